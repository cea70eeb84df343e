//! The paper's family: Cartesian products of cosines.

use super::tensor::{sin_small, sin_taylor, Factors, GradedPairs, Tables, CHUNK, MAX_ORDER};
use super::{check_normal_equations_args, Basis, SampledNormalEquations};
use crate::error::Result;
use crate::scalar::Real;
use crate::support::simd::vectorized;
use nalgebra::{DMatrixView, DMatrixViewMut, Point2};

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

    #[inline(always)]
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

    /// From the grid's moments: `cos a · cos c = (cos(a − c) + cos(a + c)) / 2` on each
    /// axis, so `(ΦᵀΦ)_{(k,j),(k',j')}` is a quarter of four entries of
    /// `H_pq = Σ_i cos(π p s(u_i)) cos(π q s(v_i))`, `p, q < 2K − 1`: `l·(2K − 1)²`
    /// products (81 per point for `K = 5`) instead of `l·N²` (625). For `K <= 16`.
    fn sampled_normal_equations_into(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        out: &mut SampledNormalEquations<T>,
    ) -> Result<bool> {
        let (order, n) = (self.order(), self.pairs.len());
        let moments = 2 * order - 1;
        if moments > MAX_ORDER {
            return Ok(false);
        }
        check_normal_equations_args(grid, signal)?;
        // Every entry is written below.
        let (gram, correlations, scratch) = out.parts_mut(n);
        vectorized(
            #[inline(always)]
            || self.moments_into(grid, signal, gram, correlations, scratch),
        );
        Ok(true)
    }
}

impl CosineBasis {
    /// [`Basis::sampled_normal_equations_into`] after its checks, in the copy
    /// [`vectorized`] compiles (`2K − 1 <= MAX_ORDER`).
    #[inline(always)]
    fn moments_into<T: Real>(
        &self,
        grid: &[Point2<T>],
        signal: &[T],
        gram: &mut [T],
        correlations: &mut [T],
        scratch: &mut Vec<T>,
    ) {
        let (order, n) = (self.order(), self.pairs.len());
        let moments = 2 * order - 1;
        // The cosines of each axis at every point: `left` (one column per point) holds
        // the 2K − 1 of `u`, then the first K of them times `y`; `cv` (one column per
        // cosine) those of `v`. One product `left · cv` then gives `H`
        // ((2K − 1) x (2K − 1)) and, below it, `Y_kj = Σ_i y_i cos(π k s(u_i)) cos(π j s(v_i))`.
        let l = grid.len();
        let rows = moments + order;
        let needed = l * (rows + moments) + rows * moments;
        if scratch.len() < needed {
            scratch.resize(needed, T::zero());
        }
        let (left, rest) = scratch[..needed].split_at_mut(l * rows);
        let (cv, product) = rest.split_at_mut(l * moments);
        let (mut xs, mut ys) = ([T::zero(); CHUNK], [T::zero(); CHUNK]);
        let mut fu: Tables<T> = [[T::zero(); CHUNK]; MAX_ORDER];
        let mut fv: Tables<T> = [[T::zero(); CHUNK]; MAX_ORDER];
        for start in (0..l).step_by(CHUNK) {
            let len = CHUNK.min(l - start);
            for (i, p) in grid[start..start + len].iter().enumerate() {
                (xs[i], ys[i]) = (p.x, p.y);
            }
            Cosines::tables(moments, &xs[..len], &mut fu);
            Cosines::tables(moments, &ys[..len], &mut fv);
            for p in 0..moments {
                cv[p * l + start..][..len].copy_from_slice(&fv[p][..len]);
            }
            let columns = left[start * rows..(start + len) * rows].chunks_exact_mut(rows);
            for (i, (column, &y)) in columns.zip(&signal[start..start + len]).enumerate() {
                let (cosines_u, weighted) = column.split_at_mut(moments);
                for (c, f) in cosines_u.iter_mut().zip(&fu) {
                    *c = f[i];
                }
                for (w, f) in weighted.iter_mut().zip(&fu) {
                    *w = f[i] * y;
                }
            }
        }
        let left = DMatrixView::from_slice(left, rows, l);
        let cv = DMatrixView::from_slice(cv, l, moments);
        let mut product = DMatrixViewMut::from_slice(product, rows, moments);
        product.gemm(T::one(), &left, &cv, T::zero());
        for (a, (k, j)) in self.pairs.iter().enumerate() {
            correlations[a] = product[(moments + k, j)];
        }
        // Axis by axis: for each pair of u-frequencies (k, k'), the row sums
        // `H_{|k−k'|,q} + H_{k+k',q}`; then each (j, j') adds two of them.
        let quarter = crate::scalar::cst::<T>(0.25);
        let mut row_sums = [T::zero(); MAX_ORDER];
        for k in 0..order {
            for k2 in 0..order {
                for (q, sum) in row_sums.iter_mut().enumerate().take(moments) {
                    *sum = product[(k.abs_diff(k2), q)] + product[(k + k2, q)];
                }
                for j in 0..order {
                    let row = self.pairs.position(k, j) * n;
                    for j2 in 0..order {
                        let value = quarter * (row_sums[j.abs_diff(j2)] + row_sums[j + j2]);
                        gram[row + self.pairs.position(k2, j2)] = value;
                    }
                }
            }
        }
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
    fn normal_equations_from_moments_match_the_sampled_ones() {
        let mut rng = crate::support::rng::Rng::new(5);
        for order in [1, 2, 5, 8, 16] {
            let b = CosineBasis::new(order).unwrap();
            // 70 points: two full chunks and a partial one, a few beyond the square.
            let grid: Vec<Point2<f64>> =
                (0..70).map(|_| Point2::new(rng.uniform_in(-1.1, 1.1), rng.uniform_in(-1.0, 1.0))).collect();
            let signal: Vec<f64> = (0..70).map(|_| rng.normal()).collect();
            let mut out = SampledNormalEquations::new();
            assert!(b.sampled_normal_equations_into(&grid, &signal, &mut out).unwrap());
            let (gram, correlations) = (out.gram(), out.correlations());
            let phi = b.sample(&grid).unwrap();
            let expected = phi.transpose() * &phi;
            let scale = expected.amax();
            for (x, y) in gram.iter().zip(expected.iter()) {
                assert!((x - y).abs() < 1e-12 * scale, "order {order}: {x} vs {y}");
            }
            let expected = phi.tr_mul(&nalgebra::DVector::from_vec(signal.clone()));
            for (x, y) in correlations.iter().zip(expected.iter()) {
                assert!((x - y).abs() < 1e-12 * scale, "order {order}: {x} vs {y}");
            }
        }
        // Above K = 16 the moments do not fit the tables: the caller samples Φ(G).
        let wide = CosineBasis::new(17).unwrap();
        let mut out = SampledNormalEquations::new();
        let grid = [Point2::new(0.0, 0.0)];
        assert!(!wide.sampled_normal_equations_into(&grid, &[1.0], &mut out).unwrap());
        assert!(out.gram().is_empty() && out.correlations().is_empty());
        let b = CosineBasis::new(2).unwrap();
        assert!(matches!(
            b.sampled_normal_equations_into(&grid, &[1.0, 2.0], &mut out),
            Err(crate::Error::DimensionMismatch { expected: 1, found: 2, .. })
        ));
        assert!(matches!(
            b.sampled_normal_equations_into(&[Point2::new(f64::NAN, 0.0)], &[1.0], &mut out),
            Err(crate::Error::NonFinite { what: "grid", .. })
        ));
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
