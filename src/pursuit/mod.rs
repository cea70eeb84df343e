//! Pursuit: sparse codes `z` with `D(G) z ≈ y`.
//!
//! Solvers are plain matrix algorithms: they see the sampled atoms `D(G)` (an `l x M`
//! matrix) and a signal `y` of length `l`, and know nothing about grids or bases. Every
//! solver reuses a [`Workspace`] across calls, so coding thousands of small patches
//! allocates nothing per patch once the buffers have grown, and codes whole batches
//! against one fixed matrix with [`Pursuit::encode_batch`].

mod lasso;
mod omp;

pub use lasso::{Lasso, LassoAlgorithm, LassoParams};
pub use omp::{Omp, OmpParams, NEGLIGIBLE_ATOM_NORM};

use crate::error::{check_finite, Error, Result};
use crate::Real;
use nalgebra::{DMatrix, DMatrixView, DVector};

/// A sparse code: `values[k]` multiplies atom `support[k]`.
///
/// # Example
/// ```
/// use cloud_dictionary::SparseCode;
/// let code = SparseCode { support: vec![2, 0], values: vec![1.5, -1.0], residual_norm: 0.0 };
/// assert_eq!(code.to_dense(4).as_slice(), &[-1.0, 0.0, 1.5, 0.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SparseCode<T> {
    /// Indices of the atoms used, in the order the solver chose them (OMP) or ascending (LASSO).
    pub support: Vec<usize>,
    /// Coefficient of each atom in `support`.
    pub values: Vec<T>,
    /// `‖y − D z‖`, the Euclidean norm of the residual.
    pub residual_norm: T,
}

impl<T: Real> Default for SparseCode<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> SparseCode<T> {
    /// The empty code.
    pub fn new() -> Self {
        Self { support: Vec::new(), values: Vec::new(), residual_norm: T::zero() }
    }

    /// Number of atoms used, `‖z‖_0`.
    pub fn n_nonzero(&self) -> usize {
        self.support.len()
    }

    /// Whether no atom is used.
    pub fn is_empty(&self) -> bool {
        self.support.is_empty()
    }

    /// Empties the code, keeping its allocations.
    pub fn clear(&mut self) {
        self.support.clear();
        self.values.clear();
        self.residual_norm = T::zero();
    }

    /// The dense code vector `z` of length `n_atoms` (entries past `n_atoms` are dropped).
    pub fn to_dense(&self, n_atoms: usize) -> DVector<T> {
        let mut z = DVector::zeros(n_atoms);
        for (&m, &v) in self.support.iter().zip(&self.values) {
            if m < n_atoms {
                z[m] += v;
            }
        }
        z
    }

    /// Checks that the code fits a dictionary of `n_atoms` atoms.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `support` and `values` differ in length or an index
    /// is `>= n_atoms`; [`Error::NonFinite`] if a value is not finite.
    pub fn check_against(&self, n_atoms: usize) -> Result<()> {
        if self.support.len() != self.values.len() {
            return Err(Error::DimensionMismatch {
                what: "code values vs support",
                expected: self.support.len(),
                found: self.values.len(),
            });
        }
        if let Some(&m) = self.support.iter().find(|&&m| m >= n_atoms) {
            return Err(Error::DimensionMismatch {
                what: "code atom index vs atoms",
                expected: n_atoms,
                found: m,
            });
        }
        check_finite("code values", self.values.iter())
    }
}

/// Scratch buffers a solver reuses between calls. Opaque: create one per thread and pass
/// it to every [`Pursuit::encode_into`] call.
#[derive(Debug, Clone, Default)]
pub struct Workspace<T> {
    pub(crate) buffers: [Vec<T>; 10],
}

impl<T: Real> Workspace<T> {
    /// Empty buffers; they grow to the largest problem seen.
    pub fn new() -> Self {
        Self { buffers: Default::default() }
    }
}

/// Sets `buffer` to `len` zeros, reusing its allocation.
pub(crate) fn zeroed<T: Real>(buffer: &mut Vec<T>, len: usize) -> &mut [T] {
    buffer.clear();
    buffer.resize(len, T::zero());
    buffer
}

/// Finds a sparse code `z` with `atoms · z ≈ signal`.
///
/// Implementors provide [`encode_into`](Pursuit::encode_into); [`encode`](Pursuit::encode)
/// and [`encode_batch`](Pursuit::encode_batch) are provided (solvers override the batch
/// method when a fixed matrix allows precomputation, as [`Omp`] and [`Lasso`] do).
///
/// # Example
/// A solver that keeps the single best-correlated atom:
/// ```
/// use cloud_dictionary::{Pursuit, Result, SparseCode, Workspace};
/// use nalgebra::{DMatrix, DMatrixView, DVector};
///
/// struct BestAtom;
/// impl Pursuit<f64> for BestAtom {
///     fn encode_into(&self, atoms: DMatrixView<'_, f64>, signal: &[f64],
///                    _work: &mut Workspace<f64>, code: &mut SparseCode<f64>) -> Result<()> {
///         let y = DVector::from_column_slice(signal);
///         let c = atoms.tr_mul(&y);
///         let m = c.iamax();
///         let z = c[m] / atoms.column(m).norm_squared();
///         code.clear();
///         code.support.push(m);
///         code.values.push(z);
///         code.residual_norm = (y - atoms.column(m) * z).norm();
///         Ok(())
///     }
/// }
///
/// let atoms = DMatrix::from_column_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
/// let code = BestAtom.encode(&atoms, &DVector::from_vec(vec![0.1, 3.0]))?;
/// assert_eq!(code.support, vec![1]);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub trait Pursuit<T: Real>: Send + Sync {
    /// Codes `signal` (length `l`) against `atoms` (`l x M`), reusing `work` and
    /// overwriting `code`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `signal.len() != atoms.nrows()`; [`Error::Empty`]
    /// for a signal of length 0 or a matrix without columns; [`Error::NonFinite`] if the
    /// signal or the atoms hold NaN or infinity.
    fn encode_into(
        &self,
        atoms: DMatrixView<'_, T>,
        signal: &[T],
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()>;

    /// Codes one signal, allocating a fresh workspace and code.
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into).
    fn encode(&self, atoms: &DMatrix<T>, signal: &DVector<T>) -> Result<SparseCode<T>> {
        let mut code = SparseCode::new();
        self.encode_into(atoms.as_view(), signal.as_slice(), &mut Workspace::new(), &mut code)?;
        Ok(code)
    }

    /// Codes every column of `signals` against the same `atoms`, in parallel under the
    /// `parallel` feature; the result is identical with and without it.
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into), for the first failing column.
    fn encode_batch(&self, atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<Vec<SparseCode<T>>> {
        check_batch(atoms, signals)?;
        for_each_block(signals.ncols(), |range| {
            let mut work = Workspace::new();
            range
                .map(|i| {
                    let mut code = SparseCode::new();
                    self.encode_into(atoms.as_view(), signals.column(i).as_slice(), &mut work, &mut code)?;
                    Ok(code)
                })
                .collect()
        })
    }
}

/// A signal known only through its normal-equation pieces in a basis: `P = Φᵀ Φ` (`N x N`),
/// `b = Φᵀ y`, `‖y‖²` and the number of samples. With `D = Φ A`, `Dᵀy = Aᵀ b` and
/// `DᵀD = Aᵀ P A`, so a solver can code the signal without `Φ` (used by the learner, which
/// caches these pieces per training signal).
pub(crate) struct NormalPieces<'a, T> {
    pub(crate) p: &'a [T],
    pub(crate) b: &'a [T],
    pub(crate) energy: T,
    pub(crate) n_samples: usize,
}

/// The per-signal products a solver needs from [`NormalPieces`] against `D = Φ A`:
/// `P A` (`pa`), `Dᵀy = aᵀ b` (`c0`) and `‖d_m‖² = aᵀ P a` (`norms2`), in buffers 6–8
/// borrowed from a [`Workspace`], with buffer 5 lent as `spare` for the solver's Gram
/// storage. [`restore`](Self::restore) hands all four back.
pub(crate) struct NormalProducts<T> {
    pub(crate) spare: Vec<T>,
    pub(crate) c0: Vec<T>,
    pub(crate) norms2: Vec<T>,
    pub(crate) pa: Vec<T>,
}

impl<T: Real> NormalProducts<T> {
    /// Computes the products of `pieces` for `coefficients` in `work`'s buffers.
    pub(crate) fn compute(
        coefficients: &DMatrix<T>,
        pieces: &NormalPieces<'_, T>,
        work: &mut Workspace<T>,
    ) -> Self {
        let [.., spare, c0, norms2, pa, _] = &mut work.buffers;
        let mut out = Self {
            spare: std::mem::take(spare),
            c0: std::mem::take(c0),
            norms2: std::mem::take(norms2),
            pa: std::mem::take(pa),
        };
        let (n, m) = coefficients.shape();
        zeroed(&mut out.pa, n * m);
        zeroed(&mut out.c0, m);
        zeroed(&mut out.norms2, m);
        let p = DMatrixView::from_slice(pieces.p, n, n);
        let mut pa_view = nalgebra::DMatrixViewMut::from_slice(&mut out.pa, n, m);
        pa_view.gemm(T::one(), &p, coefficients, T::zero());
        for (j, a) in coefficients.column_iter().enumerate() {
            let a = a.as_slice();
            out.c0[j] = crate::linalg::dot(a, pieces.b);
            out.norms2[j] = crate::linalg::dot(a, &out.pa[j * n..(j + 1) * n]);
        }
        out
    }

    /// Returns the buffers to the workspace they came from.
    pub(crate) fn restore(self, work: &mut Workspace<T>) {
        let [.., spare, c0, norms2, pa, _] = &mut work.buffers;
        (*spare, *c0, *norms2, *pa) = (self.spare, self.c0, self.norms2, self.pa);
    }
}

/// The coefficient-space Gram matrix `G = Aᵀ P A` of one grid shared by many signals
/// (image patches), with its diagonal and a step bound for LASSO.
pub(crate) struct SharedGram<T: Real> {
    pub(crate) gram: DMatrix<T>,
    pub(crate) norms2: Vec<T>,
    pub(crate) lipschitz: T,
}

impl<T: Real> SharedGram<T> {
    /// `G = Aᵀ P A` for the `N x N` matrix `p`; the LASSO step bound only if `lipschitz`.
    pub(crate) fn new(coefficients: &DMatrix<T>, p: &[T], lipschitz: bool) -> Result<Self> {
        let n = coefficients.nrows();
        let pa = DMatrixView::from_slice(p, n, n) * coefficients;
        let g = coefficients.transpose() * pa;
        let gram = (&g + g.transpose()) * crate::cst::<T>(0.5);
        let norms2 = gram.diagonal().iter().copied().collect();
        let lipschitz = if lipschitz {
            crate::linalg::max_eigenvalue_symmetric(&gram)? * crate::cst::<T>(1.000_001)
        } else {
            T::zero()
        };
        Ok(Self { gram, norms2, lipschitz })
    }
}

/// Signals per parallel task in batch coding.
pub(crate) const BATCH_BLOCK: usize = 256;

/// Runs `job` on consecutive blocks of `0..n` (in parallel with the `parallel` feature) and
/// concatenates the results in order.
pub(crate) fn for_each_block<T: Send, F>(n: usize, job: F) -> Result<Vec<T>>
where
    F: Fn(std::ops::Range<usize>) -> Result<Vec<T>> + Sync,
{
    let starts: Vec<usize> = (0..n).step_by(BATCH_BLOCK).collect();
    let run = |&start: &usize| job(start..(start + BATCH_BLOCK).min(n));
    #[cfg(feature = "parallel")]
    let blocks: Vec<Result<Vec<T>>> = {
        use rayon::prelude::*;
        starts.par_iter().map(run).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let blocks: Vec<Result<Vec<T>>> = starts.iter().map(run).collect();
    let mut out = Vec::with_capacity(n);
    for block in blocks {
        out.extend(block?);
    }
    Ok(out)
}

/// Shape and finiteness checks shared by the batch coders.
pub(crate) fn check_batch<T: Real>(atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<()> {
    if atoms.nrows() != signals.nrows() {
        return Err(Error::DimensionMismatch {
            what: "signal length vs atom rows",
            expected: atoms.nrows(),
            found: signals.nrows(),
        });
    }
    if atoms.ncols() == 0 {
        return Err(Error::Empty { what: "atoms" });
    }
    if atoms.nrows() == 0 {
        return Err(Error::Empty { what: "signal" });
    }
    check_finite("atoms", atoms.iter())?;
    check_finite("signals", signals.iter())
}

/// Shape checks shared by the single-signal coders; returns `‖y‖²` after checking `y`.
pub(crate) fn check_signal<T: Real>(atoms: &DMatrixView<'_, T>, signal: &[T]) -> Result<T> {
    if signal.len() != atoms.nrows() {
        return Err(Error::DimensionMismatch {
            what: "signal length vs atom rows",
            expected: atoms.nrows(),
            found: signal.len(),
        });
    }
    if atoms.ncols() == 0 {
        return Err(Error::Empty { what: "atoms" });
    }
    if signal.is_empty() {
        return Err(Error::Empty { what: "signal" });
    }
    let energy = crate::linalg::dot(signal, signal);
    if !energy.is_finite() {
        check_finite("signal", signal.iter())?;
        return Err(Error::InvalidParameter {
            name: "signal",
            reason: "values too large: the energy overflows",
        });
    }
    Ok(energy)
}

/// After computing the sampled squared atom norms: turns a non-finite one into an error.
pub(crate) fn check_atom_norms<T: Real>(
    atoms: &DMatrixView<'_, T>,
    norms2: impl IntoIterator<Item = T>,
) -> Result<()> {
    if norms2.into_iter().all(|x| x.is_finite()) {
        return Ok(());
    }
    check_finite("atoms", atoms.iter())?;
    Err(Error::InvalidParameter { name: "atoms", reason: "values too large: an atom's norm overflows" })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_checks_catch_bad_indices_and_lengths() {
        let code = SparseCode { support: vec![0, 3], values: vec![1.0, 2.0], residual_norm: 0.0 };
        assert!(code.check_against(4).is_ok());
        assert!(code.check_against(3).is_err());
        let ragged = SparseCode { support: vec![0], values: vec![1.0, 2.0], residual_norm: 0.0 };
        assert!(ragged.check_against(4).is_err());
        let nan = SparseCode { support: vec![0], values: vec![f64::NAN], residual_norm: 0.0 };
        assert!(matches!(nan.check_against(4), Err(Error::NonFinite { .. })));
    }

    #[test]
    fn blocks_are_concatenated_in_order() {
        let out = for_each_block(1000, |r| Ok(r.collect())).unwrap();
        assert_eq!(out, (0..1000).collect::<Vec<_>>());
    }
}
