//! Cloud units and patch units: the noise level the façade carries between them.
//!
//! Patch signals are divided by the patch radius (so dictionaries see patches of clouds in
//! any unit alike); the noise level is known in the cloud's units. [`NoiseLevel`] keeps it
//! in cloud units and converts only where a patch-unit value is needed.

/// A noise standard deviation in the cloud's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NoiseLevel(f64);

impl NoiseLevel {
    /// `sigma` in the cloud's units.
    pub(crate) fn in_cloud_units(sigma: f64) -> Self {
        Self(sigma)
    }

    /// The standard deviation in the cloud's units.
    pub(crate) fn cloud(self) -> f64 {
        self.0
    }

    /// The standard deviation of the signal of a patch of radius `radius`: `σ / r`.
    pub(crate) fn in_patch_units(self, radius: f64) -> f64 {
        self.0 / radius
    }

    /// `factor · σ` in the cloud's units.
    pub(crate) fn times(self, factor: f64) -> f64 {
        factor * self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_between_cloud_and_patch_units() {
        let noise = NoiseLevel::in_cloud_units(0.02);
        assert_eq!(noise.cloud().to_bits(), 0.02f64.to_bits());
        assert!((noise.in_patch_units(0.1) - 0.2).abs() < 1e-15);
        assert!((noise.times(3.0) - 0.06).abs() < 1e-15);
    }
}
