//! Basis families: the functions `phi_1..phi_N` that continuous atoms are built from.
//!
//! First step of the data flow after patch extraction: a patch's 2-D sample locations
//! `G` (already divided by the patch radius, so inside the unit disk) are turned into the
//! `l x N` matrix `Phi(G)` of basis values, from which the dictionary forms
//! `D(G) = Phi(G) A`. Every family evaluates exactly at arbitrary points anywhere in the
//! disk's bounding square `[-1, 1]^2` (and, as the same closed formula, beyond it).

mod quadrature;
mod tensor;
mod cosine;
mod legendre;
mod zernike;

pub use cosine::CosineBasis;
pub use legendre::LegendreBasis;
pub use quadrature::DiskQuadrature;
pub use zernike::ZernikeBasis;

use crate::error::{check_finite, Error, Result};
use crate::scalar::Real;
use nalgebra::{DMatrix, Point2};

/// A finite family of functions `phi_1..phi_N` on the patch domain (the unit disk).
///
/// Implementors provide [`n_functions`](Basis::n_functions) and the strided point
/// evaluation [`eval_strided`](Basis::eval_strided); batch sampling, the Gram matrix and
/// checked evaluation come for free.
///
/// # Example
/// A two-function family `{1, u}`:
/// ```
/// use cloud_dictionary::Basis;
/// use nalgebra::Point2;
///
/// struct Affine;
/// impl Basis<f64> for Affine {
///     fn n_functions(&self) -> usize { 2 }
///     fn eval_strided(&self, u: Point2<f64>, out: &mut [f64], stride: usize) {
///         out[0] = 1.0;
///         out[stride] = u.x;
///     }
///     fn quadrature_degree(&self) -> usize { 2 }
/// }
///
/// let phi = Affine.sample(&[Point2::new(0.5, 0.0), Point2::new(-1.0, 1.0)])?;
/// assert_eq!(phi[(1, 1)], -1.0);
/// // The Gram matrix on the unit disk: diag(pi, pi / 4).
/// let w = Affine.gram();
/// assert!((w[(0, 0)] - std::f64::consts::PI).abs() < 1e-12);
/// assert!((w[(1, 1)] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub trait Basis<T: Real>: Send + Sync {
    /// Number of functions, `N`.
    fn n_functions(&self) -> usize;

    /// Writes `phi_j(u)` into `out[j * stride]` for every `j` in `0..N`.
    ///
    /// This is the low-level hook behind every evaluation; it allocates nothing.
    ///
    /// # Panics
    /// May panic if `out.len() < (N - 1) * stride + 1`; the checked methods
    /// ([`eval_into`](Basis::eval_into), [`sample_into`](Basis::sample_into)) never call
    /// it with a shorter slice.
    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize);

    /// Total polynomial degree of a product `phi_i phi_j` (or, for non-polynomial
    /// families, the degree of a polynomial that approximates it to machine precision on
    /// the disk). [`gram`](Basis::gram) picks its quadrature from it. Default 64.
    fn quadrature_degree(&self) -> usize {
        64
    }

    /// Writes `phi_j(u)` for every `j` into `out`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out.len() != n_functions()`.
    fn eval_into(&self, u: Point2<T>, out: &mut [T]) -> Result<()> {
        let n = self.n_functions();
        if out.len() != n {
            return Err(Error::DimensionMismatch { what: "basis values", expected: n, found: out.len() });
        }
        if n > 0 {
            self.eval_strided(u, out, 1);
        }
        Ok(())
    }

    /// Writes `Phi(G)` column-major (`l` rows, `N` columns) into `out`, allocating nothing.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out.len() != grid.len() * n_functions()`;
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T]) -> Result<()> {
        let (l, n) = (grid.len(), self.n_functions());
        check_sample_args(grid, out, n)?;
        if n == 0 {
            return Ok(());
        }
        for (i, u) in grid.iter().enumerate() {
            self.eval_strided(*u, &mut out[i..], l);
        }
        Ok(())
    }

    /// `Phi(G)`: one row per sample in `grid`, one column per function.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn sample(&self, grid: &[Point2<T>]) -> Result<DMatrix<T>> {
        let mut phi = DMatrix::zeros(grid.len(), self.n_functions());
        self.sample_into(grid, phi.as_mut_slice())?;
        Ok(phi)
    }

    /// The Gram matrix on the unit disk, `W_ij = ∫_disk phi_i phi_j`.
    ///
    /// Computed by a polar product quadrature ([`DiskQuadrature`]) exact for polynomials
    /// of degree [`quadrature_degree`](Basis::quadrature_degree).
    fn gram(&self) -> DMatrix<T> {
        DiskQuadrature::rule(self.quadrature_degree()).gram(self)
    }

    /// The sampled normal equations of a grid without forming `Phi(G)`: `Phi(G)ᵀPhi(G)`
    /// and `Phi(G)ᵀy` into `out`, for families that have a faster way than sampling
    /// `Phi(G)` (cosines: from the grid's moments, `l·(2K − 1)²` products instead of
    /// `l·N²`). Returns `Ok(false)`, writing nothing, for a family without one (the
    /// default).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `signal` does not have one value per grid point;
    /// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
    fn sampled_normal_equations_into(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<bool> {
        let _ = (grid, signal, out);
        Ok(false)
    }
}

/// A grid's normal equations in a basis, `Phi(G)ᵀPhi(G)` and `Phi(G)ᵀy`, as
/// [`Basis::sampled_normal_equations_into`] writes them, with a buffer the family may
/// reuse. Keep one across calls: its buffers grow to the largest basis seen.
#[derive(Debug, Clone)]
pub struct SampledNormalEquations<T> {
    gram: Vec<T>,
    correlations: Vec<T>,
    scratch: Vec<T>,
}

impl<T: Real> SampledNormalEquations<T> {
    /// Empty buffers.
    pub fn new() -> Self {
        Self { gram: Vec::new(), correlations: Vec::new(), scratch: Vec::new() }
    }

    /// `Phi(G)ᵀPhi(G)`, `N x N`, column-major, as last written.
    pub fn gram(&self) -> &[T] {
        &self.gram
    }

    /// `Phi(G)ᵀy` (`N` values), as last written.
    pub fn correlations(&self) -> &[T] {
        &self.correlations
    }

    /// For implementations: `Phi(G)ᵀPhi(G)` (`n²` values) and `Phi(G)ᵀy` (`n`) to fill
    /// for a family of `n` functions, and a buffer of the family's own.
    pub fn parts_mut(&mut self, n: usize) -> (&mut [T], &mut [T], &mut Vec<T>) {
        self.gram.resize(n * n, T::zero());
        self.correlations.resize(n, T::zero());
        (&mut self.gram, &mut self.correlations, &mut self.scratch)
    }

    /// `Phi(G)ᵀPhi(G)` and `Phi(G)ᵀy`.
    pub(crate) fn into_parts(self) -> (Vec<T>, Vec<T>) {
        (self.gram, self.correlations)
    }
}

// Derived `Default` would require `T: Default`.
impl<T: Real> Default for SampledNormalEquations<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// The checks of [`Basis::sampled_normal_equations_into`], for implementations.
///
/// # Errors
/// As [`Basis::sampled_normal_equations_into`].
pub fn check_normal_equations_args<T: Real>(grid: &[Point2<T>], signal: &[T]) -> Result<()> {
    if signal.len() != grid.len() {
        return Err(Error::DimensionMismatch {
            what: "signal length vs grid points",
            expected: grid.len(),
            found: signal.len(),
        });
    }
    check_grid(grid)
}

/// The parameters that identify one of the crate's families (what a saved dictionary
/// records about its basis).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "family", rename_all = "lowercase"))]
pub enum BasisDescriptor {
    /// [`CosineBasis`] of this order `K`.
    Cosine {
        /// `K`.
        order: usize,
    },
    /// [`LegendreBasis`] of this order `K`.
    Legendre {
        /// `K`.
        order: usize,
    },
    /// [`ZernikeBasis`] with this many functions.
    Zernike {
        /// `N`.
        n_functions: usize,
    },
}

impl BasisDescriptor {
    /// The family's name: `"cosine"`, `"legendre"` or `"zernike"`.
    pub fn family(&self) -> &'static str {
        match self {
            BasisDescriptor::Cosine { .. } => "cosine",
            BasisDescriptor::Legendre { .. } => "legendre",
            BasisDescriptor::Zernike { .. } => "zernike",
        }
    }

    /// The number of functions `N` the descriptor names (`K²` for the tensor families),
    /// computed without building the basis (`None` if it overflows); whether the family
    /// accepts that size is its constructor's check.
    pub fn n_functions(&self) -> Option<usize> {
        match *self {
            BasisDescriptor::Cosine { order } | BasisDescriptor::Legendre { order } => {
                order.checked_mul(order)
            }
            BasisDescriptor::Zernike { n_functions } => Some(n_functions),
        }
    }
}

/// A family that can be described by a [`BasisDescriptor`] and rebuilt from one (the
/// crate's three families).
pub trait KnownBasis: Sized {
    /// The family's name, as in [`BasisDescriptor::family`].
    const FAMILY: &'static str;
    /// This family's descriptor.
    fn descriptor(&self) -> BasisDescriptor;
    /// Rebuilds the family from a descriptor.
    ///
    /// # Errors
    /// [`Error::BasisMismatch`] if the descriptor names another family; the family's own
    /// constructor errors for out-of-range parameters.
    fn from_descriptor(descriptor: &BasisDescriptor) -> Result<Self>;
}

impl KnownBasis for CosineBasis {
    const FAMILY: &'static str = "cosine";
    fn descriptor(&self) -> BasisDescriptor {
        BasisDescriptor::Cosine { order: self.order() }
    }
    fn from_descriptor(d: &BasisDescriptor) -> Result<Self> {
        match d {
            BasisDescriptor::Cosine { order } => Self::new(*order),
            other => Err(Error::BasisMismatch { expected: Self::FAMILY, found: other.family() }),
        }
    }
}

impl KnownBasis for LegendreBasis {
    const FAMILY: &'static str = "legendre";
    fn descriptor(&self) -> BasisDescriptor {
        BasisDescriptor::Legendre { order: self.order() }
    }
    fn from_descriptor(d: &BasisDescriptor) -> Result<Self> {
        match d {
            BasisDescriptor::Legendre { order } => Self::new(*order),
            other => Err(Error::BasisMismatch { expected: Self::FAMILY, found: other.family() }),
        }
    }
}

impl KnownBasis for ZernikeBasis {
    const FAMILY: &'static str = "zernike";
    fn descriptor(&self) -> BasisDescriptor {
        BasisDescriptor::Zernike { n_functions: Basis::<f64>::n_functions(self) }
    }
    fn from_descriptor(d: &BasisDescriptor) -> Result<Self> {
        match d {
            BasisDescriptor::Zernike { n_functions } => Self::new(*n_functions),
            other => Err(Error::BasisMismatch { expected: Self::FAMILY, found: other.family() }),
        }
    }
}

/// One of the crate's families, chosen at run time (clonable and comparable, unlike
/// `Box<dyn Basis<T>>`).
#[derive(Debug, Clone, PartialEq)]
pub enum AnyBasis {
    /// Products of cosines.
    Cosine(CosineBasis),
    /// Tensor Legendre polynomials.
    Legendre(LegendreBasis),
    /// Zernike polynomials.
    Zernike(ZernikeBasis),
}

impl AnyBasis {
    /// The family a descriptor names.
    ///
    /// # Errors
    /// The family's constructor errors for out-of-range parameters.
    pub fn new(descriptor: BasisDescriptor) -> Result<Self> {
        Ok(match descriptor {
            BasisDescriptor::Cosine { order } => AnyBasis::Cosine(CosineBasis::new(order)?),
            BasisDescriptor::Legendre { order } => AnyBasis::Legendre(LegendreBasis::new(order)?),
            BasisDescriptor::Zernike { n_functions } => AnyBasis::Zernike(ZernikeBasis::new(n_functions)?),
        })
    }

    fn inner<T: Real>(&self) -> &dyn Basis<T> {
        match self {
            AnyBasis::Cosine(b) => b,
            AnyBasis::Legendre(b) => b,
            AnyBasis::Zernike(b) => b,
        }
    }
}

impl<T: Real> Basis<T> for AnyBasis {
    fn n_functions(&self) -> usize {
        self.inner::<T>().n_functions()
    }
    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        self.inner::<T>().eval_strided(u, out, stride)
    }
    fn quadrature_degree(&self) -> usize {
        self.inner::<T>().quadrature_degree()
    }
    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T]) -> Result<()> {
        self.inner::<T>().sample_into(grid, out)
    }
    fn sampled_normal_equations_into(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<bool> {
        self.inner::<T>().sampled_normal_equations_into(grid, signal, out)
    }
}

impl KnownBasis for AnyBasis {
    const FAMILY: &'static str = "any";
    fn descriptor(&self) -> BasisDescriptor {
        match self {
            AnyBasis::Cosine(b) => b.descriptor(),
            AnyBasis::Legendre(b) => b.descriptor(),
            AnyBasis::Zernike(b) => b.descriptor(),
        }
    }
    fn from_descriptor(descriptor: &BasisDescriptor) -> Result<Self> {
        Self::new(*descriptor)
    }
}

/// A boxed family is a family, so the family can be chosen at run time
/// (`Box<dyn Basis<T>>`).
impl<T: Real, B: Basis<T> + ?Sized> Basis<T> for Box<B> {
    fn n_functions(&self) -> usize {
        (**self).n_functions()
    }
    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        (**self).eval_strided(u, out, stride)
    }
    fn quadrature_degree(&self) -> usize {
        (**self).quadrature_degree()
    }
    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T]) -> Result<()> {
        (**self).sample_into(grid, out)
    }
    fn gram(&self) -> DMatrix<T> {
        (**self).gram()
    }
    fn sampled_normal_equations_into(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<bool> {
        (**self).sampled_normal_equations_into(grid, signal, out)
    }
}

/// The checks of [`Basis::sample_into`], for implementations that override it.
///
/// # Errors
/// [`Error::DimensionMismatch`] if `out.len() != grid.len() * n_functions`;
/// [`Error::NonFinite`] if a grid coordinate is NaN or infinite.
pub fn check_sample_args<T: Real>(grid: &[Point2<T>], out: &[T], n_functions: usize) -> Result<()> {
    let expected = grid.len() * n_functions;
    if out.len() != expected {
        return Err(Error::DimensionMismatch { what: "sampled basis buffer", expected, found: out.len() });
    }
    check_grid(grid)
}

/// Checks that every grid coordinate is finite (the error names the first bad
/// coordinate, counted `u, v` point after point). One sum over the grid, since a sum of
/// `0 · x` is NaN exactly when some `x` is not finite; the position only on failure.
pub(crate) fn check_grid<T: Real>(grid: &[Point2<T>]) -> Result<()> {
    let flag = |p: &Point2<T>| p.x * T::zero() + p.y * T::zero();
    let mut lanes = [T::zero(); 4];
    let mut chunks = grid.chunks_exact(4);
    for chunk in &mut chunks {
        for (lane, p) in lanes.iter_mut().zip(chunk) {
            *lane += flag(p);
        }
    }
    let flags =
        chunks.remainder().iter().fold((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]), |acc, p| acc + flag(p));
    if flags == T::zero() {
        return Ok(());
    }
    check_finite("grid", grid.iter().flat_map(|p| p.coords.iter()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checked_methods_reject_wrong_sizes_and_non_finite_points() {
        let b = CosineBasis::new(3).unwrap();
        let mut out = vec![0.0; 8];
        assert!(matches!(
            b.eval_into(Point2::new(0.0, 0.0), &mut out),
            Err(Error::DimensionMismatch { expected: 9, found: 8, .. })
        ));
        let grid = [Point2::new(0.0, 0.0), Point2::new(f64::NAN, 0.0)];
        assert!(matches!(b.sample(&grid), Err(Error::NonFinite { what: "grid", index: 2 })));
        assert!(matches!(b.sample_into(&grid, &mut out), Err(Error::DimensionMismatch { .. })));
    }

    /// Every non-finite coordinate is found, wherever it sits (in the four-lane sums or
    /// after them, `u` or `v`), in `f64` and `f32`, and finite grids pass (signed zeros,
    /// subnormals and the largest values included).
    #[test]
    fn the_grid_check_finds_every_non_finite_coordinate() {
        let finite = [0.0, -0.0, 1e-310, -f64::MAX, f64::MAX, 0.5];
        for n in [1, 4, 5, 11] {
            let grid: Vec<Point2<f64>> =
                (0..n).map(|i| Point2::new(finite[i % 6], finite[(i + 3) % 6])).collect();
            assert!(check_grid(&grid).is_ok());
            let finite32 = [0.0, -0.0, 1e-40, -f32::MAX, f32::MAX, 0.5];
            let small: Vec<Point2<f32>> =
                (0..n).map(|i| Point2::new(finite32[i % 6], finite32[(i + 3) % 6])).collect();
            assert!(check_grid(&small).is_ok());
            for at in 0..n {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    for axis in 0..2 {
                        let mut broken = grid.clone();
                        broken[at][axis] = bad;
                        let found = check_grid(&broken);
                        assert!(
                            matches!(found, Err(Error::NonFinite { what: "grid", index }) if index == 2 * at + axis)
                        );
                        let mut small = small.clone();
                        small[at][axis] = bad as f32;
                        assert!(matches!(check_grid(&small), Err(Error::NonFinite { .. })));
                    }
                }
            }
        }
    }

    #[test]
    fn empty_grid_gives_empty_matrix() {
        let b = LegendreBasis::new(2).unwrap();
        let phi = Basis::<f64>::sample(&b, &[]).unwrap();
        assert_eq!(phi.shape(), (0, 4));
    }
}
