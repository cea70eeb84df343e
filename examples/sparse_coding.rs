//! Sparse coding of irregularly sampled patches with continuous dictionaries.
//!
//! Builds synthetic patches (a smooth height field `w(u, v)` sampled at random points of
//! the unit disk, plus Gaussian noise), codes them with OMP and FISTA against the three
//! basis families, and reports how well the *continuous* reconstruction `ŵ(u)` matches the
//! clean surface both at the samples and at points that were never sampled.
//!
//! ```sh
//! cargo run --release --example sparse_coding
//! ```

use cloud_dictionary::rng::Rng;
use cloud_dictionary::synthetic::disk_points;
use cloud_dictionary::{
    Basis, BasisDictionary, ContinuousDictionary, CosineBasis, Lasso, LassoParams, LegendreBasis, Omp,
    OmpParams, Pursuit, ZernikeBasis,
};
use nalgebra::{DVector, Point2};

/// A smooth bump-and-tilt surface, different for every patch seed.
fn surface(seed: u64) -> impl Fn(Point2<f64>) -> f64 {
    let mut rng = Rng::new(seed);
    let (a, b, c) = (rng.uniform_in(-0.2, 0.2), rng.uniform_in(-0.2, 0.2), rng.uniform_in(0.5, 2.0));
    move |p: Point2<f64>| a * p.x + b * p.y + 0.1 * (c * p.x).sin() * (c * p.y).cos() + 0.05 * p.x * p.y
}

fn rms(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    ((a - b).norm_squared() / a.len() as f64).sqrt()
}

fn run<B: Basis<f64>>(name: &str, basis: B, sigma: f64) -> cloud_dictionary::Result<()> {
    let dict = BasisDictionary::orthonormal(basis)?;
    let omp = Omp::new(OmpParams { sparsity: 25, ..OmpParams::denoising(25, sigma) })?;
    let lasso = Lasso::new(LassoParams { lambda: 2.0 * sigma, ..Default::default() })?;
    let solvers: [(&str, &dyn Pursuit<f64>); 2] = [("OMP (error target)", &omp), ("FISTA", &lasso)];
    for (solver_name, solver) in solvers {
        let mut rng = Rng::new(7);
        let (mut noisy, mut at_samples, mut off_samples, mut atoms_used) = (0.0, 0.0, 0.0, 0.0);
        let patches = 200;
        for seed in 0..patches {
            let w = surface(seed);
            let grid = disk_points(&mut rng, 100);
            let probe = disk_points(&mut rng, 50);
            let clean = DVector::from_iterator(grid.len(), grid.iter().map(|&p| w(p)));
            let y = &clean + DVector::from_fn(grid.len(), |_, _| sigma * rng.normal());
            let code = solver.encode(&dict.sample(&grid)?, &y)?;
            noisy += rms(&y, &clean);
            at_samples += rms(&dict.synthesize(&grid, &code)?, &clean);
            let truth = DVector::from_iterator(probe.len(), probe.iter().map(|&p| w(p)));
            off_samples += rms(&dict.synthesize(&probe, &code)?, &truth);
            atoms_used += code.n_nonzero() as f64;
        }
        let n = patches as f64;
        println!(
            "| {name} | {solver_name} | {:.4} | {:.4} | {:.4} | {:.1} |",
            noisy / n,
            at_samples / n,
            off_samples / n,
            atoms_used / n
        );
    }
    Ok(())
}

fn main() -> cloud_dictionary::Result<()> {
    let sigma = 0.01;
    println!(
        "200 patches, 100 noisy samples each (σ = {sigma}), atoms orthonormal on the disk (N = M = 25)\n"
    );
    println!("| family | pursuit | RMS noise | RMS error at samples | RMS error off samples | atoms |");
    println!("|---|---|---:|---:|---:|---:|");
    run("cosine K=5", CosineBasis::new(5)?, sigma)?;
    run("Legendre K=5", LegendreBasis::new(5)?, sigma)?;
    run("Zernike N=25", ZernikeBasis::new(25)?, sigma)?;
    Ok(())
}
