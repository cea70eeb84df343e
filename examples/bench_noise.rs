//! The automatic noise estimate against the truth: every input of the bunny benchmark and
//! of the development set (`../shared/bench/dev`: boot, cat, scorpion, each as mesh
//! vertices and as 50,000 Poisson-disk samples), seeded synthetic spheres with even and
//! deliberately uneven sampling density at 1/2/3% noise, a dense sphere whose noise spans
//! several spacings, and two parallel sheets a few noise levels apart (a thin part, where
//! balls wider than the gap read it as noise).
//!
//! ```sh
//! cargo run --release --example bench_noise -- [--bench ../shared/bench] [--seeds N]
//! ```
//!
//! Prints one row per input (points, true σ, the estimate `Denoiser::estimated_noise`
//! makes for a run, and their ratio) and the largest relative error per group. Nothing is
//! tuned here: the truth only scores the estimate. With `--seeds N`, the range of the ratio
//! over the seeds 0..N (the seed draws the centres) and the largest error over all of them.

use clap::Parser;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, rng::Rng, DenoiseParams, Denoiser, PointCloud};
use nalgebra::Point3;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(about = "The automatic noise estimate against the true noise level")]
struct Args {
    /// The bunny benchmark folder (its `dev` folder holds the development set).
    #[arg(long, default_value = "../shared/bench")]
    bench: PathBuf,
    /// Estimate under this many seeds (0, 1, ...) and report the range of the ratios.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
}

const LEVELS: [f64; 3] = [0.01, 0.02, 0.03];

/// Two unit squares `gap` apart (`z = 0` and `z = gap`), each on a grid of spacing 0.02
/// jittered by up to 30% of it, with Gaussian noise `sigma` along `z` (the cloud of
/// `benches/thin_sheets.py`, drawn here with the crate's generator).
fn sheets(gap: f64, sigma: f64, seed: u64) -> Vec<Point3<f64>> {
    const SPACING: f64 = 0.02;
    let mut rng = Rng::new(seed ^ 0x7368_6565_7473);
    let side = (1.0 / SPACING).round() as usize;
    let mut out = Vec::with_capacity(2 * side * side);
    for height in [0.0, gap] {
        for i in 0..side * side {
            let (u, v) = ((i % side) as f64 + 0.5, (i / side) as f64 + 0.5);
            let jitter = |rng: &mut Rng| (rng.uniform() - 0.5) * 0.6;
            let (x, y) = ((u + jitter(&mut rng)) * SPACING, (v + jitter(&mut rng)) * SPACING);
            out.push(Point3::new(x, y, height + sigma * rng.normal()));
        }
    }
    out
}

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

/// One input's row: the estimate at seed 0, its ratio to the truth, and the range of the
/// ratios over `seeds` seeds; `worst` takes the largest relative error over the seeds.
fn row(
    name: &str,
    points: Vec<Point3<f64>>,
    sigma: f64,
    seeds: u64,
    worst: &mut f64,
) -> cloud_dictionary::Result<()> {
    let n = points.len();
    let cloud = PointCloud::new(points)?;
    let mut ratios = Vec::new();
    for seed in 0..seeds.max(1) {
        let denoiser = Denoiser::new(DenoiseParams { seed, ..Default::default() })?;
        ratios.push(denoiser.estimated_noise(&cloud)? / sigma);
    }
    for r in &ratios {
        *worst = worst.max((r - 1.0).abs());
    }
    let (low, high) = ratios.iter().fold((f64::MAX, f64::MIN), |(l, h), &r| (l.min(r), h.max(r)));
    let estimate = ratios[0] * sigma;
    println!("| {name} | {n} | {sigma:.3} | {estimate:.4} | {:.3} | {low:.3}–{high:.3} |", ratios[0]);
    Ok(())
}

fn file_rows(group: &str, dir: &Path, seeds: u64, worst: &mut f64) -> cloud_dictionary::Result<()> {
    for sigma in LEVELS {
        let path = dir.join(format!("noisy_s{sigma:.2}.xyz"));
        if !path.exists() {
            eprintln!("skipped: {} not found", path.display());
            continue;
        }
        row(&format!("{group} {sigma:.2}"), io::read(&path)?.points, sigma, seeds, worst)?;
    }
    Ok(())
}

fn main() -> cloud_dictionary::Result<()> {
    let args = Args::parse();
    println!("| input | points | true σ | estimate | estimate / true | over {} seeds |", args.seeds);
    println!("|---|---:|---:|---:|---:|---:|");
    // The largest relative error of each group.
    let mut groups = [
        ("bunny", 0.0),
        ("dev vertices", 0.0),
        ("dev poisson50k", 0.0),
        ("sphere even", 0.0),
        ("sphere uneven 10x", 0.0),
        ("sphere dense", 0.0),
        ("two sheets", 0.0),
    ];
    file_rows("bunny", &args.bench.join("inputs"), args.seeds, &mut groups[0].1)?;
    for shape in ["boot", "cat", "scorpion"] {
        for (group, track, sub) in [(1, "vertices", ""), (2, "poisson50k", "poisson50k")] {
            let dir = args.bench.join("dev/inputs").join(shape).join(sub);
            file_rows(&format!("{shape} {track}"), &dir, args.seeds, &mut groups[group].1)?;
        }
    }
    for (group, uneven) in [(3, false), (4, true)] {
        let name = groups[group].0;
        for (k, sigma) in LEVELS.into_iter().enumerate() {
            let seed = 11 + k as u64;
            let clean = if uneven { uneven_sphere(30_000, seed) } else { BumpySphere.sample(30_000, seed) };
            let noisy = add_noise(&clean, sigma, seed + 100);
            row(&format!("{name} {sigma:.2}"), noisy, sigma, args.seeds, &mut groups[group].1)?;
        }
    }
    // 300,000 points on the bumpy sphere: a spacing of about 0.007, so 3% noise spans
    // four spacings (the balls must grow well beyond the smallest to hold the noise).
    let dense = add_noise(&BumpySphere.sample(300_000, 21), 0.03, 121);
    row("sphere dense 0.03", dense, 0.03, args.seeds, &mut groups[5].1)?;
    for gap in [0.05, 0.1] {
        for sigma in [0.005, 0.01] {
            let seed = (gap * 1000.0) as u64 + (sigma * 1e4) as u64;
            let name = format!("sheets gap {gap} {sigma}");
            row(&name, sheets(gap, sigma, seed), sigma, args.seeds, &mut groups[6].1)?;
        }
    }
    println!();
    println!("| group | largest relative error |");
    println!("|---|---:|");
    for (name, w) in groups {
        println!("| {name} | {:.1}% |", 100.0 * w);
    }
    Ok(())
}
