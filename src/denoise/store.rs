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
use nalgebra::Point3;

/// The code and fit weight of the patch centred on a point (`None`: skipped).
pub(crate) type PatchCode = Option<(SparseCode<f64>, f64)>;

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
    /// The relaxation only: the last pass's output and its patch codes.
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

    /// The points whose input or a position `stage` reads lies in `low..=high`, with what
    /// the stage reads, and where the points of `tile` are among them; no point whose
    /// input lies farther than `search` from the box has such a position.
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

/// Refinements of a [`TileLayout::PointsPerTile`](super::TileLayout) side by the
/// occupancy it gives.
const OCCUPANCY_ROUNDS: usize = 4;

/// The cube of side `side` holding `p`, counted from `low`.
pub(crate) fn cube_of(p: &Point3<f64>, low: [f64; 3], side: f64) -> [u64; 3] {
    [0, 1, 2].map(|a| ((p[a] - low[a]) / side) as u64)
}

/// The side of the cubes of a [`TileLayout`](super::TileLayout) over a cloud with
/// bounding box `low..high`, `points` (a sample of the cloud, or all of it) standing for
/// `n` points; 1 when the box has no extent.
///
/// # Errors
/// [`Error::InvalidParameter`] for a side that is not finite and positive or a point count
/// of 0.
pub(crate) fn tile_side(
    layout: super::TileLayout,
    points: &[Point3<f64>],
    n: usize,
    (low, high): ([f64; 3], [f64; 3]),
) -> Result<f64> {
    let extent = (0..3).map(|a| high[a] - low[a]).fold(0.0, f64::max);
    let side = match layout {
        super::TileLayout::Side(s) => s,
        super::TileLayout::PointsPerTile(count) => {
            check_count("points_per_tile", count, usize::MAX)?;
            side_for(points, n, low, extent, count)
        }
    };
    if !(side.is_finite() && side > 0.0) {
        return Err(Error::invalid("tile side", side, "must be finite and > 0"));
    }
    Ok(if extent > 0.0 { side } else { 1.0 })
}

/// The cube side for about `count` points per cube: first as if the surface filled the box
/// (`extent` its largest side), then corrected by the occupancy, the mean size of the cube
/// a point falls in (weighted by points, so slivers of the surface in a corner cube do not
/// count as tiles of their own), measured on `points` standing for `n`; the side whose
/// occupancy came closest wins (cube counts are discrete).
fn side_for(points: &[Point3<f64>], n: usize, low: [f64; 3], extent: f64, count: usize) -> f64 {
    let (scale, count) = (n as f64 / points.len().max(1) as f64, count as f64);
    let mut side = extent * (count / n as f64).sqrt();
    let mut best = (f64::INFINITY, side);
    for _ in 0..OCCUPANCY_ROUNDS {
        if !(side.is_finite() && side > 0.0) {
            break;
        }
        let mut counts: std::collections::HashMap<[u64; 3], usize> = Default::default();
        for p in points {
            *counts.entry(cube_of(p, low, side)).or_default() += 1;
        }
        // A point's cube holds about `scale` times its sampled count.
        let per_cube = counts.values().map(|&c| (c * c) as f64).sum::<f64>() / points.len().max(1) as f64;
        let per_cube = (per_cube * scale).max(1.0);
        let miss = (per_cube / count).ln().abs();
        if miss < best.0 {
            best = (miss, side);
        }
        side *= (count / per_cube).sqrt().clamp(0.5, 2.0);
    }
    best.1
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
        let side = tile_side(layout, cloud.points(), cloud.n_points(), bounds)?;
        let mut keyed: Vec<([u64; 3], usize)> =
            cloud.points().iter().map(|p| cube_of(p, bounds.0, side)).zip(0..).collect();
        keyed.sort_unstable();
        let (mut tiles, mut members) = (Vec::new(), Vec::<Vec<usize>>::new());
        let mut current: Option<[u64; 3]> = None;
        for (key, i) in keyed {
            if current != Some(key) {
                current = Some(key);
                let low = [0, 1, 2].map(|a| bounds.0[a] + key[a] as f64 * side);
                tiles.push(TileBox { low, high: low.map(|c| c + side) });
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
                inside(&points[i])
                    || before.is_some_and(|b| inside(&b.points[i]))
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
        let arrays = self.stages[stage - 1].get_or_insert_with(|| StageArrays {
            points: vec![Point3::origin(); n],
            coverage: vec![0; n],
            codes: PatchCodes::new(n),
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
/// patches code as their plane): 12 bytes per point instead of 64.
struct PatchCodes {
    weights: Vec<f64>,
    code_of: Vec<u32>,
    codes: Vec<SparseCode<f64>>,
}

impl PatchCodes {
    /// No patch at any of `n` points.
    fn new(n: usize) -> Self {
        Self { weights: vec![0.0; n], code_of: vec![u32::MAX; n], codes: Vec::new() }
    }

    fn set(&mut self, i: usize, code: PatchCode) {
        let Some((code, weight)) = code else { return };
        self.weights[i] = weight;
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
            (code, weight)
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
