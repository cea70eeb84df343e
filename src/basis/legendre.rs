//! Tensor products of Legendre polynomials.

use super::tensor::{Factors, GradedPairs, Tables};
use super::Basis;
use crate::error::Result;
use crate::scalar::{cst, Real};
use nalgebra::Point2;

/// Tensor Legendre polynomials, `phi_{k,j}(u, v) = p_k(u) · p_j(v)`, `k, j = 0..K-1`.
///
/// `p_n(x) = √((2n + 1)/2) · P_n(x)` is the Legendre polynomial normalised on `[-1, 1]`,
/// evaluated by Bonnet's recurrence `(n + 1) P_{n+1} = (2n + 1) x P_n − n P_{n−1}`, so the
/// family is orthonormal on the disk's bounding square (not on the disk itself: see
/// [`Basis::gram`]). `N = K²`, listed in graded order (by `k + j`, then by `j`).
///
/// # Example
/// ```
/// use cloud_dictionary::{Basis, LegendreBasis};
/// use nalgebra::Point2;
/// let basis = LegendreBasis::new(3)?;
/// let mut phi = vec![0.0; 9];
/// basis.eval_into(Point2::new(1.0, 0.0), &mut phi)?;
/// // phi_{1,0}(1, 0) = p_1(1) p_0(0) = √(3/2) · √(1/2)
/// assert!((phi[1] - (0.75f64).sqrt()).abs() < 1e-15);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LegendreBasis {
    pairs: GradedPairs,
}

impl LegendreBasis {
    /// `K x K` products, degrees `0..K-1` per axis.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) unless `1 <= order <= 32`.
    pub fn new(order: usize) -> Result<Self> {
        Ok(Self { pairs: GradedPairs::new(order)? })
    }

    /// `K`, the number of degrees per axis.
    pub fn order(&self) -> usize {
        self.pairs.order()
    }

    /// The degree pair `(k, j)` of function `index`, or `None` past `N`.
    pub fn degrees(&self, index: usize) -> Option<(usize, usize)> {
        self.pairs.get(index)
    }
}

/// `out[n] = p_n(x)` (normalised Legendre) for `n < out.len()`.
#[inline]
fn legendre<T: Real>(x: T, out: &mut [T]) {
    let (mut prev, mut cur) = (T::zero(), T::one());
    for (n, slot) in out.iter_mut().enumerate() {
        *slot = cur * cst::<T>(((2 * n + 1) as f64 / 2.0).sqrt());
        let nf = cst::<T>(n as f64);
        let next = (cst::<T>((2 * n + 1) as f64) * x * cur - nf * prev) / (nf + T::one());
        prev = cur;
        cur = next;
    }
}

/// The 1-D factors, normalised Legendre polynomials `√((2k + 1)/2) P_k(x)`.
struct Polynomials;

impl<T: Real> Factors<T> for Polynomials {
    fn values(x: T, out: &mut [T]) {
        legendre(x, out)
    }

    #[inline(always)]
    fn tables(order: usize, xs: &[T], table: &mut Tables<T>) {
        // Unnormalised P_k by Bonnet's recurrence, then the normalisation per row.
        let n = xs.len();
        table[0][..n].fill(T::one());
        if order > 1 {
            table[1][..n].copy_from_slice(xs);
        }
        for k in 2..order {
            let (a, b) = (cst::<T>((2 * k - 1) as f64 / k as f64), cst::<T>((k - 1) as f64 / k as f64));
            let (done, rest) = table.split_at_mut(k);
            for i in 0..n {
                rest[0][i] = a * xs[i] * done[k - 1][i] - b * done[k - 2][i];
            }
        }
        for (k, row) in table.iter_mut().take(order).enumerate() {
            let scale = cst::<T>(((2 * k + 1) as f64 / 2.0).sqrt());
            for v in &mut row[..n] {
                *v *= scale;
            }
        }
    }
}

impl<T: Real> Basis<T> for LegendreBasis {
    fn n_functions(&self) -> usize {
        self.pairs.len()
    }

    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        self.pairs.eval_strided::<T, Polynomials>(u, out, stride)
    }

    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T]) -> Result<()> {
        self.pairs.sample_into::<T, Polynomials>(grid, out)
    }

    fn quadrature_degree(&self) -> usize {
        4 * (self.order() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn low_degrees_match_closed_forms() {
        let mut p = [0.0; 4];
        for &x in &[-1.0, -0.3, 0.0, 0.8, 1.0, 1.3] {
            legendre(x, &mut p);
            let s = |n: f64| ((2.0 * n + 1.0) / 2.0f64).sqrt();
            assert_relative_eq!(p[0], s(0.0), epsilon = 1e-14);
            assert_relative_eq!(p[1], s(1.0) * x, epsilon = 1e-14);
            assert_relative_eq!(p[2], s(2.0) * (3.0 * x * x - 1.0) / 2.0, epsilon = 1e-14);
            assert_relative_eq!(p[3], s(3.0) * (5.0 * x * x * x - 3.0 * x) / 2.0, epsilon = 1e-14);
        }
    }

    #[test]
    fn orthonormal_on_the_square() {
        // Gauss–Legendre on the square integrates these products exactly.
        let b = LegendreBasis::new(4).unwrap();
        let nodes = crate::basis::quadrature::gauss_legendre(6);
        let mut w = nalgebra::DMatrix::<f64>::zeros(16, 16);
        let mut phi = vec![0.0; 16];
        for &(x, wx) in &nodes {
            for &(y, wy) in &nodes {
                b.eval_into(Point2::new(x, y), &mut phi).unwrap();
                for i in 0..16 {
                    for j in 0..16 {
                        w[(i, j)] += wx * wy * phi[i] * phi[j];
                    }
                }
            }
        }
        assert_relative_eq!(w, nalgebra::DMatrix::identity(16, 16), epsilon = 1e-12);
    }
}
