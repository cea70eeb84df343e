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

/// The Stanford bunny's PLY in the shared data folder (`CLOUD_DICTIONARY_DATA`, default
/// `../shared/data`), or `None` with a message saying the calling test is skipped.
pub fn shared_bunny() -> Option<std::path::PathBuf> {
    let dir = std::env::var("CLOUD_DICTIONARY_DATA").unwrap_or_else(|_| "../shared/data".into());
    let path = std::path::Path::new(&dir).join("stanford-bunny/bun_zipper.ply");
    if path.exists() {
        Some(path)
    } else {
        eprintln!("skipped: {} not found (set CLOUD_DICTIONARY_DATA)", path.display());
        None
    }
}
