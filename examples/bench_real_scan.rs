//! Denoising a real range scan: `bun000.ply` from the Stanford repository (real scanner
//! noise, open boundary, uneven density), with the crate's automatic defaults.
//!
//! The scan is moved into the reconstruction's frame with its `bun.conf` transform
//! (`x_ref = R(qx, qy, qz, −qw) x + t`, see the data README), then denoised; the program
//! reports the distance to `bun_zipper.ply` before and after (registration error plus
//! scanner noise, so not an independent ground truth), the point count and the bounding
//! box (the boundary must not shrink), and writes before/after PNG renders coloured by that
//! distance into `--out DIR` (default `target/real-scan`).
//!
//! ```sh
//! cargo run --release --example bench_real_scan [-- --out DIR] [--data DIR]
//! ```
//!
//! Data come from `--data DIR` (default `../shared/data`).

mod support;

use cloud_dictionary::denoise::{DenoiseParams, RadiusChoice};
use cloud_dictionary::metrics::TriangleMesh;
use cloud_dictionary::{io, Denoiser, PointCloud};
use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};
use std::path::PathBuf;

/// The `bmesh NAME tx ty tz qx qy qz qw` transform of `name` in `bun.conf`.
fn transform(conf: &str, name: &str) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
    conf.lines().find_map(|line| {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() == 9 && f[0] == "bmesh" && f[1] == name {
            let v: Vec<f64> = f[2..].iter().filter_map(|x| x.parse().ok()).collect();
            (v.len() == 7).then(|| {
                let q = UnitQuaternion::from_quaternion(Quaternion::new(-v[6], v[3], v[4], v[5]));
                (Vector3::new(v[0], v[1], v[2]), q)
            })
        } else {
            None
        }
    })
}

fn bbox(points: &[Point3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    points.iter().fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), p| {
        (lo.inf(&p.coords), hi.sup(&p.coords))
    })
}

/// Denoises the raw `bun000.ply` scan and compares it with the reconstruction.
#[derive(clap::Parser)]
struct Args {
    /// Where the renders go.
    #[arg(long, default_value = "target/real-scan")]
    out: PathBuf,
    /// The data folder (with `stanford-bunny/bun000.ply`, `bun_zipper.ply`, `bun.conf`).
    #[arg(long, default_value = "../shared/data")]
    data: PathBuf,
}

fn main() -> cloud_dictionary::Result<()> {
    let Args { out, data } = clap::Parser::parse();
    let dir = data.join("stanford-bunny");
    let (Ok(scan), Ok(reference), Ok(conf)) = (
        io::read(dir.join("bun000.ply")),
        io::read(dir.join("bun_zipper.ply")),
        std::fs::read_to_string(dir.join("bun.conf")),
    ) else {
        println!("(Stanford bunny files not found in {}; pass --data DIR)", dir.display());
        return Ok(());
    };
    let (t, q) = transform(&conf, "bun000.ply").unwrap_or((Vector3::zeros(), UnitQuaternion::identity()));
    let points: Vec<Point3<f64>> = scan.points.iter().map(|p| q * p + t).collect();
    let mesh = TriangleMesh::new(&reference.points, &reference.triangles())?;
    let cloud = PointCloud::new(points.clone())?;
    println!(
        "bun000.ply: {} points; reference bun_zipper.ply: {} triangles\n",
        points.len(),
        mesh.n_triangles()
    );
    println!(
        "| result | points | mean distance | RMS distance | bbox min | bbox max | seconds (2 threads) |"
    );
    println!("|---|---:|---:|---:|---|---|---:|");
    let row =
        |label: &str, pts: &[Point3<f64>], seconds: Option<f64>| -> cloud_dictionary::Result<Vec<f64>> {
            let d2 = mesh.squared_distances(pts)?;
            let mean = d2.iter().map(|v| v.sqrt()).sum::<f64>() / d2.len() as f64;
            let rms = (d2.iter().sum::<f64>() / d2.len() as f64).sqrt();
            let (lo, hi) = bbox(pts);
            let s = seconds.map_or("-".into(), |s| format!("{s:.2}"));
            println!(
            "| {label} | {} | {mean:.3e} | {rms:.3e} | ({:.4}, {:.4}, {:.4}) | ({:.4}, {:.4}, {:.4}) | {s} |",
            pts.len(),
            lo.x,
            lo.y,
            lo.z,
            hi.x,
            hi.y,
            hi.z
        );
            Ok(d2)
        };
    let before = row("scan", &points, None)?;
    let mut results = Vec::new();
    for (label, radius) in [
        ("denoised (defaults)", DenoiseParams::default().radius),
        ("denoised (cross-validated radius for both passes)", RadiusChoice::CrossValidated),
    ] {
        let report = Denoiser::new(DenoiseParams { radius, ..Default::default() })?.denoise(&cloud)?;
        let d2 = row(label, &report.points, Some(report.timings.total.as_secs_f64()))?;
        results.push((report, d2));
    }
    std::fs::create_dir_all(&out).map_err(|e| cloud_dictionary::Error::io("create", &out, e))?;
    let scale = 3.0 * (before.iter().sum::<f64>() / before.len() as f64).sqrt();
    let colours = |d: &[f64]| d.iter().map(|v| support::colour(v.sqrt() / scale)).collect::<Vec<_>>();
    let view = support::View::framing(&points, 0.0, 0.0, Vector3::y(), 520);
    let mut image = support::Image::new(1080, 660, [255, 255, 255]);
    let ink = [30, 30, 30];
    image.text_centred(275, 12, "range scan bun000.ply", 2, ink);
    image.text_centred(805, 12, "denoised (defaults)", 2, ink);
    image.blit(&view.render(&points, &colours(&before), 1.5), 15, 35);
    image.blit(&view.render(&results[0].0.points, &colours(&results[0].1), 1.5), 545, 35);
    let bar = support::text::labelled_colour_bar(
        1050,
        "colour: distance to bun_zipper.ply",
        (0.0, scale),
        support::colour,
    );
    image.blit(&bar, 15, 570);
    let png = out.join("scan_before_after.png");
    image.save(&png).map_err(|e| cloud_dictionary::Error::io("write", &png, e))?;
    io::write(out.join("bun000_denoised.ply"), &results[0].0.points)?;
    println!("\nradius {:.5}, estimated noise {:.2e} (defaults)", results[0].0.radius, results[0].0.noise);
    println!("render: left scan, right denoised (defaults); colour = distance to bun_zipper.ply, 0 (blue) to {scale:.2e} (red)");
    println!("wrote {}", png.display());
    println!("wrote {}", out.join("bun000_denoised.ply").display());
    Ok(())
}
