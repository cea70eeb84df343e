//! The linear continuous dictionary over a basis: atoms `d_m = Φ a_m`, sampled at any grid
//! as `D(G) = Φ(G) A`.

use super::{check_synthesis, ContinuousDictionary};
use crate::basis::{Basis, SampledNormalEquations};
use crate::code::SparseCode;
use crate::error::{check_at_most, check_count, check_finite, Error, Result};
use crate::scalar::{cst, to_f64, Real};
use crate::support::rng::Rng;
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
/// use cloud_dictionary::{BasisDictionary, ContinuousDictionary, CosineBasis};
/// use nalgebra::Point2;
/// let dict = BasisDictionary::identity(CosineBasis::new(5)?, 25)?;
/// let grid = [Point2::new(0.1, 0.2), Point2::new(-0.5, 0.4), Point2::new(0.0, -0.9)];
/// let atoms = dict.sample(&grid)?; // D(G), 3 x 25
/// assert_eq!(atoms.shape(), (3, 25));
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct BasisDictionary<T: Real, B> {
    basis: B,
    coefficients: DMatrix<T>,
    gram: OnceLock<DMatrix<T>>,
}

impl<T: Real, B> BasisDictionary<T, B> {
    /// The most atoms a dictionary may have (its Gram matrix `DᵀD` then has 2²⁴ entries).
    pub const MAX_ATOMS: usize = 4096;
}

impl<T: Real, B: Basis<T>> BasisDictionary<T, B> {
    /// A dictionary from a basis and its `N x M` coefficient matrix `A`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `A` does not have `N` rows; [`Error::Empty`] if it
    /// has no columns; [`Error::TooLarge`] for more than [`Self::MAX_ATOMS`] columns;
    /// [`Error::NonFinite`] if an entry is NaN or infinite.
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
            return Err(Error::invalid("n_atoms", n_atoms, "must be in 1..=N for an identity dictionary"));
        }
        Self::new(basis, DMatrix::identity(n, n_atoms))
    }

    /// `n_atoms` atoms with independent standard normal coefficients, normalised to unit
    /// continuous norm: the paper's (and K-SVD's) random start. Same seed, same dictionary.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `n_atoms == 0`; [`Error::TooLarge`] above
    /// [`Self::MAX_ATOMS`].
    pub fn random(basis: B, n_atoms: usize, seed: u64) -> Result<Self> {
        check_count("n_atoms", n_atoms, Self::MAX_ATOMS)?;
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

    /// Number of basis functions, `N`.
    pub fn n_functions(&self) -> usize {
        self.coefficients.nrows()
    }

    /// The basis Gram matrix on the unit disk, `W` (computed once, then cached).
    pub fn gram(&self) -> &DMatrix<T> {
        self.gram.get_or_init(|| self.basis.gram())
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
}

/// `D(G) = Φ(G) A`, synthesis through the basis coefficients `A z`, and the exact
/// continuous norms `√(a_mᵀ W a_m)`.
impl<T: Real, B: Basis<T>> ContinuousDictionary<T> for BasisDictionary<T, B> {
    fn n_atoms(&self) -> usize {
        self.coefficients.ncols()
    }

    /// `Φ(G)` into `scratch`, then one matrix product.
    fn sample_unchecked(&self, grid: &[Point2<T>], out: &mut [T], scratch: &mut Vec<T>) {
        let (l, n, m) = (grid.len(), self.n_functions(), self.n_atoms());
        scratch.resize(l * n, T::zero());
        // The grid is finite (the trait's contract), so sampling cannot fail.
        let sampled = self.basis.sample_into(grid, &mut scratch[..l * n]);
        debug_assert!(sampled.is_ok());
        let phi = DMatrixView::from_slice(&scratch[..l * n], l, n);
        DMatrixViewMut::from_slice(out, l, m).gemm(T::one(), &phi, &self.coefficients, T::zero());
    }

    fn quadrature_degree(&self) -> usize {
        self.basis.quadrature_degree()
    }

    /// When the family computes them without `Φ(G)`
    /// ([`Basis::sampled_normal_equations_into`]) and the grid has at least `N` points
    /// (below that, sampling `D(G)` costs less).
    fn normal_equations_in_basis(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<Option<&DMatrix<T>>> {
        let n = self.n_functions();
        if grid.len() < n {
            return Ok(None);
        }
        let done = self.basis.sampled_normal_equations_into(grid, signal, out)?;
        Ok(done.then_some(&self.coefficients))
    }

    /// `c = A z` (only the support), then `ŵ(u) = Φ(u) c` point by point.
    fn synthesize_into(
        &self,
        grid: &[Point2<T>],
        code: &SparseCode<T>,
        scratch: &mut Vec<T>,
        out: &mut [T],
    ) -> Result<()> {
        check_synthesis(self.n_atoms(), grid, code, out)?;
        let n = self.n_functions();
        scratch.resize(2 * n, T::zero());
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

    /// Exact: `√(a_mᵀ W a_m)` with the cached Gram matrix `W`.
    fn atom_norms(&self) -> DVector<T> {
        let wa = self.gram() * &self.coefficients;
        DVector::from_iterator(
            self.n_atoms(),
            wa.column_iter()
                .zip(self.coefficients.column_iter())
                .map(|(w, a)| w.dot(&a).max(T::zero()).sqrt()),
        )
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
    check_at_most("n_atoms", coefficients.ncols(), BasisDictionary::<T, ()>::MAX_ATOMS)?;
    check_finite("coefficients", coefficients.iter())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dictionary::GridSampler;
    use crate::{CosineBasis, ZernikeBasis};
    use approx::assert_relative_eq;

    #[test]
    fn constructors_validate_their_input() {
        let b = CosineBasis::new(3).unwrap();
        assert!(matches!(
            BasisDictionary::new(b.clone(), DMatrix::<f64>::zeros(8, 4)),
            Err(Error::DimensionMismatch { expected: 9, found: 8, .. })
        ));
        assert!(matches!(
            BasisDictionary::new(b.clone(), DMatrix::<f64>::zeros(9, 0)),
            Err(Error::Empty { .. })
        ));
        let mut a = DMatrix::<f64>::zeros(9, 2);
        a[(3, 1)] = f64::INFINITY;
        assert!(matches!(
            BasisDictionary::new(b.clone(), a),
            Err(Error::NonFinite { what: "coefficients", index: 12 })
        ));
        assert!(BasisDictionary::<f64, _>::identity(b.clone(), 10).is_err());
        assert!(BasisDictionary::<f64, _>::identity(b.clone(), 0).is_err());
        assert!(BasisDictionary::<f64, _>::random(b, 0, 1).is_err());
    }

    #[test]
    fn random_dictionaries_are_seeded_and_unit_norm() {
        let b = ZernikeBasis::new(15).unwrap();
        let d1 = BasisDictionary::<f64, _>::random(b.clone(), 20, 42).unwrap();
        let d2 = BasisDictionary::<f64, _>::random(b.clone(), 20, 42).unwrap();
        let d3 = BasisDictionary::<f64, _>::random(b, 20, 43).unwrap();
        assert_eq!(d1.coefficients(), d2.coefficients());
        assert_ne!(d1.coefficients(), d3.coefficients());
        for norm in d1.atom_norms().iter() {
            assert_relative_eq!(*norm, 1.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn orthonormal_atoms_have_identity_continuous_gram() {
        let dict = BasisDictionary::<f64, _>::orthonormal(CosineBasis::new(4).unwrap()).unwrap();
        let a = dict.coefficients();
        let inner = a.transpose() * dict.gram() * a;
        assert_relative_eq!(inner, DMatrix::identity(16, 16), epsilon = 1e-10);
    }

    #[test]
    fn normalize_rejects_a_zero_atom() {
        let b = CosineBasis::new(2).unwrap();
        let mut a = DMatrix::<f64>::identity(4, 3);
        a[(2, 2)] = 0.0;
        let mut d = BasisDictionary::new(b, a.clone()).unwrap();
        assert!(matches!(d.normalize(), Err(Error::DegenerateAtom { atom: 2, .. })));
        assert_eq!(d.coefficients(), &a);
    }

    #[test]
    fn sampler_agrees_with_sample_and_synthesis_with_the_dense_product() {
        let dict = BasisDictionary::<f64, _>::random(CosineBasis::new(4).unwrap(), 10, 7).unwrap();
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
