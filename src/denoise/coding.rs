//! Patch coding: every patch's code against the dictionary, its new heights and fit, and
//! the fitted continuous surfaces evaluated wherever the points move.

use super::units::NoiseLevel;
use super::Progress;
use crate::code::SparseCode;
use crate::dictionary::{ContinuousDictionary, GridSampler};
use crate::error::Result;
use crate::geometry::Patch;
use crate::pursuit::{Pursuit, Workspace};
use crate::support::parallel::{blocks, map_with, PATCH_BLOCK};
use nalgebra::{Point2, Point3};

/// A coded patch: its code, new heights `ŵ(u_i)` (patch units) and mean squared residual.
pub(crate) struct CodedPatch {
    pub(crate) code: SparseCode<f64>,
    pub(crate) heights: Vec<f64>,
    pub(crate) mse: f64,
}

/// Codes every patch; with no dictionary every code is empty (projection onto the patch
/// plane, heights 0). Blocks of patches run in parallel; progress is reported per block.
pub(crate) fn code_patches(
    patches: &[Patch<f64>],
    dictionary: Option<&dyn ContinuousDictionary<f64>>,
    pursuit: &dyn Pursuit<f64>,
    pass: usize,
    progress: &mut dyn FnMut(Progress),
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
        progress(Progress::Coding { pass, done: range.end, total });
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
    coded: &[CodedPatch],
    dictionary: Option<&dyn ContinuousDictionary<f64>>,
    moved: &[Point3<f64>],
) -> Result<Vec<Vec<Point3<f64>>>> {
    let pairs: Vec<(&Patch<f64>, &CodedPatch)> = patches.iter().zip(coded).collect();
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
        if let Some(d) = dictionary.filter(|_| !c.code.is_empty()) {
            d.synthesize_into(&grid, &c.code, scratch, &mut heights)?;
        }
        Ok(grid.iter().zip(heights).map(|(g, h)| Point3::new(g.x, g.y, h)).collect())
    });
    local.into_iter().collect()
}
