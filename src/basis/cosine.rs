//! The paper's family: Cartesian products of cosines.

use super::tensor::{sin_small, sin_taylor, Factors, GradedPairs, Tables};
use super::Basis;
use crate::error::Result;
use crate::scalar::Real;
use nalgebra::Point2;

/// Products of cosines, `phi_{k,j}(u, v) = cos(π k s(u)) · cos(π j s(v))`, `k, j = 0..K-1`.
///
/// `s(x) = (x + 1) / 2` maps the disk's bounding square `[-1, 1]^2` onto `[0, 1]^2`, so
/// for `K = 8` and the 64 pixel centres of an 8x8 patch (`u = (2c + 1)/8 − 1`) the family
/// is exactly the 2-D DCT-II. `N = K²`; functions are listed in graded order (by `k + j`,
/// then by `j`), so the first `M` are the `M` lowest frequencies. Values are not
/// normalised (`|phi| ≤ 1`); use the dictionary's continuous norm.
///
/// # Example
/// ```
/// use cloud_dictionary::{Basis, CosineBasis};
/// use nalgebra::Point2;
/// let basis = CosineBasis::new(5)?; // the paper's N = 25
/// let mut phi = vec![0.0f64; 25];
/// basis.eval_into(Point2::new(-1.0, -1.0), &mut phi)?; // s = 0: every cosine is 1
/// assert!(phi.iter().all(|&x| (x - 1.0).abs() < 1e-14));
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CosineBasis {
    pairs: GradedPairs,
}

impl CosineBasis {
    /// `K x K` cosines.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) unless `1 <= order <= 32`.
    pub fn new(order: usize) -> Result<Self> {
        Ok(Self { pairs: GradedPairs::new(order)? })
    }

    /// `K`, the number of frequencies per axis.
    pub fn order(&self) -> usize {
        self.pairs.order()
    }

    /// The frequency pair `(k, j)` of function `index`, or `None` past `N`.
    pub fn frequencies(&self, index: usize) -> Option<(usize, usize)> {
        self.pairs.get(index)
    }
}

/// `cos(π s(x)) = cos(π (x + 1)/2) = −sin(π x / 2)`.
#[inline]
fn first_cosine<T: Real>(x: T) -> T {
    -sin_small(T::frac_pi_2() * x)
}

/// `out[k] = cos(π k s(x))` for `k < out.len()`, by the Chebyshev recurrence.
#[inline]
fn cosines<T: Real>(x: T, out: &mut [T]) {
    let c = first_cosine(x);
    let two_c = c + c;
    let (mut prev, mut cur) = (T::one(), c);
    for slot in out.iter_mut() {
        *slot = prev;
        let next = two_c * cur - prev;
        prev = cur;
        cur = next;
    }
}

/// The 1-D factors `cos(π k (x + 1) / 2)`.
struct Cosines;

impl<T: Real> Factors<T> for Cosines {
    fn values(x: T, out: &mut [T]) {
        cosines(x, out)
    }

    fn tables(order: usize, xs: &[T], table: &mut Tables<T>) {
        let n = xs.len();
        table[0][..n].fill(T::one());
        if order > 1 {
            // Branch-free series for the whole chunk, then libm for points outside the
            // bounding square (rare).
            for (t, &x) in table[1][..n].iter_mut().zip(xs) {
                *t = -sin_taylor(T::frac_pi_2() * x);
            }
            for (t, &x) in table[1][..n].iter_mut().zip(xs) {
                if x.abs() > T::one() {
                    *t = first_cosine(x);
                }
            }
        }
        for k in 2..order {
            let (done, rest) = table.split_at_mut(k);
            for i in 0..n {
                let c = done[1][i];
                rest[0][i] = (c + c) * done[k - 1][i] - done[k - 2][i];
            }
        }
    }
}

impl<T: Real> Basis<T> for CosineBasis {
    fn n_functions(&self) -> usize {
        self.pairs.len()
    }

    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        self.pairs.eval_strided::<T, Cosines>(u, out, stride)
    }

    fn sample_into(&self, grid: &[Point2<T>], out: &mut [T]) -> Result<()> {
        self.pairs.sample_into::<T, Cosines>(grid, out)
    }

    fn quadrature_degree(&self) -> usize {
        // A product of two functions has frequency up to π(K−1) per axis; a polynomial of
        // degree ~ e·π(K−1)/2·√2 + 30 resolves it to machine precision on the disk.
        6 * self.order() + 30
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn matches_the_closed_formula_at_arbitrary_points() {
        let b = CosineBasis::new(6).unwrap();
        let mut out = vec![0.0; 36];
        for &(x, y) in &[(0.3, -0.7), (-1.0, 1.0), (0.999, 0.0), (1.4, -1.2)] {
            b.eval_into(Point2::new(x, y), &mut out).unwrap();
            for (i, value) in out.iter().enumerate() {
                let (k, j) = b.frequencies(i).unwrap();
                let pi = std::f64::consts::PI;
                let expected =
                    (pi * k as f64 * (x + 1.0) / 2.0).cos() * (pi * j as f64 * (y + 1.0) / 2.0).cos();
                assert_relative_eq!(*value, expected, epsilon = 1e-13);
            }
        }
    }

    #[test]
    fn order_eight_on_pixel_centres_is_the_dct() {
        let b = CosineBasis::new(8).unwrap();
        let grid: Vec<Point2<f64>> = (0..8)
            .flat_map(|r| {
                (0..8)
                    .map(move |c| Point2::new((2 * c + 1) as f64 / 8.0 - 1.0, (2 * r + 1) as f64 / 8.0 - 1.0))
            })
            .collect();
        let phi = b.sample(&grid).unwrap();
        // The columns of a DCT-II are mutually orthogonal on the pixel grid.
        let g = phi.transpose() * &phi;
        for i in 0..64 {
            for j in 0..64 {
                if i != j {
                    assert!(g[(i, j)].abs() < 1e-12, "({i},{j}) {}", g[(i, j)]);
                }
            }
        }
    }
}
