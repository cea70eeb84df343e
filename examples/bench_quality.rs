//! The shared denoising benchmark: denoises the three noisy bunnies of
//! `../shared/bench/inputs` (1%, 2%, 3% noise) with the crate's automatic defaults — the same
//! configuration for all three, nothing tuned per level or on the ground truth — times each
//! run and writes the outputs as XYZ for the benchmark's scorer.
//!
//! ```sh
//! cargo run --release --example bench_quality -- [--data ../shared/bench] [--out target/bench-quality]
//! for s in 0.01 0.02 0.03; do python3 ../shared/bench/metrics.py target/bench-quality/denoised_s$s.xyz --sigma $s; done
//! ```

use cloud_dictionary::denoise::{DictionaryChoice, RadiusChoice, StoppingRule};
use cloud_dictionary::{io, DenoiseParams, Denoiser, Neighbourhood, PointCloud};
use std::path::PathBuf;

fn main() -> cloud_dictionary::Result<()> {
    let mut data = PathBuf::from("../shared/bench");
    let mut out = PathBuf::from("target/bench-quality");
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        match (flag.as_str(), args.next()) {
            ("--data", Some(v)) => data = PathBuf::from(v),
            ("--out", Some(v)) => out = PathBuf::from(v),
            _ => {
                eprintln!("usage: bench_quality [--data DIR] [--out DIR]");
                std::process::exit(2);
            }
        }
    }
    // `POINTS_PER_PATCH` (a number, or `cv` for cross-validation), `PASSES` and `DICTIONARY`
    // (plane, axiomatic) override the defaults for exploration (the documented
    // benchmark rows use the defaults).
    let mut params = DenoiseParams::default();
    match std::env::var("POINTS_PER_PATCH").as_deref() {
        Ok("cv") => params.radius = RadiusChoice::CrossValidated,
        Ok(n) => params.radius = RadiusChoice::PointsPerPatch(n.parse().unwrap_or(100)),
        Err(_) => {}
    }
    if let Some(p) = std::env::var("PASSES").ok().and_then(|v| v.parse().ok()) {
        params.passes = p;
    }
    match std::env::var("DICTIONARY").as_deref() {
        Ok("plane") => params.dictionary = DictionaryChoice::PlaneProjection,
        Ok("axiomatic") => params.dictionary = DictionaryChoice::Axiomatic,
        _ => {}
    }
    if let Ok(rule) = std::env::var("STOP") {
        let (kind, factor) = rule.split_once(':').unwrap_or((rule.as_str(), ""));
        let factor: f64 = factor.parse().unwrap_or(2.0);
        params.stopping = match kind {
            "target" => StoppingRule::NoiseTarget(factor),
            _ => StoppingRule::AtomPenalty(factor),
        };
    }
    if let Some(l) = std::env::var("SPARSITY").ok().and_then(|v| v.parse().ok()) {
        params.sparsity = l;
    }
    if let Some(m) = std::env::var("ATOMS").ok().and_then(|v| v.parse().ok()) {
        params.n_atoms = m;
    }
    if let Some(k) = std::env::var("GEODESIC").ok().and_then(|v| v.parse().ok()) {
        params.neighbourhood = Neighbourhood::Geodesic { neighbours: k };
    }
    std::fs::create_dir_all(&out).map_err(|e| cloud_dictionary::Error::Io { kind: e.kind() })?;
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("| input | points | radius | estimated noise | seconds (threads: {threads}) | output |");
    println!("|---|---:|---:|---:|---:|---|");
    for sigma in ["0.01", "0.02", "0.03"] {
        let input = data.join(format!("inputs/noisy_s{sigma}.xyz"));
        let points = match io::read(&input) {
            Ok(f) => f.points,
            Err(e) => {
                println!("(cannot read {}: {e})", input.display());
                continue;
            }
        };
        let cloud = PointCloud::new(points)?;
        let report = Denoiser::new(params.clone())?.denoise(&cloud)?;
        let output = out.join(format!("denoised_s{sigma}.xyz"));
        io::write(&output, &report.points)?;
        println!(
            "| noisy_s{sigma} | {} | {:.5} | {:.5} | {:.2} | {} |",
            cloud.n_points(),
            report.radius,
            report.noise,
            report.timings.total.as_secs_f64(),
            output.display()
        );
    }
    Ok(())
}
