//! Helpers under every stage: the crate's seeded generator and deterministic parallel
//! blocks.

pub(crate) mod parallel;
pub mod rng;
