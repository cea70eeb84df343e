//! The continuous dictionary: atoms `d_m = Φ a_m`, sampled at any grid as `D(G) = Φ(G) A`.
//!
//! Sits between the basis families and pursuit: it turns a patch's sample locations into
//! the matrix of sampled atoms that a [`Pursuit`](crate::Pursuit) codes against, and turns
//! a code back into the continuous signal `ŵ(u) = Σ_m d_m(u) z_m` at any points.

use crate::basis::{check_grid, Basis};
use crate::error::{check_finite, Error, Result};
use crate::pursuit::SparseCode;
use crate::rng::Rng;
use crate::{cst, to_f64, Real};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector, Point2};
use std::sync::OnceLock;

/// A dictionary of `M` continuous atoms over a basis family: `d_m(u) = Σ_i phi_i(u) A_im`.
///
/// Holds the `N x M` coefficient matrix `A`. The Gram matrix `W` of the basis on the unit
/// disk is computed on first use and cached; it defines the continuous inner product
/// `⟨d_m, d_k⟩ = a_mᵀ W a_k` and the grid-independent atom norm `‖d_m‖ = √(a_mᵀ W a_m)`.
///
/// # Example
/// ```
/// use cloud_dictionary::{ContinuousDictionary, CosineBasis};
/// use nalgebra::Point2;
/// let dict = ContinuousDictionary::identity(CosineBasis::new(5)?, 25)?;
/// let grid = [Point2::new(0.1, 0.2), Point2::new(-0.5, 0.4), Point2::new(0.0, -0.9)];
/// let atoms = dict.sample(&grid)?; // D(G), 3 x 25
/// assert_eq!(atoms.shape(), (3, 25));
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct ContinuousDictionary<T: Real, B> {
    basis: B,
    coefficients: DMatrix<T>,
    gram: OnceLock<DMatrix<T>>,
}

impl<T: Real, B: Basis<T>> ContinuousDictionary<T, B> {
    /// A dictionary from a basis and its `N x M` coefficient matrix `A`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `A` does not have `N` rows; [`Error::Empty`] if it
    /// has no columns; [`Error::NonFinite`] if an entry is NaN or infinite.
    pub fn new(basis: B, coefficients: DMatrix<T>) -> Result<Self> {
        check_coefficients(basis.n_functions(), &coefficients)?;
        Ok(Self { basis, coefficients, gram: OnceLock::new() })
    }

    /// The first `n_atoms` basis functions as atoms (`A` = the first columns of `I_N`),
    /// the reference code's starting point.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless `1 <= n_atoms <= N`.
    pub fn identity(basis: B, n_atoms: usize) -> Result<Self> {
        let n = basis.n_functions();
        if n_atoms == 0 || n_atoms > n {
            return Err(Error::InvalidParameter {
                name: "n_atoms",
                reason: "must be in 1..=N for an identity dictionary",
            });
        }
        Self::new(basis, DMatrix::identity(n, n_atoms))
    }

    /// `n_atoms` atoms with independent standard normal coefficients, normalised to unit
    /// continuous norm: the paper's (and K-SVD's) random start. Same seed, same dictionary.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `n_atoms == 0`.
    pub fn random(basis: B, n_atoms: usize, seed: u64) -> Result<Self> {
        if n_atoms == 0 {
            return Err(Error::InvalidParameter { name: "n_atoms", reason: "must be at least 1" });
        }
        let mut rng = Rng::new(seed);
        let a = DMatrix::from_fn(basis.n_functions(), n_atoms, |_, _| cst::<T>(rng.normal()));
        let mut dict = Self::new(basis, a)?;
        dict.normalize()?;
        Ok(dict)
    }

    /// `N` atoms orthonormal in the continuous inner product, `A = W^{-1/2}`: the basis
    /// orthonormalised on the unit disk (symmetrically, so each atom stays close to its
    /// basis function).
    ///
    /// # Errors
    /// [`Error::LinearAlgebra`] if the Gram matrix is numerically singular.
    pub fn orthonormal(basis: B) -> Result<Self> {
        let gram = basis.gram();
        let a = crate::linalg::inverse_sqrt_spd(&gram)?;
        let dict = Self::new(basis, a)?;
        let _ = dict.gram.set(gram);
        Ok(dict)
    }

    /// The basis family.
    pub fn basis(&self) -> &B {
        &self.basis
    }

    /// The coefficient matrix `A` (`N x M`; column `m` is `a_m`).
    pub fn coefficients(&self) -> &DMatrix<T> {
        &self.coefficients
    }

    /// Replaces `A`, keeping the basis (and its cached Gram matrix).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn set_coefficients(&mut self, coefficients: DMatrix<T>) -> Result<()> {
        check_coefficients(self.basis.n_functions(), &coefficients)?;
        self.coefficients = coefficients;
        Ok(())
    }

    /// Splits the dictionary into its basis and coefficients.
    pub fn into_parts(self) -> (B, DMatrix<T>) {
        (self.basis, self.coefficients)
    }

    /// Number of atoms, `M`.
    pub fn n_atoms(&self) -> usize {
        self.coefficients.ncols()
    }

    /// Number of basis functions, `N`.
    pub fn n_functions(&self) -> usize {
        self.coefficients.nrows()
    }

    /// The basis Gram matrix on the unit disk, `W` (computed once, then cached).
    pub fn gram(&self) -> &DMatrix<T> {
        self.gram.get_or_init(|| self.basis.gram())
    }

    /// Continuous atom norms `‖d_m‖ = √(a_mᵀ W a_m)`, one per atom.
    pub fn atom_norms(&self) -> DVector<T> {
        let wa = self.gram() * &self.coefficients;
        DVector::from_iterator(
            self.n_atoms(),
            wa.column_iter()
                .zip(self.coefficients.column_iter())
                .map(|(w, a)| w.dot(&a).max(T::zero()).sqrt()),
        )
    }

    /// Scales every atom to unit continuous norm.
    ///
    /// # Errors
    /// [`Error::DegenerateAtom`] if an atom's norm is below `1e-12` times the largest norm
    /// (or zero); the dictionary is then left unchanged.
    pub fn normalize(&mut self) -> Result<()> {
        let norms = self.atom_norms();
        let largest = norms.max();
        let floor = largest * cst::<T>(1e-12);
        if let Some(atom) = norms.iter().position(|&n| n <= floor || n <= T::zero()) {
            return Err(Error::DegenerateAtom { atom, norm: to_f64(norms[atom]) });
        }
        for (mut column, norm) in self.coefficients.column_iter_mut().zip(norms.iter()) {
            column /= *norm;
        }
        Ok(())
    }

    /// `D(G) = Φ(G) A`: one row per grid point, one column per atom.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    pub fn sample(&self, grid: &[Point2<T>]) -> Result<DMatrix<T>> {
        let phi = self.basis.sample(grid)?;
        Ok(phi * &self.coefficients)
    }

    /// `ŵ(u) = Σ_m d_m(u) z_m` at every point of `grid` (any points, not only the samples
    /// the code was computed on).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if the code names an atom `>= M` or its support and
    /// values differ in length; [`Error::NonFinite`] for a non-finite grid point.
    pub fn synthesize(&self, grid: &[Point2<T>], code: &SparseCode<T>) -> Result<DVector<T>> {
        let mut out = DVector::zeros(grid.len());
        let mut scratch = vec![T::zero(); 2 * self.n_functions()];
        self.synthesize_into(grid, code, &mut scratch, out.as_mut_slice())?;
        Ok(out)
    }

    /// [`synthesize`](Self::synthesize) into `out`, using `scratch` (at least `2N` long)
    /// instead of allocating.
    ///
    /// # Errors
    /// As [`synthesize`](Self::synthesize), and [`Error::DimensionMismatch`] if
    /// `out.len() != grid.len()` or `scratch` is shorter than `2N`.
    pub fn synthesize_into(
        &self,
        grid: &[Point2<T>],
        code: &SparseCode<T>,
        scratch: &mut [T],
        out: &mut [T],
    ) -> Result<()> {
        let n = self.n_functions();
        if out.len() != grid.len() {
            return Err(Error::DimensionMismatch {
                what: "synthesis output",
                expected: grid.len(),
                found: out.len(),
            });
        }
        if scratch.len() < 2 * n {
            return Err(Error::DimensionMismatch {
                what: "synthesis scratch",
                expected: 2 * n,
                found: scratch.len(),
            });
        }
        code.check_against(self.n_atoms())?;
        check_grid(grid)?;
        // Coefficients of the synthesized function in the basis: c = A z (only the support).
        let (coeffs, phi) = scratch[..2 * n].split_at_mut(n);
        coeffs.fill(T::zero());
        for (&m, &z) in code.support.iter().zip(&code.values) {
            crate::linalg::axpy(z, self.coefficients.column(m).as_slice(), coeffs);
        }
        for (u, value) in grid.iter().zip(out.iter_mut()) {
            self.basis.eval_strided(*u, phi, 1);
            *value = crate::linalg::dot(phi, coeffs);
        }
        Ok(())
    }
}

/// `A` must be `N x M` with `M ≥ 1` and finite entries.
fn check_coefficients<T: Real>(n_functions: usize, coefficients: &DMatrix<T>) -> Result<()> {
    if coefficients.nrows() != n_functions {
        return Err(Error::DimensionMismatch {
            what: "coefficient rows vs basis functions",
            expected: n_functions,
            found: coefficients.nrows(),
        });
    }
    if coefficients.ncols() == 0 {
        return Err(Error::Empty { what: "dictionary" });
    }
    check_finite("coefficients", coefficients.iter())
}

/// Reusable buffers for sampling `Φ(G)` and `D(G)` patch after patch without allocating.
///
/// Buffers grow to the largest patch seen and are then reused.
///
/// # Example
/// ```
/// use cloud_dictionary::{ContinuousDictionary, GridSampler, LegendreBasis};
/// use nalgebra::Point2;
/// let dict = ContinuousDictionary::identity(LegendreBasis::new(3)?, 9)?;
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
    phi: Vec<T>,
    atoms: Vec<T>,
    rows: usize,
    n_functions: usize,
    n_atoms: usize,
}

impl<T: Real> GridSampler<T> {
    /// Empty buffers.
    pub fn new() -> Self {
        Self { phi: Vec::new(), atoms: Vec::new(), rows: 0, n_functions: 0, n_atoms: 0 }
    }

    /// Samples `Φ(G)` and `D(G) = Φ(G) A` into the buffers and returns a view of `D(G)`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    pub fn sample<B: Basis<T>>(
        &mut self,
        dict: &ContinuousDictionary<T, B>,
        grid: &[Point2<T>],
    ) -> Result<DMatrixView<'_, T>> {
        let (l, n, m) = (grid.len(), dict.n_functions(), dict.n_atoms());
        self.phi.resize(l * n, T::zero());
        self.atoms.resize(l * m, T::zero());
        dict.basis.sample_into(grid, &mut self.phi)?;
        (self.rows, self.n_functions, self.n_atoms) = (l, n, m);
        let phi = DMatrixView::from_slice(&self.phi, l, n);
        let mut atoms = DMatrixViewMut::from_slice(&mut self.atoms, l, m);
        atoms.gemm(T::one(), &phi, &dict.coefficients, T::zero());
        Ok(DMatrixView::from_slice(&self.atoms, l, m))
    }

    /// `Φ(G)` of the last [`sample`](Self::sample) call.
    pub fn basis_values(&self) -> DMatrixView<'_, T> {
        DMatrixView::from_slice(&self.phi[..self.rows * self.n_functions], self.rows, self.n_functions)
    }

    /// `D(G)` of the last [`sample`](Self::sample) call.
    pub fn atoms(&self) -> DMatrixView<'_, T> {
        DMatrixView::from_slice(&self.atoms[..self.rows * self.n_atoms], self.rows, self.n_atoms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CosineBasis, ZernikeBasis};
    use approx::assert_relative_eq;

    #[test]
    fn constructors_validate_their_input() {
        let b = CosineBasis::new(3).unwrap();
        assert!(matches!(
            ContinuousDictionary::new(b.clone(), DMatrix::<f64>::zeros(8, 4)),
            Err(Error::DimensionMismatch { expected: 9, found: 8, .. })
        ));
        assert!(matches!(
            ContinuousDictionary::new(b.clone(), DMatrix::<f64>::zeros(9, 0)),
            Err(Error::Empty { .. })
        ));
        let mut a = DMatrix::<f64>::zeros(9, 2);
        a[(3, 1)] = f64::INFINITY;
        assert!(matches!(
            ContinuousDictionary::new(b.clone(), a),
            Err(Error::NonFinite { what: "coefficients", index: 12 })
        ));
        assert!(ContinuousDictionary::<f64, _>::identity(b.clone(), 10).is_err());
        assert!(ContinuousDictionary::<f64, _>::identity(b.clone(), 0).is_err());
        assert!(ContinuousDictionary::<f64, _>::random(b, 0, 1).is_err());
    }

    #[test]
    fn random_dictionaries_are_seeded_and_unit_norm() {
        let b = ZernikeBasis::new(15).unwrap();
        let d1 = ContinuousDictionary::<f64, _>::random(b.clone(), 20, 42).unwrap();
        let d2 = ContinuousDictionary::<f64, _>::random(b.clone(), 20, 42).unwrap();
        let d3 = ContinuousDictionary::<f64, _>::random(b, 20, 43).unwrap();
        assert_eq!(d1.coefficients(), d2.coefficients());
        assert_ne!(d1.coefficients(), d3.coefficients());
        for norm in d1.atom_norms().iter() {
            assert_relative_eq!(*norm, 1.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn orthonormal_atoms_have_identity_continuous_gram() {
        let dict = ContinuousDictionary::<f64, _>::orthonormal(CosineBasis::new(4).unwrap()).unwrap();
        let a = dict.coefficients();
        let inner = a.transpose() * dict.gram() * a;
        assert_relative_eq!(inner, DMatrix::identity(16, 16), epsilon = 1e-10);
    }

    #[test]
    fn normalize_rejects_a_zero_atom() {
        let b = CosineBasis::new(2).unwrap();
        let mut a = DMatrix::<f64>::identity(4, 3);
        a[(2, 2)] = 0.0;
        let mut d = ContinuousDictionary::new(b, a.clone()).unwrap();
        assert!(matches!(d.normalize(), Err(Error::DegenerateAtom { atom: 2, .. })));
        assert_eq!(d.coefficients(), &a);
    }

    #[test]
    fn sampler_agrees_with_sample_and_synthesis_with_the_dense_product() {
        let dict = ContinuousDictionary::<f64, _>::random(CosineBasis::new(4).unwrap(), 10, 7).unwrap();
        let grid: Vec<_> =
            (0..13).map(|i| Point2::new(0.07 * i as f64 - 0.4, 0.3 - 0.05 * i as f64)).collect();
        let dense = dict.sample(&grid).unwrap();
        let mut sampler = GridSampler::new();
        let view = sampler.sample(&dict, &grid).unwrap();
        assert_relative_eq!(view.clone_owned(), dense, epsilon = 1e-13);
        let code = SparseCode { support: vec![1, 6], values: vec![0.5, -2.0], residual_norm: 0.0 };
        let w = dict.synthesize(&grid, &code).unwrap();
        let expected = dense.column(1) * 0.5 - dense.column(6) * 2.0;
        assert_relative_eq!(w, expected, epsilon = 1e-12);
        let bad = SparseCode { support: vec![10], values: vec![1.0], residual_norm: 0.0 };
        assert!(dict.synthesize(&grid, &bad).is_err());
    }
}
