//! Seeded fixtures shared by the integration tests.
#![allow(dead_code)]

use cloud_dictionary::rng::Rng;
use cloud_dictionary::{Basis, CosineBasis, LegendreBasis, ZernikeBasis};
use nalgebra::Point2;

/// `n` points uniform in the unit disk.
pub fn disk_grid(rng: &mut Rng, n: usize) -> Vec<Point2<f64>> {
    (0..n)
        .map(|_| {
            let r = rng.uniform().sqrt();
            let t = rng.uniform_in(0.0, std::f64::consts::TAU);
            Point2::new(r * t.cos(), r * t.sin())
        })
        .collect()
}

/// A family by name, with `N = 25` functions each.
pub fn family(name: &str) -> Box<dyn Basis<f64>> {
    match name {
        "cosine" => Box::new(CosineBasis::new(5).unwrap()),
        "legendre" => Box::new(LegendreBasis::new(5).unwrap()),
        "zernike" => Box::new(ZernikeBasis::new(25).unwrap()),
        _ => panic!("unknown family {name}"),
    }
}

pub const FAMILIES: [&str; 3] = ["cosine", "legendre", "zernike"];

/// A random `L`-sparse code over `m` atoms: distinct indices, magnitudes in `[1, 2]`,
/// random signs.
pub fn planted_code(rng: &mut Rng, m: usize, sparsity: usize) -> Vec<(usize, f64)> {
    let mut atoms: Vec<usize> = (0..m).collect();
    rng.shuffle(&mut atoms);
    atoms
        .into_iter()
        .take(sparsity)
        .map(|a| {
            let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            (a, sign * rng.uniform_in(1.0, 2.0))
        })
        .collect()
}
