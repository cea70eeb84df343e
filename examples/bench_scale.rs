//! Scaling benchmark: the automatic denoiser on seeded synthetic surfaces of growing size,
//! each size in a fresh process so that its peak resident memory is its own.
//!
//! ```sh
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 35000,100000,300000
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 1000000 --tiled 100000
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 300000 --tiled 30000 --compare
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 35000,1000000 --csv scale.csv
//! RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 10000000 --out-of-core 500000 --work-dir DIR
//! ```
//!
//! `--tiled P` runs `Denoiser::denoise_tiled` with tiles of about `P` points instead;
//! `--compare` also runs the untiled denoiser in the same process and counts the output
//! points that differ in any bit (the peak memory is then the larger of the two runs').
//! `--out-of-core P` writes each point set to a binary PLY file in `--work-dir` (a process
//! of its own), then denoises the file into another with `io::denoise_out_of_core` and
//! tiles of about `P` points (its tile files in `--work-dir` too): the time and peak memory
//! are the whole job's, reading and writing included; `--format laz` (or `las`, `xyz`)
//! writes and denoises that format instead (LAS and LAZ need `--features las`).
//! `--csv FILE` appends one line per size (`mode,points,seconds,peak_rss_bytes,p2f_before,
//! p2f_after`, mode `untiled` or `tiled:P`) for `benches/plot_scale.py`.
//!
//! Each point set is the bumpy sphere of `synthetic::BumpySphere` (radius about 1) with
//! Gaussian noise of 0.005, or with `--mesh FILE` points drawn uniformly by area from a
//! triangle mesh (the development set's shapes, normalised to the unit sphere) with the
//! same noise, scored against the mesh; prints, per size, the wall time of `Denoiser::denoise` (the
//! cloud's index included, generation excluded), the time per point relative to the
//! smallest size, the peak resident memory of the whole process (Linux `VmHWM`) and the
//! point-to-surface error before and after against the analytic surface.

use clap::Parser;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{Denoiser, PointCloud, TileLayout};
use std::ops::ControlFlow;
use std::process::Command;
use std::time::Instant;

/// Noise of the synthetic inputs (the surface's radius is about 1).
const SIGMA: f64 = 0.005;

#[derive(Parser)]
#[command(about = "Wall time and peak memory of the automatic denoiser against the number of points")]
struct Args {
    /// Point counts, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "35000,100000,300000")]
    points: Vec<usize>,
    /// Denoise in tiles of about this many points (`Denoiser::denoise_tiled`).
    #[arg(long)]
    tiled: Option<usize>,
    /// With `--tiled`: also run untiled and count the points that differ.
    #[arg(long, requires = "tiled")]
    compare: bool,
    /// Denoise a file through tile files of about this many points
    /// (`io::denoise_out_of_core`).
    #[arg(long, conflicts_with = "tiled")]
    out_of_core: Option<usize>,
    /// With `--out-of-core`: the input file's format, `ply` (binary), `xyz`, `las` or
    /// `laz` (the last two need the `las` feature).
    #[arg(long, default_value = "ply", requires = "out_of_core")]
    format: String,
    /// With `--out-of-core`: the folder for the input, output and tile files.
    #[arg(long, default_value = ".")]
    work_dir: std::path::PathBuf,
    /// Write the point set of `--one` to this PLY file and stop (used by the driver).
    #[arg(long, hide = true)]
    write: Option<std::path::PathBuf>,
    /// Append each size's figures to this CSV file.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    /// Run one size in this process and print its row's fields (used by the driver).
    #[arg(long, hide = true)]
    one: Option<usize>,
    /// Draw the point sets from this triangle mesh (a PLY file with faces, such as the
    /// development set's `inputs/boot/mesh.ply`) instead of the bumpy sphere: points
    /// uniform by area, the same noise, P2F against the mesh.
    #[arg(long)]
    mesh: Option<std::path::PathBuf>,
}

/// The surface the point sets are drawn from and scored against.
enum Surface {
    Sphere,
    Mesh {
        vertices: Vec<nalgebra::Point3<f64>>,
        triangles: Vec<[usize; 3]>,
        /// Cumulative triangle areas, for sampling by area.
        cumulative: Vec<f64>,
        scorer: cloud_dictionary::metrics::TriangleMesh,
    },
}

impl Surface {
    fn new(mesh: Option<&std::path::Path>) -> cloud_dictionary::Result<Self> {
        let Some(path) = mesh else { return Ok(Surface::Sphere) };
        let file = cloud_dictionary::io::read(path)?;
        let (vertices, triangles) = (file.points.clone(), file.triangles());
        let scorer = cloud_dictionary::metrics::TriangleMesh::new(&vertices, &triangles)?;
        let mut total = 0.0;
        let cumulative = triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (vertices[t[0]], vertices[t[1]], vertices[t[2]]);
                total += 0.5 * (b - a).cross(&(c - a)).norm();
                total
            })
            .collect();
        Ok(Surface::Mesh { vertices, triangles, cumulative, scorer })
    }

    /// `n` points with Gaussian noise `SIGMA` (seeded).
    fn noisy(&self, n: usize) -> Vec<nalgebra::Point3<f64>> {
        let clean = match self {
            Surface::Sphere => BumpySphere.sample(n, 1),
            Surface::Mesh { vertices, triangles, cumulative, .. } => {
                let mut rng = cloud_dictionary::rng::Rng::new(1);
                let total = cumulative.last().copied().unwrap_or(0.0);
                (0..n)
                    .map(|_| {
                        let at = rng.uniform() * total;
                        let k = cumulative.partition_point(|&c| c < at).min(triangles.len() - 1);
                        let t = triangles[k];
                        let (s, r) = (rng.uniform().sqrt(), rng.uniform());
                        let (a, b, c) = (vertices[t[0]].coords, vertices[t[1]].coords, vertices[t[2]].coords);
                        nalgebra::Point3::from(a * (1.0 - s) + b * (s * (1.0 - r)) + c * (s * r))
                    })
                    .collect()
            }
        };
        add_noise(&clean, SIGMA, 2)
    }

    /// Mean squared distance of `points` to the surface.
    fn p2f(&self, points: &[nalgebra::Point3<f64>]) -> cloud_dictionary::Result<f64> {
        match self {
            Surface::Sphere => Ok(p2f(points)),
            Surface::Mesh { scorer, .. } => scorer.mean_squared_distance(points),
        }
    }
}

/// Peak resident memory of this process in bytes (Linux; 0 elsewhere).
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// Mean squared distance of `points` to the analytic surface, along the radial direction
/// (exact enough for bumps of amplitude 0.05 at this noise).
fn p2f(points: &[nalgebra::Point3<f64>]) -> f64 {
    let sum: f64 = points
        .iter()
        .map(|p| {
            let d = p.coords.normalize();
            (p.coords.norm() - BumpySphere.radius(&d)).powi(2)
        })
        .sum();
    sum / points.len() as f64
}

/// A run's stage times and estimates, as one line.
fn stages(t: &cloud_dictionary::denoise::Timings, radius: f64, refine: Option<f64>, noise: f64) -> String {
    format!(
        "estimate {:.2} s, learn {:.2} s, extract {:.2} s, code {:.2} s, average {:.2} s, relax {:.2} s; \
         radius {radius:.4}, refine {refine:?}, noise {noise:.4}",
        t.estimate.as_secs_f64(),
        t.learn.as_secs_f64(),
        t.extract.as_secs_f64(),
        t.code.as_secs_f64(),
        t.average.as_secs_f64(),
        t.relax.as_secs_f64(),
    )
}

/// `io::denoise_out_of_core` on the file of `n` points (extension `format`), tiles of
/// about `tile` points.
fn run_out_of_core(
    n: usize,
    tile: usize,
    dir: &std::path::Path,
    format: &str,
    surface: &Surface,
) -> cloud_dictionary::Result<()> {
    use cloud_dictionary::io;
    let input = dir.join(format!("scale-{n}.{format}"));
    let output = dir.join(format!("scale-{n}-denoised.{format}"));
    let options = io::OutOfCore { work_dir: Some(dir.to_path_buf()), points_per_tile: Some(tile) };
    let start = Instant::now();
    let mut last = Instant::now();
    let report = io::denoise_out_of_core(&Denoiser::default(), &input, &output, &options, &mut |p| {
        if let cloud_dictionary::Progress::Tile { stage, stages, done, total } = p {
            if done == total || last.elapsed().as_secs() >= 30 {
                last = Instant::now();
                eprintln!(
                    "  {:.0} s: stage {stage}/{stages}, tile {done}/{total}",
                    start.elapsed().as_secs_f64()
                );
            }
        }
        ControlFlow::Continue(())
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let rss = peak_rss();
    eprintln!(
        "{n} points out of core: {} tiles, largest load {} points, load factor {:.2}, {} halo growths; {}",
        report.tiles,
        report.largest_load,
        report.load_factor,
        report.halo_growths,
        stages(&report.timings, report.radius, report.refine_radius, report.noise)
    );
    let before = surface.p2f(&io::read(&input)?.points)?;
    let after = surface.p2f(&io::read(&output)?.points)?;
    let _ = std::fs::remove_file(&output);
    println!("{n} {seconds} {rss} {before} {after}");
    Ok(())
}

fn run_one(n: usize, tiled: Option<usize>, compare: bool, surface: &Surface) -> cloud_dictionary::Result<()> {
    let noisy = surface.noisy(n);
    let before = surface.p2f(&noisy)?;
    let start = Instant::now();
    let cloud = PointCloud::new(noisy)?;
    let report = match tiled {
        None => Denoiser::default().denoise(&cloud)?,
        Some(points) => {
            let layout = TileLayout::PointsPerTile(points);
            let out =
                Denoiser::default().denoise_tiled(&cloud, layout, &mut |_| ControlFlow::Continue(()))?;
            eprintln!(
                "{n} points: {} tiles, largest load {} points, load factor {:.2}, {} halo growths",
                out.tiles, out.largest_load, out.load_factor, out.halo_growths
            );
            out.report
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    if compare {
        let whole = Denoiser::default().denoise(&cloud)?;
        let differ = whole.points.iter().zip(&report.points).filter(|(a, b)| a != b).count();
        eprintln!("{n} points: {differ} of {n} output points differ from the untiled run's");
    }
    let after = surface.p2f(&report.points)?;
    eprintln!("{n} points: {}", stages(&report.timings, report.radius, report.refine_radius, report.noise));
    println!("{n} {seconds} {} {before} {after}", peak_rss());
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if let Some(n) = args.one {
        let surface = Surface::new(args.mesh.as_deref())?;
        if let Some(path) = &args.write {
            return Ok(cloud_dictionary::io::write(path, &surface.noisy(n))?);
        }
        if let Some(tile) = args.out_of_core {
            return Ok(run_out_of_core(n, tile, &args.work_dir, &args.format, &surface)?);
        }
        return Ok(run_one(n, args.tiled, args.compare, &surface)?);
    }
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("| points | seconds (threads: {threads}) | µs per point | per point / smallest's | peak RSS | bytes per point | P2F x1e4 before → after |");
    println!("|---:|---:|---:|---:|---:|---:|---|");
    let mut first: Option<f64> = None;
    for &n in &args.points {
        let mut child = Command::new(std::env::current_exe()?);
        child.args(["--one", &n.to_string()]);
        if let Some(mesh) = &args.mesh {
            child.arg("--mesh").arg(mesh);
        }
        let input = args.work_dir.join(format!("scale-{n}.{}", args.format));
        if let Some(tile) = args.out_of_core {
            let mut writer = Command::new(std::env::current_exe()?);
            writer.args(["--one", &n.to_string(), "--write"]).arg(&input);
            if let Some(mesh) = &args.mesh {
                writer.arg("--mesh").arg(mesh);
            }
            let written = writer.status()?;
            if !written.success() {
                eprintln!("{n} points: writing {} failed", input.display());
                continue;
            }
            child
                .args(["--out-of-core", &tile.to_string(), "--format", &args.format, "--work-dir"])
                .arg(&args.work_dir);
        }
        if let Some(points) = args.tiled {
            child.args(["--tiled", &points.to_string()]);
        }
        if args.compare {
            child.arg("--compare");
        }
        // The child's progress, stage times (or its error) go to our stderr.
        let out = child.stderr(std::process::Stdio::inherit()).output()?;
        if args.out_of_core.is_some() {
            let _ = std::fs::remove_file(&input);
        }
        if !out.status.success() {
            eprintln!("{n} points failed");
            continue;
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let f: Vec<f64> = text.split_whitespace().filter_map(|v| v.parse().ok()).collect();
        let [_, seconds, rss, before, after] = f[..] else {
            eprintln!("{n} points: unexpected output {text}");
            continue;
        };
        let per_point = seconds / n as f64;
        let ratio = per_point / *first.get_or_insert(per_point);
        if let Some(path) = &args.csv {
            use std::io::Write;
            let mode = match (args.tiled, args.out_of_core) {
                (Some(p), _) => format!("tiled:{p}"),
                (_, Some(p)) => format!("out-of-core:{p}"),
                _ => "untiled".to_string(),
            };
            let mut file = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
            writeln!(file, "{mode},{n},{seconds},{rss},{before},{after}")?;
        }
        println!(
            "| {n} | {seconds:.2} | {:.1} | {ratio:.2} | {:.0} MiB | {:.0} | {:.3} → {:.3} |",
            per_point * 1e6,
            rss / 1048576.0,
            rss / n as f64,
            before * 1e4,
            after * 1e4
        );
    }
    Ok(())
}
