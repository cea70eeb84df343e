//! The main job: denoise a point cloud with a continuous dictionary learned on the cloud
//! itself.
//!
//! With no arguments it runs on a built-in synthetic surface with exact ground truth (a
//! sphere with bumps and fine ridges, generated with a seed), adds Gaussian noise of 1% of
//! the radius, and compares four results: the noisy input, the classical PCA-plane
//! projection, the axiomatic cosine dictionary and the learned dictionary. It prints
//! point-to-surface, Chamfer and the paper's error (x1e4) and times, and writes the clouds as
//! PLY into the output folder.
//!
//! ```sh
//! cargo run --release --example denoise                       # built-in default
//! cargo run --release --example denoise -- --out my-results   # choose the output folder
//! cargo run --release --example denoise -- --input scan.ply [--output clean.ply] [--radius r] [--noise sigma]
//! ```
//!
//! The output folder defaults to `target/denoise-output`.

use cloud_dictionary::metrics::{chamfer, one_sided, TriangleMesh};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, PointCloud};
use cloud_dictionary::{
    DenoiseParams, DenoiseReport, Denoiser, DictionaryChoice, NoiseChoice, Progress, RadiusChoice,
};
use nalgebra::Point3;
mod support;

use std::io::Write as _;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Args {
    input: Option<PathBuf>,
    output: Option<PathBuf>,
    out: PathBuf,
    radius: Option<f64>,
    noise: Option<f64>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        input: None,
        output: None,
        out: PathBuf::from("target/denoise-output"),
        radius: None,
        noise: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--input" => args.input = Some(PathBuf::from(value()?)),
            "--output" => args.output = Some(PathBuf::from(value()?)),
            "--out" => args.out = PathBuf::from(value()?),
            "--radius" => args.radius = Some(value()?.parse().map_err(|_| "--radius needs a number")?),
            "--noise" => args.noise = Some(value()?.parse().map_err(|_| "--noise needs a number")?),
            "--help" | "-h" => {
                return Err(
                    "usage: denoise [--out DIR] [--input FILE [--output FILE] [--radius r] [--noise sigma]]"
                        .into(),
                )
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

/// A one-line progress bar on standard error.
fn progress_bar(label: &'static str) -> impl FnMut(Progress) -> ControlFlow<()> {
    move |p| {
        let (text, fraction) = match p {
            Progress::Learning { iteration, total, rms_error } => (
                format!("learning sweep {iteration}/{total}, rms {rms_error:.4}"),
                iteration as f64 / total as f64,
            ),
            Progress::Coding { pass, done, total } => {
                (format!("coding pass {pass}: {done}/{total} patches"), done as f64 / total as f64)
            }
            _ => return ControlFlow::Continue(()),
        };
        let filled = (fraction * 30.0).round() as usize;
        eprint!("\r{label:>10} [{}{}] {text:<50}", "#".repeat(filled), " ".repeat(30 - filled.min(30)));
        let _ = std::io::stderr().flush();
        ControlFlow::Continue(())
    }
}

fn run_file(args: &Args) -> cloud_dictionary::Result<()> {
    let input = args.input.as_ref().expect("input given");
    let file = io::read(input)?; // its errors name the file
    println!("read {} points from {}", file.points.len(), input.display());
    let cloud = PointCloud::new(file.points)?;
    let params = DenoiseParams {
        radius: args.radius.map_or(DenoiseParams::default().radius, RadiusChoice::Fixed),
        noise: args.noise.map_or(NoiseChoice::Automatic, NoiseChoice::Fixed),
        ..Default::default()
    };
    let report = Denoiser::new(params)?.denoise_with_progress(&cloud, &mut progress_bar("denoise"))?;
    eprintln!();
    let output = args.output.clone().unwrap_or_else(|| {
        let stem = input.file_stem().map_or("cloud".into(), |s| s.to_string_lossy().to_string());
        args.out.join(format!("{stem}_denoised.ply"))
    });
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| cloud_dictionary::Error::io("create", dir, e))?;
    }
    io::write(&output, &report.points)?;
    println!(
        "radius {:.6}, noise {:.6} (cloud units), {} patches skipped, {:.2} s (estimate {:.2}, learn {:.2}, extract {:.2}, code {:.2}, average {:.2}, relax {:.2})",
        report.radius,
        report.noise,
        report.skipped_patches,
        report.timings.total.as_secs_f64(),
        report.timings.estimate.as_secs_f64(),
        report.timings.learn.as_secs_f64(),
        report.timings.extract.as_secs_f64(),
        report.timings.code.as_secs_f64(),
        report.timings.average.as_secs_f64(),
        report.timings.relax.as_secs_f64()
    );
    println!("wrote {}", output.display());
    Ok(())
}

fn write(
    dir: &Path,
    name: &str,
    points: &[Point3<f64>],
    written: &mut Vec<PathBuf>,
) -> cloud_dictionary::Result<()> {
    let path = dir.join(name);
    io::write(&path, points)?;
    written.push(path);
    Ok(())
}

fn run_default(args: &Args) -> cloud_dictionary::Result<()> {
    let (n, sigma, seed) = (30_000, 0.01, 7);
    println!("Synthetic bumpy sphere (radius ~1, ridges of wavelength ~0.35): {n} points, Gaussian noise σ = {sigma}, seed {seed}");
    let clean = BumpySphere.sample(n, seed);
    let noisy = add_noise(&clean, sigma, seed + 1);
    let (vertices, triangles) = BumpySphere.mesh(600, 1200);
    let mesh = TriangleMesh::new(&vertices, &triangles)?;
    let cloud = PointCloud::new(noisy.clone())?;

    std::fs::create_dir_all(&args.out).map_err(|e| cloud_dictionary::Error::io("create", &args.out, e))?;
    let mut written = Vec::new();
    write(&args.out, "clean.ply", &clean, &mut written)?;
    write(&args.out, "noisy.ply", &noisy, &mut written)?;

    let score = |points: &[Point3<f64>]| -> cloud_dictionary::Result<(f64, f64, f64)> {
        Ok((
            mesh.mean_squared_distance(points)? * 1e4,
            chamfer(points, &clean)? * 1e4,
            one_sided(&clean, points)? * 1e4,
        ))
    };
    let mut rows = vec![("noisy input", score(&noisy)?, None::<f64>)];
    let methods = [
        ("PCA-plane projection", DictionaryChoice::PlaneProjection, "plane.ply"),
        ("axiomatic cosines (25)", DictionaryChoice::Axiomatic, "axiomatic.ply"),
        ("learned dictionary (25)", DictionaryChoice::Learned, "denoised.ply"),
    ];
    let mut learned: Option<DenoiseReport> = None;
    for (label, dictionary, file) in methods {
        let start = Instant::now();
        let params = DenoiseParams { dictionary, ..Default::default() };
        let report = Denoiser::new(params)?.denoise_with_progress(&cloud, &mut progress_bar("denoise"))?;
        let seconds = start.elapsed().as_secs_f64();
        eprint!("\r{:100}\r", "");
        rows.push((label, score(&report.points)?, Some(seconds)));
        write(&args.out, file, &report.points, &mut written)?;
        learned = Some(report);
    }
    let report = learned.expect("ran");
    // Renders: noisy | denoised, coloured by distance to the true surface (same scale).
    let noisy_d = mesh.squared_distances(&noisy)?;
    let clean_d = mesh.squared_distances(&report.points)?;
    let scale = 2.5 * sigma;
    let colours = |d: &[f64]| d.iter().map(|v| support::colour(v.sqrt() / scale)).collect::<Vec<_>>();
    let mut panels = support::Image::new(1640, 900, [255, 255, 255]);
    let ink = [30, 30, 30];
    for (k, yaw) in [0.6, 2.2].into_iter().enumerate() {
        let view = support::View::framing(&clean, yaw, 0.35, nalgebra::Vector3::z(), 400);
        let top = 40 + k * 440;
        panels.text_centred(220, top - 22, &format!("noisy input, sigma {sigma}"), 2, ink);
        panels.text_centred(640, top - 22, "denoised (learned dictionary)", 2, ink);
        panels.blit(&view.render(&noisy, &colours(&noisy_d), 2.4), 20, top);
        panels.blit(&view.render(&report.points, &colours(&clean_d), 2.4), 440, top);
    }
    // Close-up of one region, same colouring.
    let window = |p: &Point3<f64>| p.z > 0.55;
    let (near_noisy, near_clean): (Vec<usize>, Vec<usize>) = (
        (0..noisy.len()).filter(|&i| window(&noisy[i])).collect(),
        (0..report.points.len()).filter(|&i| window(&report.points[i])).collect(),
    );
    let pick = |pts: &[Point3<f64>], idx: &[usize]| idx.iter().map(|&i| pts[i]).collect::<Vec<_>>();
    let view = support::View::framing(
        &pick(&clean, &(0..clean.len()).filter(|&i| window(&clean[i])).collect::<Vec<_>>()),
        0.3,
        1.2,
        nalgebra::Vector3::z(),
        390,
    );
    let sub = |d: &[f64], idx: &[usize]| {
        idx.iter().map(|&i| support::colour(d[i].sqrt() / scale)).collect::<Vec<_>>()
    };
    panels.text_centred(1055, 18, "noisy, close-up (z > 0.55)", 2, ink);
    panels.text_centred(1435, 18, "denoised, close-up", 2, ink);
    panels.blit(&view.render(&pick(&noisy, &near_noisy), &sub(&noisy_d, &near_noisy), 2.2), 860, 40);
    panels.blit(&view.render(&pick(&report.points, &near_clean), &sub(&clean_d, &near_clean), 2.2), 1240, 40);
    let bar = support::text::labelled_colour_bar(
        760,
        "colour: distance to the true surface (radius about 1)",
        (0.0, scale),
        support::colour,
    );
    panels.blit(&bar, 860, 480);
    let png = args.out.join("noisy_vs_denoised.png");
    panels.save(&png).map_err(|e| cloud_dictionary::Error::io("write", &png, e))?;
    written.push(png);
    let refine = report
        .refine_radius
        .map_or(String::new(), |r| format!(", refinement radius {r:.4} (cross-validated)"));
    println!(
        "automatic parameters: radius {:.4} (~100 points per patch){refine}, estimated noise {:.5} (true {sigma})\n",
        report.radius, report.noise
    );
    println!("| result | point-to-surface | Chamfer | paper error | seconds |");
    println!("|---|---:|---:|---:|---:|");
    for (label, (p2s, cd, paper), seconds) in &rows {
        let t = seconds.map_or("-".to_string(), |s| format!("{s:.2}"));
        println!("| {label} | {p2s:.3} | {cd:.3} | {paper:.3} | {t} |");
    }
    println!("\n(squared distances x1e4; ground truth: a 1.44 M-triangle mesh of the analytic surface)");
    println!(
        "render: left column noisy, right column denoised (two views), top right a close-up of the cap z > 0.55;\n\
         colour = distance to the true surface, from 0 (blue) to {:.3} = 2.5 σ (red), bar below the close-up",
        2.5 * sigma
    );
    println!("wrote:");
    for path in &written {
        println!("  {}", path.display());
    }
    Ok(())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(message) => {
            eprintln!("{message}");
            std::process::exit(2);
        }
    };
    let result = if args.input.is_some() { run_file(&args) } else { run_default(&args) };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
