//! Training signals `(G_i, y_i)` of different sizes, and the per-signal pieces the learner
//! caches.

use crate::basis::Basis;
use crate::error::{check_finite, Error, Result};
use crate::patch::Patch;
use crate::Real;
use nalgebra::{DMatrixView, DMatrixViewMut, DVector, Point2};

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

    /// The grids and signals of patches (copied).
    pub fn from_patches(patches: &[Patch<T>]) -> Self {
        Self {
            grids: patches.iter().map(|p| p.grid.clone()).collect(),
            signals: patches.iter().map(|p| p.signal.clone()).collect(),
        }
    }

    /// Adds one signal.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `signal.len() != grid.len()`; [`Error::Empty`] for an
    /// empty grid; [`Error::NonFinite`] for a non-finite coordinate or value.
    pub fn push(&mut self, grid: Vec<Point2<T>>, signal: DVector<T>) -> Result<()> {
        if grid.len() != signal.len() {
            return Err(Error::DimensionMismatch { what: "signal vs grid length", expected: grid.len(), found: signal.len() });
        }
        if grid.is_empty() {
            return Err(Error::Empty { what: "training signal" });
        }
        crate::basis::check_grid(&grid)?;
        check_finite("training signal", signal.iter())?;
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

/// The pieces of one signal the learner keeps: `P_i = Φ_iᵀΦ_i`, `b_i = Φ_iᵀ y_i`, `‖y_i‖²`.
pub(crate) struct Cached<T> {
    pub(crate) p: Vec<T>,
    pub(crate) b: Vec<T>,
    pub(crate) energy: T,
    pub(crate) n_samples: usize,
}

impl<T: Real> Cached<T> {
    /// Samples `Φ(G)` once and keeps only its normal-equation pieces.
    pub(crate) fn new<B: Basis<T>>(basis: &B, grid: &[Point2<T>], signal: &DVector<T>) -> Result<Self> {
        let (l, n) = (grid.len(), basis.n_functions());
        let mut phi = vec![T::zero(); l * n];
        basis.sample_into(grid, &mut phi)?;
        let phi = DMatrixView::from_slice(&phi, l, n);
        let mut p = vec![T::zero(); n * n];
        DMatrixViewMut::from_slice(&mut p, n, n).gemm(T::one(), &phi.transpose(), &phi, T::zero());
        let b = phi.tr_mul(signal).as_slice().to_vec();
        Ok(Self { p, b, energy: signal.norm_squared(), n_samples: l })
    }

    pub(crate) fn pieces(&self) -> crate::pursuit::NormalPieces<'_, T> {
        crate::pursuit::NormalPieces { p: &self.p, b: &self.b, energy: self.energy, n_samples: self.n_samples }
    }
}
