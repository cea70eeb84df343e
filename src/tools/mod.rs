//! Around the pipeline, not part of it: point-cloud files, saved dictionaries, scores
//! and synthetic inputs. Nothing in the pipeline imports these modules.

#[cfg(feature = "io")]
pub mod io;
pub mod metrics;
#[cfg(feature = "serde")]
pub mod persist;
pub mod synthetic;
