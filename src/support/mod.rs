//! Helpers under every stage: the crate's seeded generator and deterministic parallel
//! blocks.

pub mod rng;
pub(crate) mod parallel;
pub(crate) mod simd;
