//! Criterion benchmarks for pursuit: OMP in the paper's regime (many small problems with
//! their own `D(G)`, l in 60..200, N = M = 25, L = 4: `D(G)` given, sampled, or never
//! formed when coding from the grid), batch OMP and batch FISTA at the
//! standard size (n = 64, M = 256, L = 8, fixed `D`).
//!
//! `cargo bench --bench pursuit` (prefix `RAYON_NUM_THREADS=1` for one thread); figures in
//! `docs/benchmarks.md`.

#[path = "../examples/support/problems.rs"]
mod problems;
use cloud_dictionary::{GridSampler, Lasso, LassoParams, Omp, OmpParams, Pursuit, SparseCode, Workspace};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use problems::{PaperProblems, StandardProblems};
use std::hint::black_box;

fn paper_regime(c: &mut Criterion) {
    let count = 1000;
    let PaperProblems { dictionary: dict, grids, atoms, signals, .. } = PaperProblems::new(count);
    let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() }).unwrap();
    let (mut work, mut code, mut sampler) = (Workspace::new(), SparseCode::new(), GridSampler::new());
    let mut group = c.benchmark_group("paper regime: 1000 problems, l in 60..200, N = M = 25, L = 4");
    group.throughput(Throughput::Elements(count as u64));
    group.bench_function("OMP, D(G) given", |b| {
        b.iter(|| {
            for (d, y) in atoms.iter().zip(&signals) {
                omp.encode_into(d.as_view(), y, &mut work, &mut code).unwrap();
            }
            black_box(&code);
        })
    });
    group.bench_function("sample D(G) + OMP", |b| {
        b.iter(|| {
            for (g, y) in grids.iter().zip(&signals) {
                let d = sampler.sample(&dict, g).unwrap();
                omp.encode_into(d, y, &mut work, &mut code).unwrap();
            }
            black_box(&code);
        })
    });
    group.bench_function("OMP from the grid (Pursuit::encode_at)", |b| {
        b.iter(|| {
            for (g, y) in grids.iter().zip(&signals) {
                omp.encode_at(&dict, g, y, &mut work, &mut code).unwrap();
            }
            black_box(&code);
        })
    });
    group.finish();
}

fn standard_size(c: &mut Criterion) {
    let count = 10_000;
    let StandardProblems { atoms, signals, .. } = StandardProblems::new(count);
    let omp = Omp::new(OmpParams { sparsity: 8, ..Default::default() }).unwrap();
    let mut group = c.benchmark_group("standard size: n = 64, M = 256");
    group.throughput(Throughput::Elements(count as u64));
    group.bench_function("batch OMP, L = 8, 10000 signals", |b| {
        b.iter(|| black_box(omp.encode_batch(&atoms, &signals).unwrap()))
    });
    let few = signals.columns(0, 500).into_owned();
    let lasso =
        Lasso::new(LassoParams { lambda: 0.156, max_iterations: 200, tolerance: 0.0, ..Default::default() })
            .unwrap();
    group.throughput(Throughput::Elements(500));
    group.bench_function("batch FISTA, lambda = 0.156, 200 iterations, 500 signals", |b| {
        b.iter(|| black_box(lasso.encode_batch(&atoms, &few).unwrap()))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = paper_regime, standard_size
}
criterion_main!(benches);
