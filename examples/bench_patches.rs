//! Benchmark program for patch extraction: patches around every point of the Stanford
//! bunny (35,947 points) and of synthetic bumpy spheres of 100,000 and 1,000,000 points, at
//! a radius giving about 100 points per patch. Prints medians of repeated runs.
//!
//! ```sh
//! cargo run --release --example bench_patches                      # all cores
//! RAYON_NUM_THREADS=1 cargo run --release --example bench_patches
//! ```
//!
//! The bunny is read from `DIR/stanford-bunny/bun_zipper.ply` (`--data DIR`, default
//! `../shared/data`); without it that row is skipped with a message.

use cloud_dictionary::rng::Rng;
use cloud_dictionary::{CentreStrategy, PatchExtractor, PatchParams, PointCloud};
use nalgebra::Point3;
use std::path::PathBuf;
use std::time::Instant;

/// `n` points on a sphere with bumps, Fibonacci-spiral sampled with jitter.
fn bumpy_sphere(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(seed);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + rng.uniform()) / n as f64;
            let s = (1.0 - z * z).max(0.0).sqrt();
            let t = golden * i as f64;
            let (x, y) = (s * t.cos(), s * t.sin());
            let r = 1.0 + 0.05 * (8.0 * x).sin() * (6.0 * y).sin() * (5.0 * z).cos();
            Point3::new(r * x, r * y, r * z)
        })
        .collect()
}

fn measure(name: &str, points: Vec<Point3<f64>>, runs: usize) {
    let start = Instant::now();
    let cloud = PointCloud::new(points).expect("valid cloud");
    let index_seconds = start.elapsed().as_secs_f64();
    let radius = cloud.radius_for_points(100).expect("radius");
    let extractor = PatchExtractor::new(PatchParams::with_radius(radius)).expect("params");
    let centres = extractor.centres(&cloud, &CentreStrategy::Every).expect("centres");
    let mut times = Vec::new();
    let mut mean_points = 0.0;
    for _ in 0..runs {
        let start = Instant::now();
        let mut total = 0usize;
        // Chunks keep memory bounded on large clouds: patches are dropped after each chunk.
        for chunk in centres.chunks(50_000) {
            let set = extractor.extract_at(&cloud, chunk).expect("extraction");
            total += set.patches.iter().map(|p| p.n_points()).sum::<usize>();
        }
        times.push(start.elapsed().as_secs_f64());
        mean_points = total as f64 / centres.len() as f64;
    }
    times.sort_by(f64::total_cmp);
    let median = times[runs / 2];
    println!(
        "| {name} | {} | {radius:.5} | {mean_points:.1} | {index_seconds:.3} | {median:.3} | {:.0} |",
        cloud.n_points(),
        cloud.n_points() as f64 / median
    );
}

/// Patch extraction around every point of the bunny and of large synthetic spheres.
#[derive(clap::Parser)]
struct Args {
    /// The data folder (with `stanford-bunny/bun_zipper.ply`).
    #[arg(long, default_value = "../shared/data")]
    data: PathBuf,
}

fn main() {
    let args: Args = clap::Parser::parse();
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("Patches around every point, r for ~100 points per patch; threads: {threads}\n");
    println!("| cloud | points | radius | points/patch | index s | median extract s | patches/s |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let bunny = args.data.join("stanford-bunny/bun_zipper.ply");
    match cloud_dictionary::io::read(&bunny).ok().map(|f| f.points) {
        Some(points) => measure("Stanford bunny", points, 7),
        None => println!("(bunny not found at {}; pass --data DIR)", bunny.display()),
    }
    measure("bumpy sphere", bumpy_sphere(100_000, 1), 5);
    measure("bumpy sphere", bumpy_sphere(1_000_000, 2), 3);
}
