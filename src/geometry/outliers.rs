//! Outliers: input points far from the surface that the denoised points around them
//! describe. A point's own output cannot vouch for it (an isolated point is left where it
//! is), so each point is measured against its nearest *other* outputs: the distance to
//! their plane, which does not grow where the sampling is sparse, or to the nearest of
//! them, which does not grow where the plane misfits (a tube thinner than the
//! neighbourhood), whichever is smaller.

use crate::error::Result;
use crate::geometry::grid::distance2;
use crate::geometry::patch::knn_grid;
use crate::geometry::PointCloud;
use crate::support::parallel::{map, map_blocks};
use nalgebra::{Matrix3, Point3, Vector3};

/// Input points per block of queries (each block's queries run in order, each ball sized
/// by the one before).
const QUERY_BLOCK: usize = 1024;

/// Output points whose plane an input point is measured against.
pub const OUTLIER_NEIGHBOURS: usize = 16;

/// For each point `i` of `input`, the smaller of its distances to the least-squares plane
/// of the [`OUTLIER_NEIGHBOURS`] points of `output` nearest to it other than `output[i]`
/// (its own output) and to the nearest of them, in the cloud's units: `output` holds the
/// denoised positions, indexed as `input`. With fewer than three other points, the
/// distance to the nearest one (0 without any). The same result on any thread count.
///
/// Costs a nearest-neighbour query per point (ball queries in a grid of cells).
///
/// # Panics
/// Never: an `output` of another length than `input` measures every point against all of
/// `output`'s points.
pub fn surface_distances(input: &[Point3<f64>], output: &PointCloud<f64>) -> Vec<f64> {
    // The nearest outputs by ball queries in a grid of cells about their size, each
    // ball sized from the previous query's (the same answers as a nearest-neighbour
    // search, whatever the sizes).
    let grid = knn_grid(output, OUTLIER_NEIGHBOURS + 1);
    let queries = |range: std::ops::Range<usize>| {
        let mut hint = 0.0;
        let mut distances = Vec::with_capacity(range.len());
        for i in range {
            let (nearest, kth) =
                output.nearest_hinted(grid.as_ref(), &input[i], OUTLIER_NEIGHBOURS + 1, hint * 1.25);
            hint = kth;
            distances.push(distance_to_surface(input[i], i, nearest, output));
        }
        distances
    };
    map_blocks(input.len(), QUERY_BLOCK, queries).concat()
}

/// Whether each point of `input` is farther than `limit` from the surface the points of
/// `output` (indexed as `input`) describe: `surface_distances(input, output)[i] > limit`,
/// with the same answers. A point with another output within `limit` among its
/// [`INDEX_WINDOW`] neighbours in index order on either side (a cloud in spatial order
/// has them nearby) is within `limit` of the surface, so only the others are measured,
/// in a spatial index built for them.
///
/// # Errors
/// [`Error::NonFinite`](crate::Error::NonFinite) if a point of `output` is not finite and
/// a point must be measured.
pub fn far_from_surface(input: &[Point3<f64>], output: &[Point3<f64>], limit: f64) -> Result<Vec<bool>> {
    let as_array = |p: &Point3<f64>| [p.x, p.y, p.z];
    let vouched = |i: usize| {
        let window = i.saturating_sub(INDEX_WINDOW)..(i + INDEX_WINDOW + 1).min(output.len());
        let p = as_array(&input[i]);
        // The distance as the spatial index computes it, so the bound is exact.
        window.filter(|&j| j != i).any(|j| distance2(&p, &as_array(&output[j])).sqrt() <= limit)
    };
    let unsure: Vec<usize> = (0..input.len()).filter(|&i| !vouched(i)).collect();
    let mut flags = vec![false; input.len()];
    if unsure.is_empty() {
        return Ok(flags);
    }
    let output = PointCloud::new(output.to_vec())?;
    let distances = map(&unsure, |&i| {
        distance_to_surface(input[i], i, output.nearest(&input[i], OUTLIER_NEIGHBOURS + 1), &output)
    });
    for (&i, d) in unsure.iter().zip(distances) {
        flags[i] = d > limit;
    }
    Ok(flags)
}

/// Output points before and after a point in index order that
/// [`far_from_surface`] tries before measuring the point.
pub const INDEX_WINDOW: usize = 4;

/// [`surface_distances`] of input point `i` at `p`, given its nearest outputs.
fn distance_to_surface(
    p: Point3<f64>,
    i: usize,
    nearest: Vec<(usize, f64)>,
    output: &PointCloud<f64>,
) -> f64 {
    let others: Vec<(usize, f64)> = nearest.into_iter().filter(|&(j, _)| j != i).collect();
    let nearest = others.first().map_or(0.0, |&(_, d)| d);
    let near: Vec<Point3<f64>> =
        others.iter().take(OUTLIER_NEIGHBOURS).map(|&(j, _)| output.points()[j]).collect();
    match near.len() {
        0..=2 => nearest,
        count => {
            let centroid = near.iter().fold(Vector3::zeros(), |acc, q| acc + q.coords) / count as f64;
            let covariance = near.iter().fold(Matrix3::zeros(), |acc, q| {
                let d = q.coords - centroid;
                acc + d * d.transpose()
            });
            let eigen = covariance.symmetric_eigen();
            let smallest = eigen.eigenvalues.imin();
            let normal = eigen.eigenvectors.column(smallest).into_owned();
            (p.coords - centroid).dot(&normal).abs().min(nearest)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::rng::Rng;

    /// A noisy plane with far points: the far points measure their distance, the plane's
    /// points their noise, however sparse the plane; a thin tube's points their spacing.
    #[test]
    fn far_points_measure_their_distance_and_plane_points_their_noise() {
        let mut rng = Rng::new(3);
        for side in [1.0, 10.0] {
            let mut input: Vec<Point3<f64>> = (0..2000)
                .map(|_| {
                    Point3::new(rng.uniform_in(0.0, side), rng.uniform_in(0.0, side), 0.01 * rng.normal())
                })
                .collect();
            input.push(Point3::new(0.5 * side, 0.5 * side, 0.4));
            input.push(Point3::new(0.2 * side, 0.7 * side, -0.3));
            // The "output": the plane's points projected, the far ones left in place.
            let output: Vec<Point3<f64>> = input
                .iter()
                .enumerate()
                .map(|(i, p)| if i < 2000 { Point3::new(p.x, p.y, 0.0) } else { *p })
                .collect();
            let output = PointCloud::new(output).unwrap();
            let d = surface_distances(&input, &output);
            assert!((d[2000] - 0.4).abs() < 1e-9 && (d[2001] - 0.3).abs() < 1e-9, "{:?}", &d[2000..]);
            // The flags skip the planes of points near another output, with the same answers.
            for limit in [0.0, 0.005, 0.02, 0.35, 1.0] {
                let flags = far_from_surface(&input, output.points(), limit).unwrap();
                assert!(flags.iter().zip(&d).all(|(&f, &x)| f == (x > limit)), "limit {limit}");
            }
            assert!(
                d[..2000].iter().all(|&x| x < 0.06),
                "{}",
                d[..2000].iter().fold(0.0f64, |a, &b| a.max(b))
            );
        }
        // A tube of radius 0.02 sampled every 0.01: each point's 16 neighbours span the
        // tube, whose plane passes near its axis; the nearest neighbour vouches for it.
        let tube: Vec<Point3<f64>> = (0..4000)
            .map(|k| {
                let (a, x) = (f64::from(k % 12) * std::f64::consts::TAU / 12.0, f64::from(k / 12) * 0.01);
                Point3::new(x, 0.02 * a.cos(), 0.02 * a.sin())
            })
            .collect();
        let d = surface_distances(&tube, &PointCloud::new(tube.clone()).unwrap());
        assert!(d.iter().all(|&x| x <= 0.0105), "{}", d.iter().fold(0.0f64, |a, &b| a.max(b)));
        // In index order each ring's points vouch for each other (0.0105 apart): the same
        // flags with and without measuring.
        for limit in [0.001, 0.0105, 0.02] {
            let flags = far_from_surface(&tube, &tube, limit).unwrap();
            assert!(flags.iter().zip(&d).all(|(&f, &x)| f == (x > limit)), "limit {limit}");
        }
        // Fewer than three others: the nearest one's distance; none: 0.
        let pair = PointCloud::new(vec![Point3::origin(), Point3::new(5.0, 0.0, 0.0)]).unwrap();
        let far_and_near = [Point3::new(1.0, 0.0, 0.0), Point3::origin()];
        assert_eq!(surface_distances(&far_and_near, &pair), vec![4.0, 0.0]);
        assert_eq!(far_from_surface(&far_and_near, pair.points(), 3.9).unwrap(), vec![true, false]);
        let single = PointCloud::new(vec![Point3::origin()]).unwrap();
        assert_eq!(surface_distances(single.points(), &single), vec![0.0]);
    }
}
