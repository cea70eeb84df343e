//! Synthetic data generated in code with a seed: surfaces with exact ground truth (the
//! crate's default input for examples, tests and benchmarks), random patch grids and
//! planted sparse codes.

use crate::support::rng::Rng;
use nalgebra::{Point2, Point3, Vector3};

/// A sphere with bumps and fine ridges: the radius in direction `d` (a unit vector) is
/// `1 + 0.05 sin(7x) sin(5y) sin(6z) + 0.015 sin(18(x + y))`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BumpySphere;

impl BumpySphere {
    /// The radius in direction `d` (unit vector).
    pub fn radius(&self, d: &Vector3<f64>) -> f64 {
        1.0 + 0.05 * (7.0 * d.x).sin() * (5.0 * d.y).sin() * (6.0 * d.z).sin()
            + 0.015 * (18.0 * (d.x + d.y)).sin()
    }

    /// `n` points on the surface, uniform over directions, drawn with `seed`.
    pub fn sample(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let d = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                Point3::from(d * self.radius(&d))
            })
            .collect()
    }

    /// The surface as a latitude-longitude triangle mesh with `rings x segments` quads
    /// (`2 rings segments` triangles): the ground truth for point-to-surface errors.
    pub fn mesh(&self, rings: usize, segments: usize) -> (Vec<Point3<f64>>, Vec<[usize; 3]>) {
        let mut vertices = Vec::with_capacity((rings + 1) * segments);
        for i in 0..=rings {
            let theta = std::f64::consts::PI * i as f64 / rings as f64;
            for j in 0..segments {
                let phi = std::f64::consts::TAU * j as f64 / segments as f64;
                let d = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                vertices.push(Point3::from(d * self.radius(&d)));
            }
        }
        let mut triangles = Vec::with_capacity(2 * rings * segments);
        for i in 0..rings {
            for j in 0..segments {
                let (a, b) = (i * segments + j, i * segments + (j + 1) % segments);
                let (c, d) = (a + segments, b + segments);
                triangles.push([a, c, b]);
                triangles.push([b, c, d]);
            }
        }
        (vertices, triangles)
    }
}

/// Adds isotropic Gaussian noise of standard deviation `sigma`, drawn with `seed`.
pub fn add_noise(points: &[Point3<f64>], sigma: f64, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(seed);
    points.iter().map(|p| p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sigma).collect()
}

/// `n` points uniform in the unit disk (radius `√u`, angle uniform), from `rng`.
pub fn disk_points(rng: &mut Rng, n: usize) -> Vec<Point2<f64>> {
    (0..n)
        .map(|_| {
            let r = rng.uniform().sqrt();
            let t = rng.uniform_in(0.0, std::f64::consts::TAU);
            Point2::new(r * t.cos(), r * t.sin())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_on_the_mesh_and_noise_has_the_right_scale() {
        let s = BumpySphere;
        let points = s.sample(500, 1);
        let (v, t) = s.mesh(300, 600);
        let mesh = crate::tools::metrics::TriangleMesh::new(&v, &t).unwrap();
        assert!(mesh.mean_squared_distance(&points).unwrap() < 1e-7);
        let noisy = add_noise(&points, 0.01, 2);
        let mean2 = points.iter().zip(&noisy).map(|(a, b)| (a - b).norm_squared()).sum::<f64>() / 500.0;
        assert!((mean2 / 3e-4 - 1.0).abs() < 0.15, "{mean2}");
    }
}
