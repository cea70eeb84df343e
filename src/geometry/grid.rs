//! A uniform grid over a cloud's points for many ball queries of about one size: the
//! neighbourhood graph's and the relaxation's. It finds exactly the points a ball query of
//! the cloud's R*-tree finds (the same squared distances, computed the same way), at a
//! fraction of the cost when the balls are about a cell wide.

use crate::scalar::{to_f64, Real};
use nalgebra::Point3;

/// Cells per axis at most (21 bits each, so a cell's coordinates pack into one `u64`).
const AXIS_CELLS: i64 = 1 << 21;

/// Widest ball a query accepts, in cells (wider ones are left to the R*-tree).
const MOST_CELLS_ACROSS: f64 = 2.0;

/// A uniform grid of cubic cells over a set of points: each occupied cell's points, found
/// through an open-addressing table of the cells' packed coordinates.
pub(crate) struct CellGrid {
    origin: [f64; 3],
    inverse_side: f64,
    /// Point indices, cell by cell.
    order: Vec<u32>,
    /// The table: a cell's packed coordinates (`u64::MAX`: empty slot) and the range of its
    /// points in `order`.
    keys: Vec<u64>,
    ranges: Vec<(u32, u32)>,
}

impl CellGrid {
    /// A grid of cells of side `side` over `points`; `None` if the side is not finite and
    /// positive, there are more than `u32::MAX` points, or the points span more than 2²¹
    /// cells along an axis (far outliers): callers then use the R*-tree.
    pub(crate) fn new<T: Real>(points: &[Point3<T>], side: f64) -> Option<Self> {
        if !(side.is_finite() && side > 0.0) || u32::try_from(points.len()).is_err() || points.is_empty() {
            return None;
        }
        let coords = |p: &Point3<T>| [to_f64(p.x), to_f64(p.y), to_f64(p.z)];
        let mut origin = [f64::INFINITY; 3];
        for p in points {
            for (o, c) in origin.iter_mut().zip(coords(p)) {
                *o = o.min(c);
            }
        }
        let inverse_side = 1.0 / side;
        let mut keyed = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            let cell = cell_of(&coords(p), &origin, inverse_side);
            if cell.iter().any(|&c| !(0..AXIS_CELLS).contains(&c)) {
                return None;
            }
            keyed.push((pack(cell), i as u32));
        }
        keyed.sort_unstable();
        let cells = keyed.chunk_by(|a, b| a.0 == b.0).count();
        let capacity = (2 * cells).next_power_of_two();
        let (mut keys, mut ranges) = (vec![u64::MAX; capacity], vec![(0u32, 0u32); capacity]);
        let mut start = 0;
        for run in keyed.chunk_by(|a, b| a.0 == b.0) {
            let mut slot = slot_of(run[0].0, capacity);
            while keys[slot] != u64::MAX {
                slot = (slot + 1) & (capacity - 1);
            }
            keys[slot] = run[0].0;
            ranges[slot] = (start as u32, (start + run.len()) as u32);
            start += run.len();
        }
        let order = keyed.into_iter().map(|(_, i)| i).collect();
        Some(Self { origin, inverse_side, order, keys, ranges })
    }

    /// The points of `points` (the grid's) within `radius` of `centre` (inclusive), with
    /// their squared distances, into `found` (appended, in no particular order); `false`
    /// (nothing added) if the ball is wider than the grid serves.
    pub(crate) fn within<T: Real>(
        &self,
        points: &[Point3<T>],
        centre: &[f64; 3],
        radius: f64,
        found: &mut Vec<(f64, usize)>,
    ) -> bool {
        if !(radius >= 0.0 && radius * self.inverse_side <= MOST_CELLS_ACROSS) {
            return false;
        }
        let limit = radius * radius;
        // A hair wider than the ball: a point the squared-distance test keeps lies in a
        // cell of this box despite rounding.
        let reach = radius * (1.0 + 1e-9);
        let low = cell_of(
            &[centre[0] - reach, centre[1] - reach, centre[2] - reach],
            &self.origin,
            self.inverse_side,
        );
        let high = cell_of(
            &[centre[0] + reach, centre[1] + reach, centre[2] + reach],
            &self.origin,
            self.inverse_side,
        );
        let span = |axis: usize| low[axis].max(0)..=high[axis].min(AXIS_CELLS - 1);
        let capacity = self.keys.len();
        for x in span(0) {
            for y in span(1) {
                for z in span(2) {
                    let key = pack([x, y, z]);
                    let mut slot = slot_of(key, capacity);
                    while self.keys[slot] != u64::MAX && self.keys[slot] != key {
                        slot = (slot + 1) & (capacity - 1);
                    }
                    if self.keys[slot] != key {
                        continue;
                    }
                    let (start, end) = self.ranges[slot];
                    for &i in &self.order[start as usize..end as usize] {
                        let p = &points[i as usize];
                        let d2 = distance2(&[to_f64(p.x), to_f64(p.y), to_f64(p.z)], centre);
                        if d2 <= limit {
                            found.push((d2, i as usize));
                        }
                    }
                }
            }
        }
        true
    }
}

/// The squared distance as the R*-tree computes it (`rstar`'s `distance_2` on `[f64; 3]`:
/// the differences' squares added from the first coordinate on), so both find the same
/// points and report the same bits.
#[inline]
pub(crate) fn distance2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dz * dz + (dy * dy + (dx * dx + 0.0))
}

/// The cell holding `p`.
#[inline]
fn cell_of(p: &[f64; 3], origin: &[f64; 3], inverse_side: f64) -> [i64; 3] {
    // Saturating float-to-integer casts: far values land outside `0..AXIS_CELLS`.
    std::array::from_fn(|k| ((p[k] - origin[k]) * inverse_side).floor() as i64)
}

#[inline]
fn pack(cell: [i64; 3]) -> u64 {
    (cell[0] as u64) | ((cell[1] as u64) << 21) | ((cell[2] as u64) << 42)
}

#[inline]
fn slot_of(key: u64, capacity: usize) -> usize {
    (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32) as usize & (capacity - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PointCloud;
    use crate::support::rng::Rng;

    /// The grid's balls hold exactly the R*-tree's points, with the same squared
    /// distances, on a noisy surface with duplicates and an outlier; wide balls and far
    /// outliers are declined.
    #[test]
    fn balls_match_the_tree() {
        let mut rng = Rng::new(8);
        let mut points: Vec<Point3<f64>> = (0..3000)
            .map(|_| {
                let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
                Point3::new(x, y, 0.1 * (3.0 * x).sin() + 0.01 * rng.normal())
            })
            .collect();
        points.extend(points[..100].to_vec());
        points.push(Point3::new(3.0, -2.0, 1.0));
        let cloud = PointCloud::new(points.clone()).unwrap();
        let grid = CellGrid::new(&points, 0.05).unwrap();
        let mut found = Vec::new();
        for (i, p) in points.iter().enumerate().step_by(11) {
            let q = [p.x, p.y, p.z];
            for radius in [0.0, 0.01, 0.03, 0.05, 0.1] {
                found.clear();
                assert!(grid.within(&points, &q, radius, &mut found));
                found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut tree = Vec::new();
                cloud.within_into(p, radius, &mut tree);
                let mut expected: Vec<(f64, usize)> = tree
                    .iter()
                    .map(|&j| (distance2(&[points[j].x, points[j].y, points[j].z], &q), j))
                    .collect();
                expected.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                assert_eq!(found, expected, "point {i}, radius {radius}");
            }
        }
        assert!(!grid.within(&points, &[0.0, 0.0, 0.0], 0.2, &mut found));
        points.push(Point3::new(1e9, 0.0, 0.0));
        assert!(CellGrid::new(&points, 0.05).is_none());
        assert!(CellGrid::new(&points[..10], 0.0).is_none());
    }
}
