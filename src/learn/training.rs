//! Training signals `(G_i, y_i)` of different sizes, and the per-signal pieces the learner
//! caches.

use crate::basis::{check_grid, Basis, SampledNormalEquations};
use crate::error::{check_finite, Error, Result};
use crate::geometry::Patch;
use crate::linalg::max_eigenvalue_symmetric;
use crate::scalar::cst;
use crate::scalar::Real;
use crate::support::parallel::{try_concat_blocks, SIGNAL_BLOCK};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector, Point2};
use std::collections::HashMap;

/// Training signals: grids `G_i` in the patch domain and the values `y_i` sampled there.
///
/// # Example
/// ```
/// use cloud_dictionary::learn::TrainingSet;
/// use nalgebra::{DVector, Point2};
/// let mut data = TrainingSet::new();
/// data.push(vec![Point2::new(0.1, 0.2), Point2::new(-0.3, 0.0)], DVector::from_vec(vec![0.5, -0.1]))?;
/// assert_eq!(data.n_signals(), 1);
/// assert!(data.push(vec![Point2::new(0.0, 0.0)], DVector::from_vec(vec![1.0, 2.0])).is_err());
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainingSet<T: Real> {
    pub(crate) grids: Vec<Vec<Point2<T>>>,
    pub(crate) signals: Vec<DVector<T>>,
}

impl<T: Real> TrainingSet<T> {
    /// An empty set.
    pub fn new() -> Self {
        Self { grids: Vec::new(), signals: Vec::new() }
    }

    /// The grids and signals of patches (copied), checked as [`push`](Self::push) does.
    ///
    /// # Errors
    /// As [`push`](Self::push), for the first bad patch.
    pub fn from_patches<'p>(patches: impl IntoIterator<Item = &'p Patch<T>>) -> Result<Self>
    where
        T: 'p,
    {
        let mut set = Self::new();
        for patch in patches {
            set.push(patch.grid.clone(), patch.signal.clone())?;
        }
        Ok(set)
    }

    /// Adds one signal.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `signal.len() != grid.len()`; [`Error::Empty`] for an
    /// empty grid; [`Error::NonFinite`] for a non-finite coordinate or value;
    /// [`Error::OutOfRange`] for values so large that the signal's energy `‖y‖²` overflows.
    pub fn push(&mut self, grid: Vec<Point2<T>>, signal: DVector<T>) -> Result<()> {
        if grid.len() != signal.len() {
            return Err(Error::DimensionMismatch {
                what: "signal vs grid length",
                expected: grid.len(),
                found: signal.len(),
            });
        }
        if grid.is_empty() {
            return Err(Error::Empty { what: "training signal" });
        }
        check_grid(&grid)?;
        check_finite("training signal", signal.iter())?;
        if !signal.norm_squared().is_finite() {
            let (index, value) = signal.iter().enumerate().fold((0, T::zero()), |(k, m), (i, &x)| {
                if x.abs() > m {
                    (i, x.abs())
                } else {
                    (k, m)
                }
            });
            let limit = (T::max_value().unwrap_or_else(T::one) / cst(signal.len() as f64)).sqrt();
            let (value, limit) = (crate::scalar::to_f64(value), crate::scalar::to_f64(limit));
            return Err(Error::OutOfRange { what: "training signal", index, value, limit });
        }
        self.grids.push(grid);
        self.signals.push(signal);
        Ok(())
    }

    /// Number of signals.
    pub fn n_signals(&self) -> usize {
        self.signals.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.signals.is_empty()
    }

    /// `Σ_i l_i`, the number of samples over all signals.
    pub fn n_samples(&self) -> usize {
        self.signals.iter().map(|s| s.len()).sum()
    }

    /// The grid and values of signal `i`.
    pub fn get(&self, i: usize) -> Option<(&[Point2<T>], &DVector<T>)> {
        Some((self.grids.get(i)?.as_slice(), self.signals.get(i)?))
    }
}

/// The pieces the learner keeps: per distinct grid `P_g = Φ_gᵀΦ_g`, per signal
/// `b_i = Φ_gᵀ y_i` and `‖y_i‖²`. Signals sampled on the same grid (bitwise equal
/// coordinates, e.g. image patches) share one `P_g`.
pub(crate) struct Cache<T> {
    /// `P_g` (`N x N`, column-major) per distinct grid.
    pub(crate) p: Vec<Vec<T>>,
    /// Samples and number of signals per distinct grid.
    pub(crate) grid_samples: Vec<usize>,
    pub(crate) grid_signals: Vec<usize>,
    /// Grid of each signal.
    pub(crate) group: Vec<usize>,
    /// `b_i` per signal.
    pub(crate) b: Vec<Vec<T>>,
    /// `‖y_i‖²` per signal.
    pub(crate) energy: Vec<T>,
}

impl<T: Real> Cache<T> {
    /// Samples `Φ(G)` once per distinct grid and keeps only the normal-equation pieces.
    pub(crate) fn build<B: Basis<T>>(basis: &B, data: &TrainingSet<T>) -> Result<Self> {
        let mut index: HashMap<Vec<u64>, usize> = HashMap::new();
        let mut members: Vec<Vec<usize>> = Vec::new();
        let mut group = Vec::with_capacity(data.n_signals());
        for grid in &data.grids {
            let key: Vec<u64> = grid
                .iter()
                .flat_map(|p| [crate::scalar::to_f64(p.x).to_bits(), crate::scalar::to_f64(p.y).to_bits()])
                .collect();
            let next = members.len();
            let g = *index.entry(key).or_insert(next);
            if g == next {
                members.push(Vec::new());
            }
            members[g].push(group.len());
            group.push(g);
        }
        let n = basis.n_functions();
        let pieces = try_concat_blocks(members.len(), SIGNAL_BLOCK, |range| {
            range
                .map(|g| {
                    let grid = &data.grids[members[g][0]];
                    let l = grid.len();
                    // A grid of one signal: the family's own normal equations where it
                    // has them (no Φ(G)), for grids of at least N points.
                    if let [only] = members[g][..] {
                        let mut out = SampledNormalEquations::new();
                        if l >= n
                            && basis.sampled_normal_equations_into(
                                grid,
                                data.signals[only].as_slice(),
                                &mut out,
                            )?
                        {
                            let (p, b) = out.into_parts();
                            return Ok((p, l, vec![b]));
                        }
                    }
                    let mut phi = vec![T::zero(); l * n];
                    basis.sample_into(grid, &mut phi)?;
                    let phi = DMatrixView::from_slice(&phi, l, n);
                    let mut p = vec![T::zero(); n * n];
                    DMatrixViewMut::from_slice(&mut p, n, n).gemm(
                        T::one(),
                        &phi.transpose(),
                        &phi,
                        T::zero(),
                    );
                    let b: Vec<Vec<T>> = members[g]
                        .iter()
                        .map(|&i| phi.tr_mul(&data.signals[i]).as_slice().to_vec())
                        .collect();
                    Ok((p, l, b))
                })
                .collect()
        })?;
        let mut b = vec![Vec::new(); data.n_signals()];
        let mut p = Vec::with_capacity(members.len());
        let mut grid_samples = Vec::with_capacity(members.len());
        for ((pg, l, bs), m) in pieces.into_iter().zip(&members) {
            for (&i, bi) in m.iter().zip(bs) {
                b[i] = bi;
            }
            p.push(pg);
            grid_samples.push(l);
        }
        let energy = data.signals.iter().map(|s| s.norm_squared()).collect();
        Ok(Self { p, grid_samples, grid_signals: members.iter().map(Vec::len).collect(), group, b, energy })
    }

    /// Number of signals.
    pub(crate) fn len(&self) -> usize {
        self.b.len()
    }

    /// `Σ_i l_i` over the signals.
    pub(crate) fn n_samples(&self) -> usize {
        self.group.iter().map(|&g| self.grid_samples[g]).sum()
    }

    /// `P` of signal `i`'s grid.
    pub(crate) fn p_of(&self, i: usize) -> &[T] {
        &self.p[self.group[i]]
    }
}

/// The coefficient-space Gram matrix `G = Aᵀ P A` of one grid shared by many signals
/// (image patches), with its diagonal and, for solvers that use one, a step bound.
pub(crate) struct SharedGram<T: Real> {
    pub(crate) gram: DMatrix<T>,
    pub(crate) norms2: Vec<T>,
    pub(crate) spectral_bound: Option<T>,
}

impl<T: Real> SharedGram<T> {
    /// `G = Aᵀ P A` for the `N x N` matrix `p`; `λ_max(G)` (times `1 + 1e-6`) only if
    /// `spectral_bound`.
    pub(crate) fn new(coefficients: &DMatrix<T>, p: &[T], spectral_bound: bool) -> Result<Self> {
        let n = coefficients.nrows();
        let pa = DMatrixView::from_slice(p, n, n) * coefficients;
        let g = coefficients.transpose() * pa;
        let gram = (&g + g.transpose()) * cst::<T>(0.5);
        let norms2 = gram.diagonal().iter().copied().collect();
        let spectral_bound = match spectral_bound {
            true => Some(max_eigenvalue_symmetric(&gram)? * cst::<T>(1.000_001)),
            false => None,
        };
        Ok(Self { gram, norms2, spectral_bound })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CentreStrategy, PatchExtractor, PatchParams, PointCloud};
    use nalgebra::Point3;

    /// Issue 12, item 5: patches with a signal shorter than their grid, or NaN signals,
    /// went unchecked into the learner (which then panicked or returned a NaN error).
    #[test]
    fn patches_are_checked_like_pushed_signals() {
        let points: Vec<_> = (0..100).map(|i| Point3::new((i % 10) as f64, (i / 10) as f64, 0.0)).collect();
        let cloud = PointCloud::new(points).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(2.0)).unwrap();
        let mut patches = set.extract(&cloud, &CentreStrategy::Given(vec![44, 55])).unwrap().patches;
        assert_eq!(TrainingSet::from_patches(&patches).unwrap().n_signals(), 2);
        patches[1].signal = DVector::zeros(patches[1].grid.len() - 1);
        assert!(matches!(TrainingSet::from_patches(&patches), Err(Error::DimensionMismatch { .. })));
        patches[1].signal = DVector::from_element(patches[1].grid.len(), f64::NAN);
        assert!(matches!(TrainingSet::from_patches(&patches), Err(Error::NonFinite { .. })));
    }
}
