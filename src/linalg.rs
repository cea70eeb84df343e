//! Small dense kernels and the crate's dense factorizations. This is the only file that
//! knows about the `lapack` feature.

use crate::error::{Error, Result};
use crate::scalar::{cst, to_f64, Real};
use nalgebra::{DMatrix, DVector};

// The `lapack` feature's library: the system OpenBLAS, which holds BLAS and LAPACK.
#[cfg(feature = "lapack")]
#[link(name = "openblas")]
extern "C" {}

/// `Σ a_i b_i` with four accumulators, so the compiler vectorises it.
#[inline(always)]
pub(crate) fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [T::zero(); 4];
    let (ca, ra) = a.split_at(a.len() - a.len() % 4);
    let (cb, rb) = b.split_at(ca.len());
    for (x, y) in ca.chunks_exact(4).zip(cb.chunks_exact(4)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut tail = T::zero();
    for (x, y) in ra.iter().zip(rb) {
        tail += *x * *y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// [`dot`] of four vectors with one `b` at once: each result is computed exactly as
/// `dot` computes it (the same lanes, tail and sums), but the four independent chains
/// keep the processor's adders busy where one chain waits on each addition.
#[inline(always)]
pub(crate) fn dot4<T: Real>(a: [&[T]; 4], b: &[T]) -> [T; 4] {
    let len = b.len();
    debug_assert!(a.iter().all(|x| x.len() == len));
    let split = len - len % 4;
    let mut acc = [[T::zero(); 4]; 4];
    let [a0, a1, a2, a3] = a;
    let columns = a0[..split].chunks_exact(4).zip(a1[..split].chunks_exact(4));
    let columns = columns.zip(a2[..split].chunks_exact(4)).zip(a3[..split].chunks_exact(4));
    for (y, (((x0, x1), x2), x3)) in b[..split].chunks_exact(4).zip(columns) {
        for lane in 0..4 {
            acc[0][lane] += x0[lane] * y[lane];
            acc[1][lane] += x1[lane] * y[lane];
            acc[2][lane] += x2[lane] * y[lane];
            acc[3][lane] += x3[lane] * y[lane];
        }
    }
    let mut out = [T::zero(); 4];
    for ((o, acc), x) in out.iter_mut().zip(&acc).zip(&a) {
        let mut tail = T::zero();
        for (xi, yi) in x[split..].iter().zip(&b[split..]) {
            tail += *xi * *yi;
        }
        *o = (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail;
    }
    out
}

/// `(a·a, a·b)` in one pass.
#[inline(always)]
pub(crate) fn norm2_and_dot<T: Real>(a: &[T], b: &[T]) -> (T, T) {
    debug_assert_eq!(a.len(), b.len());
    let mut aa = [T::zero(); 4];
    let mut ab = [T::zero(); 4];
    let split = a.len() - a.len() % 4;
    for (x, y) in a[..split].chunks_exact(4).zip(b[..split].chunks_exact(4)) {
        for lane in 0..4 {
            aa[lane] += x[lane] * x[lane];
            ab[lane] += x[lane] * y[lane];
        }
    }
    let (mut ta, mut tb) = (T::zero(), T::zero());
    for (x, y) in a[split..].iter().zip(&b[split..]) {
        ta += *x * *x;
        tb += *x * *y;
    }
    ((aa[0] + aa[1]) + (aa[2] + aa[3]) + ta, (ab[0] + ab[1]) + (ab[2] + ab[3]) + tb)
}

/// The largest of `values` and 0 (NaNs are ignored).
#[inline(always)]
pub(crate) fn largest<T: Real>(values: impl IntoIterator<Item = T>) -> T {
    values.into_iter().fold(T::zero(), |a, b| if b > a { b } else { a })
}

/// [`largest`] of a slice, in four vectorisable lanes (exact: a maximum does not round,
/// so the lanes' order changes nothing).
#[inline(always)]
pub(crate) fn max_or_zero<T: Real>(values: &[T]) -> T {
    let mut top = [T::zero(); 4];
    let split = values.len() - values.len() % 4;
    for chunk in values[..split].chunks_exact(4) {
        for lane in 0..4 {
            top[lane] = if chunk[lane] > top[lane] { chunk[lane] } else { top[lane] };
        }
    }
    largest(top.into_iter().chain(values[split..].iter().copied()))
}

/// `argmax_i c_i² w_i` among scores strictly above `floor`, ties to the lowest index.
///
/// One vectorisable pass over eight independent lanes, each keeping its largest score and
/// where it first occurs, then the lanes' best (ties to the lowest position). The
/// positions are held as `T`, so the lanes stay in vector registers; they are exact
/// below 2²⁴ (`f32`'s integers), and longer inputs take a plain scan instead.
#[inline(always)]
pub(crate) fn argmax_weighted_square<T: Real>(c: &[T], w: &[T], floor: T) -> Option<usize> {
    debug_assert_eq!(c.len(), w.len());
    // Eight lanes fill two AVX2 registers each for the scores and the positions.
    const LANES: usize = 8;
    if c.len() >= 1 << 24 {
        let mut best = (floor, None);
        for (j, (&ci, &wi)) in c.iter().zip(w).enumerate() {
            let score = ci * ci * wi;
            if score > best.0 {
                best = (score, Some(j));
            }
        }
        return best.1;
    }
    let mut top = [floor; LANES];
    let mut at = [-T::one(); LANES];
    let split = c.len() - c.len() % LANES;
    let mut base = T::zero();
    let offsets: [T; LANES] = std::array::from_fn(|lane| cst::<T>(lane as f64));
    for (cc, ww) in c[..split].chunks_exact(LANES).zip(w[..split].chunks_exact(LANES)) {
        for lane in 0..LANES {
            let score = cc[lane] * cc[lane] * ww[lane];
            let better = score > top[lane];
            top[lane] = if better { score } else { top[lane] };
            at[lane] = if better { base + offsets[lane] } else { at[lane] };
        }
        base += cst::<T>(LANES as f64);
    }
    let (mut best, mut position) = (floor, None);
    for lane in 0..LANES {
        let earlier = position.is_some_and(|p: T| at[lane] < p);
        if top[lane] > best || (top[lane] == best && earlier) {
            best = top[lane];
            position = Some(at[lane]);
        }
    }
    let mut position = position.map(|p| to_f64(p) as usize);
    for (j, (&ci, &wi)) in c.iter().zip(w).enumerate().skip(split) {
        let score = ci * ci * wi;
        if score > best {
            best = score;
            position = Some(j);
        }
    }
    position
}

/// `y += alpha x`.
#[inline(always)]
pub(crate) fn axpy<T: Real>(alpha: T, x: &[T], y: &mut [T]) {
    debug_assert_eq!(x.len(), y.len());
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * *xi;
    }
}

/// Largest eigenvalue of a symmetric matrix (only its lower triangle is read).
///
/// With the `lapack` feature this is LAPACK's `dsyev` (in `f64`), otherwise nalgebra's
/// symmetric QR iteration.
pub(crate) fn max_eigenvalue_symmetric<T: Real>(m: &DMatrix<T>) -> Result<T> {
    if m.is_empty() {
        return Ok(T::zero());
    }
    let failure = Error::LinearAlgebra { what: "symmetric eigenvalues" };
    #[cfg(feature = "lapack")]
    {
        let m64: DMatrix<f64> = m.map(crate::scalar::to_f64);
        let values = nalgebra_lapack::SymmetricEigen::try_new(m64).ok_or(failure)?.eigenvalues;
        Ok(crate::scalar::cst(values.max()))
    }
    #[cfg(not(feature = "lapack"))]
    {
        let values = m.clone().try_symmetric_eigen(T::default_epsilon(), 10_000).ok_or(failure)?.eigenvalues;
        Ok(values.max())
    }
}

/// Solves `H x = rhs` for a symmetric positive definite `H` by Cholesky (LAPACK's
/// `dpotrf`/`dpotrs` with the `lapack` feature, in `f64`).
///
/// # Errors
/// [`Error::LinearAlgebra`] if `H` is not numerically positive definite.
pub(crate) fn solve_spd<T: Real>(h: DMatrix<T>, rhs: &DVector<T>) -> Result<DVector<T>> {
    let failure = Error::LinearAlgebra { what: "Cholesky solve (matrix not positive definite)" };
    #[cfg(feature = "lapack")]
    {
        let chol = nalgebra_lapack::Cholesky::new(h.map(crate::scalar::to_f64)).ok_or(failure.clone())?;
        let x = chol.solve(&rhs.map(crate::scalar::to_f64)).ok_or(failure)?;
        Ok(x.map(crate::scalar::cst::<T>))
    }
    #[cfg(not(feature = "lapack"))]
    {
        let chol = h.cholesky().ok_or(failure)?;
        Ok(chol.solve(rhs))
    }
}

/// `M^{-1/2}` of a symmetric positive definite matrix, by its eigen-decomposition.
///
/// # Errors
/// [`Error::LinearAlgebra`] if the eigen-solver fails or an eigenvalue is not positive
/// (relative to the largest, below `1e-13`).
pub(crate) fn inverse_sqrt_spd<T: Real>(m: &DMatrix<T>) -> Result<DMatrix<T>> {
    let failure = Error::LinearAlgebra { what: "inverse square root (matrix not positive definite)" };
    #[cfg(feature = "lapack")]
    let (values, vectors) = {
        let m64: DMatrix<f64> = m.map(crate::scalar::to_f64);
        let eigen = nalgebra_lapack::SymmetricEigen::try_new(m64).ok_or(failure.clone())?;
        (eigen.eigenvalues.map(crate::scalar::cst::<T>), eigen.eigenvectors.map(crate::scalar::cst::<T>))
    };
    #[cfg(not(feature = "lapack"))]
    let (values, vectors) = {
        let eigen = m.clone().try_symmetric_eigen(T::default_epsilon(), 10_000).ok_or(failure.clone())?;
        (eigen.eigenvalues, eigen.eigenvectors)
    };
    let largest = values.max();
    if !largest.is_finite()
        || largest <= T::zero()
        || values.min() <= largest * crate::scalar::cst::<T>(1e-13)
    {
        return Err(failure);
    }
    let scaled =
        DMatrix::from_fn(vectors.nrows(), vectors.ncols(), |i, j| vectors[(i, j)] / values[j].sqrt());
    Ok(&scaled * vectors.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn dot_and_axpy_match_naive_loops() {
        for n in [0, 1, 3, 4, 7, 17] {
            let a: Vec<f64> = (0..n).map(|i| i as f64 * 0.5 - 1.0).collect();
            let b: Vec<f64> = (0..n).map(|i| (i * i) as f64 * 0.25).collect();
            let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert_relative_eq!(dot(&a, &b), naive, epsilon = 1e-12);
            let mut y = b.clone();
            axpy(2.0, &a, &mut y);
            for i in 0..n {
                assert_relative_eq!(y[i], b[i] + 2.0 * a[i], epsilon = 1e-14);
            }
        }
    }

    /// Four dot products at once are bit for bit four calls of `dot`.
    #[test]
    fn four_dots_at_once_are_four_dots() {
        for n in [0, 1, 3, 4, 7, 17, 130] {
            let column = |k: usize| -> Vec<f64> {
                (0..n).map(|i| ((i * 31 + k * 7) % 13) as f64 / 7.0 - 0.9).collect()
            };
            let (a0, a1, a2, a3) = (column(0), column(1), column(2), column(3));
            let b = column(9);
            let four = dot4([&a0, &a1, &a2, &a3], &b);
            for (got, a) in four.iter().zip([&a0, &a1, &a2, &a3]) {
                assert_eq!(got.to_bits(), dot(a, &b).to_bits(), "n = {n}");
            }
        }
    }

    #[test]
    fn weighted_argmax_matches_a_scan_with_ties_to_the_lowest_index() {
        for n in [1, 3, 4, 9, 33] {
            let c: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.5).collect();
            let w: Vec<f64> = (0..n).map(|i| if i % 5 == 2 { 0.0 } else { 1.0 }).collect();
            let mut expected = None;
            let mut top = 0.0;
            for i in 0..n {
                let s = c[i] * c[i] * w[i];
                if s > top {
                    top = s;
                    expected = Some(i);
                }
            }
            assert_eq!(argmax_weighted_square(&c, &w, 0.0), expected, "n = {n}");
            let (aa, ab) = norm2_and_dot(&c, &w);
            assert_relative_eq!(aa, dot(&c, &c), epsilon = 1e-12);
            assert_relative_eq!(ab, dot(&c, &w), epsilon = 1e-12);
        }
        // Equal scores in different lanes: the lowest index wins.
        assert_eq!(argmax_weighted_square(&[0.0, 2.0, -2.0, 2.0, 2.0], &[1.0; 5], 0.0), Some(1));
        assert_eq!(argmax_weighted_square(&[0.0, 0.0], &[1.0; 2], 0.0), None);
        // Few distinct scores: ties within lanes, across lanes and with the tail.
        for n in 1..40 {
            for shift in 0..5 {
                let c: Vec<f64> = (0..n).map(|i| ((i * 7 + shift) % 5) as f64 - 2.0).collect();
                let w: Vec<f64> = (0..n).map(|i| if (i + shift) % 6 == 0 { 0.0 } else { 1.0 }).collect();
                let scores: Vec<f64> = c.iter().zip(&w).map(|(x, y)| x * x * y).collect();
                let top = scores.iter().fold(0.5, |a: f64, &b| a.max(b));
                let expected = scores.iter().position(|&s| s >= top && s > 0.5);
                assert_eq!(argmax_weighted_square(&c, &w, 0.5), expected, "n = {n}, shift {shift}");
            }
        }
    }

    #[test]
    fn lane_maximum_is_the_maximum() {
        // Exact: a maximum is one of its inputs.
        assert_eq!(max_or_zero::<f64>(&[]).to_bits(), 0.0f64.to_bits());
        assert_eq!(max_or_zero(&[-1.0f64, -2.0]).to_bits(), 0.0f64.to_bits());
        for n in 1..20 {
            let v: Vec<f64> = (0..n).map(|i| ((i * 13 + 5) % 17) as f64).collect();
            let scan = v.iter().fold(0.0, |a: f64, &b| a.max(b));
            assert_eq!(max_or_zero(&v).to_bits(), scan.to_bits(), "n = {n}");
        }
    }

    #[test]
    fn inverse_sqrt_squares_to_the_inverse() {
        let m = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let r = inverse_sqrt_spd(&m).unwrap();
        assert_relative_eq!(&r * &m * &r, DMatrix::identity(3, 3), epsilon = 1e-12);
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(inverse_sqrt_spd(&singular).is_err());
    }

    #[test]
    fn spd_solve_inverts_and_rejects_indefinite_matrices() {
        let h = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 3.0]);
        let x = solve_spd(h.clone(), &DVector::from_vec(vec![1.0, 2.0])).unwrap();
        assert_relative_eq!(&h * x, DVector::from_vec(vec![1.0, 2.0]), epsilon = 1e-12);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(solve_spd(bad, &DVector::from_vec(vec![1.0, 0.0])).is_err());
    }

    #[test]
    fn max_eigenvalue_of_a_known_matrix() {
        let m = DMatrix::from_row_slice(3, 3, &[2.0, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 1.0]);
        assert_relative_eq!(max_eigenvalue_symmetric(&m).unwrap(), 3.0, epsilon = 1e-12);
    }
}
