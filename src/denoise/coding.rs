//! Patch coding: every patch's code against the dictionary, its new heights and fit, and
//! the fitted continuous surfaces evaluated wherever the points move.

use super::units::NoiseLevel;
use super::{report, Progress};
use crate::code::SparseCode;
use crate::dictionary::{ContinuousDictionary, GridSampler};
use crate::error::Result;
use crate::geometry::Patch;
use crate::pursuit::{Pursuit, Workspace};
use crate::support::parallel::{blocks, map_with, PATCH_BLOCK};
use nalgebra::{Point2, Point3};
use std::ops::ControlFlow;

/// A coded patch: its code, new heights `ŵ(u_i)` (patch units) and mean squared residual.
pub(crate) struct CodedPatch {
    pub(crate) code: SparseCode<f64>,
    pub(crate) heights: Vec<f64>,
    pub(crate) mse: f64,
}

/// Codes every patch; with no dictionary every code is empty (projection onto the patch
/// plane, heights 0). Blocks of patches run in parallel; progress is reported per block,
/// and a `Break` from `progress` ends the run with [`Error::Cancelled`](crate::Error::Cancelled).
pub(crate) fn code_patches(
    patches: &[Patch<f64>],
    dictionary: Option<&dyn ContinuousDictionary<f64>>,
    pursuit: &dyn Pursuit<f64>,
    pass: usize,
    progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
) -> Result<Vec<CodedPatch>> {
    let Some(dictionary) = dictionary else {
        return Ok(patches.iter().map(plane).collect());
    };
    let total = patches.len();
    let mut out = Vec::with_capacity(total);
    for range in blocks(total, PATCH_BLOCK) {
        let init = || (GridSampler::new(), Workspace::new());
        let coded = map_with(&patches[range.clone()], init, |(sampler, work), patch| {
            code_patch(patch, dictionary, pursuit, sampler, work)
        });
        for c in coded {
            out.push(c?);
        }
        report(progress, Progress::Coding { pass, done: range.end, total })?;
    }
    Ok(out)
}

/// The plane projection of a patch: the empty code.
fn plane(patch: &Patch<f64>) -> CodedPatch {
    let l = patch.n_points();
    CodedPatch { code: SparseCode::new(), heights: vec![0.0; l], mse: patch.signal.norm_squared() / l as f64 }
}

/// One patch's code and heights `D(G) z`.
fn code_patch(
    patch: &Patch<f64>,
    dictionary: &dyn ContinuousDictionary<f64>,
    pursuit: &dyn Pursuit<f64>,
    sampler: &mut GridSampler<f64>,
    work: &mut Workspace<f64>,
) -> Result<CodedPatch> {
    let atoms = sampler.sample(dictionary, &patch.grid)?;
    let mut code = SparseCode::new();
    pursuit.encode_into(atoms, patch.signal.as_slice(), work, &mut code)?;
    let atoms = sampler.atoms();
    let mut heights = vec![0.0; patch.n_points()];
    for (&m, &z) in code.support.iter().zip(&code.values) {
        for (hi, d) in heights.iter_mut().zip(atoms.column(m).iter()) {
            *hi += z * d;
        }
    }
    let mse = code.residual_norm * code.residual_norm / patch.n_points() as f64;
    Ok(CodedPatch { code, heights, mse })
}

/// How much each patch counts: `min(1, σ²/mse)^γ`, floored at `1e-12` (all 1 for `σ = 0`
/// or `γ = 0`), `σ` in the units of patches of radius `radius`.
pub(crate) fn fit_weights(coded: &[CodedPatch], noise: NoiseLevel, radius: f64, gamma: f64) -> Vec<f64> {
    let sigma = noise.in_patch_units(radius);
    let s2 = sigma * sigma;
    coded
        .iter()
        .map(|c| if s2 > 0.0 && gamma > 0.0 { (s2 / c.mse.max(s2)).powf(gamma).max(1e-12) } else { 1.0 })
        .collect()
}

/// Mean number of atoms per code.
pub(crate) fn mean_code_size(coded: &[CodedPatch]) -> f64 {
    let atoms: usize = coded.iter().map(|c| c.code.support.len()).sum();
    atoms as f64 / coded.len().max(1) as f64
}

/// Each patch's fitted surface at the in-plane positions of the moved points: local points
/// `(u', v', ŵ(u', v'))` — the continuous atoms are evaluated where the points now are.
pub(crate) fn surface_points(
    patches: &[Patch<f64>],
    codes: &[&SparseCode<f64>],
    dictionary: Option<&dyn ContinuousDictionary<f64>>,
    moved: &[Point3<f64>],
) -> Result<Vec<Vec<Point3<f64>>>> {
    let pairs: Vec<(&Patch<f64>, &SparseCode<f64>)> = patches.iter().zip(codes.iter().copied()).collect();
    let local = map_with(&pairs, Vec::new, |scratch, &(patch, c)| -> Result<Vec<Point3<f64>>> {
        let grid: Vec<Point2<f64>> = patch
            .indices
            .iter()
            .map(|&i| {
                let l = patch.frame.to_local(&moved[i]);
                Point2::new(l.x, l.y)
            })
            .collect();
        let mut heights = vec![0.0; grid.len()];
        if let Some(d) = dictionary.filter(|_| !c.is_empty()) {
            d.synthesize_into(&grid, c, scratch, &mut heights)?;
        }
        Ok(grid.iter().zip(heights).map(|(g, h)| Point3::new(g.x, g.y, h)).collect())
    });
    local.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::CosineBasis;
    use crate::dictionary::BasisDictionary;
    use crate::geometry::{CentreStrategy, PatchExtractor, PatchParams, PointCloud};
    use crate::pursuit::{Omp, OmpParams};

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
    fn coded_heights_fit_the_signal_and_the_plane_keeps_none() {
        let patches = patches();
        let dictionary = BasisDictionary::identity(CosineBasis::new(5).unwrap(), 25).unwrap();
        let omp = Omp::new(OmpParams { sparsity: 6, ..Default::default() }).unwrap();
        let mut reports = Vec::new();
        let coded = code_patches(&patches, Some(&dictionary), &omp, 1, &mut |p| {
            reports.push(p);
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(reports, vec![Progress::Coding { pass: 1, done: 3, total: 3 }]);
        for (patch, c) in patches.iter().zip(&coded) {
            let misfit: f64 = c.heights.iter().zip(patch.signal.iter()).map(|(h, y)| (h - y).powi(2)).sum();
            assert!((misfit / patch.n_points() as f64 - c.mse).abs() < 1e-12);
            let plane = patch.signal.norm_squared() / patch.n_points() as f64;
            assert!(c.mse < 0.1 * plane, "coded {} vs plane {plane}", c.mse);
        }
        let plane = code_patches(&patches, None, &omp, 1, &mut |_| ControlFlow::Continue(())).unwrap();
        assert!(plane.iter().all(|c| c.code.is_empty() && c.heights.iter().all(|h| h.abs() < 1e-300)));
        assert!(mean_code_size(&coded) > 0.0 && mean_code_size(&plane) < 1e-300);
        // Surfaces at the unmoved points are the coded heights.
        let cloud_points: Vec<Point3<f64>> = {
            let mut all = vec![Point3::origin(); 400];
            for patch in &patches {
                for (k, &i) in patch.indices.iter().enumerate() {
                    all[i] =
                        patch.frame.to_world(&Point3::new(patch.grid[k].x, patch.grid[k].y, patch.signal[k]));
                }
            }
            all
        };
        let codes: Vec<_> = coded.iter().map(|c| &c.code).collect();
        let local = surface_points(&patches, &codes, Some(&dictionary), &cloud_points).unwrap();
        for (l, c) in local.iter().zip(&coded) {
            for (p, h) in l.iter().zip(&c.heights) {
                assert!((p.z - h).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn fit_weights_follow_the_misfit() {
        let coded = |mse| CodedPatch { code: SparseCode::new(), heights: Vec::new(), mse };
        let all = [coded(0.0), coded(0.01), coded(0.04)];
        // σ = 0.1 in patch units: σ² = 0.01.
        let w = fit_weights(&all, NoiseLevel::in_cloud_units(0.01), 0.1, 2.0);
        let near = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(near(w[0], 1.0) && near(w[1], 1.0) && near(w[2], 0.0625), "{w:?}");
        assert!(fit_weights(&all, NoiseLevel::in_cloud_units(0.0), 0.1, 2.0).iter().all(|&x| near(x, 1.0)));
        assert!(fit_weights(&all, NoiseLevel::in_cloud_units(0.01), 0.1, 0.0).iter().all(|&x| near(x, 1.0)));
    }
}
