//! Reusable sampling buffers: `D(G)` patch after patch without allocating.

use super::ContinuousDictionary;
use crate::error::Result;
use crate::scalar::Real;
use nalgebra::{DMatrixView, Point2};

/// Reusable buffers for sampling `D(G)` patch after patch without allocating.
///
/// Buffers grow to the largest patch seen and are then reused.
///
/// # Example
/// ```
/// use cloud_dictionary::{BasisDictionary, GridSampler, LegendreBasis};
/// use nalgebra::Point2;
/// let dict = BasisDictionary::identity(LegendreBasis::new(3)?, 9)?;
/// let mut sampler = GridSampler::new();
/// for l in 1..5 {
///     let grid: Vec<_> = (0..l).map(|i| Point2::new(0.1 * i as f64, -0.2)).collect();
///     let atoms = sampler.sample(&dict, &grid)?;
///     assert_eq!(atoms.shape(), (l, 9));
/// }
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct GridSampler<T> {
    atoms: Vec<T>,
    scratch: Vec<T>,
    rows: usize,
    n_atoms: usize,
}

impl<T: Real> GridSampler<T> {
    /// Empty buffers.
    pub fn new() -> Self {
        Self { atoms: Vec::new(), scratch: Vec::new(), rows: 0, n_atoms: 0 }
    }

    /// Samples `D(G)` into the buffers and returns a view of it.
    ///
    /// # Errors
    /// [`Error::NonFinite`](crate::Error::NonFinite) if a grid coordinate is NaN or infinite.
    pub fn sample<D: ContinuousDictionary<T> + ?Sized>(
        &mut self,
        dictionary: &D,
        grid: &[Point2<T>],
    ) -> Result<DMatrixView<'_, T>> {
        let (l, m) = (grid.len(), dictionary.n_atoms());
        self.atoms.resize(l * m, T::zero());
        dictionary.sample_into(grid, &mut self.atoms[..l * m], &mut self.scratch)?;
        (self.rows, self.n_atoms) = (l, m);
        Ok(self.atoms())
    }

    /// `D(G)` of the last [`sample`](Self::sample) call.
    pub fn atoms(&self) -> DMatrixView<'_, T> {
        DMatrixView::from_slice(&self.atoms[..self.rows * self.n_atoms], self.rows, self.n_atoms)
    }
}
