//! Seeded fixtures shared by the integration tests.
#![allow(dead_code)]

use cloud_dictionary::{Basis, CosineBasis, LegendreBasis, ZernikeBasis};

mod planted;

#[allow(unused_imports)]
pub use cloud_dictionary::synthetic::disk_points as disk_grid;
#[allow(unused_imports)]
pub use planted::planted_code;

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
