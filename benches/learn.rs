//! Criterion benchmark for continuous K-SVD sweeps: 2,000 synthetic patches of 60..120
//! points, 25 cosines, 25 atoms, `L = 4`, three sweeps per iteration (cache building
//! included).
//!
//! `cargo bench --bench learn` (prefix `RAYON_NUM_THREADS=1` for one thread); the bunny and
//! image-patch figures come from `examples/bench_learn.rs`.

use cloud_dictionary::learn::{KSvd, KSvdParams, Learner, LearnerParams, TrainingSet};
use cloud_dictionary::rng::Rng;
use cloud_dictionary::{CosineBasis, Omp, OmpParams};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{DVector, Point2};
use std::hint::black_box;

fn patches(count: usize) -> TrainingSet<f64> {
    let mut rng = Rng::new(1);
    let mut data = TrainingSet::new();
    for _ in 0..count {
        let (a, b, f) = (rng.uniform_in(-0.3, 0.3), rng.uniform_in(-0.3, 0.3), rng.uniform_in(1.0, 4.0));
        let l = 60 + rng.below(61);
        let grid: Vec<Point2<f64>> = (0..l)
            .map(|_| {
                let (r, t) = (rng.uniform().sqrt(), rng.uniform_in(0.0, std::f64::consts::TAU));
                Point2::new(r * t.cos(), r * t.sin())
            })
            .collect();
        let y = DVector::from_iterator(
            l,
            grid.iter().map(|p| a * p.x * p.x + b * p.y * p.y + 0.05 * (f * p.x).sin() + 0.01 * rng.normal()),
        );
        data.push(grid, y).unwrap();
    }
    data
}

fn sweeps(c: &mut Criterion) {
    let data = patches(2000);
    let learning = LearnerParams { max_iterations: 3, tolerance: 0.0, ..Default::default() };
    let omp = Omp::new(OmpParams::default()).unwrap();
    let learner = KSvd::new(KSvdParams { learning, ..Default::default() }, omp).unwrap();
    let mut group = c.benchmark_group("continuous K-SVD, 2000 patches, N = M = 25, L = 4");
    group.throughput(Throughput::Elements(3 * 2000));
    group.bench_function("3 sweeps", |b| {
        b.iter(|| black_box(learner.fit(CosineBasis::new(5).unwrap(), &data, &mut ()).unwrap()))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(5));
    targets = sweeps
}
criterion_main!(benches);
