#![doc = include_str!("../README.md")]
#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![deny(clippy::float_cmp)]
#![cfg_attr(docsrs, feature(doc_cfg))]

// The modules in the order of the data flow (docs/design.md): each uses only those above
// it. `tests/architecture.rs` checks the order.
mod scalar;
mod error;
mod support;
mod linalg;
pub mod geometry;
pub mod basis;
mod code;
pub mod dictionary;
pub mod pursuit;
pub mod learn;
pub mod denoise;
mod tools;

pub use basis::{
    AnyBasis, Basis, BasisDescriptor, CosineBasis, DiskQuadrature, KnownBasis, LegendreBasis,
    SampledNormalEquations, ZernikeBasis,
};
pub use code::SparseCode;
pub use denoise::{
    DenoiseParams, DenoisePlan, DenoiseReport, Denoiser, DictionaryChoice, NoiseChoice, PatchPursuit,
    Progress, RadiusChoice, StageHistory, StoppingRule, TileLayout, TileOutcome, TiledReport,
    PATCHES_PER_POINT, REFINE_PATCHES_PER_POINT,
};
pub use dictionary::{BasisDictionary, ContinuousDictionary, GridSampler};
pub use error::{Error, Result};
pub use geometry::{
    Accumulator, CentreStrategy, Degeneracy, LocalFrame, Neighbourhood, NormalOrientation, Patch,
    PatchExtractor, PatchParams, PatchSet, PointCloud, Reconstruction, RelaxParams, RobustMean, SkippedPatch,
    Spacing, Weighting,
};
pub use learn::{Fitted, KSvd, KSvdParams, Learner, LearnerParams, OnlineLearner, OnlineParams, TrainingSet};
/// The linear-algebra crate of the public API (`DMatrix`, `DVector`, `Point2`, `Point3`):
/// use this re-export to get the version the crate was built with.
pub use nalgebra;
pub use pursuit::{Lasso, LassoAlgorithm, LassoParams, Omp, OmpParams, Pursuit, Scratch, Workspace};
pub use scalar::Real;
pub use support::rng;
#[cfg(feature = "io")]
pub use tools::io;
#[cfg(feature = "serde")]
pub use tools::persist;
pub use tools::{metrics, synthetic};
