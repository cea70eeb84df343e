//! Local frames: the canonical PCA frame of a patch and the map between world and patch
//! coordinates.
//!
//! Sits between patch extraction (which gathers the points) and the dictionary (which
//! sees the 2-D grid `G` and the heights `w`).

use crate::scalar::{cst, Real};
use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};

/// How the sign of a patch normal is fixed.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum NormalOrientation<T: Real> {
    /// Intrinsic rule (the default): the normal points to the patch's convex side, so that
    /// heights fall away from the centre, `Σ w_i ρ_i² ≤ 0` (`ρ_i` the in-plane distance to
    /// the centre): every patch is seen as a bump rather than a dip. Invariant under rigid
    /// motions and reordering; arbitrary (but deterministic) on flat or saddle patches,
    /// where the statistic vanishes.
    #[default]
    Convex,
    /// The normal points toward this viewpoint (e.g. the scanner position):
    /// `n · (viewpoint − centroid) ≥ 0`.
    Toward(Point3<T>),
    /// The normal agrees with the sum of these per-point normals over the patch (one per
    /// cloud point, any length).
    Normals(Vec<Vector3<T>>),
}

/// Why a neighbourhood yields no frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Degeneracy {
    /// Fewer points than the documented minimum.
    TooFewPoints {
        /// Points found.
        found: usize,
        /// Points required.
        required: usize,
    },
    /// All points coincide (no spread at all).
    ZeroSpread,
    /// The points lie on a line: the second principal variance is below `1e-12` of the first.
    Collinear,
}

/// A patch frame: `x = origin + R (r u, r v, r w)` maps patch coordinates `(u, v, w)`
/// (divided by the radius `r`) to world coordinates.
///
/// Columns of `R` are the in-plane axes `e1`, `e2` and the normal `n` (right-handed:
/// `e2 = n × e1`). The origin lies in the fitted plane, at the projection of the patch
/// centre, so every in-plane coordinate satisfies `|(u, v)| ≤ 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame<T: Real> {
    /// The origin of patch coordinates (in the plane through the centroid).
    pub origin: Point3<T>,
    /// Columns `e1, e2, n`.
    pub rotation: Rotation3<T>,
    /// The patch radius `r` that divides every coordinate.
    pub radius: T,
}

impl<T: Real> LocalFrame<T> {
    /// `(u, v, w) = Rᵀ (p − origin) / r`.
    pub fn to_local(&self, p: &Point3<T>) -> Point3<T> {
        Point3::from(self.rotation.inverse_transform_vector(&(p - self.origin)) / self.radius)
    }

    /// `origin + R (r u, r v, r w)`.
    pub fn to_world(&self, local: &Point3<T>) -> Point3<T> {
        self.origin + self.rotation * (local.coords * self.radius)
    }

    /// The unit normal `n`.
    pub fn normal(&self) -> Vector3<T> {
        self.rotation.matrix().column(2).into_owned()
    }
}

/// Relative gap `(λ1 − λ2)/λ1` below which the two in-plane principal directions count as
/// equal; the first axis then follows the in-plane third-moment vector instead.
pub const ISOTROPY_TOLERANCE: f64 = 1e-3;

/// Fits the canonical frame of the points `indices` of `points`, centred at `centre`.
///
/// 1. Centroid `μ` and covariance; eigenvectors sorted by eigenvalue, largest first; the
///    normal `n` is the smallest, its sign fixed by `orientation` (default: toward the
///    convex side).
/// 2. First axis `e1`: the largest eigenvector. When the two in-plane eigenvalues are
///    nearly equal (relative gap below [`ISOTROPY_TOLERANCE`]) the PCA direction is
///    arbitrary, so `e1` is taken along the in-plane third-moment vector
///    `t = Σ ρ_i² (u_i, v_i)` instead; if `t` vanishes too (a rotationally symmetric
///    patch) no canonical in-plane direction exists and the solver's vector is kept.
/// 3. Sign of `e1`: the third moment `Σ u_i³ ≥ 0`. Then `e2 = n × e1`.
/// 4. Origin: the centre projected onto the plane through `μ`.
///
/// With `orientation` `None`, steps 1–3 keep the eigen-solver's axes as they come (no sign
/// or in-plane rule: not invariant, for comparisons only).
pub(crate) fn fit_frame<T: Real>(
    points: &[Point3<T>],
    indices: &[usize],
    centre: &Point3<T>,
    radius: T,
    orientation: Option<&NormalOrientation<T>>,
) -> Result<LocalFrame<T>, Degeneracy> {
    let count = cst::<T>(indices.len() as f64);
    let centroid = indices.iter().fold(Vector3::zeros(), |acc, &i| acc + points[i].coords) / count;
    let mut covariance = Matrix3::zeros();
    for &i in indices {
        let d = points[i].coords - centroid;
        covariance += d * d.transpose();
    }
    covariance /= count;
    let eigen = covariance.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| {
        eigen.eigenvalues[b].partial_cmp(&eigen.eigenvalues[a]).unwrap_or(std::cmp::Ordering::Equal)
    });
    let (l1, l2) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    let scale2 = radius * radius;
    if l1 <= scale2 * cst::<T>(1e-24) {
        return Err(Degeneracy::ZeroSpread);
    }
    if l2 <= l1 * cst::<T>(1e-12) {
        return Err(Degeneracy::Collinear);
    }
    let axis = |k: usize| -> Vector3<T> { eigen.eigenvectors.column(order[k]).into_owned().normalize() };
    let (mut e1, e2_pca, mut n) = (axis(0), axis(1), axis(2));
    let centroid = Point3::from(centroid);

    // The origin does not depend on the normal's sign.
    let offset = centre - centroid;
    let origin = centre - n * offset.dot(&n);
    let Some(orientation) = orientation else {
        let e2 = n.cross(&e1);
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[e1, e2, n]));
        return Ok(LocalFrame { origin, rotation, radius });
    };
    if normal_needs_flip(points, indices, centroid, origin, n, orientation) {
        n = -n;
    }
    // In-plane axes, relative to the projected centre.
    if (l1 - l2) <= l1 * cst::<T>(ISOTROPY_TOLERANCE) {
        e1 = isotropic_axis(points, indices, origin, n, e2_pca, radius);
    }
    let m3 = indices.iter().fold(T::zero(), |acc, &i| {
        let u = (points[i] - origin).dot(&e1);
        acc + u * u * u
    });
    if m3 < T::zero() {
        e1 = -e1;
    }
    let e2 = n.cross(&e1);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[e1, e2, n]));
    Ok(LocalFrame { origin, rotation, radius })
}

/// Whether the PCA normal `n` must be flipped to follow `orientation`.
fn normal_needs_flip<T: Real>(
    points: &[Point3<T>],
    indices: &[usize],
    centroid: Point3<T>,
    origin: Point3<T>,
    n: Vector3<T>,
    orientation: &NormalOrientation<T>,
) -> bool {
    match orientation {
        NormalOrientation::Convex => {
            let bending = indices.iter().fold(T::zero(), |acc, &i| {
                let w = (points[i] - centroid).dot(&n);
                let d = points[i] - origin;
                let rho2 = d.norm_squared() - d.dot(&n) * d.dot(&n);
                acc + w * rho2
            });
            bending > T::zero()
        }
        NormalOrientation::Toward(view) => (view - centroid).dot(&n) < T::zero(),
        NormalOrientation::Normals(normals) => {
            let sum = indices.iter().filter_map(|&i| normals.get(i)).fold(Vector3::zeros(), |a, v| a + v);
            sum.dot(&n) < T::zero()
        }
    }
}

/// The first axis of a patch whose in-plane variances are nearly equal: along the in-plane
/// third-moment vector `t = Σ ρ_i² (u_i, v_i)`, or (if `t` vanishes) `e2_pca × n`.
fn isotropic_axis<T: Real>(
    points: &[Point3<T>],
    indices: &[usize],
    origin: Point3<T>,
    n: Vector3<T>,
    e2_pca: Vector3<T>,
    radius: T,
) -> Vector3<T> {
    let t = indices.iter().fold(Vector3::zeros(), |acc, &i| {
        let d = points[i] - origin;
        let planar = d - n * d.dot(&n);
        acc + planar * planar.norm_squared()
    });
    let count = cst::<T>(indices.len() as f64);
    if t.norm() > cst::<T>(1e-9) * radius * radius * radius * count {
        t.normalize()
    } else {
        e2_pca.cross(&n).normalize()
    }
}

/// Patch coordinates of `p` split into the grid point `(u, v)` and the height `w`.
#[inline]
pub(crate) fn split_local<T: Real>(frame: &LocalFrame<T>, p: &Point3<T>) -> (Point2<T>, T) {
    let l = frame.to_local(p);
    (Point2::new(l.x, l.y), l.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn frames_are_proper_rotations_and_round_trip() {
        let points: Vec<Point3<f64>> = (0..40)
            .map(|i| {
                let (x, y) = ((i % 7) as f64 * 0.1 - 0.3, (i / 7) as f64 * 0.07 - 0.2);
                Point3::new(x, y, 0.3 * x * x + 0.1 * y + 0.05 * x * y * y)
            })
            .collect();
        let indices: Vec<usize> = (0..40).collect();
        let frame = fit_frame(&points, &indices, &points[17], 0.6, Some(&NormalOrientation::Convex)).unwrap();
        let r = frame.rotation.matrix();
        assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-12);
        assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-12);
        for p in &points {
            assert_relative_eq!(frame.to_world(&frame.to_local(p)), *p, epsilon = 1e-14);
            let (uv, _) = split_local(&frame, p);
            assert!(uv.coords.norm() <= 1.0 + 1e-12 || (p - points[17]).norm() > 0.6);
        }
        // The centre itself sits at (0, 0) in the plane.
        let (uv, _) = split_local(&frame, &points[17]);
        assert_relative_eq!(uv.coords.norm(), 0.0, epsilon = 1e-14);
    }

    #[test]
    fn degenerate_neighbourhoods_are_named() {
        let same = vec![Point3::new(1.0, 2.0, 3.0); 10];
        let idx: Vec<usize> = (0..10).collect();
        let o = NormalOrientation::Convex;
        assert_eq!(fit_frame(&same, &idx, &same[0], 1.0, Some(&o)), Err(Degeneracy::ZeroSpread));
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0)).collect();
        assert_eq!(fit_frame(&line, &idx, &line[0], 1.0, Some(&o)), Err(Degeneracy::Collinear));
    }

    #[test]
    fn orientation_rules_fix_the_normal_sign() {
        // A cap of the unit sphere around the north pole: the convex side is +z.
        let points: Vec<Point3<f64>> = (0..60)
            .map(|i| {
                let (t, rho) = (i as f64 * 2.399, 0.05 + 0.4 * ((i % 10) as f64 / 10.0));
                Point3::new(rho * t.cos(), rho * t.sin(), (1.0 - rho * rho).sqrt())
            })
            .collect();
        let idx: Vec<usize> = (0..60).collect();
        let up = fit_frame(&points, &idx, &points[0], 0.5, Some(&NormalOrientation::Convex)).unwrap();
        assert!(up.normal().z > 0.9);
        let down =
            fit_frame(&points, &idx, &points[0], 0.5, Some(&NormalOrientation::Toward(Point3::origin())))
                .unwrap();
        assert!(down.normal().z < -0.9);
        let normals: Vec<Vector3<f64>> = points.iter().map(|p| -p.coords).collect();
        let given =
            fit_frame(&points, &idx, &points[0], 0.5, Some(&NormalOrientation::Normals(normals))).unwrap();
        assert!(given.normal().z < -0.9);
    }
}
