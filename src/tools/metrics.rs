//! Quality metrics for denoised clouds, against clean points or a triangle mesh.
//!
//! All metrics work in `f64` and report *squared* distances averaged over points, the
//! convention of the Cloud Dictionary paper and of the shared benchmark's scorer:
//!
//! - [`chamfer`]: `mean_a d(a, B)² + mean_b d(b, A)²` (nearest-neighbour distances, both ways);
//! - [`one_sided`]: `mean_c d(c, Out)²` over clean points `c` (the paper's error);
//! - [`TriangleMesh::mean_squared_distance`]: `mean_p d(p, mesh)²`, exact point-to-triangle
//!   distances (the benchmark's `p2f`).

use crate::error::{check_finite, Error, Result};
use nalgebra::{Point3, Vector3};
use rstar::{primitives::GeomWithData, PointDistance, RTree, RTreeObject, AABB};

/// `d(p, Q)²` for every `p` in `from`, `Q` = `to`, by an R*-tree over `to`.
///
/// # Errors
/// [`Error::Empty`] if `to` is empty; [`Error::NonFinite`] for a non-finite coordinate.
pub fn nearest_squared_distances(from: &[Point3<f64>], to: &[Point3<f64>]) -> Result<Vec<f64>> {
    if to.is_empty() {
        return Err(Error::Empty { what: "reference points" });
    }
    check_finite("points", from.iter().chain(to).flat_map(|p| p.coords.iter()))?;
    let tree = RTree::bulk_load(to.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>());
    Ok(from
        .iter()
        .map(|p| {
            tree.nearest_neighbor(&[p.x, p.y, p.z]).map_or(f64::INFINITY, |q| q.distance_2(&[p.x, p.y, p.z]))
        })
        .collect())
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// Chamfer distance `mean_a d(a, B)² + mean_b d(b, A)²`.
///
/// # Errors
/// [`Error::Empty`] if either set is empty; [`Error::NonFinite`] for non-finite coordinates.
///
/// # Example
/// ```
/// use cloud_dictionary::metrics::chamfer;
/// use nalgebra::Point3;
/// let a = [Point3::new(0.0, 0.0, 0.0)];
/// let b = [Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 2.0, 0.0)];
/// assert_eq!(chamfer(&a, &b)?, 1.0 + (1.0 + 4.0) / 2.0);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub fn chamfer(a: &[Point3<f64>], b: &[Point3<f64>]) -> Result<f64> {
    if a.is_empty() {
        return Err(Error::Empty { what: "points" });
    }
    Ok(mean(&nearest_squared_distances(a, b)?) + mean(&nearest_squared_distances(b, a)?))
}

/// The paper's error: mean over `clean` points of the squared distance to the nearest
/// `output` point.
///
/// # Errors
/// As [`chamfer`].
pub fn one_sided(clean: &[Point3<f64>], output: &[Point3<f64>]) -> Result<f64> {
    if clean.is_empty() {
        return Err(Error::Empty { what: "clean points" });
    }
    Ok(mean(&nearest_squared_distances(clean, output)?))
}

/// A triangle of a mesh, in the R*-tree over triangles.
struct Triangle {
    corners: [Vector3<f64>; 3],
}

impl RTreeObject for Triangle {
    type Envelope = AABB<[f64; 3]>;
    fn envelope(&self) -> Self::Envelope {
        let [a, b, c] = &self.corners;
        AABB::from_corners(
            [a.x.min(b.x).min(c.x), a.y.min(b.y).min(c.y), a.z.min(b.z).min(c.z)],
            [a.x.max(b.x).max(c.x), a.y.max(b.y).max(c.y), a.z.max(b.z).max(c.z)],
        )
    }
}

impl PointDistance for Triangle {
    fn distance_2(&self, point: &[f64; 3]) -> f64 {
        let p = Vector3::new(point[0], point[1], point[2]);
        (closest_point_on_triangle(&p, &self.corners) - p).norm_squared()
    }
}

/// The closest point of triangle `abc` to `p` (Ericson, *Real-Time Collision Detection*,
/// 5.1.5: Voronoi regions of vertices, edges and face).
pub fn closest_point_on_triangle(p: &Vector3<f64>, [a, b, c]: &[Vector3<f64>; 3]) -> Vector3<f64> {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denominator = va + vb + vc;
    if denominator.abs() <= f64::MIN_POSITIVE {
        // A degenerate (zero-area) triangle: the nearest of its corners.
        return *[a, b, c]
            .into_iter()
            .min_by(|x, y| (*x - p).norm_squared().total_cmp(&(*y - p).norm_squared()))
            .unwrap_or(a);
    }
    let (v, w) = (vb / denominator, vc / denominator);
    a + ab * v + ac * w
}

/// A triangle mesh with an R*-tree over its triangles, for exact point-to-surface
/// distances.
pub struct TriangleMesh {
    tree: RTree<GeomWithData<Triangle, usize>>,
    n_triangles: usize,
}

impl std::fmt::Debug for TriangleMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriangleMesh").field("n_triangles", &self.n_triangles).finish()
    }
}

impl TriangleMesh {
    /// A mesh from vertices and triangles (vertex indices).
    ///
    /// # Errors
    /// [`Error::Empty`] for no triangles; [`Error::NonFinite`] for non-finite vertices;
    /// [`Error::DimensionMismatch`] for a triangle index outside the vertices.
    pub fn new(vertices: &[Point3<f64>], triangles: &[[usize; 3]]) -> Result<Self> {
        if triangles.is_empty() {
            return Err(Error::Empty { what: "mesh triangles" });
        }
        check_finite("mesh vertices", vertices.iter().flat_map(|p| p.coords.iter()))?;
        if let Some(&bad) = triangles.iter().flatten().find(|&&i| i >= vertices.len()) {
            return Err(Error::DimensionMismatch {
                what: "triangle index vs vertices",
                expected: vertices.len(),
                found: bad,
            });
        }
        let items = triangles
            .iter()
            .enumerate()
            .map(|(k, t)| {
                GeomWithData::new(
                    Triangle {
                        corners: [vertices[t[0]].coords, vertices[t[1]].coords, vertices[t[2]].coords],
                    },
                    k,
                )
            })
            .collect();
        Ok(Self { tree: RTree::bulk_load(items), n_triangles: triangles.len() })
    }

    /// Number of triangles.
    pub fn n_triangles(&self) -> usize {
        self.n_triangles
    }

    /// `d(p, mesh)²` for every point.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite point.
    pub fn squared_distances(&self, points: &[Point3<f64>]) -> Result<Vec<f64>> {
        check_finite("points", points.iter().flat_map(|p| p.coords.iter()))?;
        Ok(points
            .iter()
            .map(|p| {
                let q = [p.x, p.y, p.z];
                self.tree.nearest_neighbor(&q).map_or(f64::INFINITY, |t| t.distance_2(&q))
            })
            .collect())
    }

    /// `mean_p d(p, mesh)²` (the benchmark's point-to-surface error).
    ///
    /// # Errors
    /// [`Error::Empty`] for no points; [`Error::NonFinite`] for a non-finite point.
    pub fn mean_squared_distance(&self, points: &[Point3<f64>]) -> Result<f64> {
        if points.is_empty() {
            return Err(Error::Empty { what: "points" });
        }
        Ok(mean(&self.squared_distances(points)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::rng::Rng;

    fn random_points(rng: &mut Rng, n: usize) -> Vec<Point3<f64>> {
        (0..n).map(|_| Point3::new(rng.normal(), rng.normal(), rng.normal())).collect()
    }

    #[test]
    fn nearest_neighbours_match_brute_force() {
        let mut rng = Rng::new(1);
        let (a, b) = (random_points(&mut rng, 200), random_points(&mut rng, 150));
        let fast = nearest_squared_distances(&a, &b).unwrap();
        for (p, d) in a.iter().zip(&fast) {
            let brute = b.iter().map(|q| (p - q).norm_squared()).fold(f64::INFINITY, f64::min);
            assert!((brute - d).abs() < 1e-12);
        }
        let cd = chamfer(&a, &b).unwrap();
        assert!((cd - (mean(&fast) + mean(&nearest_squared_distances(&b, &a).unwrap()))).abs() < 1e-12);
        assert!(chamfer(&a, &[]).is_err());
    }

    /// Brute-force point-to-triangle distance: dense barycentric sampling refined around
    /// the best sample.
    fn brute_triangle(p: &Vector3<f64>, t: &[Vector3<f64>; 3]) -> f64 {
        let mut best = f64::INFINITY;
        let steps = 400;
        for i in 0..=steps {
            for j in 0..=(steps - i) {
                let (u, v) = (i as f64 / steps as f64, j as f64 / steps as f64);
                let q = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
                best = best.min((q - p).norm_squared());
            }
        }
        best
    }

    #[test]
    fn point_to_triangle_matches_brute_force_in_every_region() {
        let mut rng = Rng::new(2);
        for _ in 0..60 {
            let t = [0, 1, 2].map(|_| Vector3::new(rng.normal(), rng.normal(), rng.normal()));
            let p = Vector3::new(2.0 * rng.normal(), 2.0 * rng.normal(), 2.0 * rng.normal());
            let exact = (closest_point_on_triangle(&p, &t) - p).norm_squared();
            let brute = brute_triangle(&p, &t);
            assert!(exact <= brute + 1e-12, "{exact} > {brute}");
            assert!(brute - exact < 1e-3 * (1.0 + brute), "{exact} vs {brute}");
        }
    }

    #[test]
    fn mesh_distances_match_brute_force_over_triangles() {
        let mut rng = Rng::new(3);
        let vertices = random_points(&mut rng, 30);
        let triangles: Vec<[usize; 3]> =
            (0..40).map(|_| [rng.below(30), rng.below(30), rng.below(30)]).collect();
        let mesh = TriangleMesh::new(&vertices, &triangles).unwrap();
        let points = random_points(&mut rng, 50);
        let fast = mesh.squared_distances(&points).unwrap();
        for (p, d) in points.iter().zip(&fast) {
            let brute = triangles
                .iter()
                .map(|t| {
                    let c = [vertices[t[0]].coords, vertices[t[1]].coords, vertices[t[2]].coords];
                    (closest_point_on_triangle(&p.coords, &c) - p.coords).norm_squared()
                })
                .fold(f64::INFINITY, f64::min);
            assert!((brute - d).abs() < 1e-12, "{brute} vs {d}");
        }
        assert!(TriangleMesh::new(&vertices, &[[0, 1, 30]]).is_err());
        assert!(TriangleMesh::new(&vertices, &[]).is_err());
    }
}
