//! Pursuit: sparse codes `z` with `D(G) z ≈ y`.
//!
//! Solvers are plain matrix algorithms and know nothing about grids or bases. Their one
//! hook, [`Pursuit::encode_normal`], codes a signal given in coefficient space — the
//! [`NormalEquations`] `DᵀD`, `Dᵀy`, `‖y‖²` — so the same solver codes a patch from its
//! sampled atoms ([`Pursuit::encode_into`]), a batch against one fixed matrix
//! ([`Pursuit::encode_batch`]) and the learner's training signals, which it knows only
//! through `ΦᵀΦ` and `Φᵀy`. Every solver reuses a [`Scratch`] across calls, so coding
//! thousands of small patches allocates nothing per patch once the buffers have grown.

mod normal;
mod scratch;
mod omp;
mod lars;
mod lasso;

pub use lasso::{Lasso, LassoAlgorithm, LassoParams};
pub(crate) use normal::{batch_gram, signal_energy, zeroed};
pub use normal::{Gram, NormalEquations};
pub use omp::{Omp, OmpParams, NEGLIGIBLE_ATOM_NORM};
pub use scratch::{Scratch, Workspace};

use crate::code::SparseCode;
use crate::dictionary::ContinuousDictionary;
use crate::error::Result;
use crate::scalar::Real;
use crate::support::parallel::{try_concat_blocks_with, SIGNAL_BLOCK};
use nalgebra::{DMatrix, DMatrixView, DVector, Point2};

/// Finds a sparse code `z` with `D z ≈ y`.
///
/// Implementors provide [`encode_normal`](Pursuit::encode_normal), which works in
/// coefficient space; coding from sampled atoms ([`encode_into`](Pursuit::encode_into),
/// [`encode`](Pursuit::encode)) and Batch coding ([`encode_batch`](Pursuit::encode_batch):
/// `DᵀD` once, `DᵀY` by blocked products) are provided on top, with every check. The
/// learner codes through the same hook, so a solver of the user's serves both.
///
/// # Example
/// A solver that keeps the single best-correlated atom:
/// ```
/// use cloud_dictionary::pursuit::NormalEquations;
/// use cloud_dictionary::{Pursuit, Result, Scratch, SparseCode};
/// use nalgebra::{DMatrix, DVector};
///
/// struct BestAtom;
/// impl Pursuit<f64> for BestAtom {
///     fn encode_normal(&self, problem: &NormalEquations<'_, f64>, _scratch: &mut Scratch<f64>,
///                      code: &mut SparseCode<f64>) -> Result<()> {
///         let (c, norms2) = (problem.correlations(), problem.atom_norms2());
///         let score = |m: usize| if norms2[m] > 0.0 { c[m] * c[m] / norms2[m] } else { 0.0 };
///         let m = (0..c.len()).max_by(|&a, &b| score(a).total_cmp(&score(b))).unwrap();
///         code.clear();
///         code.residual_norm = (problem.energy() - score(m)).max(0.0).sqrt();
///         if norms2[m] > 0.0 {
///             code.support.push(m);
///             code.values.push(c[m] / norms2[m]);
///         }
///         Ok(())
///     }
/// }
///
/// let atoms = DMatrix::from_column_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
/// let code = BestAtom.encode(&atoms, &DVector::from_vec(vec![0.1, 3.0]))?;
/// assert_eq!(code.support, vec![1]);
/// assert!((code.residual_norm - 0.1).abs() < 1e-12);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub trait Pursuit<T: Real>: Send + Sync {
    /// Codes the signal of `problem`, reusing `scratch` and overwriting `code`
    /// (`code.residual_norm` is `‖y − D z‖`).
    ///
    /// # Errors
    /// A solver's own failures (the crate's solvers have none: every check happened when
    /// the problem was built).
    fn encode_normal(
        &self,
        problem: &NormalEquations<'_, T>,
        scratch: &mut Scratch<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()>;

    /// Fewest samples a training signal must have for this solver (default 1; OMP needs
    /// `L`). The learner requires `max(3, min_samples())`.
    fn min_samples(&self) -> usize {
        1
    }

    /// Whether [`encode_normal`](Self::encode_normal) uses a known bound on `λ_max(DᵀD)`
    /// ([`NormalEquations::spectral_bound`]); callers coding many signals against one
    /// Gram matrix then compute it once. Default `false`.
    fn uses_spectral_bound(&self) -> bool {
        false
    }

    /// Codes `signal` (length `l`) against `atoms` (`l x M`), reusing `work` and
    /// overwriting `code`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`](crate::Error::DimensionMismatch) if
    /// `signal.len() != atoms.nrows()`; [`Error::Empty`](crate::Error::Empty) for a signal
    /// of length 0 or a matrix without columns; [`Error::NonFinite`](crate::Error::NonFinite)
    /// if the signal or the atoms hold NaN or infinity;
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) if values are so large
    /// that `‖y‖²` or `‖d_m‖²` overflows.
    fn encode_into(
        &self,
        atoms: DMatrixView<'_, T>,
        signal: &[T],
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        let problem = work.problem.for_atoms(atoms, signal)?;
        self.encode_normal(&problem, &mut work.scratch, code)
    }

    /// Codes `signal`, sampled at `grid`, against a continuous dictionary, reusing `work`
    /// and overwriting `code`: the code of `y ≈ D(G) z`. From the normal equations in the
    /// dictionary's basis where it builds them
    /// ([`ContinuousDictionary::normal_equations_in_basis`]: a [`BasisDictionary`] over
    /// cosines, from the grid's moments, never forming `D(G)`), otherwise from `D(G)`
    /// sampled into `work`; the two give the same code up to rounding.
    ///
    /// # Example
    /// ```
    /// use cloud_dictionary::{BasisDictionary, ContinuousDictionary, CosineBasis, Omp, OmpParams};
    /// use cloud_dictionary::{Pursuit, SparseCode, Workspace};
    /// use nalgebra::Point2;
    /// let dict = BasisDictionary::identity(CosineBasis::new(5)?, 25)?;
    /// let grid: Vec<_> = (0..100)
    ///     .map(|i| Point2::new((i % 10) as f64 / 5.0 - 0.9, (i / 10) as f64 / 5.0 - 0.9))
    ///     .collect();
    /// // y = 2 d_3 − d_7 on the grid.
    /// let atoms = dict.sample(&grid)?;
    /// let signal: Vec<f64> = (atoms.column(3) * 2.0 - atoms.column(7)).iter().copied().collect();
    /// let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() })?;
    /// let (mut work, mut code) = (Workspace::new(), SparseCode::new());
    /// omp.encode_at(&dict, &grid, &signal, &mut work, &mut code)?;
    /// assert_eq!(code.support, vec![3, 7]);
    /// assert!(code.residual_norm < 1e-6);
    /// # Ok::<(), cloud_dictionary::Error>(())
    /// ```
    ///
    /// [`BasisDictionary`]: crate::BasisDictionary
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into); [`Error::NonFinite`](crate::Error::NonFinite)
    /// for a non-finite grid point.
    fn encode_at(
        &self,
        dictionary: &dyn ContinuousDictionary<T>,
        grid: &[Point2<T>],
        signal: &[T],
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        let Workspace { problem, scratch, sampler, in_basis } = work;
        let energy = signal_energy(grid.len(), dictionary.n_atoms(), signal)?;
        if let Some(coefficients) = dictionary.normal_equations_in_basis(grid, signal, in_basis)? {
            let (gram, correlations) = (in_basis.gram(), in_basis.correlations());
            let in_basis = problem.in_basis(coefficients, gram, correlations, energy, grid.len());
            // Norms that overflow: the sampled atoms' checks report them.
            if in_basis.atom_norms2().iter().all(|x| x.is_finite()) {
                return self.encode_normal(&in_basis, scratch, code);
            }
        }
        let atoms = sampler.sample(dictionary, grid)?;
        let sampled = problem.for_atoms(atoms, signal)?;
        self.encode_normal(&sampled, scratch, code)
    }

    /// Codes one signal, allocating a fresh workspace and code.
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into).
    fn encode(&self, atoms: &DMatrix<T>, signal: &DVector<T>) -> Result<SparseCode<T>> {
        let mut code = SparseCode::new();
        self.encode_into(atoms.as_view(), signal.as_slice(), &mut Workspace::new(), &mut code)?;
        Ok(code)
    }

    /// Codes every column of `signals` against the same `atoms`: `G = DᵀD` once, `DᵀY` by
    /// blocked matrix products, then [`encode_normal`](Self::encode_normal) per signal
    /// (Batch-OMP for [`Omp`]). Blocks of 256 signals run in parallel under the `parallel`
    /// feature; the result is identical with and without it.
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into), for the first failing column.
    fn encode_batch(&self, atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<Vec<SparseCode<T>>> {
        batch_by_signal(self, atoms, signals)
    }
}

/// A boxed solver is a solver, so the solver can be chosen at run time.
impl<T: Real, P: Pursuit<T> + ?Sized> Pursuit<T> for Box<P> {
    fn encode_normal(
        &self,
        problem: &NormalEquations<'_, T>,
        scratch: &mut Scratch<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        (**self).encode_normal(problem, scratch, code)
    }
    fn min_samples(&self) -> usize {
        (**self).min_samples()
    }
    fn uses_spectral_bound(&self) -> bool {
        (**self).uses_spectral_bound()
    }
    fn encode_into(
        &self,
        atoms: DMatrixView<'_, T>,
        signal: &[T],
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        (**self).encode_into(atoms, signal, work, code)
    }
    fn encode_at(
        &self,
        dictionary: &dyn ContinuousDictionary<T>,
        grid: &[Point2<T>],
        signal: &[T],
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        (**self).encode_at(dictionary, grid, signal, work, code)
    }
    fn encode_batch(&self, atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<Vec<SparseCode<T>>> {
        (**self).encode_batch(atoms, signals)
    }
}

/// [`Pursuit::encode_batch`] signal by signal: `DᵀD` once, `DᵀY` by blocks, then each
/// signal's [`encode_normal`](Pursuit::encode_normal).
pub(crate) fn batch_by_signal<T: Real, P: Pursuit<T> + ?Sized>(
    pursuit: &P,
    atoms: &DMatrix<T>,
    signals: &DMatrix<T>,
) -> Result<Vec<SparseCode<T>>> {
    let (atoms_t, gram) = batch_gram(atoms, signals)?;
    let norms2: Vec<T> = gram.diagonal().iter().copied().collect();
    // Each task keeps its block's correlations (`M x 256`, 512 KiB for 256 atoms) and
    // its scratch from block to block instead of allocating them for every block.
    let init = || (DMatrix::<T>::zeros(atoms.ncols(), SIGNAL_BLOCK), Scratch::new());
    try_concat_blocks_with(signals.ncols(), SIGNAL_BLOCK, init, |(buffer, scratch), range| {
        let block = signals.columns(range.start, range.len());
        let mut correlations = buffer.columns_mut(0, range.len());
        correlations.gemm(T::one(), &atoms_t, &block, T::zero());
        range
            .enumerate()
            .map(|(b, i)| {
                let energy = signals.column(i).norm_squared();
                let c = correlations.column(b);
                let problem = NormalEquations::new_unchecked(
                    Gram::Full(gram.as_slice()),
                    c.as_slice(),
                    &norms2,
                    energy,
                    atoms.nrows(),
                );
                let mut code = SparseCode::new();
                pursuit.encode_normal(&problem, scratch, &mut code)?;
                Ok(code)
            })
            .collect()
    })
}
