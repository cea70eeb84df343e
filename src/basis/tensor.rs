//! Shared machinery of the tensor-product families (cosines, Legendre): a `K x K` set of
//! products `f_k(u) g_j(v)` listed in graded order.

use super::check_sample_args;
use crate::error::{Error, Result};
use crate::scalar::Real;
use crate::support::simd::vectorized;
use nalgebra::Point2;

/// Largest `K` a tensor family accepts (so `N <= 1024`); 1-D tables live on the stack.
pub(crate) const MAX_ORDER: usize = 32;

/// Points per chunk of the structure-of-arrays sampling path.
pub(crate) const CHUNK: usize = 32;

/// Values of the 1-D functions at a chunk of coordinates: `table[k][i] = f_k(x_i)`.
pub(crate) type Tables<T> = [[T; CHUNK]; MAX_ORDER];

/// `1 / ((2n)(2n + 1))` for `n = 10, 9, .., 1`: the nested Taylor factors of `sin`.
const SIN_FACTORS: [f64; 10] = [
    1.0 / 420.0,
    1.0 / 342.0,
    1.0 / 272.0,
    1.0 / 210.0,
    1.0 / 156.0,
    1.0 / 110.0,
    1.0 / 72.0,
    1.0 / 42.0,
    1.0 / 20.0,
    1.0 / 6.0,
];

/// `sin(x)` for `|x| ≤ π/2` by its Taylor series to `x²¹` in nested form
/// (`x (1 − x²/6 (1 − x²/20 (…)))`, truncation error below `1.2e-18`): branch-free, so a
/// chunk of points vectorises and sampling needs no libm call per point.
#[inline(always)]
pub(crate) fn sin_taylor<T: Real>(x: T) -> T {
    let x2 = x * x;
    let mut acc = T::one();
    for factor in SIN_FACTORS {
        acc = T::one() - x2 * acc * crate::scalar::cst::<T>(factor);
    }
    x * acc
}

/// `sin(x)`: [`sin_taylor`] on `[-π/2, π/2]`, `T::sin` elsewhere.
#[inline(always)]
pub(crate) fn sin_small<T: Real>(x: T) -> T {
    if x.abs() > T::frac_pi_2() {
        x.sin()
    } else {
        sin_taylor(x)
    }
}

/// The 1-D factors `f_0..f_{K−1}` of a tensor family: its one hook per evaluation path.
pub(crate) trait Factors<T: Real> {
    /// `out[k] = f_k(x)` for `k < out.len()`.
    fn values(x: T, out: &mut [T]);
    /// `table[k][i] = f_k(xs[i])` for `k < order` and a chunk of coordinates `xs`.
    fn tables(order: usize, xs: &[T], table: &mut Tables<T>);
}

/// The `K x K` index pairs `(k, j)` in graded order: by total order `k + j`, then by `j`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct GradedPairs {
    order: usize,
    pairs: Vec<(usize, usize)>,
    /// `positions[k * K + j]`: the index of pair `(k, j)`.
    positions: Vec<usize>,
}

impl GradedPairs {
    /// Validates `order` (`1..=MAX_ORDER`) and lists the pairs.
    pub(crate) fn new(order: usize) -> Result<Self> {
        if order == 0 || order > MAX_ORDER {
            return Err(Error::invalid("order", order, "must be in 1..=32"));
        }
        let mut pairs: Vec<(usize, usize)> =
            (0..order).flat_map(|k| (0..order).map(move |j| (k, j))).collect();
        pairs.sort_by_key(|&(k, j)| (k + j, j));
        let mut positions = vec![0; order * order];
        for (index, &(k, j)) in pairs.iter().enumerate() {
            positions[k * order + j] = index;
        }
        Ok(Self { order, pairs, positions })
    }

    pub(crate) fn order(&self) -> usize {
        self.order
    }

    pub(crate) fn len(&self) -> usize {
        self.pairs.len()
    }

    pub(crate) fn get(&self, index: usize) -> Option<(usize, usize)> {
        self.pairs.get(index).copied()
    }

    /// The index of pair `(k, j)` (`k, j < K`).
    #[inline]
    pub(crate) fn position(&self, k: usize, j: usize) -> usize {
        self.positions[k * self.order + j]
    }

    /// The pairs in order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pairs.iter().copied()
    }

    /// [`Basis::eval_strided`](super::Basis::eval_strided) of the family with factors
    /// `F`: `f_k(u) f_j(v)` for every listed pair, at `out[index * stride]`.
    #[inline]
    pub(crate) fn eval_strided<T: Real, F: Factors<T>>(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        let mut fu = [T::zero(); MAX_ORDER];
        let mut fv = [T::zero(); MAX_ORDER];
        F::values(u.x, &mut fu[..self.order]);
        F::values(u.y, &mut fv[..self.order]);
        for (index, &(k, j)) in self.pairs.iter().enumerate() {
            out[index * stride] = fu[k] * fv[j];
        }
    }

    /// [`Basis::sample_into`](super::Basis::sample_into) of the family with factors `F`:
    /// column-major `Φ(G)`, a chunk of points at a time (1-D tables for the chunk's
    /// coordinates, then each column is an elementwise product of two table rows).
    ///
    /// # Errors
    /// As [`check_sample_args`].
    #[inline]
    pub(crate) fn sample_into<T: Real, F: Factors<T>>(
        &self,
        grid: &[Point2<T>],
        out: &mut [T],
    ) -> Result<()> {
        check_sample_args(grid, out, self.len())?;
        vectorized(
            #[inline(always)]
            || self.fill_columns::<T, F>(grid, out),
        );
        Ok(())
    }

    /// [`sample_into`](Self::sample_into) after its checks, in the copy [`vectorized`]
    /// compiles.
    #[inline(always)]
    fn fill_columns<T: Real, F: Factors<T>>(&self, grid: &[Point2<T>], out: &mut [T]) {
        let order = self.order;
        let tables = |xs: &[T], table: &mut Tables<T>| F::tables(order, xs, table);
        let l = grid.len();
        let mut xs = [T::zero(); CHUNK];
        let mut ys = [T::zero(); CHUNK];
        let mut fu: Tables<T> = [[T::zero(); CHUNK]; MAX_ORDER];
        let mut fv: Tables<T> = [[T::zero(); CHUNK]; MAX_ORDER];
        for start in (0..l).step_by(CHUNK) {
            let n = CHUNK.min(l - start);
            for (i, p) in grid[start..start + n].iter().enumerate() {
                xs[i] = p.x;
                ys[i] = p.y;
            }
            tables(&xs[..n], &mut fu);
            tables(&ys[..n], &mut fv);
            for (index, &(k, j)) in self.pairs.iter().enumerate() {
                let column = &mut out[index * l + start..index * l + start + n];
                for ((o, a), b) in column.iter_mut().zip(&fu[k][..n]).zip(&fv[j][..n]) {
                    *o = *a * *b;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_sine_matches_libm() {
        for i in -200..=200 {
            let x = i as f64 * std::f64::consts::FRAC_PI_2 / 200.0;
            assert!((sin_small(x) - x.sin()).abs() <= 2.0 * f64::EPSILON, "{x}");
        }
        assert!((sin_small(3.0f64) - 3.0f64.sin()).abs() < 1e-15);
    }

    #[test]
    fn graded_order_starts_with_low_frequencies() {
        let p = GradedPairs::new(3).unwrap();
        let first: Vec<_> = (0..4).map(|i| p.get(i).unwrap()).collect();
        assert_eq!(first, vec![(0, 0), (1, 0), (0, 1), (2, 0)]);
        assert_eq!(p.len(), 9);
        assert!(GradedPairs::new(0).is_err());
        assert!(GradedPairs::new(33).is_err());
    }
}
