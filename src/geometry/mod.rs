//! The geometry stages: the cloud and its index, local frames, patch extraction (the
//! first stages of the flow), and the two stages that bring patch estimates back to the
//! cloud, averaged reconstruction and tangential relaxation (the last ones).
//!
//! These modules know nothing of bases, dictionaries or pursuit: a patch is points, a
//! frame, a grid `G` and a signal `y`; an estimate is a height (or a local point) per
//! patch point.

mod grid;
mod cloud;
mod frame;
mod sheet;
mod patch;
mod reconstruct;
mod tangential;
mod orient;
mod outliers;

// For plans from a streamed sample and the out-of-core driver (`io`).
#[cfg(feature = "io")]
pub(crate) use cloud::{position_key, OrderKey, RADIUS_NEIGHBOURS, SPACING_SAMPLE, SPACING_SEED};
pub use cloud::{PointCloud, Spacing};
pub(crate) use frame::{fit_frame, split_local};
pub use frame::{Degeneracy, LocalFrame, NormalOrientation, ISOTROPY_TOLERANCE};
pub use orient::{orient_normals, ORIENTATION_NEIGHBOURS};
pub use outliers::{far_from_surface, surface_distances, INDEX_WINDOW, OUTLIER_NEIGHBOURS};
pub(crate) use patch::{covering_centres, covering_reach, CloudGraph, PatchSource};
pub use patch::{CentreStrategy, Neighbourhood, Patch, PatchExtractor, PatchParams, PatchSet, SkippedPatch};
pub use reconstruct::{Accumulator, Reconstruction, RobustMean, Weighting};
pub use sheet::SHEET_BAND;
pub(crate) use sheet::{centre_sheet, least_squares_quadratic};
pub(crate) use tangential::{centre_motion, grid_offset, mobility_at_offset};
pub use tangential::{patch_mobility, relax_along_patches, relax_tangentially, RelaxParams};
