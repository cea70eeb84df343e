//! Continuous dictionaries: `M` atoms that are functions on the patch domain, sampled at
//! any grid as `D(G)`.
//!
//! Sits between the basis families and pursuit: it turns a patch's sample locations into
//! the matrix of sampled atoms that a [`Pursuit`](crate::Pursuit) codes against, and turns
//! a code back into the continuous signal `ŵ(u) = Σ_m d_m(u) z_m` at any points. The
//! [`ContinuousDictionary`] trait is what the pipeline needs; [`BasisDictionary`]
//! (`d_m = Φ a_m` over a [`Basis`](crate::Basis)) is the implementation the learner fits
//! and files store.

mod linear;
mod sampler;

pub use linear::BasisDictionary;
pub use sampler::GridSampler;

use crate::basis::{check_grid, DiskQuadrature, SampledNormalEquations};
use crate::code::SparseCode;
use crate::error::{Error, Result};
use crate::scalar::Real;
use nalgebra::{DMatrix, DMatrixView, DVector, Point2};

/// `M` continuous atoms `d_1..d_M` on the unit disk, sampled at any grid.
///
/// Implementors provide [`n_atoms`](Self::n_atoms) and the low-level hook
/// [`sample_unchecked`](Self::sample_unchecked); checked sampling, synthesis at any points
/// and continuous atom norms (by [`DiskQuadrature`]) come for free. Implementations may
/// override the provided methods when they know a faster exact form, as
/// [`BasisDictionary`] does for synthesis and norms.
///
/// # Example
/// Two atoms, `1` and `u`:
/// ```
/// use cloud_dictionary::ContinuousDictionary;
/// use nalgebra::Point2;
///
/// struct Affine;
/// impl ContinuousDictionary<f64> for Affine {
///     fn n_atoms(&self) -> usize { 2 }
///     fn sample_unchecked(&self, grid: &[Point2<f64>], out: &mut [f64], _scratch: &mut Vec<f64>) {
///         let l = grid.len();
///         for (i, u) in grid.iter().enumerate() {
///             out[i] = 1.0;
///             out[l + i] = u.x;
///         }
///     }
///     fn quadrature_degree(&self) -> usize { 2 }
/// }
///
/// let atoms = Affine.sample(&[Point2::new(0.5, 0.0), Point2::new(-1.0, 1.0)])?;
/// assert_eq!(atoms[(1, 1)], -1.0);
/// // Continuous norms on the unit disk: √π and √π / 2.
/// let norms = Affine.atom_norms();
/// assert!((norms[0] - std::f64::consts::PI.sqrt()).abs() < 1e-12);
/// assert!((norms[1] - std::f64::consts::PI.sqrt() / 2.0).abs() < 1e-12);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub trait ContinuousDictionary<T: Real>: Send + Sync {
    /// Number of atoms, `M`.
    fn n_atoms(&self) -> usize;

    /// Writes `D(G)` column-major (`l = grid.len()` rows, `M` columns) into `out`; `scratch`
    /// is a buffer the dictionary may grow and reuse between calls (for example for
    /// `Φ(G)`). This is the hook behind every provided method.
    ///
    /// # Panics
    /// May panic if `out.len() != grid.len() * n_atoms()`; the checked methods never call
    /// it so, and never with a non-finite grid point.
    fn sample_unchecked(&self, grid: &[Point2<T>], out: &mut [T], scratch: &mut Vec<T>);

    /// Total polynomial degree of a product `d_m d_k` (or of a polynomial approximating
    /// it to machine precision on the disk); [`atom_norms`](Self::atom_norms) picks its
    /// quadrature from it. Default 64.
    fn quadrature_degree(&self) -> usize {
        64
    }

    /// `D(G)` into `out` (column-major, `l x M`), allocating nothing once `scratch` has grown.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out.len() != grid.len() * n_atoms()`;
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T], scratch: &mut Vec<T>) -> Result<()> {
        let expected = grid.len() * self.n_atoms();
        if out.len() != expected {
            return Err(Error::DimensionMismatch {
                what: "sampled atoms buffer",
                expected,
                found: out.len(),
            });
        }
        check_grid(grid)?;
        self.sample_unchecked(grid, out, scratch);
        Ok(())
    }

    /// `D(G)`: one row per grid point, one column per atom.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn sample(&self, grid: &[Point2<T>]) -> Result<DMatrix<T>> {
        let mut atoms = DMatrix::zeros(grid.len(), self.n_atoms());
        self.sample_into(grid, atoms.as_mut_slice(), &mut Vec::new())?;
        Ok(atoms)
    }

    /// `ŵ(u) = Σ_m d_m(u) z_m` at every point of `grid` into `out` (any points, not only
    /// the samples the code was computed on). The provided version samples `D(G)` into
    /// `scratch` (reused once it has grown) and gives the hook a scratch of its own, which
    /// a hook that needs one allocates per call; implementations override it with a direct
    /// form, as [`BasisDictionary`] does.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out.len() != grid.len()`, or the code names an atom
    /// `>= M` or its support and values differ in length; [`Error::NonFinite`] for a
    /// non-finite grid point or code value.
    fn synthesize_into(
        &self,
        grid: &[Point2<T>],
        code: &SparseCode<T>,
        scratch: &mut Vec<T>,
        out: &mut [T],
    ) -> Result<()> {
        check_synthesis(self.n_atoms(), grid, code, out)?;
        let len = grid.len() * self.n_atoms();
        scratch.resize(len, T::zero());
        self.sample_unchecked(grid, &mut scratch[..len], &mut Vec::new());
        let atoms = DMatrixView::from_slice(&scratch[..len], grid.len(), self.n_atoms());
        out.fill(T::zero());
        for (&m, &z) in code.support.iter().zip(&code.values) {
            crate::linalg::axpy(z, atoms.column(m).as_slice(), out);
        }
        Ok(())
    }

    /// The coding problem of `signal`, sampled at `grid`, in a basis, for dictionaries
    /// `D = Φ A` that can build it without sampling `D(G)` and find that cheaper:
    /// `Φ(G)ᵀΦ(G)` and `Φ(G)ᵀy` into `out`, returning `A`.
    /// [`Pursuit::encode_at`](crate::Pursuit::encode_at) codes from these
    /// (`DᵀD = Aᵀ(Φ(G)ᵀΦ(G))A`, `Dᵀy = Aᵀ(Φ(G)ᵀy)`) instead of `D(G)`. The default, and
    /// a dictionary for which sampling is cheaper, returns `Ok(None)`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `signal` does not have one value per grid point;
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn normal_equations_in_basis(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<Option<&DMatrix<T>>> {
        let _ = (grid, signal, out);
        Ok(None)
    }

    /// [`synthesize_into`](Self::synthesize_into) into a new vector.
    ///
    /// # Errors
    /// As [`synthesize_into`](Self::synthesize_into).
    fn synthesize(&self, grid: &[Point2<T>], code: &SparseCode<T>) -> Result<DVector<T>> {
        let mut out = DVector::zeros(grid.len());
        self.synthesize_into(grid, code, &mut Vec::new(), out.as_mut_slice())?;
        Ok(out)
    }

    /// Continuous atom norms `‖d_m‖ = (∫_disk d_m²)^½`, one per atom, by a
    /// [`DiskQuadrature`] exact to [`quadrature_degree`](Self::quadrature_degree).
    fn atom_norms(&self) -> DVector<T> {
        let rule = DiskQuadrature::<T>::rule(self.quadrature_degree());
        let (points, weights) = (rule.points(), rule.weights());
        let mut atoms = vec![T::zero(); points.len() * self.n_atoms()];
        self.sample_unchecked(points, &mut atoms, &mut Vec::new());
        DVector::from_iterator(
            self.n_atoms(),
            atoms.chunks_exact(points.len().max(1)).map(|column| {
                column.iter().zip(weights).fold(T::zero(), |acc, (&d, &w)| acc + w * d * d).sqrt()
            }),
        )
    }
}

/// The checks of [`ContinuousDictionary::synthesize_into`], for implementations that
/// override it.
///
/// # Errors
/// As [`ContinuousDictionary::synthesize_into`].
pub fn check_synthesis<T: Real>(
    n_atoms: usize,
    grid: &[Point2<T>],
    code: &SparseCode<T>,
    out: &[T],
) -> Result<()> {
    if out.len() != grid.len() {
        return Err(Error::DimensionMismatch {
            what: "synthesis output",
            expected: grid.len(),
            found: out.len(),
        });
    }
    code.check_against(n_atoms)?;
    check_grid(grid)
}

/// A boxed dictionary is a dictionary, so the dictionary can be chosen at run time.
impl<T: Real, D: ContinuousDictionary<T> + ?Sized> ContinuousDictionary<T> for Box<D> {
    fn n_atoms(&self) -> usize {
        (**self).n_atoms()
    }
    fn sample_unchecked(&self, grid: &[Point2<T>], out: &mut [T], scratch: &mut Vec<T>) {
        (**self).sample_unchecked(grid, out, scratch)
    }
    fn quadrature_degree(&self) -> usize {
        (**self).quadrature_degree()
    }
    fn synthesize_into(
        &self,
        grid: &[Point2<T>],
        code: &SparseCode<T>,
        scratch: &mut Vec<T>,
        out: &mut [T],
    ) -> Result<()> {
        (**self).synthesize_into(grid, code, scratch, out)
    }
    fn normal_equations_in_basis(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<Option<&DMatrix<T>>> {
        (**self).normal_equations_in_basis(grid, signal, out)
    }
    fn atom_norms(&self) -> DVector<T> {
        (**self).atom_norms()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::basis::CosineBasis;
    use crate::dictionary::BasisDictionary;
    use nalgebra::Point2;

    /// A dictionary that implements only the hook, by way of a linear one.
    struct HookOnly(BasisDictionary<f64, CosineBasis>);

    impl ContinuousDictionary<f64> for HookOnly {
        fn n_atoms(&self) -> usize {
            self.0.n_atoms()
        }
        fn sample_unchecked(&self, grid: &[Point2<f64>], out: &mut [f64], scratch: &mut Vec<f64>) {
            self.0.sample_unchecked(grid, out, scratch)
        }
        fn quadrature_degree(&self) -> usize {
            self.0.quadrature_degree()
        }
    }

    #[test]
    fn provided_methods_agree_with_the_linear_overrides() {
        let linear = BasisDictionary::<f64, _>::random(CosineBasis::new(4).unwrap(), 6, 3).unwrap();
        let hook = HookOnly(linear.clone());
        for (a, b) in hook.atom_norms().iter().zip(linear.atom_norms().iter()) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
        let grid: Vec<_> = (0..9).map(|i| Point2::new(0.1 * i as f64 - 0.4, 0.05 * i as f64)).collect();
        let code = SparseCode { support: vec![4, 1], values: vec![0.7, -1.2], residual_norm: 0.0 };
        let (a, b) = (hook.synthesize(&grid, &code).unwrap(), linear.synthesize(&grid, &code).unwrap());
        assert!((a - b).amax() < 1e-12);
        let bad = SparseCode { support: vec![6], values: vec![1.0], residual_norm: 0.0 };
        assert!(matches!(hook.synthesize(&grid, &bad), Err(Error::DimensionMismatch { .. })));
        assert!(matches!(hook.sample(&[Point2::new(f64::NAN, 0.0)]), Err(Error::NonFinite { .. })));
        let mut short = vec![0.0; 5];
        assert!(matches!(
            hook.sample_into(&grid, &mut short, &mut Vec::new()),
            Err(Error::DimensionMismatch { .. })
        ));
    }
}
