//! The scalar bound: the bottom of the module graph, used by every other module.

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

/// Converts a scalar into `f64` (error reports, the spatial index).
#[inline]
pub(crate) fn to_f64<T: Real>(x: T) -> f64 {
    x.to_subset().unwrap_or(f64::NAN)
}
