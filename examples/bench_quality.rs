//! The shared denoising benchmark: denoises the three noisy bunnies of
//! `../shared/bench/inputs` (1%, 2%, 3% noise) with the crate's automatic defaults — the same
//! configuration for all three, nothing tuned per level or on the ground truth — times each
//! run and writes the outputs as XYZ for the benchmark's scorer.
//!
//! ```sh
//! cargo run --release --example bench_quality -- [--data ../shared/bench] [--out target/bench-quality]
//! cargo run --release --example bench_quality -- --help   # the ablation flags
//! for s in 0.01 0.02 0.03; do python3 ../shared/bench/metrics.py target/bench-quality/denoised_s$s.xyz --sigma $s; done
//! ```

use clap::Parser;
use cloud_dictionary::metrics::{chamfer, TriangleMesh};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, DenoiseParams, Denoiser, PointCloud};
use std::path::PathBuf;
mod support;

/// Denoises the shared bunny benchmark's inputs (or, with --synthetic, the crate's
/// synthetic surface) with the automatic defaults or the overrides given.
#[derive(Parser)]
struct Args {
    /// The benchmark folder (with `inputs/noisy_s0.0N.xyz`).
    #[arg(long, default_value = "../shared/bench")]
    data: PathBuf,
    /// Where the denoised clouds go.
    #[arg(long, default_value = "target/bench-quality")]
    out: PathBuf,
    /// Run on the synthetic sphere instead, scored against its analytic mesh.
    #[arg(long, conflicts_with_all = ["data", "out"])]
    synthetic: bool,
    #[command(flatten)]
    params: support::flags::DenoiseFlags,
}

fn main() -> cloud_dictionary::Result<()> {
    let args = Args::parse();
    let params = args.params.params();
    if args.synthetic {
        return synthetic(&params);
    }
    std::fs::create_dir_all(&args.out).map_err(|e| cloud_dictionary::Error::io("create", &args.out, e))?;
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("| input | points | radius | refine radius | estimated noise | seconds (threads: {threads}) | estimate / learn / extract / code / average / relax | atoms per patch (per pass) | tangential move, median / p99 (spacings) | output |");
    println!("|---|---:|---:|---:|---:|---:|---|---:|---:|---|");
    for sigma in ["0.01", "0.02", "0.03"] {
        let input = args.data.join(format!("inputs/noisy_s{sigma}.xyz"));
        let points = match io::read(&input) {
            Ok(f) => f.points,
            Err(e) => {
                println!("(cannot read {}: {e})", input.display());
                continue;
            }
        };
        let cloud = PointCloud::new(points)?;
        // Normals (for the tangential move) leave the points as they are.
        let report = Denoiser::new(DenoiseParams { normals: true, ..params.clone() })?.denoise(&cloud)?;
        let output = args.out.join(format!("denoised_s{sigma}.xyz"));
        io::write(&output, &report.points)?;
        let t = report.timings;
        println!(
            "| noisy_s{sigma} | {} | {:.5} | {} | {:.5} | {:.2} | {} | {} | {} | {} |",
            cloud.n_points(),
            report.radius,
            report.refine_radius.map_or("-".into(), |r| format!("{r:.5}")),
            report.noise,
            t.total.as_secs_f64(),
            [t.estimate, t.learn, t.extract, t.code, t.average, t.relax]
                .map(|d| format!("{:.2}", d.as_secs_f64()))
                .join(" / "),
            atoms(&report.mean_code_sizes),
            tangential_move(&cloud, &report)?,
            output.display()
        );
    }
    Ok(())
}

/// The median and 99th percentile of how far points moved along the surface (the
/// displacement without its component along the output normal), in units of the input's
/// mean spacing: how far a point's attributes end up from the place they describe.
fn tangential_move(
    cloud: &PointCloud<f64>,
    report: &cloud_dictionary::DenoiseReport,
) -> cloud_dictionary::Result<String> {
    let spacing = cloud.spacing()?.mean_nearest();
    let Some(normals) = &report.normals else { return Ok("-".into()) };
    let mut moves: Vec<f64> = cloud
        .points()
        .iter()
        .zip(&report.points)
        .zip(normals)
        .map(|((a, b), n)| {
            let d = b - a;
            (d - n * d.dot(n)).norm() / spacing
        })
        .collect();
    moves.sort_by(f64::total_cmp);
    let at = |q: f64| moves[((moves.len() - 1) as f64 * q).round() as usize];
    Ok(format!("{:.3} / {:.3}", at(0.5), at(0.99)))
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

/// Mean atoms per patch code, one figure per pass.
fn atoms(sizes: &[f64]) -> String {
    sizes.iter().map(|s| format!("{s:.2}")).collect::<Vec<_>>().join(" / ")
}
