//! Reproduces the paper's two learning figures: the atoms before and after learning, as
//! images over the unit disk, and the representation error per K-SVD sweep.
//!
//! Patches (about 100 points each) of the built-in synthetic surface with 1% noise, or of
//! `--input FILE` (`.ply`/`.xyz`), train 25 atoms over 25 cosines with OMP (`L = 4`) for 20
//! sweeps from a random start, as in the paper. Writes `atoms_before.png`,
//! `atoms_after.png` and `error_per_iteration.png` into `--out DIR` (default
//! `target/learn-output`).
//!
//! ```sh
//! cargo run --release --example learn_dictionary [-- --input FILE] [--out DIR]
//! ```

mod support;

use cloud_dictionary::learn::{
    Initialization, IterationReport, KSvd, KSvdParams, Learner, LearnerParams, TrainingSet,
};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{
    io, BasisDictionary, CentreStrategy, ContinuousDictionary, CosineBasis, Omp, OmpParams, PatchExtractor,
    PatchParams, PointCloud,
};
use nalgebra::{DMatrix, Point2};
use std::ops::ControlFlow;
use std::path::PathBuf;

/// A 5x5 grid of atom images, each atom evaluated on `cell x cell` points of the unit disk
/// (outside the disk: white), coloured blue–white–red by value, scaled per atom.
fn atom_grid(
    coefficients: &DMatrix<f64>,
    cell: usize,
    caption: &str,
) -> cloud_dictionary::Result<support::Image> {
    let dict = BasisDictionary::new(CosineBasis::new(5)?, coefficients.clone())?;
    let columns = 5;
    let rows = dict.n_atoms().div_ceil(columns);
    let (gap, head) = (6, 44);
    let width = columns * (cell + gap) + gap;
    let mut image = support::Image::new(width, head + rows * (cell + gap) + gap, [255, 255, 255]);
    image.text_centred(width / 2, 6, caption, 2, [30, 30, 30]);
    image.text_centred(width / 2, 24, "blue -, red +, per atom", 2, [30, 30, 30]);
    let grid: Vec<Point2<f64>> = (0..cell * cell)
        .map(|k| {
            Point2::new(
                2.0 * ((k % cell) as f64 + 0.5) / cell as f64 - 1.0,
                1.0 - 2.0 * ((k / cell) as f64 + 0.5) / cell as f64,
            )
        })
        .collect();
    let values = dict.sample(&grid)?;
    for m in 0..dict.n_atoms() {
        let column = values.column(m);
        let peak = (0..grid.len())
            .filter(|&k| grid[k].coords.norm() <= 1.0)
            .map(|k| column[k].abs())
            .fold(1e-12, f64::max);
        let (x0, y0) = (gap + (m % columns) * (cell + gap), head + gap + (m / columns) * (cell + gap));
        for (k, g) in grid.iter().enumerate() {
            let c =
                if g.coords.norm() <= 1.0 { support::diverging(column[k] / peak) } else { [255, 255, 255] };
            image.set(x0 + k % cell, y0 + k / cell, c);
        }
    }
    Ok(image)
}

/// Error per sweep as a line plot: a title, both axes with their values, the y-axis
/// from zero so that the drop looks as large as it is.
fn error_plot(errors: &[f64]) -> support::Image {
    use support::text::{number, width};
    let (w, h) = (720usize, 440usize);
    let (left, right, top, bottom) = (100.0, 40.0, 50.0, 60.0);
    let mut image = support::Image::new(w, h, [255, 255, 255]);
    let ink = [30, 30, 30];
    image.text_centred(w / 2, 14, "K-SVD: total representation error per sweep", 2, ink);
    let hi = errors.iter().fold(0.0f64, |a, &e| a.max(e)).max(1e-12) * 1.05;
    let (plot_w, plot_h) = (w as f64 - left - right, h as f64 - top - bottom);
    let x = |i: usize| left + plot_w * i as f64 / (errors.len() - 1).max(1) as f64;
    let y = |e: f64| top + plot_h * (1.0 - e / hi);
    let axis = [60, 60, 60];
    image.line((left, top + plot_h), (left + plot_w, top + plot_h), axis);
    image.line((left, top), (left, top + plot_h), axis);
    // Sweeps along x (every one if few, else every fifth), error values along y.
    let step = if errors.len() <= 12 { 1 } else { 5 };
    for i in (0..errors.len()).filter(|i| (i + 1) % step == 0 || *i == 0) {
        image.line((x(i), top + plot_h), (x(i), top + plot_h + 5.0), axis);
        image.text_centred(x(i) as usize, (top + plot_h + 10.0) as usize, &format!("{}", i + 1), 2, ink);
    }
    image.text_centred((left + plot_w / 2.0) as usize, h - 22, "sweep", 2, ink);
    for k in 0..=4 {
        let v = hi * k as f64 / 4.0;
        let label = number(v, 3);
        image.line((left - 5.0, y(v)), (left, y(v)), axis);
        image.text((left as usize).saturating_sub(10 + width(&label, 2)), y(v) as usize - 7, &label, 2, ink);
    }
    for (i, pair) in errors.windows(2).enumerate() {
        image.line((x(i), y(pair[0])), (x(i + 1), y(pair[1])), [200, 40, 40]);
    }
    for (i, &e) in errors.iter().enumerate() {
        for d in -2i64..=2 {
            image.line((x(i) + d as f64, y(e) - 2.0), (x(i) + d as f64, y(e) + 2.0), [30, 60, 160]);
        }
    }
    image
}

fn main() -> cloud_dictionary::Result<()> {
    let mut input = None;
    let mut out = PathBuf::from("target/learn-output");
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        match (flag.as_str(), args.next()) {
            ("--input", Some(v)) => input = Some(PathBuf::from(v)),
            ("--out", Some(v)) => out = PathBuf::from(v),
            _ => {
                eprintln!("usage: learn_dictionary [--input FILE] [--out DIR]");
                std::process::exit(2);
            }
        }
    }
    let points = match &input {
        Some(path) => io::read(path)?.points,
        None => add_noise(&BumpySphere.sample(30_000, 7), 0.01, 8),
    };
    let cloud = PointCloud::new(points)?;
    let radius = cloud.radius_for_points(100)?;
    let patches = PatchExtractor::new(PatchParams::with_radius(radius))?
        .extract(&cloud, &CentreStrategy::Random { count: 10_000.min(cloud.n_points()), seed: 1 })?;
    let data = TrainingSet::from_patches(&patches.patches)?;
    let start = BasisDictionary::random(CosineBasis::new(5)?, 25, 0)?;
    let learning = LearnerParams {
        n_atoms: 25,
        init: Initialization::Coefficients(start.coefficients().clone()),
        max_iterations: 20,
        tolerance: 0.0,
        ..Default::default()
    };
    let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() })?;
    let learner = KSvd::new(KSvdParams { learning, ..Default::default() }, omp)?;
    let mut errors = Vec::new();
    let fitted = learner.fit(CosineBasis::new(5)?, &data, &mut |r: &IterationReport<f64>| {
        println!(
            "sweep {:2}: total error {:.4}, rms {:.5}, mean sparsity {:.2}, {:.2} s",
            r.iteration,
            r.total_error,
            r.rms_error,
            r.mean_sparsity,
            r.elapsed.as_secs_f64()
        );
        errors.push(r.total_error);
        ControlFlow::Continue(())
    })?;
    std::fs::create_dir_all(&out).map_err(|e| cloud_dictionary::Error::io("create", &out, e))?;
    let save = |image: support::Image, name: &str| -> cloud_dictionary::Result<PathBuf> {
        let path = out.join(name);
        image.save(&path).map_err(|e| cloud_dictionary::Error::io("write", &path, e))?;
        Ok(path)
    };
    let written = [
        save(atom_grid(start.coefficients(), 64, "atoms before learning (random)")?, "atoms_before.png")?,
        save(
            atom_grid(fitted.dictionary.coefficients(), 64, "atoms after 20 K-SVD sweeps")?,
            "atoms_after.png",
        )?,
        save(error_plot(&errors), "error_per_iteration.png")?,
    ];
    println!(
        "{} patches of {} points on average; stop: {:?}",
        data.n_signals(),
        data.n_samples() / data.n_signals(),
        fitted.stop
    );
    println!("atoms: blue negative, white 0, red positive (each atom scaled to its peak); plot: total error per sweep");
    for path in written {
        println!("wrote {}", path.display());
    }
    Ok(())
}
