//! Where a tiled run keeps the points between its stages: the [`TileStore`] a tiled run
//! loads each tile stage from and hands each stage's results to, and its in-memory form.
//!
//! A tiled run (`tiled`) does one stage at a time over every tile and reads, for a tile
//! and its halo, the points whose *input* lies in a box, in the cloud's spatial order,
//! with what the stage reads of the earlier stages. The store decides where that lives:
//! [`MemoryStore`] in arrays over the whole cloud, the out-of-core file driver
//! (`io::denoise_out_of_core`) in one file per tile and stage.

use crate::code::SparseCode;
use crate::error::{check_count, Error, Result};
use crate::geometry::PointCloud;
use nalgebra::{Point3, Vector3};

/// What a pass keeps of the patch centred on a point (`None`: skipped).
pub(crate) type PatchCode = Option<PatchRecord>;

/// The code and fit weight of the patch centred on a point, and what the relaxation moves
/// the point by: the patch normal and `|ḡ|` (the stores keep them for the last pass only;
/// loaded from another pass, they are zero).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct PatchRecord {
    pub(crate) code: SparseCode<f64>,
    pub(crate) weight: f64,
    pub(crate) normal: Vector3<f64>,
    pub(crate) offset: f64,
}

/// A tile: a cube of the layout's grid holding points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TileBox {
    pub(crate) low: [f64; 3],
    pub(crate) high: [f64; 3],
}

/// What a tile stage reads: the points whose input, or a position the stage reads, lies in
/// a box (corners included), in the cloud's spatial order.
#[derive(Debug, Default)]
pub(crate) struct Loaded {
    /// Their input positions.
    pub(crate) input: Vec<Point3<f64>>,
    /// The positions the stage's patches are extracted from when they are not the input:
    /// the previous pass's output (for the relaxation, the pass before the last).
    pub(crate) neighbourhoods: Option<Vec<Point3<f64>>>,
    /// The relaxation only: the last pass's output and its patch records.
    pub(crate) last: Vec<Point3<f64>>,
    pub(crate) codes: Vec<PatchCode>,
    /// Where the tile's own points are among them, ascending.
    pub(crate) own: Vec<usize>,
}

/// One tile's share of a stage, in the order of its points ([`Loaded::own`]): their new
/// positions and coverage, and after a pass the code and weight of the patch centred on
/// each.
pub(crate) struct StageShare {
    pub(crate) points: Vec<Point3<f64>>,
    pub(crate) coverage: Vec<u32>,
    pub(crate) codes: Vec<PatchCode>,
}

/// Where a tiled run keeps the points: their input, and each stage's results until the
/// stages after it have read them. Stages are numbered from 1: one per pass, then the
/// relaxation (`passes + 1`). Pass `s > 1` reads the output of pass `s − 1`; the
/// relaxation reads the outputs and codes of the last two passes.
pub(crate) trait TileStore {
    /// The tiles, in a fixed order.
    fn tiles(&self) -> &[TileBox];

    /// The low and high corners of the input's bounding box.
    fn bounds(&self) -> ([f64; 3], [f64; 3]);

    /// The number of points.
    fn n_points(&self) -> usize;

    /// The points whose positions `stage` searches (those its patches are extracted from:
    /// the input or the previous pass's output; for the relaxation also the last pass's)
    /// lie in `low..=high`, and the points of `tile`, with what the stage reads and where
    /// the points of `tile` are among them; no point whose input lies farther than
    /// `search` from the box has such a position.
    fn load(
        &mut self,
        tile: usize,
        low: [f64; 3],
        high: [f64; 3],
        search: f64,
        stage: usize,
    ) -> Result<Loaded>;

    /// Keeps `stage`'s results for the points of `tile` (each tile once per stage).
    fn keep(&mut self, tile: usize, stage: usize, share: StageShare) -> Result<()>;
}

/// The passes whose outputs `stage` reads in a run of `passes` (stage `passes + 1` is the
/// relaxation): the positions its patches are extracted from (`None`: the input), and the
/// last pass's for the relaxation.
pub(crate) fn stage_reads(stage: usize, passes: usize) -> (Option<usize>, Option<usize>) {
    if stage > passes {
        ((stage > 2).then(|| stage - 2), Some(passes))
    } else {
        ((stage > 1).then(|| stage - 1), None)
    }
}

/// Whether `p` lies in the box `low..=high`.
pub(crate) fn in_box(p: &Point3<f64>, low: [f64; 3], high: [f64; 3]) -> bool {
    (0..3).all(|a| low[a] <= p[a] && p[a] <= high[a])
}

/// How a [`TileLayout`](super::TileLayout) assigns points to tiles: cubes of a grid
/// ([`TileLayout::Side`](super::TileLayout::Side)), or the cells of a tree of splits
/// balanced on the points ([`TileLayout::PointsPerTile`](super::TileLayout::PointsPerTile)).
/// A tile is named by a key; tiles are run in the order of their keys.
#[derive(Debug, Clone)]
pub(crate) enum Partition {
    /// Cubes of side `side` counted from `low`; a key is a cube's index along each axis.
    Cubes { low: [f64; 3], side: f64 },
    /// The cloud's bounding box split recursively (node 0 the root); a key is `[leaf, 0,
    /// 0]`.
    Splits { nodes: Vec<Split>, leaves: Vec<TileBox> },
}

/// A node of [`Partition::Splits`]: points with `p[axis] < at` go `below`, the others
/// `above`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Split {
    axis: usize,
    at: f64,
    below: Child,
    above: Child,
}

/// A split's side: another split, or a leaf (a tile).
#[derive(Debug, Clone, Copy)]
enum Child {
    Node(usize),
    Leaf(usize),
}

impl Partition {
    /// The partition of `layout` over a cloud with bounding box `bounds`, `points` (a
    /// sample of the cloud, or all of it) standing for `n` points.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a side that is not finite and positive or a point
    /// count of 0.
    pub(crate) fn new(
        layout: super::TileLayout,
        points: &[Point3<f64>],
        n: usize,
        bounds: ([f64; 3], [f64; 3]),
    ) -> Result<Self> {
        match layout {
            super::TileLayout::Side(side) => {
                if !(side.is_finite() && side > 0.0) {
                    return Err(Error::invalid("tile side", side, "must be finite and > 0"));
                }
                Ok(Self::Cubes { low: bounds.0, side })
            }
            super::TileLayout::PointsPerTile(count) => {
                check_count("points_per_tile", count, usize::MAX)?;
                let mut sample = points.to_vec();
                let mut out = (Vec::new(), Vec::new());
                let root = TileBox { low: bounds.0, high: bounds.1 };
                split(&mut sample, n.div_ceil(count), root, &mut out);
                Ok(Self::Splits { nodes: out.0, leaves: out.1 })
            }
        }
    }

    /// The key of the tile holding `p`.
    pub(crate) fn key(&self, p: &Point3<f64>) -> [u64; 3] {
        match self {
            Self::Cubes { low, side } => [0, 1, 2].map(|a| ((p[a] - low[a]) / side) as u64),
            Self::Splits { nodes, .. } => {
                let mut child = if nodes.is_empty() { Child::Leaf(0) } else { Child::Node(0) };
                loop {
                    match child {
                        Child::Leaf(leaf) => return [leaf as u64, 0, 0],
                        Child::Node(k) => {
                            let s = &nodes[k];
                            child = if p[s.axis] < s.at { s.below } else { s.above };
                        }
                    }
                }
            }
        }
    }

    /// The boxes of the tiles ([`TileLayout::PointsPerTile`](super::TileLayout) only: a
    /// cube layout has no list).
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn leaves(&self) -> &[TileBox] {
        match self {
            Self::Cubes { .. } => &[],
            Self::Splits { leaves, .. } => leaves,
        }
    }

    /// The box of the tile named `key` (it holds every point of that key).
    pub(crate) fn tile_box(&self, key: [u64; 3]) -> TileBox {
        match self {
            Self::Cubes { low, side } => {
                let corner = [0, 1, 2].map(|a| low[a] + key[a] as f64 * side);
                TileBox { low: corner, high: corner.map(|c| c + side) }
            }
            Self::Splits { leaves, .. } => leaves[key[0] as usize],
        }
    }
}

/// Splits `cell` (holding `points`, a sample of its points) into `parts` cells of as many
/// points: across the widest spread of its points, at the quantile that leaves each side a
/// whole number of cells; returns the cell's child, its splits and leaves appended to
/// `out`.
fn split(
    points: &mut [Point3<f64>],
    parts: usize,
    cell: TileBox,
    out: &mut (Vec<Split>, Vec<TileBox>),
) -> Child {
    let leaf = |out: &mut (Vec<Split>, Vec<TileBox>)| {
        out.1.push(cell);
        Child::Leaf(out.1.len() - 1)
    };
    if parts <= 1 || points.len() < 2 {
        return leaf(out);
    }
    let spread = |a: usize| {
        let (lo, hi) =
            points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p[a]), h.max(p[a])));
        hi - lo
    };
    let axis =
        (0..3).map(|a| (spread(a), a)).fold((f64::NEG_INFINITY, 0), |b, s| if s.0 > b.0 { s } else { b }).1;
    let below_parts = parts / 2;
    let k = ((points.len() as f64 * below_parts as f64 / parts as f64) as usize).clamp(1, points.len() - 1);
    points.select_nth_unstable_by(k, |p, q| p[axis].total_cmp(&q[axis]));
    let mut at = points[k][axis];
    // Points equal to the split go above; if that leaves none below (many equal to the
    // smallest), the split moves to the next value.
    let mut below = points.iter().filter(|p| p[axis] < at).count();
    if below == 0 {
        let next = points.iter().map(|p| p[axis]).filter(|&x| x > at).fold(f64::INFINITY, f64::min);
        if !next.is_finite() {
            return leaf(out);
        }
        at = next;
        below = points.iter().filter(|p| p[axis] < at).count();
    }
    points.sort_unstable_by(|p, q| (p[axis] >= at).cmp(&(q[axis] >= at)));
    let node = out.0.len();
    out.0.push(Split { axis, at, below: Child::Leaf(0), above: Child::Leaf(0) });
    let (mut low_cell, mut high_cell) = (cell, cell);
    low_cell.high[axis] = at;
    high_cell.low[axis] = at;
    let (under, over) = points.split_at_mut(below);
    let below = split(under, below_parts, low_cell, out);
    let above = split(over, parts - below_parts, high_cell, out);
    out.0[node].below = below;
    out.0[node].above = above;
    Child::Node(node)
}

/// A stage's results over the whole cloud.
struct StageArrays {
    points: Vec<Point3<f64>>,
    coverage: Vec<u32>,
    codes: PatchCodes,
}

/// The [`TileStore`] of a cloud in memory (in spatial order): tiles list their points,
/// stages' results are arrays over the cloud, each dropped once no later stage reads it.
pub(crate) struct MemoryStore<'a> {
    cloud: &'a PointCloud<f64>,
    tiles: Vec<TileBox>,
    members: Vec<Vec<usize>>,
    bounds: ([f64; 3], [f64; 3]),
    passes: usize,
    /// Stage `s`'s results at `s − 1`.
    stages: Vec<Option<StageArrays>>,
}

impl<'a> MemoryStore<'a> {
    /// The tiles of `layout` over `cloud` (in spatial order) for a run of `passes`.
    pub(crate) fn new(cloud: &'a PointCloud<f64>, layout: super::TileLayout, passes: usize) -> Result<Self> {
        let bounds = cloud.bounding_box();
        let partition = Partition::new(layout, cloud.points(), cloud.n_points(), bounds)?;
        let mut keyed: Vec<([u64; 3], usize)> =
            cloud.points().iter().map(|p| partition.key(p)).zip(0..).collect();
        keyed.sort_unstable();
        let (mut tiles, mut members) = (Vec::new(), Vec::<Vec<usize>>::new());
        let mut current: Option<[u64; 3]> = None;
        for (key, i) in keyed {
            if current != Some(key) {
                current = Some(key);
                tiles.push(partition.tile_box(key));
                members.push(Vec::new());
            }
            if let Some(points) = members.last_mut() {
                points.push(i);
            }
        }
        Ok(Self { cloud, tiles, members, bounds, passes, stages: Vec::new() })
    }

    /// The last stage's positions and coverage, in spatial order.
    pub(crate) fn output(mut self) -> Option<(Vec<Point3<f64>>, Vec<u32>)> {
        let last = self.stages.pop()??;
        Some((last.points, last.coverage))
    }

    fn stage(&self, stage: usize) -> Result<&StageArrays> {
        let missing = || Error::invalid("stage", stage, "has not been kept (tiled run out of order)");
        self.stages.get(stage.wrapping_sub(1)).and_then(Option::as_ref).ok_or_else(missing)
    }
}

impl TileStore for MemoryStore<'_> {
    fn tiles(&self) -> &[TileBox] {
        &self.tiles
    }

    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        self.bounds
    }

    fn n_points(&self) -> usize {
        self.cloud.n_points()
    }

    fn load(
        &mut self,
        tile: usize,
        low: [f64; 3],
        high: [f64; 3],
        search: f64,
        stage: usize,
    ) -> Result<Loaded> {
        let (before, last) = stage_reads(stage, self.passes);
        let before = before.map(|s| self.stage(s)).transpose()?;
        let last = last.map(|s| self.stage(s)).transpose()?;
        let inside = |p: &Point3<f64>| in_box(p, low, high);
        let candidates = self.cloud.in_box(low.map(|c| c - search), high.map(|c| c + search));
        let points = self.cloud.points();
        let members = self.members.get(tile).map_or(&[][..], Vec::as_slice);
        let mut indices: Vec<usize> = candidates
            .into_iter()
            .filter(|&i| {
                // The input is read at the points loaded, but searched only when the
                // patches are extracted from it.
                inside(before.map_or(&points[i], |b| &b.points[i]))
                    || last.is_some_and(|l| inside(&l.points[i]))
            })
            .collect();
        // The tile's own points always (a box rebuilt from the grid can miss one by
        // rounding).
        indices.extend_from_slice(members);
        indices.sort_unstable();
        indices.dedup();
        let input = indices.iter().map(|&i| points[i]).collect();
        let positions = |arrays: &StageArrays| indices.iter().map(|&i| arrays.points[i]).collect();
        let neighbourhoods = before.map(positions);
        let (last, codes) = match last {
            Some(arrays) => (positions(arrays), indices.iter().map(|&i| arrays.codes.get(i)).collect()),
            None => (Vec::new(), Vec::new()),
        };
        let own = own_positions(&indices, members);
        Ok(Loaded { input, neighbourhoods, last, codes, own })
    }

    fn keep(&mut self, tile: usize, stage: usize, share: StageShare) -> Result<()> {
        let n = self.cloud.n_points();
        if self.stages.len() < stage {
            self.stages.resize_with(stage, || None);
            // No later stage reads a stage three back (stage `s` is at `s − 1`).
            if let Some(old) = stage.checked_sub(4).and_then(|s| self.stages.get_mut(s)) {
                *old = None;
            }
        }
        let motion = stage == self.passes;
        let arrays = self.stages[stage - 1].get_or_insert_with(|| StageArrays {
            points: vec![Point3::origin(); n],
            coverage: vec![0; n],
            codes: PatchCodes::new(n, motion),
        });
        let members = self.members.get(tile).map_or(&[][..], Vec::as_slice);
        for (k, &i) in members.iter().enumerate() {
            arrays.points[i] = share.points[k];
            arrays.coverage[i] = share.coverage[k];
        }
        for (k, code) in share.codes.into_iter().enumerate() {
            arrays.codes.set(members[k], code);
        }
        Ok(())
    }
}

/// A pass's [`PatchCode`] for every point, compactly: a weight per point (0 for none: fit
/// weights are positive) and an index into the non-empty codes, which are few (most
/// patches code as their plane): 12 bytes per point instead of 64, and for the last pass
/// the normals and offsets (32 more).
struct PatchCodes {
    weights: Vec<f64>,
    code_of: Vec<u32>,
    codes: Vec<SparseCode<f64>>,
    motion: Vec<(Vector3<f64>, f64)>,
}

impl PatchCodes {
    /// No patch at any of `n` points, with room for their motion if `motion`.
    fn new(n: usize, motion: bool) -> Self {
        let motion = if motion { vec![(Vector3::zeros(), 0.0); n] } else { Vec::new() };
        Self { weights: vec![0.0; n], code_of: vec![u32::MAX; n], codes: Vec::new(), motion }
    }

    fn set(&mut self, i: usize, record: PatchCode) {
        let Some(PatchRecord { code, weight, normal, offset }) = record else { return };
        self.weights[i] = weight;
        if let Some(motion) = self.motion.get_mut(i) {
            *motion = (normal, offset);
        }
        if !code.is_empty() {
            // At most one code per point, and points fit in `u32` (`in_spatial_order`).
            self.code_of[i] = self.codes.len() as u32;
            self.codes.push(code);
        }
    }

    fn get(&self, i: usize) -> PatchCode {
        let weight = self.weights[i];
        (weight > 0.0).then(|| {
            let code = self.codes.get(self.code_of[i] as usize).cloned().unwrap_or_default();
            let (normal, offset) = self.motion.get(i).copied().unwrap_or((Vector3::zeros(), 0.0));
            PatchRecord { code, weight, normal, offset }
        })
    }
}

/// The positions in `loaded` (ascending) of `own` (ascending, a subset).
fn own_positions(loaded: &[usize], own: &[usize]) -> Vec<usize> {
    let mut out = Vec::with_capacity(own.len());
    let mut k = 0;
    for &i in own {
        while loaded[k] != i {
            k += 1;
        }
        out.push(k);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::rng::Rng;
    use crate::TileLayout;

    /// Points on a unit sphere, `n` of them.
    fn sphere(n: usize, seed: u64) -> Vec<Point3<f64>> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let v = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                Point3::from(v)
            })
            .collect()
    }

    fn bounds(points: &[Point3<f64>]) -> ([f64; 3], [f64; 3]) {
        let mut b = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in points {
            for a in 0..3 {
                b.0[a] = b.0[a].min(p[a]);
                b.1[a] = b.1[a].max(p[a]);
            }
        }
        b
    }

    /// Balanced tiles: every tile holds about the asked count or less (none a sliver),
    /// every point lies in its tile's box, and the input order changes nothing.
    #[test]
    fn points_per_tile_splits_a_surface_into_balanced_boxes() {
        let points = sphere(40_000, 3);
        let b = bounds(&points);
        let partition = Partition::new(TileLayout::PointsPerTile(3_000), &points, points.len(), b).unwrap();
        let mut counts: std::collections::HashMap<[u64; 3], usize> = Default::default();
        for p in &points {
            let key = partition.key(p);
            let tile = partition.tile_box(key);
            assert!(in_box(p, tile.low, tile.high), "{p} outside its tile");
            *counts.entry(key).or_default() += 1;
        }
        assert_eq!(counts.len(), 14, "40,000 points in tiles of 3,000");
        assert!(counts.values().all(|&c| (2_700..=3_000).contains(&c)), "{counts:?}");
        // From a sample standing for all of them: the same splits from the same multiset.
        let sample: Vec<_> = points.iter().step_by(4).copied().collect();
        let from_sample = Partition::new(TileLayout::PointsPerTile(3_000), &sample, points.len(), b).unwrap();
        let mut reversed = sample.clone();
        reversed.reverse();
        let from_reversed =
            Partition::new(TileLayout::PointsPerTile(3_000), &reversed, points.len(), b).unwrap();
        let largest = points.iter().fold(std::collections::HashMap::<[u64; 3], usize>::new(), |mut m, p| {
            assert_eq!(from_sample.key(p), from_reversed.key(p));
            *m.entry(from_sample.key(p)).or_default() += 1;
            m
        });
        assert!(largest.values().all(|&c| c <= 3_600), "{largest:?}");
        // Many points on the smallest value of the widest axis still split.
        let mut piled: Vec<Point3<f64>> = vec![Point3::new(0.0, 0.0, 0.0); 900];
        piled.extend((0..100).map(|i| Point3::new(1.0 + i as f64, 0.0, 0.0)));
        let piles = Partition::new(TileLayout::PointsPerTile(500), &piled, 1000, bounds(&piled)).unwrap();
        assert_ne!(piles.key(&piled[0]), piles.key(&piled[999]));
        // Degenerate clouds: one tile.
        let same = vec![Point3::new(1.0, 2.0, 3.0); 50];
        let one = Partition::new(TileLayout::PointsPerTile(10), &same, 50, bounds(&same)).unwrap();
        assert_eq!(one.key(&same[0]), [0, 0, 0]);
        assert!(Partition::new(TileLayout::PointsPerTile(0), &same, 50, bounds(&same)).is_err());
        assert!(Partition::new(TileLayout::Side(f64::NAN), &same, 50, bounds(&same)).is_err());
    }
}
