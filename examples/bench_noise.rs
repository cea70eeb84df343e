//! The automatic noise estimate against the truth: every input of the bunny benchmark and
//! of the development set (`../shared/bench/dev`: boot, cat, scorpion, each as mesh
//! vertices and as 50,000 Poisson-disk samples), and seeded synthetic spheres with even
//! and deliberately uneven sampling density, at 1/2/3% noise.
//!
//! ```sh
//! cargo run --release --example bench_noise -- [--bench ../shared/bench]
//! ```
//!
//! Prints one row per input (points, true σ, the estimate `Denoiser::estimated_noise`
//! makes for a run, and their ratio) and the largest relative error per group. Nothing is
//! tuned here: the truth only scores the estimate.

use clap::Parser;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, rng::Rng, Denoiser, PointCloud};
use nalgebra::Point3;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(about = "The automatic noise estimate against the true noise level")]
struct Args {
    /// The bunny benchmark folder (its `dev` folder holds the development set).
    #[arg(long, default_value = "../shared/bench")]
    bench: PathBuf,
}

const LEVELS: [f64; 3] = [0.01, 0.02, 0.03];

/// The bumpy sphere sampled with a density that varies tenfold from one pole to the other
/// (points kept with probability `0.1 + 0.9 · (1 + z) / 2`, z the unit height).
fn uneven_sphere(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(seed ^ 0x756e_6576_656e);
    let mut out = Vec::with_capacity(n);
    let mut round = 0;
    while out.len() < n {
        for p in BumpySphere.sample(n, seed.wrapping_add(round)) {
            let z = p.coords.normalize().z;
            if out.len() < n && rng.uniform() < 0.1 + 0.9 * (1.0 + z) / 2.0 {
                out.push(p);
            }
        }
        round += 1;
    }
    out
}

fn row(name: &str, points: Vec<Point3<f64>>, sigma: f64, worst: &mut f64) -> cloud_dictionary::Result<()> {
    let n = points.len();
    let cloud = PointCloud::new(points)?;
    let estimate = Denoiser::default().estimated_noise(&cloud)?;
    let ratio = estimate / sigma;
    *worst = worst.max((ratio - 1.0).abs());
    println!("| {name} | {n} | {sigma:.3} | {estimate:.4} | {ratio:.3} |");
    Ok(())
}

fn file_rows(group: &str, dir: &Path, worst: &mut f64) -> cloud_dictionary::Result<()> {
    for sigma in LEVELS {
        let path = dir.join(format!("noisy_s{sigma:.2}.xyz"));
        if !path.exists() {
            eprintln!("skipped: {} not found", path.display());
            continue;
        }
        row(&format!("{group} {sigma:.2}"), io::read(&path)?.points, sigma, worst)?;
    }
    Ok(())
}

fn main() -> cloud_dictionary::Result<()> {
    let args = Args::parse();
    println!("| input | points | true σ | estimate | estimate / true |");
    println!("|---|---:|---:|---:|---:|");
    let mut summary = Vec::new();
    let mut worst = 0.0;
    file_rows("bunny", &args.bench.join("inputs"), &mut worst)?;
    summary.push(("bunny", worst));
    for shape in ["boot", "cat", "scorpion"] {
        for (track, sub) in [("vertices", ""), ("poisson50k", "poisson50k")] {
            let mut worst = 0.0;
            let dir = args.bench.join("dev/inputs").join(shape).join(sub);
            file_rows(&format!("{shape} {track}"), &dir, &mut worst)?;
            summary.push((if track == "vertices" { "dev vertices" } else { "dev poisson50k" }, worst));
        }
    }
    for (name, uneven) in [("sphere even", false), ("sphere uneven 10x", true)] {
        let mut worst = 0.0;
        for (k, sigma) in LEVELS.into_iter().enumerate() {
            let seed = 11 + k as u64;
            let clean = if uneven { uneven_sphere(30_000, seed) } else { BumpySphere.sample(30_000, seed) };
            row(&format!("{name} {sigma:.2}"), add_noise(&clean, sigma, seed + 100), sigma, &mut worst)?;
        }
        summary.push((name, worst));
    }
    println!();
    println!("| group | largest relative error |");
    println!("|---|---:|");
    let mut groups: Vec<(&str, f64)> = Vec::new();
    for (name, w) in summary {
        match groups.iter_mut().find(|(g, _)| *g == name) {
            Some((_, g)) => *g = g.max(w),
            None => groups.push((name, w)),
        }
    }
    for (name, w) in groups {
        println!("| {name} | {:.1}% |", 100.0 * w);
    }
    Ok(())
}
