//! Point clouds: validated positions and the spatial index built once per cloud.
//!
//! First stage of the data flow. A [`PointCloud`] owns its positions and an R*-tree over
//! them (rstar, kept private), and answers the neighbourhood queries that patch extraction
//! needs: radius (ball) queries, `k` nearest neighbours, and the point-spacing estimate
//! behind the radius helper.

use crate::error::{Error, Result};
use crate::geometry::grid::CellGrid;
use crate::scalar::{cst, to_f64, Real};
use crate::support::parallel::map;
use crate::support::rng::hash_key;
use nalgebra::Point3;
use rstar::primitives::GeomWithData;
use rstar::{PointDistance, RTree};

type Indexed = GeomWithData<[f64; 3], usize>;

/// A point cloud with its spatial index.
///
/// Positions are checked once (non-empty, all finite; duplicates are allowed). The index
/// stores its own `f64` copy of the coordinates whatever the scalar type.
///
/// # Example
/// ```
/// use cloud_dictionary::PointCloud;
/// let cloud = PointCloud::<f64>::from_arrays(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])?;
/// assert_eq!(cloud.n_points(), 3);
/// assert_eq!(cloud.within(&cloud.points()[0], 1.5), vec![0, 1]);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct PointCloud<T: Real> {
    points: Vec<Point3<T>>,
    tree: RTree<Indexed>,
}

impl<T: Real> PointCloud<T> {
    /// The largest coordinate magnitude accepted: `√(max) · 10⁻⁶` of the scalar type
    /// (about `1.3e148` for `f64`, `1.8e13` for `f32`), so that squared distances and their
    /// sums over a billion points stay finite.
    pub fn max_coordinate() -> T {
        T::max_value().unwrap_or_else(T::one).sqrt() * cst(1e-6)
    }

    /// Takes ownership of `points` (no copy) and builds the index.
    ///
    /// # Errors
    /// [`Error::Empty`] for no points; [`Error::NonFinite`] for a NaN or infinite coordinate,
    /// [`Error::OutOfRange`] for one beyond [`max_coordinate`](Self::max_coordinate) (the
    /// index is the flat coordinate index, `3 * point + axis`).
    pub fn new(points: Vec<Point3<T>>) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::Empty { what: "point cloud" });
        }
        let coordinates = || points.iter().flat_map(|p| p.coords.iter());
        crate::error::check_finite("point cloud", coordinates())?;
        let limit = Self::max_coordinate();
        if let Some((index, &value)) = coordinates().enumerate().find(|(_, x)| x.abs() > limit) {
            let (value, limit) = (to_f64(value), to_f64(limit));
            return Err(Error::OutOfRange { what: "point cloud", index, value, limit });
        }
        let entries = points
            .iter()
            .enumerate()
            .map(|(i, p)| Indexed::new([to_f64(p.x), to_f64(p.y), to_f64(p.z)], i))
            .collect();
        Ok(Self { points, tree: RTree::bulk_load(entries) })
    }

    /// A key per point made from its coordinates and `seed` alone (`-0` counts as `0`):
    /// the same point gets the same key in any cloud, wherever it is stored.
    pub fn position_keys(&self, seed: u64) -> Vec<u64> {
        self.points.iter().map(|p| position_key(seed, [to_f64(p.x), to_f64(p.y), to_f64(p.z)])).collect()
    }

    /// The indices of the `count` points with the smallest [`position_keys`](Self::position_keys)
    /// under `seed` (all points if there are fewer), smallest key first: a seeded sample
    /// that does not depend on the order of the points. Exact duplicates share a key and
    /// come out side by side.
    pub fn sample_by_position(&self, count: usize, seed: u64) -> Vec<usize> {
        let mut keyed: Vec<(u64, usize)> = self.position_keys(seed).into_iter().zip(0..).collect();
        if count < keyed.len() {
            keyed.select_nth_unstable(count);
            keyed.truncate(count);
        }
        keyed.sort_unstable();
        keyed.into_iter().map(|(_, i)| i).collect()
    }

    /// The point indices in Morton (Z-curve) order of their positions in the cloud's
    /// bounding box (21 bits per axis), ties broken by the coordinates: points close in
    /// space come close in the order, and the order depends on the positions only — the
    /// same points in another order give the same sequence of positions.
    pub fn spatial_order(&self) -> Vec<usize> {
        let f = |p: &Point3<T>| [to_f64(p.x), to_f64(p.y), to_f64(p.z)];
        let bounds = self.bounding_box();
        let mut keyed: Vec<OrderKey> =
            self.points.iter().enumerate().map(|(i, p)| OrderKey::new(f(p), bounds, i as u64)).collect();
        keyed.sort_unstable();
        keyed.into_iter().map(|k| k.id as usize).collect()
    }

    /// The low and high corners of the points' axis-aligned bounding box.
    pub(crate) fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let (mut low, mut high) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in &self.points {
            for (a, x) in [p.x, p.y, p.z].into_iter().enumerate() {
                low[a] = low[a].min(to_f64(x));
                high[a] = high[a].max(to_f64(x));
            }
        }
        (low, high)
    }

    /// From `[x, y, z]` arrays.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn from_arrays(points: &[[T; 3]]) -> Result<Self> {
        Self::new(points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect())
    }

    /// From `f32` arrays, converted once.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn from_f32(points: &[[f32; 3]]) -> Result<Self> {
        Self::new(
            points
                .iter()
                .map(|p| Point3::new(cst(p[0] as f64), cst(p[1] as f64), cst(p[2] as f64)))
                .collect(),
        )
    }

    /// Number of points.
    pub fn n_points(&self) -> usize {
        self.points.len()
    }

    /// The positions, in input order.
    pub fn points(&self) -> &[Point3<T>] {
        &self.points
    }

    /// Indices of the points within distance `radius` of `centre` (inclusive), ascending.
    pub fn within(&self, centre: &Point3<T>, radius: T) -> Vec<usize> {
        let mut out = Vec::new();
        self.within_into(centre, radius, &mut out);
        out
    }

    /// Indices of the points inside the axis-aligned box `[low, high]` (inclusive), ascending.
    pub(crate) fn in_box(&self, low: [f64; 3], high: [f64; 3]) -> Vec<usize> {
        let envelope = rstar::AABB::from_corners(low, high);
        let mut out: Vec<usize> = self.tree.locate_in_envelope(&envelope).map(|e| e.data).collect();
        out.sort_unstable();
        out
    }

    /// [`within`](Self::within) into a reused buffer (cleared first). A negative, NaN or
    /// non-finite query (centre or radius) finds nothing.
    pub fn within_into(&self, centre: &Point3<T>, radius: T, out: &mut Vec<usize>) {
        out.clear();
        let r = to_f64(radius);
        let query = [to_f64(centre.x), to_f64(centre.y), to_f64(centre.z)];
        if !(r >= 0.0 && r.is_finite() && query.iter().all(|c| c.is_finite())) {
            return;
        }
        out.extend(self.tree.locate_within_distance(query, r * r).map(|e| e.data));
        out.sort_unstable();
    }

    /// The `k` nearest points to `centre` (including a point at `centre` itself), nearest
    /// first, as `(index, distance)`; points at equal distance come in index order, so the
    /// answer does not depend on how the spatial index is built (the same points in any
    /// subset of the cloud that keeps their order get the same neighbours). A non-finite
    /// centre finds nothing.
    pub fn nearest(&self, centre: &Point3<T>, k: usize) -> Vec<(usize, T)> {
        let query = [to_f64(centre.x), to_f64(centre.y), to_f64(centre.z)];
        if k == 0 || !query.iter().all(|c| c.is_finite()) {
            return Vec::new();
        }
        // Take every point tied with the k-th before choosing by index.
        let mut found: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        for (e, d2) in self.tree.nearest_neighbor_iter_with_distance_2(&query) {
            if found.len() >= k && d2 > found[found.len() - 1].0 {
                break;
            }
            found.push((d2, e.data));
        }
        found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        found.truncate(k);
        with_distances(&found)
    }

    /// The `k` nearest points to `centre` among those within `radius` of it (inclusive),
    /// nearest first, ties in index order: the same as [`nearest`](Self::nearest) without
    /// the points beyond `radius`, found by one ball query instead of a nearest-neighbour
    /// search. A negative, NaN or non-finite query finds nothing.
    pub fn nearest_within(&self, centre: &Point3<T>, k: usize, radius: T) -> Vec<(usize, T)> {
        self.nearest_within_using(None, centre, k, radius)
    }

    /// [`nearest_within`](Self::nearest_within), the ball found in `grid` (built over this
    /// cloud's points) when it serves the radius: the same answer.
    pub(crate) fn nearest_within_using(
        &self,
        grid: Option<&CellGrid>,
        centre: &Point3<T>,
        k: usize,
        radius: T,
    ) -> Vec<(usize, T)> {
        let mut found = Vec::new();
        self.nearest_within_into(grid, centre, k, to_f64(radius), &mut found);
        with_distances(&found)
    }

    /// [`nearest_within`](Self::nearest_within) as squared distances into `found`
    /// (cleared first), the ball from `grid` when it serves the radius; `false` if fewer
    /// than `k` points lie within `radius`.
    fn nearest_within_into(
        &self,
        grid: Option<&CellGrid>,
        centre: &Point3<T>,
        k: usize,
        radius: f64,
        found: &mut Vec<(f64, usize)>,
    ) -> bool {
        found.clear();
        let query = [to_f64(centre.x), to_f64(centre.y), to_f64(centre.z)];
        if k == 0 || !(radius >= 0.0 && radius.is_finite() && query.iter().all(|c| c.is_finite())) {
            return k == 0;
        }
        // The same points and squared distances from the grid or the tree.
        if !grid.is_some_and(|g| g.within(&self.points, &query, radius, found)) {
            found.extend(
                self.tree
                    .locate_within_distance(query, radius * radius)
                    .map(|e| (e.distance_2(&query), e.data)),
            );
        }
        found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let enough = found.len() >= k;
        found.truncate(k);
        enough
    }

    /// [`nearest`](Self::nearest) by ball queries: first within `hint` (for example the
    /// `k`-th distance of a point nearby), the radius doubled until the ball holds `k`
    /// points, or after a few doublings the full search; the answer is the same whatever
    /// the hint. Also returns the `k`-th distance (the hint for the next query).
    pub(crate) fn nearest_hinted(
        &self,
        grid: Option<&CellGrid>,
        centre: &Point3<T>,
        k: usize,
        hint: f64,
    ) -> (Vec<(usize, T)>, f64) {
        let mut found = Vec::with_capacity(4 * k + 8);
        let mut radius = hint;
        // A few doublings; beyond them (a point far from the rest) the full search.
        for _ in 0..4 {
            if !(radius > 0.0 && radius.is_finite()) {
                break;
            }
            if self.nearest_within_into(grid, centre, k, radius, &mut found) {
                let kth = found.last().map_or(0.0, |f| f.0.sqrt());
                return (with_distances(&found), kth);
            }
            radius *= 2.0;
        }
        let out = self.nearest(centre, k);
        let kth = out.last().map_or(0.0, |f| to_f64(f.1));
        (out, kth)
    }

    /// Mean distance from a point to its `k` nearest other points, averaged over up to
    /// 10,000 points chosen by [`sample_by_position`](Self::sample_by_position) with a
    /// fixed seed (all points for smaller clouds): the cloud's point spacing, in its own
    /// units. The same points in another order give the same value.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `k == 0`; [`Error::Empty`] if the cloud has fewer
    /// than `k + 1` points or all sampled points coincide with their neighbours.
    pub fn mean_spacing(&self, k: usize) -> Result<T> {
        Ok(cst(self.spacing_stats(k)?.mean_kth))
    }

    /// The spacing statistics the pipeline needs, from one pass of 8-nearest-neighbour
    /// queries over the sample of [`mean_spacing`](Self::mean_spacing): the mean distance
    /// to the nearest other point (`mean_spacing(1)`) and the radius helper of
    /// [`radius_for_points`](Self::radius_for_points).
    ///
    /// # Errors
    /// [`Error::Empty`] if the cloud has fewer than 9 points or no spread.
    pub fn spacing(&self) -> Result<Spacing<T>> {
        let stats = self.spacing_stats(RADIUS_NEIGHBOURS)?;
        Ok(Spacing { mean_nearest: cst(stats.mean_nearest), median_kth: stats.median_kth })
    }

    /// A patch radius at which a patch holds about `points_per_patch` points, assuming a
    /// locally uniform surface sampling: `r = d_k √(points_per_patch / k)` with `d_k` the
    /// median distance to the `k = 8`-th nearest neighbour (over the same sample as
    /// [`mean_spacing`](Self::mean_spacing)).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `points_per_patch < 3`; [`Error::Empty`] if the cloud
    /// has fewer than 9 points or no spread.
    pub fn radius_for_points(&self, points_per_patch: usize) -> Result<T> {
        if points_per_patch < 3 {
            return Err(Error::invalid("points_per_patch", points_per_patch, "must be at least 3"));
        }
        self.spacing()?.radius_for_points(points_per_patch)
    }

    /// Distances to the `k` nearest others over the spacing sample.
    fn spacing_stats(&self, k: usize) -> Result<SpacingStats> {
        if k == 0 {
            return Err(Error::invalid("k", k, "must be at least 1"));
        }
        if self.n_points() <= k {
            return Err(Error::Empty { what: "point cloud with more than k points" });
        }
        let sample = self.sample_by_position(SPACING_SAMPLE, SPACING_SEED);
        // Each sampled point's mean, nearest and k-th distance in parallel; the sums in
        // sample order.
        let per_point = map(&sample, |&i| {
            let p = &self.points[i];
            let query = [to_f64(p.x), to_f64(p.y), to_f64(p.z)];
            let distances: Vec<f64> = self
                .tree
                .nearest_neighbor_iter_with_distance_2(&query)
                .filter(|(e, _)| e.data != i)
                .take(k)
                .map(|(_, d2)| d2.sqrt())
                .collect();
            (distances.iter().sum::<f64>() / k as f64, distances[0], distances[k - 1])
        });
        let (mut mean, mut nearest) = (0.0, 0.0);
        let mut kth = Vec::with_capacity(sample.len());
        for (m, first, last) in per_point {
            mean += m;
            nearest += first;
            kth.push(last);
        }
        mean /= sample.len() as f64;
        nearest /= sample.len() as f64;
        kth.sort_by(f64::total_cmp);
        let median = kth[kth.len() / 2];
        if median.is_nan() || mean.is_nan() || median <= 0.0 || mean <= 0.0 {
            return Err(Error::Empty { what: "point cloud spread (all neighbours coincide)" });
        }
        Ok(SpacingStats { mean_kth: mean, median_kth: median, mean_nearest: nearest })
    }
}

/// `(index, distance)` pairs from `(squared distance, index)` ones.
fn with_distances<T: Real>(found: &[(f64, usize)]) -> Vec<(usize, T)> {
    found.iter().map(|&(d2, i)| (i, cst(d2.sqrt()))).collect()
}

/// The 21 low bits of `x` moved to every third bit (bit `k` to bit `3k`).
fn spread_bits(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// A point's place in the [spatial order](PointCloud::spatial_order) of a cloud with
/// bounding box `bounds`: its Morton code, then its coordinates' bits, then its identity
/// among equal positions. Keys compare as the order does, so any part of a cloud sorted by
/// them is in the cloud's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) struct OrderKey {
    morton: u64,
    bits: [u64; 3],
    /// The point's identity (its index in the cloud, or in the input).
    pub(crate) id: u64,
}

impl OrderKey {
    /// The key of the point at `p` named `id`.
    pub(crate) fn new(p: [f64; 3], (low, high): ([f64; 3], [f64; 3]), id: u64) -> Self {
        let cells = f64::from((1u32 << 21) - 1);
        let mut morton = 0u64;
        for (a, x) in p.into_iter().enumerate() {
            let extent = high[a] - low[a];
            let cell = if extent > 0.0 { ((x - low[a]) / extent * cells) as u64 } else { 0 };
            morton |= spread_bits(cell.min((1 << 21) - 1)) << a;
        }
        Self { morton, bits: p.map(|x| (x + 0.0).to_bits()), id }
    }

    /// The point's position (a zero coordinate as `+0`).
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn point(&self) -> Point3<f64> {
        let [x, y, z] = self.bits.map(f64::from_bits);
        Point3::new(x, y, z)
    }
}

/// The [`PointCloud::position_keys`] key of one position.
pub(crate) fn position_key(seed: u64, p: [f64; 3]) -> u64 {
    hash_key(seed, &p.map(|x| (x + 0.0).to_bits()))
}

/// Points whose neighbour distances give the spacing statistics.
pub(crate) const SPACING_SAMPLE: usize = 10_000;

/// The seed of the spacing sample's position keys.
pub(crate) const SPACING_SEED: u64 = 0x5eed;

/// `k` of the radius helper: patch radii scale from the median distance to the 8th
/// nearest neighbour.
pub(crate) const RADIUS_NEIGHBOURS: usize = 8;

/// What one pass of spacing queries measures.
struct SpacingStats {
    mean_kth: f64,
    median_kth: f64,
    mean_nearest: f64,
}

/// A cloud's point spacing, measured once ([`PointCloud::spacing`]) and shared by every
/// stage that needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spacing<T> {
    mean_nearest: T,
    median_kth: f64,
}

impl<T: Real> Spacing<T> {
    /// A spacing from its two statistics, as [`Spacing::parts`] gives them.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn from_parts(mean_nearest: T, median_kth: f64) -> Self {
        Self { mean_nearest, median_kth }
    }

    /// The mean distance to the nearest point and the median distance to the 8th.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn parts(&self) -> (T, f64) {
        (self.mean_nearest, self.median_kth)
    }

    /// Mean distance from a point to its nearest other point (0 if every sampled point has
    /// a duplicate).
    pub fn mean_nearest(&self) -> T {
        self.mean_nearest
    }

    /// The radius at which a patch holds about `points_per_patch` points on a locally
    /// uniform sampling: `r = d_8 √(points_per_patch / 8)`, `d_8` the median distance to the
    /// 8th nearest neighbour.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `points_per_patch < 3`.
    pub fn radius_for_points(&self, points_per_patch: usize) -> Result<T> {
        if points_per_patch < 3 {
            return Err(Error::invalid("points_per_patch", points_per_patch, "must be at least 3"));
        }
        let k = RADIUS_NEIGHBOURS as f64;
        Ok(cst(self.median_kth * (points_per_patch as f64 / k).sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The ball-query searches give the plain k-nearest answers: the same points, order and
    /// distance bits, ties (exact duplicates, a regular grid) in index order, whatever the
    /// hint; `nearest_within` drops exactly the points beyond the radius.
    #[test]
    fn ball_query_searches_equal_the_nearest_neighbour_search() {
        let mut rng = crate::support::rng::Rng::new(4);
        let mut points: Vec<Point3<f64>> =
            (0..400).map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0)).collect();
        points.extend(
            (0..600).map(|_| Point3::new(rng.uniform_in(0.0, 19.0), rng.uniform_in(0.0, 19.0), rng.normal())),
        );
        points.extend(points[..50].to_vec());
        points.push(Point3::new(100.0, 100.0, 100.0));
        let cloud = PointCloud::new(points).unwrap();
        for i in (0..cloud.n_points()).step_by(7) {
            let p = cloud.points()[i];
            for k in [1, 5, 11] {
                let plain = cloud.nearest(&p, k);
                let grid = CellGrid::new(cloud.points(), 0.8);
                assert!(grid.is_some());
                for hint in [0.0, 1e-3, 0.7, 3.0, 1e3] {
                    for g in [None, grid.as_ref()] {
                        assert_eq!(
                            cloud.nearest_hinted(g, &p, k, hint).0,
                            plain,
                            "point {i}, k {k}, hint {hint}"
                        );
                    }
                }
                for radius in [0.5, 1.0, 1.5, 4.0] {
                    let within: Vec<(usize, f64)> =
                        plain.iter().copied().filter(|&(_, d)| d <= radius).collect();
                    let ball = cloud.nearest_within(&p, k, radius);
                    assert_eq!(ball, within, "point {i}, k {k}, radius {radius}");
                }
            }
        }
        assert!(cloud.nearest_within(&Point3::new(0.0, 0.0, 0.0), 3, -1.0).is_empty());
        assert!(cloud.nearest_within(&Point3::new(f64::NAN, 0.0, 0.0), 3, 1.0).is_empty());
    }

    #[test]
    fn the_spatial_order_follows_the_z_curve_and_ignores_the_input_order() {
        assert_eq!(spread_bits(0b111), 0b1001001);
        assert_eq!(spread_bits((1 << 21) - 1), 0x1249_2492_4924_9249);
        // A 4 x 4 grid in z = 0: the Z-curve visits the 2 x 2 quadrants one after another.
        let grid: Vec<Point3<f64>> =
            (0..16).map(|i| Point3::new((i % 4) as f64, (i / 4) as f64, 0.0)).collect();
        let cloud = PointCloud::new(grid.clone()).unwrap();
        let first_quadrant: Vec<usize> = cloud.spatial_order()[..4].to_vec();
        assert_eq!(first_quadrant, vec![0, 1, 4, 5]);
        let mut shuffled = grid;
        shuffled.reverse();
        let other = PointCloud::new(shuffled).unwrap();
        let positions =
            |c: &PointCloud<f64>| c.spatial_order().iter().map(|&i| c.points()[i]).collect::<Vec<_>>();
        assert_eq!(positions(&cloud), positions(&other));
    }

    fn grid_cloud(n: usize, spacing: f64) -> PointCloud<f64> {
        let points = (0..n * n)
            .map(|i| Point3::new((i % n) as f64 * spacing, (i / n) as f64 * spacing, 0.0))
            .collect();
        PointCloud::new(points).unwrap()
    }

    #[test]
    fn rejects_empty_and_non_finite_clouds() {
        assert!(matches!(PointCloud::<f64>::new(vec![]), Err(Error::Empty { .. })));
        let bad = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, f64::NAN, 0.0)];
        assert!(matches!(PointCloud::new(bad), Err(Error::NonFinite { index: 4, .. })));
        assert!(PointCloud::<f64>::from_f32(&[[0.0, 1.0, f32::INFINITY]]).is_err());
    }

    #[test]
    fn ball_queries_match_brute_force() {
        let cloud = grid_cloud(20, 0.1);
        let centre = Point3::new(0.93, 0.41, 0.05);
        let mut brute: Vec<usize> =
            (0..cloud.n_points()).filter(|&i| (cloud.points()[i] - centre).norm() <= 0.25).collect();
        brute.sort_unstable();
        assert_eq!(cloud.within(&centre, 0.25), brute);
        let nearest = cloud.nearest(&Point3::new(0.0, 0.0, 0.0), 3);
        assert_eq!(nearest[0].0, 0);
        assert_relative_eq!(nearest[1].1, 0.1, epsilon = 1e-12);
    }

    #[test]
    fn spacing_and_radius_scale_with_units() {
        let small = grid_cloud(40, 0.01);
        let large = grid_cloud(40, 10.0);
        assert_relative_eq!(small.mean_spacing(4).unwrap(), 0.01, max_relative = 0.05);
        let ratio = large.radius_for_points(100).unwrap() / small.radius_for_points(100).unwrap();
        assert_relative_eq!(ratio, 1000.0, max_relative = 1e-9);
        // About 100 points in a ball of the suggested radius, away from the border.
        let r = small.radius_for_points(100).unwrap();
        let count = small.within(&Point3::new(0.2, 0.2, 0.0), r).len();
        assert!((60..=160).contains(&count), "{count} points at r = {r}");
        assert!(small.radius_for_points(2).is_err());
        assert!(PointCloud::<f64>::from_arrays(&[[0.0; 3]; 20]).unwrap().mean_spacing(4).is_err());
    }

    #[test]
    fn one_spacing_pass_agrees_with_the_separate_estimates() {
        let cloud = grid_cloud(40, 0.5);
        let spacing = cloud.spacing().unwrap();
        // Bit for bit: the pipeline's figures do not change with one pass instead of two.
        assert_eq!(spacing.mean_nearest().to_bits(), cloud.mean_spacing(1).unwrap().to_bits());
        for n in [3, 16, 100] {
            assert_eq!(
                spacing.radius_for_points(n).unwrap().to_bits(),
                cloud.radius_for_points(n).unwrap().to_bits()
            );
        }
        assert!(spacing.radius_for_points(2).is_err());
        // Every point doubled: the nearest other point coincides, the 8th does not.
        let doubled: Vec<_> = cloud.points().iter().flat_map(|p| [*p, *p]).collect();
        let spacing = PointCloud::new(doubled).unwrap().spacing().unwrap();
        assert!(spacing.mean_nearest().abs() < 1e-300);
        assert!(spacing.radius_for_points(8).unwrap() > 0.0);
    }

    /// Issue 12, items 5 and 6: a NaN centre panicked inside the spatial index, and a
    /// negative radius returned the ball of its absolute value.
    #[test]
    fn queries_outside_their_domain_find_nothing() {
        let cloud = grid_cloud(5, 1.0);
        let c = cloud.points()[12];
        assert!(cloud.within(&c, -1.0).is_empty());
        assert!(cloud.within(&c, f64::NAN).is_empty());
        assert!(cloud.within(&Point3::new(f64::NAN, 0.0, 0.0), 1.0).is_empty());
        assert!(cloud.nearest(&Point3::new(0.0, f64::INFINITY, 0.0), 3).is_empty());
        assert_eq!(cloud.within(&c, 1.0).len(), 5);
        assert_eq!(cloud.nearest(&c, 3).len(), 3);
    }
}
