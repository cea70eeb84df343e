//! Quadrature on the unit disk, for Gram matrices and continuous norms.

use super::Basis;
use crate::scalar::{cst, Real};
use nalgebra::{DMatrix, Point2};

/// Gauss–Legendre nodes and weights on `[-1, 1]`, computed in `f64` by Newton's method.
pub(crate) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut rule = Vec::with_capacity(n);
    for i in 0..n {
        // Tricomi's initial guess, then Newton on P_n.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut derivative = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 { 1.0 } else { p1 };
            let pn_1 = if n == 0 { 0.0 } else { p0 };
            derivative = n as f64 * (x * pn - pn_1) / (x * x - 1.0);
            let step = pn / derivative;
            x -= step;
            if step.abs() < 1e-16 {
                break;
            }
        }
        rule.push((x, 2.0 / ((1.0 - x * x) * derivative * derivative)));
    }
    rule
}

/// A polar product rule on the unit disk: Gauss–Legendre in the radius (with the
/// Jacobian `ρ`), equally spaced angles.
///
/// `∫_disk f ≈ Σ_q w_q f(x_q)`. [`exact_for_degree(d)`](DiskQuadrature::exact_for_degree)
/// is exact for every polynomial in `(u, v)` of total degree `≤ d`; all weights are positive.
///
/// # Example
/// ```
/// use cloud_dictionary::DiskQuadrature;
/// let q = DiskQuadrature::<f64>::exact_for_degree(4)?;
/// // ∫_disk (u² + v²)² = π / 3
/// let integral: f64 = q.points().iter().zip(q.weights())
///     .map(|(p, w)| w * (p.x * p.x + p.y * p.y).powi(2)).sum();
/// assert!((integral - std::f64::consts::PI / 3.0).abs() < 1e-14);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DiskQuadrature<T: Real> {
    points: Vec<Point2<T>>,
    weights: Vec<T>,
}

impl<T: Real> DiskQuadrature<T> {
    /// The highest degree accepted by [`exact_for_degree`](Self::exact_for_degree)
    /// (about 526,000 nodes).
    pub const MAX_DEGREE: usize = 1024;

    /// The rule exact for polynomials of total degree `degree`.
    ///
    /// # Errors
    /// [`Error::TooLarge`](crate::Error::TooLarge) above [`Self::MAX_DEGREE`].
    pub fn exact_for_degree(degree: usize) -> crate::error::Result<Self> {
        crate::error::check_at_most("degree", degree, Self::MAX_DEGREE)?;
        Ok(Self::rule(degree))
    }

    /// [`exact_for_degree`](Self::exact_for_degree) for a degree known to be in range (a
    /// basis's own, at most a few hundred).
    pub(crate) fn rule(degree: usize) -> Self {
        // In polar form a degree-d polynomial is ρ^a·trig(bθ) with a, b ≤ d; the Jacobian
        // adds one power of ρ, so ⌈(d + 2) / 2⌉ radial nodes and d + 1 angles suffice.
        let n_radial = degree / 2 + 2;
        let n_angular = degree + 1;
        let radial = gauss_legendre(n_radial);
        let mut points = Vec::with_capacity(n_radial * n_angular);
        let mut weights = Vec::with_capacity(n_radial * n_angular);
        let angle_weight = 2.0 * std::f64::consts::PI / n_angular as f64;
        for &(x, w) in &radial {
            let rho = 0.5 * (x + 1.0);
            let radial_weight = 0.5 * w * rho;
            for a in 0..n_angular {
                let theta = angle_weight * a as f64;
                points.push(Point2::new(cst(rho * theta.cos()), cst(rho * theta.sin())));
                weights.push(cst(radial_weight * angle_weight));
            }
        }
        Self { points, weights }
    }

    /// The nodes, inside the unit disk.
    pub fn points(&self) -> &[Point2<T>] {
        &self.points
    }

    /// The weights, one per node, all positive.
    pub fn weights(&self) -> &[T] {
        &self.weights
    }

    /// `W = Phi(Q)ᵀ diag(w) Phi(Q)`: the Gram matrix of `basis` under this rule.
    pub fn gram<B: Basis<T> + ?Sized>(&self, basis: &B) -> DMatrix<T> {
        let n = basis.n_functions();
        let q = self.points.len();
        let mut scaled = DMatrix::zeros(q, n);
        if n > 0 {
            for (i, u) in self.points.iter().enumerate() {
                basis.eval_strided(*u, &mut scaled.as_mut_slice()[i..], q);
            }
        }
        for (mut row, w) in scaled.row_iter_mut().zip(&self.weights) {
            row *= w.sqrt();
        }
        let gram = scaled.tr_mul(&scaled);
        (&gram + gram.transpose()) * cst::<T>(0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in 1..12 {
            let rule = gauss_legendre(n);
            for degree in 0..(2 * n) {
                let integral: f64 = rule.iter().map(|(x, w)| w * x.powi(degree as i32)).sum();
                let exact = if degree % 2 == 1 { 0.0 } else { 2.0 / (degree as f64 + 1.0) };
                assert_relative_eq!(integral, exact, epsilon = 1e-14);
            }
        }
    }

    #[test]
    fn disk_rule_is_exact_for_monomials_up_to_its_degree() {
        // ∫_disk u^(2a) v^(2b) = 2 Γ(a+½) Γ(b+½) / ((2a + 2b + 2) Γ(a+b+1)), via Beta functions;
        // here checked through the recursion-free cases a + b ≤ 3.
        let q = DiskQuadrature::<f64>::exact_for_degree(6).unwrap();
        let integrate = |f: &dyn Fn(f64, f64) -> f64| -> f64 {
            q.points().iter().zip(q.weights()).map(|(p, w)| w * f(p.x, p.y)).sum()
        };
        let pi = std::f64::consts::PI;
        assert_relative_eq!(integrate(&|_, _| 1.0), pi, epsilon = 1e-14);
        assert_relative_eq!(integrate(&|u, _| u * u), pi / 4.0, epsilon = 1e-14);
        assert_relative_eq!(integrate(&|u, v| u * u * v * v), pi / 24.0, epsilon = 1e-14);
        assert_relative_eq!(integrate(&|u, _| u.powi(4)), pi / 8.0, epsilon = 1e-14);
        assert_relative_eq!(integrate(&|u, _| u.powi(6)), 5.0 * pi / 64.0, epsilon = 1e-14);
        assert_relative_eq!(integrate(&|u, v| u.powi(3) * v + u * v.powi(5)), 0.0, epsilon = 1e-14);
        assert!(q.weights().iter().all(|&w| w > 0.0));
        assert!(q.points().iter().all(|p| p.coords.norm() < 1.0));
    }
}
