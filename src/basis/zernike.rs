//! Zernike polynomials, orthonormal on the unit disk.

use super::Basis;
use crate::error::{Error, Result};
use crate::scalar::{cst, Real};
use nalgebra::Point2;

/// Highest radial order accepted (`N ≤ 861`); the powers `(u + iv)^m` live on the stack.
const MAX_RADIAL_ORDER: usize = 40;

/// Zernike polynomials in ANSI (OSA) order, normalised so that `∫_disk Z_i Z_j = δ_ij`.
///
/// Function `j` has radial order `n` and azimuthal frequency `m` with
/// `j = (n (n + 2) + m) / 2`, `|m| ≤ n`, `n − |m|` even, and
///
/// `Z_j(ρ, θ) = c_nm · R_n^|m|(ρ) · (cos(mθ) if m ≥ 0, sin(|m|θ) if m < 0)`,
/// `c_nm = √((n + 1)/π)` for `m = 0` and `√(2(n + 1)/π)` otherwise.
///
/// The radial part is evaluated as `R_n^m(ρ) = (−1)^k ρ^m P_k^{(m,0)}(1 − 2ρ²)`,
/// `k = (n − m)/2`, with the three-term Jacobi recurrence, and `ρ^m cos(mθ)`,
/// `ρ^m sin(mθ)` as the real and imaginary parts of `(u + iv)^m`: every function is a
/// polynomial in `(u, v)`, exact at the origin and outside the disk (up to `ρ = √2` in the
/// corners of the bounding square) and stable to high orders.
///
/// # Example
/// ```
/// use cloud_dictionary::{Basis, ZernikeBasis};
/// use nalgebra::Point2;
/// let basis = ZernikeBasis::new(25)?;
/// let mut z = vec![0.0; 25];
/// basis.eval_into(Point2::new(0.6, 0.0), &mut z)?;
/// // Z_4 is defocus, n = 2, m = 0: √(3/π) (2ρ² − 1)
/// let expected = (3.0 / std::f64::consts::PI).sqrt() * (2.0 * 0.36 - 1.0);
/// assert!((z[4] - expected).abs() < 1e-14);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ZernikeBasis {
    n_functions: usize,
    /// For every azimuthal frequency `m`: the highest `k` used and, for every `k`,
    /// the indices of the cosine (`m ≥ 0`) and sine (`m < 0`) functions.
    ladders: Vec<Ladder>,
    max_order: usize,
}

#[derive(Debug, Clone, PartialEq)]
struct Ladder {
    m: usize,
    /// `rungs[k] = (cosine index, sine index, normalisation)`; `usize::MAX` = not in the family.
    rungs: Vec<(usize, usize, f64)>,
}

impl ZernikeBasis {
    /// The first `n_functions` Zernike polynomials in ANSI order (e.g. 21 or 28 for
    /// complete orders 5 and 6; any count is allowed).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless `1 <= n_functions <= 861` (radial order ≤ 40).
    pub fn new(n_functions: usize) -> Result<Self> {
        let max_n = (MAX_RADIAL_ORDER + 1) * (MAX_RADIAL_ORDER + 2) / 2;
        if n_functions == 0 || n_functions > max_n {
            return Err(Error::invalid("n_functions", n_functions, "must be in 1..=861"));
        }
        let mut ladders: Vec<Ladder> = Vec::new();
        let mut max_order = 0;
        for j in 0..n_functions {
            let (n, m) = Self::ansi_to_nm(j);
            max_order = max_order.max(n);
            let m_abs = m.unsigned_abs();
            let k = (n - m_abs) / 2;
            let norm = if m == 0 {
                ((n + 1) as f64 / std::f64::consts::PI).sqrt()
            } else {
                (2.0 * (n + 1) as f64 / std::f64::consts::PI).sqrt()
            };
            let ladder = match ladders.iter_mut().position(|l| l.m == m_abs) {
                Some(p) => &mut ladders[p],
                None => {
                    ladders.push(Ladder { m: m_abs, rungs: Vec::new() });
                    ladders.last_mut().expect("just pushed")
                }
            };
            if ladder.rungs.len() <= k {
                ladder.rungs.resize(k + 1, (usize::MAX, usize::MAX, norm));
            }
            if m >= 0 {
                ladder.rungs[k].0 = j;
            } else {
                ladder.rungs[k].1 = j;
            }
        }
        ladders.sort_by_key(|l| l.m);
        Ok(Self { n_functions, ladders, max_order })
    }

    /// `(n, m)` of ANSI index `j`.
    pub fn ansi_to_nm(j: usize) -> (usize, isize) {
        let mut n = 0;
        while (n + 1) * (n + 2) / 2 <= j {
            n += 1;
        }
        let m = 2 * j as isize - (n * (n + 2)) as isize;
        (n, m)
    }

    /// Highest radial order `n` in the family.
    pub fn max_order(&self) -> usize {
        self.max_order
    }
}

impl<T: Real> Basis<T> for ZernikeBasis {
    fn n_functions(&self) -> usize {
        self.n_functions
    }

    fn eval_strided(&self, u: Point2<T>, out: &mut [T], stride: usize) {
        // Powers (u + iv)^m = ρ^m (cos mθ + i sin mθ).
        let mut re = [T::zero(); MAX_RADIAL_ORDER + 1];
        let mut im = [T::zero(); MAX_RADIAL_ORDER + 1];
        re[0] = T::one();
        for m in 1..=self.max_order {
            re[m] = re[m - 1] * u.x - im[m - 1] * u.y;
            im[m] = re[m - 1] * u.y + im[m - 1] * u.x;
        }
        let x = T::one() - cst::<T>(2.0) * (u.x * u.x + u.y * u.y);
        for ladder in &self.ladders {
            let a = ladder.m as f64;
            // Jacobi P_k^{(a,0)}(x), three-term recurrence in k.
            let (mut prev, mut cur) = (T::zero(), T::one());
            for (k, &(cos_index, sin_index, norm)) in ladder.rungs.iter().enumerate() {
                if k == 1 {
                    prev = T::one();
                    cur = cst::<T>(a + 1.0) + cst::<T>(a + 2.0) * (x - T::one()) * cst::<T>(0.5);
                } else if k >= 2 {
                    let kf = k as f64;
                    let c = 2.0 * kf + a;
                    let denominator = 2.0 * kf * (kf + a) * (c - 2.0);
                    let next = (cst::<T>((c - 1.0) * c * (c - 2.0)) * x + cst::<T>((c - 1.0) * a * a)) * cur
                        - cst::<T>(2.0 * (kf + a - 1.0) * (kf - 1.0) * c) * prev;
                    prev = cur;
                    cur = next / cst::<T>(denominator);
                }
                let sign = if k % 2 == 0 { norm } else { -norm };
                let radial = cst::<T>(sign) * cur;
                if cos_index != usize::MAX {
                    out[cos_index * stride] = radial * re[ladder.m];
                }
                if sin_index != usize::MAX {
                    out[sin_index * stride] = radial * im[ladder.m];
                }
            }
        }
    }

    fn quadrature_degree(&self) -> usize {
        2 * self.max_order
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// `R_n^m(ρ)` by its explicit factorial sum (fine at low orders).
    fn radial_explicit(n: usize, m: usize, rho: f64) -> f64 {
        let f = |x: usize| (1..=x).map(|i| i as f64).product::<f64>();
        (0..=(n - m) / 2)
            .map(|s| {
                let sign = if s % 2 == 0 { 1.0 } else { -1.0 };
                sign * f(n - s) / (f(s) * f((n + m) / 2 - s) * f((n - m) / 2 - s))
                    * rho.powi((n - 2 * s) as i32)
            })
            .sum()
    }

    #[test]
    fn ansi_indices_round_trip() {
        assert_eq!(ZernikeBasis::ansi_to_nm(0), (0, 0));
        assert_eq!(ZernikeBasis::ansi_to_nm(1), (1, -1));
        assert_eq!(ZernikeBasis::ansi_to_nm(2), (1, 1));
        assert_eq!(ZernikeBasis::ansi_to_nm(4), (2, 0));
        assert_eq!(ZernikeBasis::ansi_to_nm(12), (4, 0));
    }

    #[test]
    fn matches_the_explicit_formula() {
        let basis = ZernikeBasis::new(45).unwrap();
        let mut z = vec![0.0; 45];
        for &(x, y) in &[(0.3f64, -0.4f64), (0.0, 0.0), (-0.9, 0.1), (1.0, 1.0)] {
            basis.eval_into(Point2::new(x, y), &mut z).unwrap();
            let rho = (x * x + y * y).sqrt();
            let theta = f64::atan2(y, x);
            for (j, value) in z.iter().enumerate() {
                let (n, m) = ZernikeBasis::ansi_to_nm(j);
                let ma = m.unsigned_abs();
                let norm = if m == 0 {
                    (n as f64 + 1.0) / std::f64::consts::PI
                } else {
                    2.0 * (n as f64 + 1.0) / std::f64::consts::PI
                }
                .sqrt();
                let angular = if m >= 0 { (ma as f64 * theta).cos() } else { (ma as f64 * theta).sin() };
                let expected = norm * radial_explicit(n, ma, rho) * angular;
                assert_relative_eq!(*value, expected, epsilon = 1e-11, max_relative = 1e-11);
            }
        }
    }

    #[test]
    fn rejects_sizes_out_of_range() {
        assert!(ZernikeBasis::new(0).is_err());
        assert!(ZernikeBasis::new(862).is_err());
        assert!(ZernikeBasis::new(861).is_ok());
    }
}
