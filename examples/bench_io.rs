//! Reading and writing speed of the point-cloud formats, in memory (no disk): a seeded
//! cloud with colours and faces in each PLY format and as XYZ, each read and written five
//! times; medians.
//!
//! ```sh
//! cargo run --release --example bench_io --features las -- [--points 2000000]
//! ```

use clap::Parser;
use cloud_dictionary::io::{self, FileFormat, PlyFormat};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Points in the cloud.
    #[arg(long, default_value_t = 2_000_000)]
    points: usize,
}

fn median(mut f: impl FnMut() -> cloud_dictionary::Result<()>) -> cloud_dictionary::Result<f64> {
    let mut times = Vec::new();
    for _ in 0..5 {
        let start = Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok(times[2])
}

fn main() -> cloud_dictionary::Result<()> {
    let n = Args::parse().points;
    let mut text = format!("ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n", n / 3);
    let mut rng = cloud_dictionary::rng::Rng::new(1);
    for i in 0..n {
        let (x, y, z) = (rng.normal() as f32, rng.normal() as f32, rng.normal() as f32);
        text.push_str(&format!("{x} {y} {z} {} {} {}\n", i % 256, (i / 256) % 256, 7));
    }
    for f in 0..n / 3 {
        text.push_str(&format!("3 {} {} {}\n", 3 * f, 3 * f + 1, 3 * f + 2));
    }
    let file = io::parse_ply(text.as_bytes())?;
    println!("| {n} points, colours, {} faces | MB | read s | read Mpoints/s | write s |", n / 3);
    println!("|---|---:|---:|---:|---:|");
    for format in [PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian, PlyFormat::Ascii] {
        let mut copy = file.clone();
        if let Some(document) = copy.ply_mut() {
            document.format = format;
        }
        let bytes = copy.to_bytes(FileFormat::Ply)?;
        let read = median(|| io::parse_ply(&bytes).map(drop))?;
        let write = median(|| copy.to_bytes(FileFormat::Ply).map(drop))?;
        println!(
            "| PLY {format:?} | {} | {read:.3} | {:.1} | {write:.3} |",
            bytes.len() / 1_000_000,
            n as f64 / read / 1e6
        );
    }
    let points_only = file.clone().points_only();
    let bytes = points_only.to_bytes(FileFormat::Xyz)?;
    let read = median(|| io::parse_xyz_file(&bytes).map(drop))?;
    let write = median(|| points_only.to_bytes(FileFormat::Xyz).map(drop))?;
    println!(
        "| XYZ (points only) | {} | {read:.3} | {:.1} | {write:.3} |",
        bytes.len() / 1_000_000,
        n as f64 / read / 1e6
    );
    #[cfg(feature = "las")]
    for format in [FileFormat::Las, FileFormat::Laz] {
        let bytes = points_only.to_bytes(format)?;
        let read_back = io::parse_las(bytes.clone())?;
        let read = median(|| io::parse_las(bytes.clone()).map(drop))?;
        let write = median(|| read_back.to_bytes(format).map(drop))?;
        let rate = n as f64 / read / 1e6;
        println!(
            "| {format:?} (points only) | {} | {read:.3} | {rate:.1} | {write:.3} |",
            bytes.len() / 1_000_000
        );
    }
    Ok(())
}
