//! Criterion benchmarks for patch extraction and averaged reconstruction on a synthetic
//! 20,000-point bumpy sphere at about 100 points per patch.
//!
//! `cargo bench --bench patches` (prefix `RAYON_NUM_THREADS=1` for one thread); the
//! full-bunny and million-point figures come from `examples/bench_patches.rs`.

use cloud_dictionary::rng::Rng;
use cloud_dictionary::{Accumulator, CentreStrategy, PatchExtractor, PatchParams, PointCloud, Weighting};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Point3;
use std::hint::black_box;

fn bumpy_sphere(n: usize) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(1);
    (0..n)
        .map(|_| {
            let (z, t) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(0.0, std::f64::consts::TAU));
            let s = (1.0 - z * z).sqrt();
            let (x, y) = (s * t.cos(), s * t.sin());
            let r = 1.0 + 0.05 * (8.0 * x).sin() * (6.0 * y).sin();
            Point3::new(r * x, r * y, r * z)
        })
        .collect()
}

fn extraction(c: &mut Criterion) {
    let cloud = PointCloud::new(bumpy_sphere(20_000)).unwrap();
    let radius = cloud.radius_for_points(100).unwrap();
    let extractor = PatchExtractor::new(PatchParams::with_radius(radius)).unwrap();
    let mut group = c.benchmark_group("patches, 20000-point sphere, ~100 points each");
    group.throughput(Throughput::Elements(cloud.n_points() as u64));
    group.bench_function("every point", |b| {
        b.iter(|| black_box(extractor.extract(&cloud, &CentreStrategy::Every).unwrap()))
    });
    let cover = CentreStrategy::FarthestPointCover { rounds: 2, seed: 1 };
    group.bench_function("farthest-point cover, 2 rounds", |b| {
        b.iter(|| black_box(extractor.extract(&cloud, &cover).unwrap()))
    });
    let set = extractor.extract(&cloud, &CentreStrategy::Every).unwrap();
    group.bench_function("identity reconstruction of every-point patches", |b| {
        b.iter(|| {
            let mut acc = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
            for patch in &set.patches {
                acc.add_heights(patch, patch.signal.as_slice()).unwrap();
            }
            black_box(acc.finish(&cloud).unwrap())
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(5));
    targets = extraction
}
criterion_main!(benches);
