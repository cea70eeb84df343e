//! Patch coding: every patch's code against the dictionary and how well it fits.

use super::units::NoiseLevel;
use crate::code::SparseCode;
use crate::dictionary::ContinuousDictionary;
use crate::error::Result;
use crate::geometry::Patch;
use crate::pursuit::{Pursuit, Workspace};

/// Codes patches one after the other on the calling thread (callers run blocks in
/// parallel): each patch's code and mean squared residual `‖y − D(G) z‖² / l`. With no
/// dictionary every code is empty (projection onto the patch plane).
pub(crate) struct Coder<'a> {
    dictionary: Option<&'a dyn ContinuousDictionary<f64>>,
    pursuit: &'a dyn Pursuit<f64>,
    work: Workspace<f64>,
}

impl<'a> Coder<'a> {
    pub(crate) fn new(
        dictionary: Option<&'a dyn ContinuousDictionary<f64>>,
        pursuit: &'a dyn Pursuit<f64>,
    ) -> Self {
        Self { dictionary, pursuit, work: Workspace::new() }
    }

    /// `patch`'s code and mean squared residual.
    ///
    /// # Errors
    /// The dictionary's sampling and the pursuit's errors.
    pub(crate) fn code(&mut self, patch: &Patch<f64>) -> Result<(SparseCode<f64>, f64)> {
        let l = patch.n_points().max(1) as f64;
        let Some(dictionary) = self.dictionary else {
            return Ok((SparseCode::new(), patch.signal.norm_squared() / l));
        };
        let mut code = SparseCode::new();
        self.pursuit.encode_at(
            dictionary,
            &patch.grid,
            patch.signal.as_slice(),
            &mut self.work,
            &mut code,
        )?;
        let mse = code.residual_norm * code.residual_norm / l;
        Ok((code, mse))
    }
}

/// How much a patch counts: `min(1, σ²/mse)^γ`, floored at `1e-12` (1 for `σ = 0` or
/// `γ = 0`), `σ` in the units of patches of radius `radius`.
pub(crate) fn fit_weight(mse: f64, noise: NoiseLevel, radius: f64, gamma: f64) -> f64 {
    let sigma = noise.in_patch_units(radius);
    let s2 = sigma * sigma;
    if s2 > 0.0 && gamma > 0.0 {
        (s2 / mse.max(s2)).powf(gamma).max(1e-12)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::CosineBasis;
    use crate::dictionary::BasisDictionary;
    use crate::geometry::{CentreStrategy, PatchExtractor, PatchParams, PointCloud};
    use crate::pursuit::{Omp, OmpParams};
    use nalgebra::Point3;

    /// Patches of the surface `z = 0.3 x²` on a grid.
    fn patches() -> Vec<Patch<f64>> {
        let points: Vec<Point3<f64>> = (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1);
                Point3::new(x, y, 0.3 * x * x)
            })
            .collect();
        let cloud = PointCloud::new(points).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(0.35)).unwrap();
        set.extract(&cloud, &CentreStrategy::Given(vec![105, 210, 315])).unwrap().patches
    }

    #[test]
    fn codes_fit_the_signal_and_the_plane_keeps_none() {
        let dictionary = BasisDictionary::identity(CosineBasis::new(5).unwrap(), 25).unwrap();
        let omp = Omp::new(OmpParams { sparsity: 6, ..Default::default() }).unwrap();
        let mut coder = Coder::new(Some(&dictionary), &omp);
        let mut plane = Coder::new(None, &omp);
        for patch in &patches() {
            let (code, mse) = coder.code(patch).unwrap();
            let mut heights = vec![0.0; patch.n_points()];
            dictionary.synthesize_into(&patch.grid, &code, &mut Vec::new(), &mut heights).unwrap();
            let misfit: f64 = heights.iter().zip(patch.signal.iter()).map(|(h, y)| (h - y).powi(2)).sum();
            assert!((misfit / patch.n_points() as f64 - mse).abs() < 1e-12);
            let (flat, plane_mse) = plane.code(patch).unwrap();
            assert!(flat.is_empty());
            assert!(mse < 0.1 * plane_mse, "coded {mse} vs plane {plane_mse}");
        }
    }

    #[test]
    fn fit_weights_follow_the_misfit() {
        // σ = 0.1 in patch units: σ² = 0.01.
        let noise = NoiseLevel::in_cloud_units(0.01);
        let w: Vec<f64> = [0.0, 0.01, 0.04].iter().map(|&mse| fit_weight(mse, noise, 0.1, 2.0)).collect();
        let near = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(near(w[0], 1.0) && near(w[1], 1.0) && near(w[2], 0.0625), "{w:?}");
        assert!(near(fit_weight(0.04, NoiseLevel::in_cloud_units(0.0), 0.1, 2.0), 1.0));
        assert!(near(fit_weight(0.04, noise, 0.1, 0.0), 1.0));
    }
}
