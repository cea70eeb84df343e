//! Orthogonal matching pursuit with progressive Cholesky updates.

use super::normal::GramColumns;
use super::scratch::OmpScratch;
use super::{zeroed, NormalEquations, Pursuit, Scratch};
use crate::code::SparseCode;
use crate::error::{Error, Result};
use crate::linalg::{argmax_weighted_square, axpy, max_or_zero};
use crate::scalar::{cst, Real};
use crate::support::simd::vectorized;

/// An atom whose sampled norm is below this fraction of the largest sampled norm of the
/// same matrix is never selected: the patch does not "see" it (for example a function that
/// vanishes at every sample). Its code value is 0.
pub const NEGLIGIBLE_ATOM_NORM: f64 = 1e-8;

/// A candidate whose Cholesky pivot falls below this fraction of its squared norm lies
/// (numerically) in the span of the atoms already chosen; it is excluded from this code and
/// the selection is repeated.
const DEPENDENT_PIVOT: f64 = 1e-12;

/// Parameters of [`Omp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OmpParams<T> {
    /// Most atoms in a code, `L`. Default 4, range `1..` (capped at `min(l, M)` per signal;
    /// use a large value to stop on the residual target alone).
    pub sparsity: usize,
    /// Stop once `‖y − D z‖² ≤ l · residual_tolerance`, `l` = samples in the signal, i.e.
    /// once the mean squared residual per sample is at most this (≈ `1.1 σ²` for denoising
    /// with noise level `σ`). Default 0: only `sparsity` stops. Range `[0, ∞)`.
    pub residual_tolerance: T,
    /// Stop before an atom that would lower `‖y − D z‖²` by less than this (a penalty per
    /// atom, as in Mallows' `C_p`: `2σ²` adds an atom only if it lowers the expected
    /// prediction error). Default 0: no penalty. Range `[0, ∞)`.
    pub atom_penalty: T,
}

impl<T: Real> Default for OmpParams<T> {
    fn default() -> Self {
        Self { sparsity: 4, residual_tolerance: T::zero(), atom_penalty: T::zero() }
    }
}

impl<T: Real> OmpParams<T> {
    /// The reference code's denoising rule: at most `sparsity` atoms, stopping once
    /// `‖y − D z‖² ≤ 1.1 · l · σ²`.
    pub fn denoising(sparsity: usize, sigma: T) -> Self {
        Self { sparsity, residual_tolerance: cst::<T>(1.1) * sigma * sigma, atom_penalty: T::zero() }
    }

    /// A penalised rule: at most `sparsity` atoms, each kept only if it lowers
    /// `‖y − D z‖²` by at least `penalty · σ²` (`penalty = 2` is Mallows' `C_p`; larger
    /// values account for the choice among many atoms).
    pub fn penalized(sparsity: usize, sigma: T, penalty: T) -> Self {
        Self { sparsity, residual_tolerance: T::zero(), atom_penalty: penalty * sigma * sigma }
    }
}

/// Orthogonal matching pursuit: greedily adds the atom most correlated with the residual
/// (correlation divided by the atom's sampled norm, so atom scale does not bias the
/// choice), then re-fits all chosen coefficients by least squares.
///
/// The least-squares systems `G_II z_I = (Dᵀy)_I` are solved through a Cholesky factor of
/// `G_II = D_Iᵀ D_I` grown by one row per step, and the correlations are updated from Gram
/// columns, `c = Dᵀy − G_{:,I} z_I` (Batch-OMP), so the residual is never formed. With a
/// single signal, Gram columns are computed on demand (`l·M` per step); in
/// [`encode_batch`](Pursuit::encode_batch) the Gram matrix `DᵀD` is computed once.
///
/// Atoms with negligible sampled norm are never chosen ([`NEGLIGIBLE_ATOM_NORM`]), nor are
/// atoms linearly dependent on those already chosen. Coding stops at `L` atoms, at the
/// residual target, or when no remaining atom correlates with the residual.
///
/// # Example
/// ```
/// use cloud_dictionary::{Omp, OmpParams, Pursuit};
/// use nalgebra::{DMatrix, DVector};
/// let atoms = DMatrix::from_fn(6, 4, |i, j| ((i + 1) as f64 * (j + 1) as f64).sin());
/// let z = DVector::from_vec(vec![0.0, 2.0, 0.0, -1.0]);
/// let code = Omp::new(OmpParams { sparsity: 2, ..Default::default() })?.encode(&atoms, &(&atoms * &z))?;
/// let mut support = code.support.clone();
/// support.sort();
/// assert_eq!(support, vec![1, 3]);
/// assert!(code.residual_norm < 1e-10);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
///
/// ## Reference
/// Pati, Rezaiifar, Krishnaprasad, "Orthogonal matching pursuit", 1993; Rubinstein,
/// Zibulevsky, Elad, "Efficient implementation of the K-SVD algorithm using Batch
/// Orthogonal Matching Pursuit", 2008.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Omp<T> {
    params: OmpParams<T>,
}

impl<T: Real> Omp<T> {
    /// A solver with validated parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `sparsity == 0` or a negative or non-finite
    /// `residual_tolerance` or `atom_penalty`.
    pub fn new(params: OmpParams<T>) -> Result<Self> {
        if params.sparsity == 0 {
            return Err(Error::invalid("sparsity", params.sparsity, "must be at least 1"));
        }
        for (name, value) in
            [("residual_tolerance", params.residual_tolerance), ("atom_penalty", params.atom_penalty)]
        {
            if !value.is_finite() || value < T::zero() {
                return Err(Error::invalid(name, value, "must be finite and >= 0"));
            }
        }
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &OmpParams<T> {
        &self.params
    }
}

impl<T: Real> Pursuit<T> for Omp<T> {
    /// The pursuit proper: selection by the largest normalised correlation, a Cholesky
    /// factor of `G_II` grown by one row per atom, `c = Dᵀy − G_{:,I} z_I`.
    fn encode_normal(
        &self,
        problem: &NormalEquations<'_, T>,
        scratch: &mut Scratch<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        vectorized(
            #[inline(always)]
            || self.pursue(problem, scratch, code),
        );
        Ok(())
    }

    /// `L`: a training signal needs at least as many samples as atoms it may use.
    fn min_samples(&self) -> usize {
        self.params.sparsity
    }
}

impl<T: Real> Omp<T> {
    /// [`Pursuit::encode_normal`], in the copy [`vectorized`] compiles.
    #[inline(always)]
    fn pursue(&self, problem: &NormalEquations<'_, T>, scratch: &mut Scratch<T>, code: &mut SparseCode<T>) {
        let (c0, norms2, energy) = (problem.correlations(), problem.atom_norms2(), problem.energy());
        let n_samples = problem.n_samples();
        code.clear();
        code.residual_norm = energy.sqrt();
        let target = cst::<T>(n_samples as f64) * self.params.residual_tolerance;
        let max_atoms = self.params.sparsity.min(c0.len()).min(n_samples);
        if energy <= target || max_atoms == 0 {
            return;
        }
        let OmpScratch { cholesky, forward, z, row, weights, correlations, columns } = &mut scratch.omp;
        let c = zeroed(correlations, c0.len());
        c.copy_from_slice(c0);
        let factor = &mut Cholesky { values: zeroed(cholesky, max_atoms * max_atoms), stride: max_atoms };
        let forward = zeroed(forward, max_atoms);
        let z = zeroed(z, max_atoms);
        let row = zeroed(row, max_atoms);
        let weights = selection_weights(norms2, weights);
        let mut gram = GramColumns { problem, storage: columns };
        let progress_floor = energy * cst::<T>(1e-28);
        let mut residual = energy;
        while code.support.len() < max_atoms {
            let Some(j) = argmax_weighted_square(c, weights, progress_floor) else {
                break;
            };
            weights[j] = T::zero();
            let k = code.support.len();
            gram.load(k, j);
            let pivot2 = factor.new_row(gram.column(k, j), &code.support, norms2[j], row);
            if pivot2 <= norms2[j] * cst::<T>(DEPENDENT_PIVOT) {
                continue;
            }
            // Adding d_j lowers ‖r‖² by (d_jᵀ r)² / ‖P⊥ d_j‖² = c_j² / pivot².
            if c[j] * c[j] < self.params.atom_penalty * pivot2 {
                break;
            }
            factor.push_row(k, row, pivot2);
            code.support.push(j);
            forward[k] = factor.forward_entry(k, c0[j], forward);
            factor.solve_back(&forward[..=k], z);
            // ‖y − D_I z‖² = ‖y‖² − c0_Iᵀ z at the least-squares solution.
            let explained =
                code.support.iter().zip(z.iter()).map(|(&a, &zi)| c0[a] * zi).fold(T::zero(), |a, b| a + b);
            residual = (energy - explained).max(T::zero());
            if residual <= target || code.support.len() == max_atoms {
                break;
            }
            // c = c0 − G_{:,I} z_I, four columns per sweep, each subtracted in turn (the
            // same roundings as one column at a time).
            c.copy_from_slice(c0);
            let support = &code.support;
            let mut i = 0;
            while i + 4 <= support.len() {
                let (g0, g1) = (gram.column(i, support[i]), gram.column(i + 1, support[i + 1]));
                let (g2, g3) = (gram.column(i + 2, support[i + 2]), gram.column(i + 3, support[i + 3]));
                let (z0, z1, z2, z3) = (z[i], z[i + 1], z[i + 2], z[i + 3]);
                for ((((cj, &x0), &x1), &x2), &x3) in c.iter_mut().zip(g0).zip(g1).zip(g2).zip(g3) {
                    *cj = (((*cj + -z0 * x0) + -z1 * x1) + -z2 * x2) + -z3 * x3;
                }
                i += 4;
            }
            for (s, &atom) in support.iter().enumerate().skip(i) {
                axpy(-z[s], gram.column(s, atom), c);
            }
        }
        code.values.extend_from_slice(&z[..code.support.len()]);
        code.residual_norm = residual.sqrt();
    }
}

/// Selection weights `1/‖d_m‖²`, 0 for atoms that may not be chosen (negligible norm; the
/// pursuit zeroes chosen and dependent ones as it goes).
#[inline(always)]
fn selection_weights<'w, T: Real>(norms2: &[T], weights: &'w mut Vec<T>) -> &'w mut [T] {
    let largest = max_or_zero(norms2);
    let floor = largest * cst::<T>(NEGLIGIBLE_ATOM_NORM * NEGLIGIBLE_ATOM_NORM);
    let weights = zeroed(weights, norms2.len());
    for (wm, &n2) in weights.iter_mut().zip(norms2) {
        if n2 > floor && n2 > T::zero() {
            *wm = T::one() / n2;
        }
    }
    weights
}

/// The lower Cholesky factor `L` of `G_II`, row by row in a `stride x stride` buffer.
struct Cholesky<'a, T> {
    values: &'a mut [T],
    stride: usize,
}

impl<T: Real> Cholesky<'_, T> {
    #[inline(always)]
    fn at(&self, i: usize, p: usize) -> T {
        self.values[i * self.stride + p]
    }

    /// The next row for a candidate with Gram column `column` and squared norm `g_jj`:
    /// solves `L w = G_{I,j}` into `row` and returns the pivot² `g_jj − wᵀw`.
    #[inline(always)]
    fn new_row(&self, column: &[T], support: &[usize], g_jj: T, row: &mut [T]) -> T {
        let mut pivot2 = g_jj;
        for (i, &atom) in support.iter().enumerate() {
            let mut s = column[atom];
            for (p, &r) in row[..i].iter().enumerate() {
                s -= self.at(i, p) * r;
            }
            row[i] = s / self.at(i, i);
            pivot2 -= row[i] * row[i];
        }
        pivot2
    }

    /// Appends row `k`: `row[..k]` and the pivot `√pivot2`.
    fn push_row(&mut self, k: usize, row: &[T], pivot2: T) {
        let start = k * self.stride;
        self.values[start..start + k].copy_from_slice(&row[..k]);
        self.values[start + k] = pivot2.sqrt();
    }

    /// Entry `k` of `v = L⁻¹ c0_I` from the entries before it, for the row `k` just
    /// pushed (`c0_k`: the new atom's correlation). The earlier entries do not change
    /// as rows are added, so each step computes only its own.
    #[inline(always)]
    fn forward_entry(&self, k: usize, c0_k: T, forward: &[T]) -> T {
        let row = &self.values[k * self.stride..k * self.stride + k + 1];
        let mut s = c0_k;
        for (&l, &v) in row[..k].iter().zip(&forward[..k]) {
            s -= l * v;
        }
        s / row[k]
    }

    /// Solves `Lᵀ z = v` for the `v.len()` rows in use (`L Lᵀ z = c0_I` with `v` from
    /// [`forward_entry`](Self::forward_entry)).
    #[inline(always)]
    fn solve_back(&self, forward: &[T], z: &mut [T]) {
        let k = forward.len();
        z[..k].copy_from_slice(forward);
        for i in (0..k).rev() {
            let mut s = z[i];
            for (p, &zp) in z.iter().enumerate().take(k).skip(i + 1) {
                s -= self.at(p, i) * zp;
            }
            z[i] = s / self.at(i, i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{DMatrix, DVector};

    fn omp(sparsity: usize) -> Omp<f64> {
        Omp::new(OmpParams { sparsity, ..Default::default() }).unwrap()
    }

    #[test]
    fn rejects_invalid_parameters_and_inputs() {
        assert!(Omp::<f64>::new(OmpParams { sparsity: 0, ..Default::default() }).is_err());
        assert!(Omp::new(OmpParams { sparsity: 1, residual_tolerance: -1.0, ..Default::default() }).is_err());
        assert!(
            Omp::new(OmpParams { sparsity: 1, residual_tolerance: f64::NAN, ..Default::default() }).is_err()
        );
        assert!(Omp::new(OmpParams { sparsity: 1, atom_penalty: -1.0, ..Default::default() }).is_err());
        assert!(
            Omp::new(OmpParams { sparsity: 1, atom_penalty: f64::INFINITY, ..Default::default() }).is_err()
        );
        let atoms = DMatrix::<f64>::identity(3, 3);
        let p = omp(2);
        assert!(matches!(p.encode(&atoms, &DVector::zeros(2)), Err(Error::DimensionMismatch { .. })));
        assert!(matches!(
            p.encode(&atoms, &DVector::from_vec(vec![1.0, f64::NAN, 0.0])),
            Err(Error::NonFinite { what: "signal", index: 1 })
        ));
        let mut bad = atoms.clone();
        bad[(2, 1)] = f64::INFINITY;
        assert!(matches!(
            p.encode(&bad, &DVector::from_vec(vec![1.0, 0.0, 0.0])),
            Err(Error::NonFinite { what: "atoms", index: 5 })
        ));
        assert!(matches!(p.encode(&DMatrix::zeros(3, 0), &DVector::zeros(3)), Err(Error::Empty { .. })));
        assert!(matches!(p.encode(&DMatrix::zeros(0, 3), &DVector::zeros(0)), Err(Error::Empty { .. })));
    }

    #[test]
    fn orthonormal_atoms_keep_the_largest_correlations() {
        let atoms = DMatrix::<f64>::identity(5, 5);
        let y = DVector::from_vec(vec![0.1, -3.0, 0.5, 2.0, -0.2]);
        let code = omp(2).encode(&atoms, &y).unwrap();
        assert_eq!(code.support, vec![1, 3]);
        assert_relative_eq!(code.values[0], -3.0, epsilon = 1e-14);
        assert_relative_eq!(code.residual_norm, (0.01f64 + 0.25 + 0.04).sqrt(), epsilon = 1e-12);
    }

    #[test]
    fn zero_and_duplicate_atoms_are_never_chosen() {
        // Column 0 is zero, column 2 duplicates column 1.
        let atoms =
            DMatrix::from_column_slice(3, 4, &[0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        let y = DVector::from_vec(vec![1.0, 1.0, 1.0]);
        let code = omp(3).encode(&atoms, &y).unwrap();
        let mut support = code.support.clone();
        support.sort();
        assert!(support == vec![1, 3] || support == vec![2, 3], "{support:?}");
        assert!(code.residual_norm < 1e-12);
    }

    #[test]
    fn stops_on_the_residual_target() {
        let atoms = DMatrix::<f64>::identity(4, 4);
        let y = DVector::from_vec(vec![4.0, 3.0, 0.2, 0.1]);
        // Target ‖r‖² ≤ 4 · 0.05 = 0.2: after two atoms ‖r‖² = 0.05.
        let p = Omp::new(OmpParams { sparsity: 4, residual_tolerance: 0.05, ..Default::default() }).unwrap();
        let code = p.encode(&atoms, &y).unwrap();
        assert_eq!(code.support, vec![0, 1]);
        // A signal already under the target gets the empty code.
        let small = p.encode(&atoms, &DVector::from_vec(vec![0.1, 0.1, 0.1, 0.1])).unwrap();
        assert!(small.is_empty());
        assert_relative_eq!(small.residual_norm, 0.2, epsilon = 1e-15);
    }

    #[test]
    fn stops_before_an_atom_worth_less_than_the_penalty() {
        let atoms = DMatrix::<f64>::identity(4, 4);
        let y = DVector::from_vec(vec![4.0, 3.0, 0.5, 0.1]);
        // Gains 16, 9, 0.25, 0.01: a penalty of 0.2 keeps three atoms, 10 keeps one.
        for (penalty, kept) in [(0.2, 3), (10.0, 1), (20.0, 0)] {
            let p = Omp::new(OmpParams { sparsity: 4, atom_penalty: penalty, ..Default::default() }).unwrap();
            let code = p.encode(&atoms, &y).unwrap();
            assert_eq!(code.support.len(), kept, "penalty {penalty}");
            let expected: f64 = y.iter().skip(kept).map(|v| v * v).sum();
            assert_relative_eq!(code.residual_norm, expected.sqrt(), epsilon = 1e-12);
        }
        // Correlated atoms: the gain is the residual decrease c²/‖P⊥d‖² (here 1e-6), not the
        // squared correlation (1e-10).
        let atoms = DMatrix::from_column_slice(2, 2, &[1.0, 0.0, 1.0, 0.01]);
        let y = DVector::from_vec(vec![1.0, 0.001]);
        for (penalty, kept) in [(5e-7, 2), (2e-6, 1)] {
            let p = Omp::new(OmpParams { sparsity: 2, atom_penalty: penalty, ..Default::default() }).unwrap();
            assert_eq!(p.encode(&atoms, &y).unwrap().support.len(), kept, "penalty {penalty}");
        }
    }

    #[test]
    fn batch_and_single_signal_agree() {
        let atoms = DMatrix::from_fn(20, 30, |i, j| ((i * 7 + j * 3) as f64 * 0.37).sin());
        let signals = DMatrix::from_fn(20, 300, |i, j| ((i + 2 * j) as f64 * 0.11).cos());
        let p = omp(5);
        let batch = p.encode_batch(&atoms, &signals).unwrap();
        for (i, code) in batch.iter().enumerate() {
            let single = p.encode(&atoms, &signals.column(i).into_owned()).unwrap();
            assert_eq!(single.support, code.support);
            for (a, b) in single.values.iter().zip(&code.values) {
                assert_relative_eq!(a, b, epsilon = 1e-8, max_relative = 1e-8);
            }
        }
    }
}
