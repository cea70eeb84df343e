//! Criterion benchmarks of the denoising façade and its new stages on the synthetic
//! default (20,000 points, σ = 1%): the whole automatic run, geodesic patch extraction,
//! and the tangential relaxation.
//!
//! `cargo bench --bench denoise` (prefix `RAYON_NUM_THREADS=2` for two threads); the
//! bunny benchmark's figures come from `examples/bench_quality.rs`.

use cloud_dictionary::geometry::{relax_tangentially, RelaxParams};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{CentreStrategy, Denoiser, Neighbourhood, PatchExtractor, PatchParams, PointCloud};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

fn denoise(c: &mut Criterion) {
    let cloud = PointCloud::new(add_noise(&BumpySphere.sample(20_000, 1), 0.01, 2)).unwrap();
    let radius = cloud.radius_for_points(100).unwrap();
    let mut group = c.benchmark_group("denoise, 20000-point sphere, σ = 1%");
    group.sample_size(10);
    group.throughput(Throughput::Elements(cloud.n_points() as u64));
    let denoiser = Denoiser::default();
    group.bench_function("whole automatic run", |b| b.iter(|| black_box(denoiser.denoise(&cloud).unwrap())));
    let geodesic = PatchExtractor::new(PatchParams {
        neighbourhood: Neighbourhood::Geodesic { neighbours: 6 },
        ..PatchParams::with_radius(radius)
    })
    .unwrap();
    group.bench_function("geodesic patches at every point (~100 points)", |b| {
        b.iter(|| black_box(geodesic.extract(&cloud, &CentreStrategy::Every).unwrap()))
    });
    let set = geodesic.extract(&cloud, &CentreStrategy::Every).unwrap();
    let mut normals = vec![nalgebra::Vector3::zeros(); cloud.n_points()];
    for patch in &set.patches {
        normals[patch.centre] = patch.frame.normal();
    }
    let mobility = vec![1.0; cloud.n_points()];
    let spacing = cloud.mean_spacing(1).unwrap();
    group.bench_function("tangential relaxation, 2 steps", |b| {
        b.iter(|| {
            black_box(
                relax_tangentially(cloud.points(), &normals, &mobility, spacing, &RelaxParams::default())
                    .unwrap(),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, denoise);
criterion_main!(benches);
