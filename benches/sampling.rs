//! Criterion benchmarks: sampling `Φ(G)` and `D(G) = Φ(G) A` at the paper's size
//! (l = 100, N = M = 25) and at the standard size (8x8 pixel grid, N = 64, M = 256).
//!
//! `cargo bench --bench sampling`; figures in `docs/benchmarks.md`.

use cloud_dictionary::rng::Rng;
use cloud_dictionary::synthetic::disk_points;
use cloud_dictionary::{Basis, BasisDictionary, CosineBasis, GridSampler, LegendreBasis, ZernikeBasis};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Point2;
use std::hint::black_box;

fn basis_values(c: &mut Criterion) {
    let grid = disk_points(&mut Rng::new(1), 100);
    let families: [(&str, Box<dyn Basis<f64>>); 3] = [
        ("cosine K=5", Box::new(CosineBasis::new(5).unwrap())),
        ("legendre K=5", Box::new(LegendreBasis::new(5).unwrap())),
        ("zernike N=25", Box::new(ZernikeBasis::new(25).unwrap())),
    ];
    let mut group = c.benchmark_group("phi(G), l = 100, N = 25");
    group.throughput(Throughput::Elements(grid.len() as u64));
    let mut out = vec![0.0; 100 * 25];
    for (name, basis) in &families {
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| basis.sample_into(black_box(&grid), &mut out).unwrap())
        });
    }
    group.finish();
}

fn sampled_atoms(c: &mut Criterion) {
    let mut group = c.benchmark_group("D(G) = phi(G) A");
    let paper = BasisDictionary::random(CosineBasis::new(5).unwrap(), 25, 2).unwrap();
    let grid = disk_points(&mut Rng::new(3), 100);
    let mut sampler = GridSampler::new();
    group.throughput(Throughput::Elements(1));
    group.bench_function("paper: l = 100, N = M = 25", |b| {
        b.iter(|| {
            black_box(sampler.sample(&paper, black_box(&grid)).unwrap());
        })
    });
    let standard = BasisDictionary::random(CosineBasis::new(8).unwrap(), 256, 4).unwrap();
    let pixels: Vec<Point2<f64>> = (0..64)
        .map(|i| Point2::new((2 * (i % 8) + 1) as f64 / 8.0 - 1.0, (2 * (i / 8) + 1) as f64 / 8.0 - 1.0))
        .collect();
    group.bench_function("standard: 8x8 pixels, N = 64, M = 256", |b| {
        b.iter(|| {
            black_box(sampler.sample(&standard, black_box(&pixels)).unwrap());
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = basis_values, sampled_atoms
}
criterion_main!(benches);
