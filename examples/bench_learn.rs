//! Benchmark program for the continuous K-SVD learner.
//!
//! - `china`: the discrete special case, 8x8 image patches of `china.jpg` from
//!   `../shared/bench/patches` (20,000 training, 2,000 held-out, mean removed). With `K = 8`
//!   cosines at the pixel centres the basis is the 2-D DCT; 256 atoms, OMP with `L = 8`.
//!   Online learning (batches of 128, forgetting 16, 10 epochs; `--algorithm ksvd` for 12
//!   K-SVD sweeps, `--rounds R` alternations per atom, `--max-coherence c`). Prints held-out RMSE (grey levels) against learning time after every
//!   epoch or sweep.
//! - `bunny`: 10,000 patches (about 100 points each) of the Stanford bunny, 25 cosines,
//!   25 atoms, `L = 4`, 20 sweeps (the paper's setting); `bunny-large`: 64 cosines, 128 atoms.
//!   Prints seconds per sweep and the peak resident memory.
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo run --release --example bench_learn -- china
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_learn -- bunny
//! cargo run --release --example bench_learn -- --help
//! ```
//!
//! Data come from `--bench DIR` (default `../shared/bench`) and `--data DIR` (default
//! `../shared/data`).

use clap::{Parser, ValueEnum};
use cloud_dictionary::learn::{
    Initialization, IterationReport, KSvd, KSvdParams, Learner, LearnerParams, OnlineLearner, OnlineParams,
    TrainingSet,
};
use cloud_dictionary::{
    BasisDictionary, CentreStrategy, ContinuousDictionary, CosineBasis, Omp, OmpParams, PatchExtractor,
    PatchParams, PointCloud, Pursuit,
};
use nalgebra::{DMatrix, Point2};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn read_f64(path: &PathBuf, rows: usize, cols: usize) -> Option<DMatrix<f64>> {
    let bytes = std::fs::read(path).ok()?;
    if bytes.len() != rows * cols * 8 {
        return None;
    }
    let values: Vec<f64> = bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
    // Row-major patches become the columns of a 64 x rows matrix.
    Some(DMatrix::from_column_slice(cols, rows, &values))
}

fn peak_memory_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Which learner the china benchmark runs.
#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum Algorithm {
    /// Online mini-batches (batches of 128, forgetting 16), 10 epochs.
    Online,
    /// Continuous K-SVD, 12 sweeps.
    Ksvd,
}

/// Which benchmarks run.
#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum Benchmark {
    China,
    Bunny,
    BunnyLarge,
}

/// Benchmarks of the learners: image patches (the discrete special case) and bunny patches.
#[derive(Parser)]
struct Args {
    /// The benchmarks to run (all if none is named).
    #[arg(value_enum)]
    benchmarks: Vec<Benchmark>,
    /// The learner of the china benchmark.
    #[arg(long, value_enum, default_value_t = Algorithm::Online)]
    algorithm: Algorithm,
    /// K-SVD alternations per atom update.
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// K-SVD replaces an atom whose coherence with an earlier one exceeds this.
    #[arg(long, default_value_t = 0.95)]
    max_coherence: f64,
    /// The benchmark folder (with `patches/china_8x8_*.f64`).
    #[arg(long, default_value = "../shared/bench")]
    bench: PathBuf,
    /// The data folder (with `stanford-bunny/bun_zipper.ply`).
    #[arg(long, default_value = "../shared/data")]
    data: PathBuf,
}

fn china(args: &Args) {
    let dir = args.bench.join("patches");
    let (Some(train), Some(test)) = (
        read_f64(&dir.join("china_8x8_train.f64"), 20_000, 64),
        read_f64(&dir.join("china_8x8_test.f64"), 2_000, 64),
    ) else {
        println!("(patches not found in {}; pass --bench DIR)", dir.display());
        return;
    };
    let pixels: Vec<Point2<f64>> = (0..64)
        .map(|i| Point2::new((2 * (i % 8) + 1) as f64 / 8.0 - 1.0, (2 * (i / 8) + 1) as f64 / 8.0 - 1.0))
        .collect();
    let mut data = TrainingSet::new();
    for column in train.column_iter() {
        data.push(pixels.clone(), column.into_owned()).unwrap();
    }
    let omp = Omp::new(OmpParams { sparsity: 8, ..Default::default() }).unwrap();
    let held_out_rmse = |coefficients: &DMatrix<f64>| -> f64 {
        let dict = BasisDictionary::new(CosineBasis::new(8).unwrap(), coefficients.clone()).unwrap();
        let atoms = dict.sample(&pixels).unwrap();
        let codes = omp.encode_batch(&atoms, &test).unwrap();
        let sq: f64 = codes.iter().map(|c| c.residual_norm * c.residual_norm).sum();
        255.0 * (sq / (test.len() as f64)).sqrt()
    };
    let init = Initialization::Signals { seed: 0 };
    let sweeps = if args.algorithm == Algorithm::Ksvd { 12 } else { 10 };
    let learning = LearnerParams {
        n_atoms: 256,
        init: init.clone(),
        max_iterations: sweeps,
        tolerance: 0.0,
        ..Default::default()
    };
    println!("## china 8x8: N = 64 (DCT), M = 256, L = 8, init {init:?}, {:?}", args.algorithm);
    println!("| sweep | learning s | held-out RMSE | replaced atoms |");
    println!("|---:|---:|---:|---:|");
    // Held-out evaluation runs inside the observer; its time is taken out of the timeline.
    let mut evaluation = Duration::ZERO;
    let mut observer = |r: &IterationReport<f64>| {
        let e = Instant::now();
        let rmse = held_out_rmse(&r.coefficients);
        evaluation += e.elapsed();
        println!(
            "| {} | {:.2} | {rmse:.2} | {} |",
            r.iteration,
            (r.elapsed - evaluation + e.elapsed()).as_secs_f64(),
            r.replaced_atoms.len()
        );
        ControlFlow::Continue(())
    };
    let basis = CosineBasis::new(8).unwrap();
    match args.algorithm {
        Algorithm::Ksvd => {
            let params =
                KSvdParams { learning, atom_update_rounds: args.rounds, max_coherence: args.max_coherence };
            KSvd::new(params, omp).unwrap().fit(basis, &data, &mut observer).unwrap();
        }
        Algorithm::Online => {
            let params = OnlineParams { learning, batch_size: 128, forgetting: 16.0, seed: 0 };
            OnlineLearner::new(params, omp).unwrap().fit(basis, &data, &mut observer).unwrap();
        }
    }
    println!("peak memory {:.0} MB\n", peak_memory_mb());
}

fn bunny(args: &Args, order: usize, n_atoms: usize) {
    let path = args.data.join("stanford-bunny/bun_zipper.ply");
    let Some(points) = cloud_dictionary::io::read(&path).ok().map(|f| f.points) else {
        println!("(bunny not found at {}; pass --data DIR)", path.display());
        return;
    };
    let cloud = PointCloud::new(points).unwrap();
    let radius = cloud.radius_for_points(100).unwrap();
    let extractor = PatchExtractor::new(PatchParams::with_radius(radius)).unwrap();
    let patches = extractor.extract(&cloud, &CentreStrategy::Random { count: 10_000, seed: 1 }).unwrap();
    let data = TrainingSet::from_patches(&patches.patches).unwrap();
    let basis = CosineBasis::new(order).unwrap();
    let learning = LearnerParams {
        n_atoms,
        init: Initialization::Random { seed: 0 },
        max_iterations: 20,
        tolerance: 0.0,
        ..Default::default()
    };
    let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() }).unwrap();
    let learner = KSvd::new(KSvdParams { learning, ..Default::default() }, omp).unwrap();
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    let mut sweeps = Vec::new();
    let mut last = Duration::ZERO;
    let start = Instant::now();
    let fitted = learner
        .fit(basis, &data, &mut |r: &IterationReport<f64>| {
            sweeps.push((r.elapsed - last).as_secs_f64());
            last = r.elapsed;
            ControlFlow::Continue(())
        })
        .unwrap();
    let total = start.elapsed().as_secs_f64();
    let mut sorted = sweeps.clone();
    sorted.sort_by(f64::total_cmp);
    let mean_points = data.n_samples() as f64 / data.n_signals() as f64;
    println!(
        "| bunny, {} patches ({mean_points:.0} points), N = {}, M = {n_atoms}, L = 4 | {threads} | {:.3} | {:.3} | {total:.2} | {:.0} | {:.4} → {:.4} |",
        data.n_signals(),
        order * order,
        sorted[sorted.len() / 2],
        sweeps[0],
        peak_memory_mb(),
        fitted.reports[0].rms_error,
        fitted.reports.last().unwrap().rms_error,
    );
}

fn main() {
    let args = Args::parse();
    let wants = |b: Benchmark| args.benchmarks.is_empty() || args.benchmarks.contains(&b);
    if wants(Benchmark::China) {
        china(&args);
    }
    if wants(Benchmark::Bunny) || wants(Benchmark::BunnyLarge) {
        println!("| setting | threads | median s/sweep | first sweep s (with cache) | total s | peak MB | RMS error (patch units) |");
        println!("|---|---:|---:|---:|---:|---:|---:|");
    }
    if wants(Benchmark::Bunny) {
        bunny(&args, 5, 25);
    }
    if wants(Benchmark::BunnyLarge) {
        bunny(&args, 8, 128);
    }
}
