#![doc = include_str!("../README.md")]
#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![deny(clippy::float_cmp)]

pub mod basis;
pub mod cloud;
pub mod denoise;
pub mod dictionary;
mod error;
pub mod frame;
#[cfg(feature = "io")]
pub mod io;
pub mod learn;
mod linalg;
pub mod metrics;
pub mod patch;
#[cfg(feature = "serde")]
pub mod persist;
pub mod pursuit;
pub mod reconstruct;
pub mod rng;
pub mod synthetic;
pub mod tangential;

pub use basis::{
    AnyBasis, Basis, BasisDescriptor, CosineBasis, DiskQuadrature, KnownBasis, LegendreBasis, ZernikeBasis,
};
pub use cloud::PointCloud;
pub use denoise::{DenoiseParams, DenoiseReport, Denoiser};
pub use dictionary::{ContinuousDictionary, GridSampler};
pub use error::{Error, Result};
pub use frame::{Degeneracy, LocalFrame, NormalOrientation};
pub use learn::{Fitted, Learner, LearnerAlgorithm, LearnerParams, LearnerPursuit, TrainingSet};
pub use patch::{CentreStrategy, Neighbourhood, Patch, PatchExtractor, PatchParams, PatchSet, SkippedPatch};
pub use pursuit::{Lasso, LassoAlgorithm, LassoParams, Omp, OmpParams, Pursuit, SparseCode, Workspace};
pub use reconstruct::{Accumulator, Reconstruction, Weighting};

/// The one scalar bound of the crate: a real field that is `Copy` (`f32` or `f64`).
///
/// Every type is generic over it; tests, docs and benchmarks use `f64`.
pub trait Real: nalgebra::RealField + Copy {}

impl<T: nalgebra::RealField + Copy> Real for T {}

/// Converts an `f64` constant into the scalar type.
#[inline]
pub(crate) fn cst<T: Real>(x: f64) -> T {
    T::from_subset(&x)
}

/// Converts a scalar into `f64` for error reports.
#[inline]
pub(crate) fn to_f64<T: Real>(x: T) -> f64 {
    x.to_subset().unwrap_or(f64::NAN)
}
