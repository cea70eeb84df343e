//! Tiled runs: the cloud denoised tile by tile, each tile with a halo, every output point
//! identical to the untiled run's.
//!
//! A run is a sequence of stages (one per pass, then the relaxation); each stage maps the
//! previous stage's positions to new ones, point by point, and reads only a neighbourhood
//! of each point. A tiled run does one stage at a time over every tile: it loads the tile's
//! points with a halo, runs the stage's code on them (the very functions the untiled run
//! uses), and keeps the results of the tile's own points. Three things make those results
//! bit-identical to the untiled run's:
//!
//! - **the same global choices**: spacing, noise, radii and dictionary come from a
//!   [`DenoisePlan`] measured once on the whole cloud;
//! - **the same order**: a tile's points keep their order in the cloud's
//!   [spatial order](PointCloud::spatial_order), so every patch holds the same points in
//!   the same order, every tie between neighbours is broken the same way
//!   ([`PointCloud::nearest`]) and every point's estimates are summed in the same order;
//! - **complete neighbourhoods, checked**: a point's result counts only if everything it
//!   read was loaded and exact — each patch ball, each point's graph neighbours, each
//!   relaxation neighbour — which the stage checks against the loaded box, allowing for
//!   how far the points of the previous stage can have moved (the largest displacement,
//!   measured exactly when that stage ended). A tile whose own points fail the check is run
//!   again with a halo 1.5 times wider, so the halo adapts to the data (an outlier that
//!   reaches far widens only the tiles around it).
//!
//! Between stages a tiled run keeps one position per point, and after the last pass each
//! point's patch code and weight: memory in the tile size plus about 100 bytes per point.

use super::estimate::Estimates;
use super::fits::Fits;
use super::{
    in_spatial_order, report, to_input_order, Codes, Coding, DenoiseReport, Denoiser, DynDictionary,
    Progress, Stage, StageClock, Timings,
};
use crate::code::SparseCode;
use crate::dictionary::ContinuousDictionary;
use crate::error::{check_count, Error, Result};
use crate::geometry::{relax_tangentially, CentreStrategy, CloudGraph, PointCloud, RelaxParams};
use crate::support::parallel::map_indices;
use nalgebra::Point3;
use std::ops::ControlFlow;
use std::time::Instant;

/// What a run fixes for the whole cloud before coding: the spacing, the noise level, the
/// patch radii and the dictionary ([`Denoiser::plan`]). It reads the cloud only around
/// points chosen by their position keys, so it does not depend on the point order.
#[derive(Debug, Clone)]
pub struct DenoisePlan {
    pub(crate) estimates: Estimates,
    pub(crate) dictionary: Option<DynDictionary>,
    pub(crate) timings: Timings,
}

impl DenoisePlan {
    /// The noise level, in the cloud's units.
    pub fn noise(&self) -> f64 {
        self.estimates.noise.cloud()
    }

    /// The first pass's patch radius.
    pub fn radius(&self) -> f64 {
        self.estimates.radius
    }

    /// The later passes' patch radius (`None` with one pass).
    pub fn refine_radius(&self) -> Option<f64> {
        self.estimates.refine_radius
    }

    /// The mean distance from a point to its nearest other point.
    pub fn spacing(&self) -> f64 {
        self.estimates.spacing.mean_nearest()
    }

    /// The dictionary (`None` for plane projection).
    pub fn dictionary(&self) -> Option<&DynDictionary> {
        self.dictionary.as_ref()
    }
}

/// How [`Denoiser::denoise_tiled`] cuts the cloud: into cubes aligned with the low corner
/// of its bounding box. The layout changes the cost, never the result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TileLayout {
    /// Cubes of this side, in the cloud's units (finite, `> 0`).
    Side(f64),
    /// Cubes sized for about this many points each, at least 1: the side is refined from
    /// the occupancy it gives (the mean size of the cube a point falls in, which grows with
    /// the side squared on a surface), whatever part of the bounding box the surface fills.
    PointsPerTile(usize),
}

/// The result of [`Denoiser::denoise_tiled`].
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct TiledReport {
    /// The run's report, equal to the untiled run's ([`Denoiser::denoise`]) but for the
    /// timings.
    pub report: DenoiseReport,
    /// Tiles holding points.
    pub tiles: usize,
    /// Tile stages run again with a wider halo.
    pub halo_growths: usize,
    /// The most points one tile stage loaded (its own and its halo's).
    pub largest_load: usize,
    /// Points loaded over all tile stages, divided by the points times the stages: the
    /// halos' overhead (1 without halos).
    pub load_factor: f64,
}

/// Refinements of a [`TileLayout::PointsPerTile`] side by the occupancy it gives.
const OCCUPANCY_ROUNDS: usize = 4;

/// Halos grow by this factor when a tile's points read beyond them.
const HALO_GROWTH: f64 = 1.5;

/// Relative slack on every completeness check, for the rounding of the distances.
const SLACK: f64 = 1e-9;

/// The tiles of a cloud in spatial order: each tile's points (ascending) and cube.
struct Tiles {
    tiles: Vec<Tile>,
    /// The cloud's bounding box.
    low: [f64; 3],
    high: [f64; 3],
}

struct Tile {
    points: Vec<usize>,
    low: [f64; 3],
    high: [f64; 3],
}

impl Tiles {
    fn new(cloud: &PointCloud<f64>, layout: TileLayout) -> Result<Self> {
        let (low, high) = cloud.bounding_box();
        let extent = (0..3).map(|a| high[a] - low[a]).fold(0.0, f64::max);
        let cell = |p: &Point3<f64>, side: f64| cube_of(p, low, side);
        let side = match layout {
            TileLayout::Side(s) => s,
            TileLayout::PointsPerTile(count) => {
                check_count("points_per_tile", count, usize::MAX)?;
                side_for(cloud, low, extent, count)
            }
        };
        if !(side.is_finite() && side > 0.0) {
            return Err(Error::invalid("tile side", side, "must be finite and > 0"));
        }
        let side = if extent > 0.0 { side } else { 1.0 };
        let mut keyed: Vec<([u64; 3], usize)> =
            cloud.points().iter().map(|p| cell(p, side)).zip(0..).collect();
        keyed.sort_unstable();
        let mut tiles: Vec<Tile> = Vec::new();
        let mut current: Option<[u64; 3]> = None;
        for (key, i) in keyed {
            if current != Some(key) {
                current = Some(key);
                let corner = [0, 1, 2].map(|a| low[a] + key[a] as f64 * side);
                tiles.push(Tile { points: Vec::new(), low: corner, high: corner.map(|c| c + side) });
            }
            if let Some(tile) = tiles.last_mut() {
                tile.points.push(i);
            }
        }
        Ok(Self { tiles, low, high })
    }
}

/// The cube of side `side` holding `p`, counted from `low`.
fn cube_of(p: &Point3<f64>, low: [f64; 3], side: f64) -> [u64; 3] {
    [0, 1, 2].map(|a| ((p[a] - low[a]) / side) as u64)
}

/// The cube side for about `count` points per cube ([`TileLayout::PointsPerTile`]): first as
/// if the surface filled the box (`extent` its largest side), then corrected by the
/// occupancy, the mean size of the cube a point falls in (weighted by points, so slivers of
/// the surface in a corner cube do not count as tiles of their own); the side whose
/// occupancy came closest wins (cube counts are discrete).
fn side_for(cloud: &PointCloud<f64>, low: [f64; 3], extent: f64, count: usize) -> f64 {
    let (n, count) = (cloud.n_points() as f64, count as f64);
    let mut side = extent * (count / n).sqrt();
    let mut best = (f64::INFINITY, side);
    for _ in 0..OCCUPANCY_ROUNDS {
        if !(side.is_finite() && side > 0.0) {
            break;
        }
        let mut counts: std::collections::HashMap<[u64; 3], usize> = Default::default();
        for p in cloud.points() {
            *counts.entry(cube_of(p, low, side)).or_default() += 1;
        }
        let per_cube = counts.values().map(|&c| (c * c) as f64).sum::<f64>() / n;
        let miss = (per_cube / count).ln().abs();
        if miss < best.0 {
            best = (miss, side);
        }
        side *= (count / per_cube).sqrt().clamp(0.5, 2.0);
    }
    best.1
}

impl Tiles {
    /// The points within `halo` of `tile` (ascending) and the box they fill.
    fn load(&self, cloud: &PointCloud<f64>, tile: &Tile, halo: f64) -> (Vec<usize>, Room) {
        let low = tile.low.map(|c| c - halo);
        let high = tile.high.map(|c| c + halo);
        let indices = cloud.in_box(low, high);
        // Beyond the cloud's bounding box there is nothing to miss.
        let room = Room {
            low: [0, 1, 2].map(|a| if low[a] <= self.low[a] { f64::NEG_INFINITY } else { low[a] }),
            high: [0, 1, 2].map(|a| if high[a] >= self.high[a] { f64::INFINITY } else { high[a] }),
        };
        (indices, room)
    }
}

/// The box whose points a tile stage holds (sides at the cloud's bounds are open).
struct Room {
    low: [f64; 3],
    high: [f64; 3],
}

impl Room {
    /// Whether every point within `reach` of `q` is held, when the points' positions may be
    /// up to `moved` away from the input positions the box was filled by.
    fn holds(&self, q: &Point3<f64>, reach: f64, moved: f64) -> bool {
        let need = (reach + moved) * (1.0 + SLACK);
        (0..3).all(|a| q[a] - self.low[a] > need && self.high[a] - q[a] > need)
    }

    /// Whether `q`, an input position, lies within `margin` of the box (outside at most).
    fn near(&self, q: &Point3<f64>, margin: f64) -> bool {
        (0..3).all(|a| q[a] >= self.low[a] - margin && q[a] <= self.high[a] + margin)
    }
}

/// What one stage knows of the points: positions of the previous stage (`None`: the input)
/// and how far they moved from the input at most.
struct Before<'a> {
    positions: Option<&'a [Point3<f64>]>,
    moved: f64,
}

/// The code and fit weight of the patch centred on a point (`None`: skipped).
type PatchCode = Option<(SparseCode<f64>, f64)>;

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

    fn has(&self, i: usize) -> bool {
        self.weights[i] > 0.0
    }

    /// The mean number of atoms per patch, and the points without a patch.
    fn summary(&self) -> (f64, usize) {
        let coded = self.weights.iter().filter(|&&w| w > 0.0).count();
        let atoms: usize = self.codes.iter().map(|c| c.support.len()).sum();
        (atoms as f64 / coded.max(1) as f64, self.weights.len() - coded)
    }
}

/// One tile's share of a stage: its points' new positions and coverage, and after a pass
/// the code and weight of the patch centred on each.
struct PassShare {
    points: Vec<Point3<f64>>,
    coverage: Vec<u32>,
    codes: Vec<PatchCode>,
}

/// A pass's output over the whole cloud.
struct PassOut {
    points: Vec<Point3<f64>>,
    coverage: Vec<u32>,
    codes: PatchCodes,
}

/// A tile stage's patch fits with the points whose results they make inexact.
struct TileFits {
    /// The loaded points at the positions the patches were extracted from.
    neighbourhoods: PointCloud<f64>,
    /// The positions of the tile's own points among the loaded ones.
    own: Vec<usize>,
    fits: Fits,
    /// Points some inexact patch (or inexact skip) may have reached.
    tainted: Vec<bool>,
    /// Whether the patch centred on each point (or its skip) is exact.
    own_exact: Vec<bool>,
}

impl Denoiser {
    /// The choices a run fixes before coding ([`DenoisePlan`]), as
    /// [`denoise`](Self::denoise) makes them.
    ///
    /// # Errors
    /// As [`denoise`](Self::denoise).
    pub fn plan(&self, cloud: &PointCloud<f64>) -> Result<DenoisePlan> {
        let (_, sorted) = in_spatial_order(cloud)?;
        self.plan_sorted(&sorted, None, &mut |_| ControlFlow::Continue(()))
    }

    /// [`plan`](Self::plan) of a cloud in spatial order.
    pub(crate) fn plan_sorted(
        &self,
        cloud: &PointCloud<f64>,
        graph: Option<&CloudGraph<f64>>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DenoisePlan> {
        let start = Instant::now();
        let estimates = Estimates::measure(&self.params, cloud)?;
        let estimate = start.elapsed();
        let learn_start = Instant::now();
        let dictionary = self.dictionary(cloud, &estimates, graph, progress)?;
        let timings = Timings { estimate, learn: learn_start.elapsed(), ..Default::default() };
        Ok(DenoisePlan { estimates, dictionary, timings })
    }

    /// [`denoise_with_progress`](Self::denoise_with_progress) tile by tile: the same output
    /// bit for bit (points, coverage, code sizes; `docs/design.md`, "Tiled runs"), with each
    /// stage holding one tile and its halo at a time. Progress is reported after each tile
    /// of each stage ([`Progress::Tile`]) and for the plan's learning.
    ///
    /// # Example
    /// ```
    /// use cloud_dictionary::{rng::Rng, DenoiseParams, Denoiser, PointCloud, TileLayout};
    /// use nalgebra::Point3;
    /// use std::ops::ControlFlow;
    /// let mut rng = Rng::new(2);
    /// let points: Vec<_> = (0..4000)
    ///     .map(|_| {
    ///         let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
    ///         Point3::new(x, y, 0.2 * (2.0 * x).sin() + 0.01 * rng.normal())
    ///     })
    ///     .collect();
    /// let cloud = PointCloud::new(points)?;
    /// let denoiser = Denoiser::new(DenoiseParams { learning_iterations: 2, ..Default::default() })?;
    /// let whole = denoiser.denoise(&cloud)?;
    /// let tiled = denoiser.denoise_tiled(&cloud, TileLayout::Side(0.7), &mut |_| ControlFlow::Continue(()))?;
    /// assert!(tiled.tiles >= 9);
    /// assert!(whole.points.iter().zip(&tiled.report.points).all(|(a, b)| a == b));
    /// # Ok::<(), cloud_dictionary::Error>(())
    /// ```
    ///
    /// # Errors
    /// As [`denoise`](Self::denoise); [`Error::InvalidParameter`] for centres other than
    /// [`CentreStrategy::Every`] (the other strategies choose centres over the whole
    /// cloud), [`DenoiseParams::normals`](super::DenoiseParams::normals) (oriented over
    /// the whole cloud) or an invalid layout.
    pub fn denoise_tiled(
        &self,
        cloud: &PointCloud<f64>,
        layout: TileLayout,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<TiledReport> {
        self.tiled(cloud, layout, None, progress)
    }

    /// [`denoise_tiled`](Self::denoise_tiled) with every tile stage starting from a halo of
    /// `first_halo` (cloud units, finite, `≥ 0`) instead of one estimated from the radii and
    /// the motion of the points: the output is the same whatever the halo (a narrow one
    /// only costs reruns, [`TiledReport::halo_growths`]; a wide one, memory).
    ///
    /// # Errors
    /// As [`denoise_tiled`](Self::denoise_tiled); [`Error::InvalidParameter`] for a halo
    /// that is negative or not finite.
    pub fn denoise_tiled_with_halo(
        &self,
        cloud: &PointCloud<f64>,
        layout: TileLayout,
        first_halo: f64,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<TiledReport> {
        if !(first_halo.is_finite() && first_halo >= 0.0) {
            return Err(Error::invalid("first_halo", first_halo, "must be finite and >= 0"));
        }
        self.tiled(cloud, layout, Some(first_halo), progress)
    }

    fn tiled(
        &self,
        cloud: &PointCloud<f64>,
        layout: TileLayout,
        first_halo: Option<f64>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<TiledReport> {
        let start = Instant::now();
        if self.params.centres != CentreStrategy::Every {
            return Err(Error::invalid(
                "centres",
                format_args!("{:?}", self.params.centres),
                "a tiled run centres a patch on every point (CentreStrategy::Every)",
            ));
        }
        if self.params.normals {
            return Err(Error::invalid(
                "normals",
                true,
                "are oriented over the whole cloud, which a tiled run does not hold",
            ));
        }
        let (order, sorted) = in_spatial_order(cloud)?;
        let tiles = Tiles::new(&sorted, layout)?;
        let plan = self.plan_sorted(&sorted, None, progress)?;
        let mut run = TiledRun {
            denoiser: self,
            plan: &plan,
            cloud: &sorted,
            tiles: &tiles,
            first_halo,
            stats: Stats::default(),
            clock: StageClock::default(),
        };
        let out = run.stages(progress)?;
        let report = DenoiseReport {
            points: to_input_order(&order, &out.points),
            coverage: to_input_order(&order, &out.coverage),
            skipped_patches: out.skipped,
            mean_code_sizes: out.code_sizes,
            radius: plan.radius(),
            refine_radius: plan.refine_radius(),
            noise: plan.noise(),
            dictionary: plan.dictionary.clone(),
            timings: run.clock.fill(Timings { total: start.elapsed(), ..plan.timings }),
            normals: None,
        };
        let stats = run.stats;
        let stages = self.params.passes + usize::from(self.params.tangential.is_some());
        Ok(TiledReport {
            report,
            tiles: tiles.tiles.len(),
            halo_growths: stats.growths,
            largest_load: stats.largest,
            load_factor: stats.loaded as f64 / (sorted.n_points() * stages) as f64,
        })
    }
}

#[derive(Default)]
struct Stats {
    growths: usize,
    largest: usize,
    loaded: usize,
}

/// The outputs of every stage, in spatial order.
struct StagesOut {
    points: Vec<Point3<f64>>,
    coverage: Vec<u32>,
    skipped: usize,
    code_sizes: Vec<f64>,
}

struct TiledRun<'a> {
    denoiser: &'a Denoiser,
    plan: &'a DenoisePlan,
    cloud: &'a PointCloud<f64>,
    tiles: &'a Tiles,
    first_halo: Option<f64>,
    stats: Stats,
    clock: StageClock,
}

impl TiledRun<'_> {
    fn dictionary(&self) -> Option<&dyn ContinuousDictionary<f64>> {
        self.plan.dictionary.as_ref().map(|d| d as &dyn ContinuousDictionary<f64>)
    }

    fn radius(&self, pass: usize) -> f64 {
        let e = &self.plan.estimates;
        if pass == 1 {
            e.radius
        } else {
            e.refine_radius.unwrap_or(e.radius)
        }
    }

    /// Every pass, then the relaxation.
    fn stages(&mut self, progress: &mut dyn FnMut(Progress) -> ControlFlow<()>) -> Result<StagesOut> {
        let n = self.cloud.n_points();
        let passes = self.denoiser.params.passes;
        let relax = self.denoiser.params.tangential;
        let stages = passes + usize::from(relax.is_some());
        // The pass before the current one (its neighbourhoods) and the current one.
        let (mut neighbourhoods, mut neighbourhood_moved): (Option<Vec<Point3<f64>>>, f64) = (None, 0.0);
        let mut current: Option<PassOut> = None;
        let mut moved = 0.0;
        let mut code_sizes = Vec::with_capacity(passes);
        for pass in 1..=passes {
            if let Some(PassOut { points, .. }) = current.take() {
                (neighbourhoods, neighbourhood_moved) = (Some(points), moved);
            }
            let before = Before { positions: neighbourhoods.as_deref(), moved: neighbourhood_moved };
            let mut points = vec![Point3::origin(); n];
            let mut coverage = vec![0u32; n];
            let mut codes = PatchCodes::new(n);
            for (t, tile) in self.tiles.tiles.iter().enumerate() {
                let share = self.with_growing_halo(self.pass_halo(pass, &before), |run, halo| {
                    run.pass_tile(pass, tile, halo, &before)
                })?;
                for (k, &i) in tile.points.iter().enumerate() {
                    points[i] = share.points[k];
                    coverage[i] = share.coverage[k];
                }
                for (k, code) in share.codes.into_iter().enumerate() {
                    codes.set(tile.points[k], code);
                }
                let total = self.tiles.tiles.len();
                report(progress, Progress::Tile { stage: pass, stages, done: t + 1, total })?;
            }
            code_sizes.push(codes.summary().0);
            moved = displacement(self.cloud.points(), &points);
            current = Some(PassOut { points, coverage, codes });
        }
        let Some(PassOut { points, coverage, codes }) = current else {
            return Err(Error::invalid("passes", 0, "must be at least 1"));
        };
        let skipped = codes.summary().1;
        let Some(relax) = relax else { return Ok(StagesOut { points, coverage, skipped, code_sizes }) };
        let mut out_points = vec![Point3::origin(); n];
        let mut out_coverage = vec![0u32; n];
        let last = Last {
            points: &points,
            moved,
            neighbourhoods: Before { positions: neighbourhoods.as_deref(), moved: neighbourhood_moved },
            codes: &codes,
        };
        let halo = self.relax_halo(passes, &last, &relax);
        for (t, tile) in self.tiles.tiles.iter().enumerate() {
            let share =
                self.with_growing_halo(halo, |run, halo| run.relax_tile(passes, tile, halo, &last, &relax))?;
            for (k, &i) in tile.points.iter().enumerate() {
                out_points[i] = share.points[k];
                out_coverage[i] = share.coverage[k];
            }
            let total = self.tiles.tiles.len();
            report(progress, Progress::Tile { stage: stages, stages, done: t + 1, total })?;
        }
        Ok(StagesOut { points: out_points, coverage: out_coverage, skipped, code_sizes })
    }

    /// Runs `stage` on `tile` with a halo grown until the tile's points are exact (at the
    /// latest when the halo holds the whole cloud).
    fn with_growing_halo<R>(
        &mut self,
        mut halo: f64,
        mut stage: impl FnMut(&mut Self, f64) -> Result<Option<R>>,
    ) -> Result<R> {
        let whole = (0..3).map(|a| self.tiles.high[a] - self.tiles.low[a]).fold(0.0, f64::max);
        loop {
            if let Some(share) = stage(self, halo)? {
                return Ok(share);
            }
            if halo > 2.0 * whole {
                // Unreachable: a halo over the whole cloud has open sides only.
                return Err(Error::invalid("halo", halo, "held the whole cloud and still missed points"));
            }
            self.stats.growths += 1;
            // A zero halo grows from a thousandth of the cloud.
            halo = (halo * HALO_GROWTH).max(whole / 1024.0);
        }
    }

    /// A first halo for a pass: a patch around each point of the tile, the patches around
    /// its points and their graph neighbours, the previous stage's motion.
    fn pass_halo(&self, pass: usize, before: &Before<'_>) -> f64 {
        if let Some(halo) = self.first_halo {
            return halo;
        }
        2.0 * self.radius(pass) + 3.0 * before.moved + 4.0 * self.plan.spacing()
    }

    fn relax_halo(&self, passes: usize, last: &Last<'_>, relax: &RelaxParams) -> f64 {
        if let Some(halo) = self.first_halo {
            return halo;
        }
        let reach = relax_reach(self.plan, relax);
        self.pass_halo(passes, &last.neighbourhoods)
            + self.radius(passes)
            + relax.iterations as f64 * (reach + 2.0 * last.moved)
    }

    /// Loads a tile with its halo, recording the load.
    fn load(&mut self, tile: &Tile, halo: f64) -> (Vec<usize>, Room) {
        let (indices, room) = self.tiles.load(self.cloud, tile, halo);
        self.stats.loaded += indices.len();
        self.stats.largest = self.stats.largest.max(indices.len());
        (indices, room)
    }

    /// The fits of a pass around the loaded points whose input lies within `margin` of
    /// `tile`, with their exactness; `None` if an own point may be in a patch that was not
    /// made or is inexact.
    fn fits(
        &self,
        pass: usize,
        tile: &Tile,
        margin: f64,
        (loaded, room, input): (&[usize], &Room, &[Point3<f64>]),
        before: &Before<'_>,
        codes: &Codes<'_>,
    ) -> Result<Option<TileFits>> {
        let tile_room = Room { low: tile.low, high: tile.high };
        let centres: Vec<usize> = (0..loaded.len()).filter(|&k| tile_room.near(&input[k], margin)).collect();
        let neighbourhoods = PointCloud::new(match before.positions {
            Some(p) => loaded.iter().map(|&i| p[i]).collect(),
            None => input.to_vec(),
        })?;
        let radius = self.radius(pass);
        let extractor = self.denoiser.extractor(radius)?;
        let source = extractor.bind(&neighbourhoods)?;
        let signal = (pass > 1).then_some(input);
        let fits = self.clock.time(Stage::Patches, || {
            self.denoiser.fit_centres(&source, &centres, signal, codes, &self.clock, &mut |_| Ok(()))
        })?;
        let at = neighbourhoods.points();
        let reach = source.reach();
        // A patch is exact if its ball and every reached point's graph neighbours were held.
        let held = |q: usize, within: f64| room.holds(&at[q], within, before.moved);
        let graph_held = |q: usize| reach.is_none_or(|k| held(q, k[q]));
        let mut tainted = vec![false; loaded.len()];
        let mut own_exact = vec![false; loaded.len()];
        for (fit, points) in fits.iter() {
            let centre = fit.centre as usize;
            own_exact[centre] = held(centre, radius) && points.clone().all(graph_held);
            if !own_exact[centre] {
                points.for_each(|q| tainted[q] = true);
            }
        }
        for skip in &fits.skipped {
            // A skipped patch's points are unknown; its Euclidean ball holds them all.
            let ball = neighbourhoods.within(&at[skip.centre], radius);
            own_exact[skip.centre] = held(skip.centre, radius) && ball.iter().all(|&q| graph_held(q));
            if !own_exact[skip.centre] {
                ball.iter().for_each(|&q| tainted[q] = true);
            }
        }
        let own = own_positions(loaded, &tile.points);
        if own.iter().any(|&k| tainted[k] || !room.holds(&at[k], radius, before.moved)) {
            return Ok(None);
        }
        drop(source);
        Ok(Some(TileFits { neighbourhoods, fits, tainted, own_exact, own }))
    }

    /// One pass over one tile; `None` if a tile point's result may have read beyond the
    /// halo.
    fn pass_tile(
        &mut self,
        pass: usize,
        tile: &Tile,
        halo: f64,
        before: &Before<'_>,
    ) -> Result<Option<PassShare>> {
        let (loaded, room) = self.load(tile, halo);
        let input: Vec<Point3<f64>> = loaded.iter().map(|&i| self.cloud.points()[i]).collect();
        let radius = self.radius(pass);
        let noise = self.plan.estimates.noise;
        let pursuit = self.denoiser.params.pursuit.for_patches(noise, radius)?;
        let codes = Codes::Coded {
            coding: Coding { radius, noise, dictionary: self.dictionary() },
            pursuit: pursuit.as_ref(),
        };
        // Centres whose patches may hold a tile point.
        let margin = radius + 2.0 * before.moved;
        let Some(TileFits { neighbourhoods, fits, own, .. }) =
            self.fits(pass, tile, margin, (&loaded, &room, &input), before, &codes)?
        else {
            return Ok(None);
        };
        let out = self.clock.time(Stage::Average, || {
            self.denoiser.average(&fits, &input, neighbourhoods.points(), None, noise, self.dictionary())
        })?;
        let mut codes: Vec<PatchCode> = vec![None; loaded.len()];
        for fit in fits.into_fits() {
            codes[fit.centre as usize] = Some((fit.code, fit.weight));
        }
        Ok(Some(PassShare {
            points: own.iter().map(|&k| out.points[k]).collect(),
            coverage: own.iter().map(|&k| out.coverage[k]).collect(),
            codes: own.iter().map(|&k| codes[k].take()).collect(),
        }))
    }

    /// The relaxation and re-projection over one tile; `None` if a tile point's result may
    /// have read beyond the halo.
    fn relax_tile(
        &mut self,
        pass: usize,
        tile: &Tile,
        halo: f64,
        last: &Last<'_>,
        relax: &RelaxParams,
    ) -> Result<Option<PassShare>> {
        let (loaded, room) = self.load(tile, halo);
        let input: Vec<Point3<f64>> = loaded.iter().map(|&i| self.cloud.points()[i]).collect();
        // The last pass's codes and weights; a patch that exists here but not in the pass
        // (or the reverse) is inexact.
        let given = |centre: usize| last.codes.get(loaded[centre]).unwrap_or((SparseCode::new(), 1.0));
        // Patches deeper in the halo than a radius could not be exact: a point without one
        // counts as inexact.
        let margin = halo - self.radius(pass);
        let inputs = (loaded.as_slice(), &room, input.as_slice());
        let Some(mut patches) =
            self.fits(pass, tile, margin, inputs, &last.neighbourhoods, &Codes::Given(&given))?
        else {
            return Ok(None);
        };
        for (fit, points) in patches.fits.iter() {
            if !last.codes.has(loaded[fit.centre as usize]) {
                patches.own_exact[fit.centre as usize] = false;
                points.for_each(|q| patches.tainted[q] = true);
            }
        }
        for skip in &patches.fits.skipped {
            if last.codes.has(loaded[skip.centre]) {
                patches.own_exact[skip.centre] = false;
            }
        }
        self.clock.time(Stage::Relax, || self.relax_loaded(&loaded, &room, last, relax, patches))
    }

    /// The relaxation of a loaded tile, step by step, tracking which points moved exactly,
    /// and its re-projection; `None` if a tile point's result may have read beyond the
    /// halo.
    fn relax_loaded(
        &self,
        loaded: &[usize],
        room: &Room,
        last: &Last<'_>,
        relax: &RelaxParams,
        mut patches: TileFits,
    ) -> Result<Option<PassShare>> {
        let (normals, mobility) = patches.fits.centre_motion(loaded.len(), relax.boundary_guard)?;
        let spacing = self.plan.spacing();
        let reach = relax_reach(self.plan, relax);
        let step = RelaxParams { iterations: 1, ..*relax };
        let mut exact = patches.own_exact.clone();
        let mut current: Vec<Point3<f64>> = loaded.iter().map(|&i| last.points[i]).collect();
        for iteration in 0..relax.iterations {
            let cloud = PointCloud::new(current)?;
            let moved = last.moved + iteration as f64 * relax.step * reach;
            let at = cloud.points();
            let next: Vec<bool> = map_indices(loaded.len(), |j| {
                exact[j]
                    && (mobility[j] <= 0.0
                        || room.holds(&at[j], reach, moved)
                            && cloud
                                .nearest(&at[j], relax.neighbours + 1)
                                .iter()
                                .all(|&(q, d)| d > reach || exact[q]))
            });
            exact = next;
            current = relax_tangentially(at, &normals, &mobility, spacing, &step)?;
        }
        for (_, points) in patches.fits.iter() {
            if points.clone().any(|q| !exact[q]) {
                points.for_each(|q| patches.tainted[q] = true);
            }
        }
        if patches.own.iter().any(|&k| patches.tainted[k]) {
            return Ok(None);
        }
        let out =
            self.denoiser.reproject(&patches.fits, &current, self.plan.estimates.noise, self.dictionary())?;
        Ok(Some(PassShare {
            points: patches.own.iter().map(|&k| out.points[k]).collect(),
            coverage: patches.own.iter().map(|&k| out.coverage[k]).collect(),
            codes: Vec::new(),
        }))
    }
}

/// What the relaxation reads of the last pass.
struct Last<'a> {
    points: &'a [Point3<f64>],
    moved: f64,
    neighbourhoods: Before<'a>,
    codes: &'a PatchCodes,
}

/// How far a relaxation neighbour can be.
fn relax_reach(plan: &DenoisePlan, relax: &RelaxParams) -> f64 {
    plan.spacing() * relax.kernel_width * RelaxParams::REACH_IN_WIDTHS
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

/// The largest distance between matching points.
fn displacement(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max)
}
