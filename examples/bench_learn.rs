//! Benchmark program for the continuous K-SVD learner.
//!
//! - `china`: the discrete special case, 8x8 image patches of `china.jpg` from
//!   `../shared/bench/patches` (20,000 training, 2,000 held-out, mean removed). With `K = 8`
//!   cosines at the pixel centres the basis is the 2-D DCT; 256 atoms, OMP with `L = 8`.
//!   Online learning (batches of 128, forgetting 16, 10 epochs; `ALGORITHM=ksvd` for 12
//!   K-SVD sweeps). Prints held-out RMSE (grey levels) against learning time after every
//!   epoch or sweep.
//! - `bunny`: 10,000 patches (about 100 points each) of the Stanford bunny, 25 cosines,
//!   25 atoms, `L = 4`, 20 sweeps (the paper's setting); `bunny-large`: 64 cosines, 128 atoms.
//!   Prints seconds per sweep and the peak resident memory.
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo run --release --example bench_learn -- china
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_learn -- bunny
//! ```
//!
//! Data come from `$CLOUD_DICTIONARY_BENCH` (default `../shared/bench`) and
//! `$CLOUD_DICTIONARY_DATA` (default `../shared/data`).

use cloud_dictionary::learn::{
    Initialization, IterationReport, Learner, LearnerAlgorithm, LearnerParams, LearnerPursuit, TrainingSet,
};
use cloud_dictionary::{
    CentreStrategy, CosineBasis, Omp, OmpParams, PatchExtractor, PatchParams, PointCloud, Pursuit,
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

fn china(init: Initialization<f64>, sweeps: usize, rounds: usize) {
    let dir =
        PathBuf::from(std::env::var("CLOUD_DICTIONARY_BENCH").unwrap_or_else(|_| "../shared/bench".into()))
            .join("patches");
    let (Some(train), Some(test)) = (
        read_f64(&dir.join("china_8x8_train.f64"), 20_000, 64),
        read_f64(&dir.join("china_8x8_test.f64"), 2_000, 64),
    ) else {
        println!("(patches not found in {}; set CLOUD_DICTIONARY_BENCH)", dir.display());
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
        let dict =
            cloud_dictionary::ContinuousDictionary::new(CosineBasis::new(8).unwrap(), coefficients.clone())
                .unwrap();
        let atoms = dict.sample(&pixels).unwrap();
        let codes = omp.encode_batch(&atoms, &test).unwrap();
        let sq: f64 = codes.iter().map(|c| c.residual_norm * c.residual_norm).sum();
        255.0 * (sq / (test.len() as f64)).sqrt()
    };
    let params = LearnerParams {
        n_atoms: 256,
        pursuit: LearnerPursuit::Omp(OmpParams { sparsity: 8, ..Default::default() }),
        init: init.clone(),
        max_iterations: sweeps,
        tolerance: 0.0,
        atom_update_rounds: rounds,
        max_coherence: std::env::var("MAX_COHERENCE").ok().and_then(|r| r.parse().ok()).unwrap_or(0.95),
        algorithm: if std::env::var("ALGORITHM").as_deref() == Ok("ksvd") {
            LearnerAlgorithm::KSvd
        } else {
            LearnerAlgorithm::Online { batch_size: 128, forgetting: 16.0, seed: 0 }
        },
        ..Default::default()
    };
    let learner = Learner::new(params).unwrap();
    println!("## china 8x8: N = 64 (DCT), M = 256, L = 8, init {init:?}, {:?}", learner.params().algorithm);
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
    learner.fit(CosineBasis::new(8).unwrap(), &data, &mut observer).unwrap();
    println!("peak memory {:.0} MB\n", peak_memory_mb());
}

fn bunny(order: usize, n_atoms: usize) {
    let data_dir =
        PathBuf::from(std::env::var("CLOUD_DICTIONARY_DATA").unwrap_or_else(|_| "../shared/data".into()));
    let path = data_dir.join("stanford-bunny/bun_zipper.ply");
    let Some(points) = cloud_dictionary::io::read(&path).ok().map(|f| f.points) else {
        println!("(bunny not found at {}; set CLOUD_DICTIONARY_DATA)", path.display());
        return;
    };
    let cloud = PointCloud::new(points).unwrap();
    let radius = cloud.radius_for_points(100).unwrap();
    let extractor = PatchExtractor::new(PatchParams::with_radius(radius)).unwrap();
    let patches = extractor.extract(&cloud, &CentreStrategy::Random { count: 10_000, seed: 1 }).unwrap();
    let data = TrainingSet::from_patches(&patches.patches);
    let basis = CosineBasis::new(order).unwrap();
    let params = LearnerParams {
        n_atoms,
        pursuit: LearnerPursuit::Omp(OmpParams { sparsity: 4, ..Default::default() }),
        init: Initialization::Random { seed: 0 },
        max_iterations: 20,
        tolerance: 0.0,
        ..Default::default()
    };
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    let mut sweeps = Vec::new();
    let mut last = Duration::ZERO;
    let start = Instant::now();
    let fitted = Learner::new(params)
        .unwrap()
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
    let args: Vec<String> = std::env::args().skip(1).collect();
    let wants = |s: &str| args.is_empty() || args.iter().any(|a| a == s);
    if wants("china") {
        // K-SVD (ALGORITHM=ksvd): 12 sweeps; online (default): 10 epochs.
        let rounds = std::env::var("ROUNDS").ok().and_then(|r| r.parse().ok()).unwrap_or(2);
        let sweeps = if std::env::var("ALGORITHM").as_deref() == Ok("ksvd") { 12 } else { 10 };
        china(Initialization::Signals { seed: 0 }, sweeps, rounds);
    }
    if wants("bunny") || wants("bunny-large") {
        println!("| setting | threads | median s/sweep | first sweep s (with cache) | total s | peak MB | RMS error (patch units) |");
        println!("|---|---:|---:|---:|---:|---:|---:|");
    }
    if wants("bunny") {
        bunny(5, 25);
    }
    if wants("bunny-large") {
        bunny(8, 128);
    }
}
