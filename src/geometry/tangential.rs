//! Tangential relaxation: points slide along their surface toward an even spacing.
//!
//! A denoiser that corrects only the normal coordinate keeps the tangential noise: points
//! clump and leave gaps although each lies on the surface, which costs Chamfer and
//! coverage scores. A few steps of short-range repulsion in each point's tangent plane
//! even the spacing out. Callers pass a mobility per point: points near an open boundary,
//! where repulsion would push them outward off the surface, get a low one
//! ([`patch_mobility`]). Moved points are off the surface by a second-order amount; the
//! denoiser re-projects them onto its fitted patch surfaces afterwards.

use crate::error::{check_at_most, check_count, check_finite, Error, Result};
use crate::geometry::grid::CellGrid;
use crate::geometry::Patch;
use crate::geometry::PointCloud;
use crate::scalar::{cst, to_f64, Real};
use crate::support::parallel::map_indices;
use nalgebra::{Point3, Vector3};

/// Parameters of [`relax_tangentially`].
///
/// | field | meaning | default |
/// |---|---|---|
/// | `iterations` | relaxation steps | 2 |
/// | `step` | fraction of the repulsion applied per step, `[0, 1]` | 0.3 |
/// | `kernel_width` | repulsion range in units of the point spacing, `> 0` | 1 |
/// | `neighbours` | neighbours that repel a point, `≥ 1` | 8 |
/// | `boundary_guard` | mean patch offset at which a point stops moving ([`patch_mobility`]), `> 0` | 0.3 |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxParams {
    /// Relaxation steps.
    pub iterations: usize,
    /// Fraction of the repulsion displacement applied per step.
    pub step: f64,
    /// Width of the Gaussian repulsion kernel, in units of the point spacing.
    pub kernel_width: f64,
    /// Nearest neighbours that repel a point.
    pub neighbours: usize,
    /// Offset of a patch's mean grid point from its centre (patch units) at which the
    /// centre point counts as on a boundary and stops moving.
    pub boundary_guard: f64,
}

impl Default for RelaxParams {
    fn default() -> Self {
        Self { iterations: 2, step: 0.3, kernel_width: 1.0, neighbours: 8, boundary_guard: 0.3 }
    }
}

impl RelaxParams {
    /// The most relaxation steps accepted.
    pub const MAX_ITERATIONS: usize = 100;

    /// Neighbours farther than this many kernel widths do not repel (their weight would be
    /// below `e⁻⁹`): a step moves a point by at most `step · 3 · kernel_width · spacing`
    /// and reads nothing beyond that range, so the relaxation is local.
    pub const REACH_IN_WIDTHS: f64 = 3.0;

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a step outside `[0, 1]`, a kernel width or boundary
    /// guard that is not finite and positive, or no neighbours; [`Error::TooLarge`] for more
    /// than [`Self::MAX_ITERATIONS`] steps or [`Neighbourhood::MAX_NEIGHBOURS`](crate::geometry::Neighbourhood::MAX_NEIGHBOURS) neighbours.
    pub fn validate(&self) -> Result<()> {
        check_at_most("iterations", self.iterations, Self::MAX_ITERATIONS)?;
        check_count("neighbours", self.neighbours, crate::geometry::Neighbourhood::MAX_NEIGHBOURS)?;
        if !(self.step.is_finite() && (0.0..=1.0).contains(&self.step)) {
            return Err(Error::invalid("step", self.step, "must be in [0, 1]"));
        }
        if !(self.kernel_width.is_finite() && self.kernel_width > 0.0) {
            return Err(Error::invalid("kernel_width", self.kernel_width, "must be finite and > 0"));
        }
        if !(self.boundary_guard.is_finite() && self.boundary_guard > 0.0) {
            return Err(Error::invalid("boundary_guard", self.boundary_guard, "must be finite and > 0"));
        }
        Ok(())
    }
}

/// How freely the centre point of `patch` may move: `1 − |ḡ| / guard`, clamped to
/// `[0, 1]`, with `ḡ` the mean grid point of the patch. Inside a surface the patch's points
/// surround its centre and `ḡ ≈ 0`; at an open boundary they lie on one side (`|ḡ| ≈ 0.42`
/// for a half disk), so the point stays where it is.
pub fn patch_mobility<T: Real>(patch: &Patch<T>, guard: T) -> T {
    mobility_at_offset(grid_offset(patch), guard)
}

/// `|ḡ|`, the distance of a patch's mean grid point from its centre (patch units).
pub(crate) fn grid_offset<T: Real>(patch: &Patch<T>) -> T {
    let n = cst::<T>(patch.n_points().max(1) as f64);
    let mean = patch.grid.iter().fold(nalgebra::Vector2::zeros(), |a, g| a + g.coords) / n;
    mean.norm()
}

/// The [`patch_mobility`] of a patch whose mean grid point is `offset` from its centre.
pub(crate) fn mobility_at_offset<T: Real>(offset: T, guard: T) -> T {
    (T::one() - offset / guard).max(T::zero()).min(T::one())
}

/// Moves every point within its tangent plane (normal `normals[i]`) away from its
/// `neighbours` nearest points within [`RelaxParams::REACH_IN_WIDTHS`] kernel widths, weighted by `exp(−(d / (kernel_width · spacing))²)`, by
/// `step · mobility[i]` of the weighted mean offset, `iterations` times. Every step moves
/// all points from the previous positions (the result does not depend on the order or on
/// threads).
///
/// # Example
/// ```
/// use cloud_dictionary::geometry::{relax_tangentially, RelaxParams};
/// use nalgebra::{Point3, Vector3};
/// // A clump of three points on a line of evenly spaced points in the plane z = 0.
/// let mut points: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
/// points[5].x = 4.3;
/// let normals = vec![Vector3::z(); 10];
/// let relaxed = relax_tangentially(&points, &normals, &[1.0; 10], 1.0, &RelaxParams::default())?;
/// assert!(relaxed[5].x > 4.3); // pushed away from its close neighbour at 4
/// assert!(relaxed.iter().all(|p| p.z == 0.0)); // and never off the plane
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
///
/// # Errors
/// [`Error::DimensionMismatch`] unless `normals` and `mobility` have one entry per point;
/// [`Error::Empty`] for no points; [`Error::NonFinite`] for non-finite points or normals;
/// [`Error::InvalidParameter`] for a mobility outside `[0, 1]`, a spacing that is not
/// finite and positive, or invalid [`RelaxParams`].
pub fn relax_tangentially<T: Real>(
    points: &[Point3<T>],
    normals: &[Vector3<T>],
    mobility: &[T],
    spacing: T,
    params: &RelaxParams,
) -> Result<Vec<Point3<T>>> {
    params.validate()?;
    for (what, len) in [("normals vs points", normals.len()), ("mobility vs points", mobility.len())] {
        if len != points.len() {
            return Err(Error::DimensionMismatch { what, expected: points.len(), found: len });
        }
    }
    check_finite("normals", normals.iter().flat_map(|n| n.iter()))?;
    if let Some(&m) = mobility.iter().find(|&&m| !(m >= T::zero() && m <= T::one())) {
        return Err(Error::invalid("mobility", m, "must be in [0, 1]"));
    }
    if !(spacing.is_finite() && spacing > T::zero()) {
        return Err(Error::invalid("spacing", spacing, "must be finite and > 0"));
    }
    let width = spacing * cst::<T>(params.kernel_width);
    let reach = width * cst::<T>(RelaxParams::REACH_IN_WIDTHS);
    let step = cst::<T>(params.step);
    let unit_normals: Vec<Vector3<T>> = normals
        .iter()
        .map(|n| n.try_normalize(T::default_epsilon()).unwrap_or_else(Vector3::zeros))
        .collect();
    let mut current = points.to_vec();
    for _ in 0..params.iterations {
        let cloud = PointCloud::new(current)?;
        let pts = cloud.points();
        // Balls of the reach, found in a grid of cells that size (the same neighbours).
        let grid = CellGrid::new(pts, to_f64(reach));
        let moved = |i: usize| -> Point3<T> {
            let p = pts[i];
            if mobility[i] <= T::zero() {
                return p;
            }
            let (mut offset, mut total) = (Vector3::zeros(), T::zero());
            // The neighbours within reach (a ball query; a hair wider, so that the filter
            // below decides exactly as it does on the plain k-nearest list).
            let ball = reach * cst::<T>(1.0 + 1e-9);
            for (j, d) in cloud.nearest_within_using(grid.as_ref(), &p, params.neighbours + 1, ball) {
                if j != i && d <= reach {
                    let w = (-(d / width) * (d / width)).exp();
                    offset += (pts[j] - p) * w;
                    total += w;
                }
            }
            if total <= T::zero() {
                return p;
            }
            let n = unit_normals[i];
            let away = -offset / total;
            p + (away - n * away.dot(&n)) * (step * mobility[i])
        };
        current = map_indices(pts.len(), moved);
    }
    Ok(current)
}

/// [`relax_tangentially`] of `points` (one per cloud point), each point moving in the
/// tangent plane of the patch centred on it with that patch's [`patch_mobility`]; points
/// that centre no patch stay put.
///
/// # Errors
/// As [`relax_tangentially`], and [`Error::DimensionMismatch`] for a patch centre outside
/// `points`.
pub fn relax_along_patches<T: Real>(
    points: &[Point3<T>],
    patches: &[Patch<T>],
    spacing: T,
    params: &RelaxParams,
) -> Result<Vec<Point3<T>>> {
    let centred = patches.iter().map(|p| (p.centre, p.frame.normal(), grid_offset(p)));
    let (normals, mobility) = centre_motion(points.len(), centred, cst(params.boundary_guard))?;
    relax_tangentially(points, &normals, &mobility, spacing, params)
}

/// The normal and mobility ([`patch_mobility`] with `guard`) of the patch centred on each
/// of `n_points` points, from each patch's `(centre, normal, grid offset)` (zero for points
/// that centre no patch).
///
/// # Errors
/// [`Error::DimensionMismatch`] for a patch centre outside the points.
pub(crate) fn centre_motion<T: Real>(
    n_points: usize,
    patches: impl IntoIterator<Item = (usize, Vector3<T>, T)>,
    guard: T,
) -> Result<(Vec<Vector3<T>>, Vec<T>)> {
    let mut normals = vec![Vector3::zeros(); n_points];
    let mut mobility = vec![T::zero(); n_points];
    for (centre, normal, offset) in patches {
        if centre >= n_points {
            let (expected, found) = (n_points, centre);
            return Err(Error::DimensionMismatch { what: "patch centre vs points", expected, found });
        }
        normals[centre] = normal;
        mobility[centre] = mobility_at_offset(offset, guard);
    }
    Ok((normals, mobility))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CentreStrategy, PatchExtractor, PatchParams};
    use crate::support::rng::Rng;

    #[test]
    fn relaxation_evens_out_a_jittered_grid_and_stays_in_the_plane() {
        let mut rng = Rng::new(3);
        let points: Vec<Point3<f64>> = (0..900)
            .map(|i| {
                let (x, y) = ((i % 30) as f64, (i / 30) as f64);
                Point3::new(x + 0.35 * rng.normal(), y + 0.35 * rng.normal(), 0.0)
            })
            .collect();
        // Coverage: mean squared distance from probes on a fine grid (inside the sampled
        // square) to the nearest point; clumps and gaps raise it.
        let coverage = |pts: &[Point3<f64>]| {
            let cloud = PointCloud::new(pts.to_vec()).unwrap();
            let probes: Vec<Point3<f64>> = (0..10_000)
                .map(|i| Point3::new(5.0 + 0.19 * (i % 100) as f64, 5.0 + 0.19 * (i / 100) as f64, 0.0))
                .collect();
            probes.iter().map(|q| cloud.nearest(q, 1)[0].1.powi(2)).sum::<f64>() / probes.len() as f64
        };
        let normals = vec![Vector3::z(); points.len()];
        let params = RelaxParams { iterations: 3, ..Default::default() };
        let relaxed = relax_tangentially(&points, &normals, &vec![1.0; 900], 1.0, &params).unwrap();
        assert!(relaxed.iter().all(|p| p.z.abs() < 1e-15));
        let (before, after) = (coverage(&points), coverage(&relaxed));
        assert!(after < 0.9 * before, "coverage {before} -> {after}");
        // Mobility 0 pins every point.
        let pinned = relax_tangentially(&points, &normals, &vec![0.0; 900], 1.0, &params).unwrap();
        assert_eq!(pinned, points);
    }

    #[test]
    fn boundary_points_get_low_mobility() {
        let points: Vec<Point3<f64>> =
            (0..400).map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0)).collect();
        let cloud = PointCloud::new(points).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(3.0))
            .unwrap()
            .extract(&cloud, &CentreStrategy::Given(vec![210, 200, 0]))
            .unwrap();
        let m: Vec<f64> = set.patches.iter().map(|p| patch_mobility(p, 0.3)).collect();
        assert!(m[0] > 0.9, "interior {m:?}");
        assert!(m[1] < 0.1 && m[2] < 0.1, "edge and corner {m:?}");
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let points = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let normals = vec![Vector3::z(); 2];
        let ok = RelaxParams::default();
        assert!(relax_tangentially(&points, &normals[..1], &[1.0; 2], 1.0, &ok).is_err());
        assert!(relax_tangentially(&points, &normals, &[1.0; 1], 1.0, &ok).is_err());
        assert!(relax_tangentially(&points, &normals, &[1.5, 1.0], 1.0, &ok).is_err());
        assert!(relax_tangentially(&points, &normals, &[1.0; 2], 0.0, &ok).is_err());
        assert!(
            relax_tangentially(&points, &[Vector3::new(f64::NAN, 0.0, 1.0); 2], &[1.0; 2], 1.0, &ok).is_err()
        );
        assert!(relax_tangentially(&[], &[], &[], 1.0, &ok).is_err());
        for bad in [
            RelaxParams { step: 1.5, ..ok },
            RelaxParams { kernel_width: 0.0, ..ok },
            RelaxParams { neighbours: 0, ..ok },
            RelaxParams { boundary_guard: f64::NAN, ..ok },
        ] {
            assert!(relax_tangentially(&points, &normals, &[1.0; 2], 1.0, &bad).is_err());
        }
    }

    #[test]
    fn only_patch_centres_move_along_their_patches() {
        let points: Vec<Point3<f64>> =
            (0..400).map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0)).collect();
        let mut jittered = points.clone();
        jittered[210].x += 0.4;
        let cloud = PointCloud::new(jittered.clone()).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(3.0))
            .unwrap()
            .extract(&cloud, &CentreStrategy::Given(vec![210]))
            .unwrap();
        let params = RelaxParams::default();
        let moved = relax_along_patches(&jittered, &set.patches, 1.0, &params).unwrap();
        assert!(moved[210].x < jittered[210].x, "the jittered centre moves back");
        assert!(moved.iter().enumerate().all(|(i, p)| i == 210 || *p == jittered[i]), "others stay");
        assert!(matches!(
            relax_along_patches(&jittered[..100], &set.patches, 1.0, &params),
            Err(Error::DimensionMismatch { .. })
        ));
    }
}
