//! The shared denoising benchmark: denoises the three noisy bunnies of
//! `../shared/bench/inputs` (1%, 2%, 3% noise) with the crate's automatic defaults — the same
//! configuration for all three, nothing tuned per level or on the ground truth — times each
//! run and writes the outputs as XYZ for the benchmark's scorer.
//!
//! ```sh
//! cargo run --release --example bench_quality -- [--data ../shared/bench] [--out target/bench-quality]
//! for s in 0.01 0.02 0.03; do python3 ../shared/bench/metrics.py target/bench-quality/denoised_s$s.xyz --sigma $s; done
//! ```

use cloud_dictionary::denoise::{DictionaryChoice, PatchPursuit, RadiusChoice, StoppingRule};
use cloud_dictionary::metrics::{chamfer, TriangleMesh};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::tangential::RelaxParams;
use cloud_dictionary::{
    io, BasisDescriptor, CentreStrategy, DenoiseParams, Denoiser, Neighbourhood, PointCloud,
};
use std::path::PathBuf;

fn main() -> cloud_dictionary::Result<()> {
    let mut data = PathBuf::from("../shared/bench");
    let mut out = PathBuf::from("target/bench-quality");
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        if flag == "--synthetic" {
            return synthetic(&params_from_env());
        }
        match (flag.as_str(), args.next()) {
            ("--data", Some(v)) => data = PathBuf::from(v),
            ("--out", Some(v)) => out = PathBuf::from(v),
            _ => {
                eprintln!("usage: bench_quality [--data DIR] [--out DIR] | --synthetic");
                std::process::exit(2);
            }
        }
    }
    let params = params_from_env();
    std::fs::create_dir_all(&out).map_err(|e| cloud_dictionary::Error::Io { kind: e.kind() })?;
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("| input | points | radius | refine radius | estimated noise | seconds (threads: {threads}) | estimate / learn / code | atoms per patch (per pass) | output |");
    println!("|---|---:|---:|---:|---:|---:|---|---:|---|");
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
        let t = report.timings;
        println!(
            "| noisy_s{sigma} | {} | {:.5} | {} | {:.5} | {:.2} | {:.2} / {:.2} / {:.2} | {} | {} |",
            cloud.n_points(),
            report.radius,
            report.refine_radius.map_or("-".into(), |r| format!("{r:.5}")),
            report.noise,
            t.total.as_secs_f64(),
            t.estimate.as_secs_f64(),
            t.learn.as_secs_f64(),
            t.code.as_secs_f64(),
            atoms(&report.mean_code_sizes),
            output.display()
        );
    }
    Ok(())
}

/// The same configuration on the crate's synthetic surface (the input the defaults were
/// tuned on), scored against its analytic mesh: `--synthetic`.
fn synthetic(params: &DenoiseParams) -> cloud_dictionary::Result<()> {
    let clean = BumpySphere.sample(30_000, 7);
    let (vertices, triangles) = BumpySphere.mesh(600, 1200);
    let mesh = TriangleMesh::new(&vertices, &triangles)?;
    println!("| synthetic noise | point-to-surface | Chamfer | seconds | atoms per patch (per pass) |");
    println!("|---|---:|---:|---:|---:|");
    for sigma in [0.01, 0.02, 0.03] {
        let noisy = add_noise(&clean, sigma, 8);
        let report = Denoiser::new(params.clone())?.denoise(&PointCloud::new(noisy)?)?;
        println!(
            "| {sigma} | {:.3} | {:.3} | {:.2} | {} |",
            mesh.mean_squared_distance(&report.points)? * 1e4,
            chamfer(&report.points, &clean)? * 1e4,
            report.timings.total.as_secs_f64(),
            atoms(&report.mean_code_sizes)
        );
    }
    Ok(())
}

/// The defaults, with overrides from the environment for the ablations (the documented
/// benchmark rows use no overrides):
///
/// | variable | values |
/// |---|---|
/// | `POINTS_PER_PATCH`, `REFINE` | first-pass / refinement patch size: a number, or `cv` |
/// | `PASSES` | 1, 2, ... |
/// | `DICTIONARY` | `learned`, `axiomatic`, `plane` |
/// | `BASIS` | `cosine:K`, `legendre:K`, `zernike:N` |
/// | `ATOMS`, `SPARSITY` | `M`, `L` |
/// | `STOP` | `target:f` (mean residual `f σ²`) or `penalty:f` (`f σ²` per atom) |
/// | `PURSUIT` | `omp`, `fista:f` (LASSO, `λ = f σ`) |
/// | `NEIGHBOURHOOD` | `euclidean`, `geodesic:k` |
/// | `FRAMES` | `canonical`, `raw` (PCA axes as the eigen-solver returns them) |
/// | `CENTRES` | `every`, `fps:rounds` |
/// | `FIT_WEIGHT` | `γ` (0: off) |
/// | `ROBUST` | `off` or the scale in `σ` |
/// | `TANGENTIAL` | `off` or the number of relaxation steps |
fn params_from_env() -> DenoiseParams {
    let mut p = DenoiseParams::default();
    let var = |name: &str| std::env::var(name).ok();
    let fail = |name: &str, value: &str| -> ! {
        eprintln!("bench_quality: cannot use {name}={value} (see the table in examples/bench_quality.rs)");
        std::process::exit(2)
    };
    let number = |name: &str, v: &str| -> f64 { v.parse().unwrap_or_else(|_| fail(name, v)) };
    let radius = |name: &str, v: &str| match v {
        "cv" => RadiusChoice::CrossValidated,
        n => RadiusChoice::PointsPerPatch(number(name, n) as usize),
    };
    let split = |v: &str| -> (String, String) {
        let (a, b) = v.split_once(':').unwrap_or((v, ""));
        (a.to_string(), b.to_string())
    };
    if let Some(v) = var("POINTS_PER_PATCH") {
        p.radius = radius("POINTS_PER_PATCH", &v);
    }
    if let Some(v) = var("REFINE") {
        p.refine_radius = radius("REFINE", &v);
    }
    if let Some(v) = var("PASSES") {
        p.passes = number("PASSES", &v) as usize;
    }
    if let Some(v) = var("DICTIONARY") {
        p.dictionary = match v.as_str() {
            "learned" => DictionaryChoice::Learned,
            "axiomatic" => DictionaryChoice::Axiomatic,
            "plane" => DictionaryChoice::PlaneProjection,
            _ => fail("DICTIONARY", &v),
        };
    }
    if let Some(v) = var("BASIS") {
        let (family, size) = split(&v);
        let size = number("BASIS", &size) as usize;
        p.basis = match family.as_str() {
            "cosine" => BasisDescriptor::Cosine { order: size },
            "legendre" => BasisDescriptor::Legendre { order: size },
            "zernike" => BasisDescriptor::Zernike { n_functions: size },
            _ => fail("BASIS", &v),
        };
    }
    if let Some(v) = var("ATOMS") {
        p.n_atoms = number("ATOMS", &v) as usize;
    }
    if let Some(v) = var("SPARSITY") {
        p.sparsity = number("SPARSITY", &v) as usize;
    }
    if let Some(v) = var("STOP") {
        let (kind, f) = split(&v);
        let f = number("STOP", &f);
        p.stopping = match kind.as_str() {
            "target" => StoppingRule::NoiseTarget(f),
            "penalty" => StoppingRule::AtomPenalty(f),
            _ => fail("STOP", &v),
        };
    }
    if let Some(v) = var("PURSUIT") {
        let (kind, f) = split(&v);
        p.pursuit = match kind.as_str() {
            "omp" => PatchPursuit::Omp,
            "fista" => PatchPursuit::Lasso { lambda: number("PURSUIT", &f) },
            _ => fail("PURSUIT", &v),
        };
    }
    if let Some(v) = var("NEIGHBOURHOOD") {
        let (kind, k) = split(&v);
        p.neighbourhood = match kind.as_str() {
            "euclidean" => Neighbourhood::Euclidean,
            "geodesic" => Neighbourhood::Geodesic { neighbours: number("NEIGHBOURHOOD", &k) as usize },
            _ => fail("NEIGHBOURHOOD", &v),
        };
    }
    if let Some(v) = var("FRAMES") {
        p.canonical_frames = match v.as_str() {
            "canonical" => true,
            "raw" => false,
            _ => fail("FRAMES", &v),
        };
    }
    if let Some(v) = var("CENTRES") {
        let (kind, rounds) = split(&v);
        p.centres = match kind.as_str() {
            "every" => CentreStrategy::Every,
            "fps" => {
                CentreStrategy::FarthestPointCover { rounds: number("CENTRES", &rounds) as usize, seed: 0 }
            }
            _ => fail("CENTRES", &v),
        };
    }
    if let Some(v) = var("FIT_WEIGHT") {
        p.fit_weight_exponent = number("FIT_WEIGHT", &v);
    }
    if let Some(v) = var("ROBUST") {
        p.robust_scale = if v == "off" { None } else { Some(number("ROBUST", &v)) };
    }
    if let Some(v) = var("TANGENTIAL") {
        p.tangential = if v == "off" {
            None
        } else {
            Some(RelaxParams { iterations: number("TANGENTIAL", &v) as usize, ..RelaxParams::default() })
        };
    }
    p
}

/// Mean atoms per patch code, one figure per pass.
fn atoms(sizes: &[f64]) -> String {
    sizes.iter().map(|s| format!("{s:.2}")).collect::<Vec<_>>().join(" / ")
}
