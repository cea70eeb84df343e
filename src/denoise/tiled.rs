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
//! - **complete neighbourhoods, checked**: a stage loads every point whose position the
//!   stage reads (the one its patches are extracted from, or for the relaxation the last
//!   pass's) lies in the box, and a point's result counts only if
//!   everything it read was loaded and exact — each patch ball, each point's graph
//!   neighbours, each relaxation neighbour — which the stage checks against the box. A
//!   tile whose own points fail the check is run again with a halo 1.5 times wider, so the
//!   halo adapts to the data (an outlier that reaches far widens only the tiles around it).
//!
//! Where the points live between stages is a [`TileStore`]'s choice: in memory
//! ([`Denoiser::denoise_tiled`]: one position per point per stage read, and after the last
//! pass each point's patch code and weight, about 100 bytes per point beside the tile's
//! load), or in files (the out-of-core driver, memory in the tile size alone).

use super::estimate::Estimates;
use super::fits::Fits;
use super::store::{in_box, Loaded, MemoryStore, Partition, PatchCode, PatchRecord, StageShare, TileStore};
use super::units::NoiseLevel;
use super::{
    in_spatial_order, report, to_input_order, Codes, Coding, DenoiseReport, Denoiser, DynDictionary,
    Progress, Stage, StageClock, Timings,
};
use crate::code::SparseCode;
use crate::dictionary::ContinuousDictionary;
use crate::error::{Error, Result};
use crate::geometry::{
    centre_motion, covering_centres, covering_reach, relax_tangentially, CentreStrategy, CloudGraph,
    PointCloud, RelaxParams, Spacing,
};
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

    /// The patch radius of pass `pass` (from 1).
    pub(crate) fn pass_radius(&self, pass: usize) -> f64 {
        let e = &self.estimates;
        if pass == 1 {
            e.radius
        } else {
            e.refine_radius.unwrap_or(e.radius)
        }
    }

    /// The mean distance from a point to its nearest other point.
    pub fn spacing(&self) -> f64 {
        self.estimates.spacing.mean_nearest()
    }

    /// The dictionary (`None` for plane projection).
    pub fn dictionary(&self) -> Option<&DynDictionary> {
        self.dictionary.as_ref()
    }

    /// The plan's numbers, as a file records them ([`DenoisePlan::from_numbers`]).
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn numbers(&self) -> PlanNumbers {
        let e = &self.estimates;
        let (mean_nearest, median_kth) = e.spacing.parts();
        PlanNumbers {
            mean_nearest,
            median_kth,
            noise: e.noise.cloud(),
            radius: e.radius,
            refine_radius: e.refine_radius,
            estimate_seconds: self.timings.estimate.as_secs_f64(),
            learn_seconds: self.timings.learn.as_secs_f64(),
        }
    }

    /// The plan of `numbers` with `dictionary`.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn from_numbers(n: PlanNumbers, dictionary: Option<DynDictionary>) -> Self {
        let seconds = |s: f64| std::time::Duration::try_from_secs_f64(s).unwrap_or_default();
        let estimates = Estimates {
            spacing: Spacing::from_parts(n.mean_nearest, n.median_kth),
            noise: NoiseLevel::in_cloud_units(n.noise),
            radius: n.radius,
            refine_radius: n.refine_radius,
        };
        let timings = Timings {
            estimate: seconds(n.estimate_seconds),
            learn: seconds(n.learn_seconds),
            ..Default::default()
        };
        Self { estimates, dictionary, timings }
    }
}

/// The numbers of a [`DenoisePlan`] besides its dictionary.
#[cfg_attr(not(feature = "io"), allow(dead_code))]
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PlanNumbers {
    pub(crate) mean_nearest: f64,
    pub(crate) median_kth: f64,
    pub(crate) noise: f64,
    pub(crate) radius: f64,
    pub(crate) refine_radius: Option<f64>,
    pub(crate) estimate_seconds: f64,
    pub(crate) learn_seconds: f64,
}

/// How [`Denoiser::denoise_tiled`] cuts the cloud into tiles (boxes). The layout changes
/// the cost, never the result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TileLayout {
    /// Cubes of this side, in the cloud's units (finite, `> 0`).
    Side(f64),
    /// Boxes of at most about this many points each (at least 1): the bounding box split
    /// recursively across the widest spread of its points, at the quantile that leaves
    /// each side a whole number of tiles, so that tiles are balanced (no slivers of the
    /// surface in a corner of a cube) and their halos small beside them. Out of core the
    /// splits are measured on a sample of 65,536 points, so tiles hold the count within a
    /// few percent.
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
    /// halos' overhead in memory and reading (1 without halos).
    pub load_factor: f64,
    /// Patches fitted over all tile stages, divided by the points times the stages: the
    /// halos' overhead in work (1 without halos).
    pub patch_factor: f64,
}

/// What one tile stage did, as the stages after it and the run's report need it: how far
/// the tile's points moved and where they went (the halos of later stages are sized from
/// it), its codes and its loads. A [`StageHistory`] holds them stage by stage.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct TileOutcome {
    /// How far the tile's points moved from their input at most.
    pub moved: f64,
    /// How far the tile's points moved at most from the positions the stage read them at
    /// (the stage before's output; the input for the first pass).
    pub stepped: f64,
    /// The low corner of the tile's new positions (`+∞` for a tile without points).
    pub low: [f64; 3],
    /// The high corner of the tile's new positions (`−∞` for a tile without points).
    pub high: [f64; 3],
    /// The tile's points centring a coded patch (passes only; 0 for the relaxation).
    pub coded: usize,
    /// The atoms of those patches' codes, added up.
    pub atoms: usize,
    /// The tile's points centring a patch too small to code (passes only).
    pub skipped: usize,
    /// Points loaded, over every attempt (halo growths included).
    pub loaded: usize,
    /// The most points one attempt loaded.
    pub largest_load: usize,
    /// Patches fitted (or found degenerate), over every attempt: the tile's own points'
    /// and those of the halo that reach them.
    pub patches: usize,
    /// Attempts run again with a wider halo.
    pub halo_growths: usize,
    /// The stage's times on this tile (`total`: its wall time).
    pub timings: Timings,
}

impl Default for TileOutcome {
    /// Nothing done yet: no motion, an empty extent, no loads.
    fn default() -> Self {
        Self {
            moved: 0.0,
            stepped: 0.0,
            low: [f64::INFINITY; 3],
            high: [f64::NEG_INFINITY; 3],
            coded: 0,
            atoms: 0,
            skipped: 0,
            loaded: 0,
            largest_load: 0,
            patches: 0,
            halo_growths: 0,
            timings: Timings::default(),
        }
    }
}

/// The [`TileOutcome`]s of a tiled run's stages so far, one list per stage in tile order:
/// what a stage needs to know of the stages before it (how far their points moved), and
/// what the run's report adds up.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageHistory {
    stages: Vec<Vec<TileOutcome>>,
}

impl StageHistory {
    /// No stage yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records the next stage: one outcome per tile, in tile order.
    pub fn push(&mut self, outcomes: Vec<TileOutcome>) {
        self.stages.push(outcomes);
    }

    /// The stages recorded.
    pub fn stages(&self) -> usize {
        self.stages.len()
    }

    /// The outcomes of each stage recorded, tile by tile.
    pub fn outcomes(&self) -> &[Vec<TileOutcome>] {
        &self.stages
    }

    /// Checks that the history holds `stages` stages of `tiles` tiles each.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn check(&self, stages: usize, tiles: usize) -> Result<()> {
        if self.stages.len() != stages {
            return Err(Error::invalid(
                "history",
                format_args!("{} stages where {stages} came before", self.stages.len()),
                "must hold every stage before the one run",
            ));
        }
        if let Some(wrong) = self.stages.iter().find(|s| s.len() != tiles) {
            return Err(Error::invalid(
                "history",
                format_args!("a stage of {} outcomes for {tiles} tiles", wrong.len()),
                "must have one outcome per tile",
            ));
        }
        // Halos are sized from these: a NaN would never be wide enough.
        let motion = self
            .stages
            .iter()
            .flatten()
            .flat_map(|o| [o.moved, o.stepped])
            .find(|m| !(m.is_finite() && *m >= 0.0));
        if let Some(moved) = motion {
            return Err(Error::invalid("history", format_args!("moved {moved}"), "must be finite and >= 0"));
        }
        let corners = |o: &TileOutcome| o.low.iter().chain(&o.high).any(|c| c.is_nan());
        if self.stages.iter().flatten().any(corners) {
            return Err(Error::invalid("history", "a NaN corner", "extents must be numbers"));
        }
        Ok(())
    }

    /// The outcomes of pass `output` (`None` for the input).
    fn stage(&self, output: usize) -> Option<&[TileOutcome]> {
        self.stages.get(output.checked_sub(1)?).map(Vec::as_slice)
    }

    /// How far any point moved from the input at most in pass `output`.
    fn farthest(&self, output: usize) -> f64 {
        self.stage(output).map_or(0.0, |s| s.iter().fold(0.0, |a: f64, o| a.max(o.moved)))
    }

    /// How far any point moved at most in pass `output` from where that pass read it.
    fn largest_step(&self, output: usize) -> f64 {
        self.stage(output).map_or(0.0, |s| s.iter().fold(0.0, |a: f64, o| a.max(o.stepped)))
    }

    /// The bounding box of the positions pass `output` gave the points of `tile` (`None`
    /// for the input, or a tile without points).
    fn tile_extent(&self, output: usize, tile: usize) -> Option<([f64; 3], [f64; 3])> {
        let o = self.stage(output)?.get(tile)?;
        (0..3).all(|a| o.low[a] <= o.high[a]).then_some((o.low, o.high))
    }

    /// The bounding box of pass `output`'s positions (`None` for the input).
    fn extent(&self, output: usize) -> Option<([f64; 3], [f64; 3])> {
        let mut extent = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        self.stage(output)?.iter().for_each(|o| enclose(&mut extent, (o.low, o.high)));
        Some(extent)
    }
}

/// Halos grow by this factor when a tile's points read beyond them.
const HALO_GROWTH: f64 = 1.5;

/// Relative slack on every completeness check, for the rounding of the distances.
const SLACK: f64 = 1e-9;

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

    /// Whether `q` lies within `margin` of the box (outside at most).
    fn near(&self, q: &Point3<f64>, margin: f64) -> bool {
        (0..3).all(|a| q[a] >= self.low[a] - margin && q[a] <= self.high[a] + margin)
    }

    /// The box grown by `margin` on every side.
    fn grown(&self, margin: f64) -> Self {
        Self { low: self.low.map(|c| c - margin), high: self.high.map(|c| c + margin) }
    }
}

/// The bounding box of a load's own points where its patches are extracted from.
fn own_box(load: &Load) -> Room {
    let at = load.points.neighbourhoods.as_deref().unwrap_or(&load.points.input);
    let mut own = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    load.points.own.iter().for_each(|&k| widen(&mut own, &at[k]));
    Room { low: own.0, high: own.1 }
}

/// Grows a bounding box to hold `p`.
fn widen(hull: &mut ([f64; 3], [f64; 3]), p: &Point3<f64>) {
    enclose(hull, (p.coords.into(), p.coords.into()));
}

/// Grows a bounding box to hold the box `low..high`.
fn enclose(hull: &mut ([f64; 3], [f64; 3]), (low, high): ([f64; 3], [f64; 3])) {
    for a in 0..3 {
        hull.0[a] = hull.0[a].min(low[a]);
        hull.1[a] = hull.1[a].max(high[a]);
    }
}

/// A tile stage's patch fits with the points whose results they make inexact.
struct TileFits {
    /// The loaded points at the positions the patches were extracted from.
    neighbourhoods: PointCloud<f64>,
    fits: Fits,
    /// Points some inexact patch (or inexact skip) may have reached.
    tainted: Vec<bool>,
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
    /// [`CentreStrategy::Every`] and [`CentreStrategy::Covering`] (the other strategies
    /// choose centres over the whole cloud), [`DenoiseParams::normals`](super::DenoiseParams::normals) (oriented over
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
        self.check_tiled()?;
        let (order, sorted) = in_spatial_order(cloud)?;
        let mut store = MemoryStore::new(&sorted, layout, self.params.passes)?;
        let plan = self.plan_sorted(&sorted, None, progress)?;
        let run = self.run_tiles(&plan, &mut store, first_halo, progress)?;
        let Some((points, coverage)) = store.output() else {
            return Err(Error::Empty { what: "tiled run output" });
        };
        let report = DenoiseReport {
            points: to_input_order(&order, &points),
            coverage: to_input_order(&order, &coverage),
            skipped_patches: run.skipped,
            mean_code_sizes: run.code_sizes.clone(),
            radius: plan.radius(),
            refine_radius: plan.refine_radius(),
            noise: plan.noise(),
            dictionary: plan.dictionary.clone(),
            timings: run.timings(Timings { total: start.elapsed(), ..plan.timings }),
            normals: None,
            outliers: None,
        };
        Ok(run.report(report))
    }

    /// The parameters a tiled run refuses: centres other than every point, normals.
    pub(crate) fn check_tiled(&self) -> Result<()> {
        for (name, centres) in
            [("centres", &self.params.centres), ("refine_centres", &self.params.refine_centres)]
        {
            if !matches!(centres, CentreStrategy::Every | CentreStrategy::Covering { .. }) {
                return Err(Error::invalid(
                    name,
                    format_args!("{centres:?}"),
                    "a tiled run centres patches by the positions alone (CentreStrategy::Every or Covering)",
                ));
            }
        }
        if self.params.normals {
            return Err(Error::invalid(
                "normals",
                true,
                "are oriented over the whole cloud, which a tiled run does not hold",
            ));
        }
        Ok(())
    }

    /// Every stage of a run with `plan`, tile by tile over `store`, each tile stage
    /// starting from `first_halo` (or one estimated from the radii and the motion).
    pub(crate) fn run_tiles(
        &self,
        plan: &DenoisePlan,
        store: &mut dyn TileStore,
        first_halo: Option<f64>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<TilesRun> {
        let mut history = StageHistory::new();
        let stages = self.stage_count();
        let total = store.tiles().len();
        for stage in 1..=stages {
            let mut run = TiledRun::new(self, plan, &mut *store, first_halo, &history);
            let mut outcomes = Vec::with_capacity(total);
            for t in 0..total {
                outcomes.push(run.stage_tile(stage, t)?);
                report(progress, Progress::Tile { stage, stages, done: t + 1, total })?;
            }
            history.push(outcomes);
        }
        Ok(self.tiles_run(&history, store.n_points()))
    }

    /// The halos' overhead in loaded points (points a tile stage loads beyond its own, per
    /// point and stage) predicted for tiles of about `points_per_tile` points of a run with
    /// `plan`, counted on `sample` (points of the cloud standing for `n`, in `bounds`):
    /// each stage's first halo around each tile's box, that box widened by twice the
    /// noise for the stages after the first (where the passes moved the points).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for 0 points per tile; [`Error::Empty`] for an empty
    /// sample.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn predicted_overhead(
        &self,
        plan: &DenoisePlan,
        sample: &[Point3<f64>],
        n: usize,
        bounds: ([f64; 3], [f64; 3]),
        points_per_tile: usize,
    ) -> Result<f64> {
        if sample.is_empty() {
            return Err(Error::Empty { what: "sample" });
        }
        let partition = Partition::new(TileLayout::PointsPerTile(points_per_tile), sample, n, bounds)?;
        let stages = self.stage_count();
        let mut loaded = 0usize;
        for stage in 1..=stages {
            let moved = if stage > 1 { 2.0 * plan.noise() } else { 0.0 };
            let halo = stage_halo(self, plan, stage, 0.0) + moved;
            for tile in partition.leaves() {
                let (low, high) = (tile.low.map(|c| c - halo), tile.high.map(|c| c + halo));
                loaded += sample.iter().filter(|p| in_box(p, low, high)).count();
            }
        }
        Ok(loaded as f64 / (sample.len() * stages) as f64 - 1.0)
    }

    /// The stages of a run: one per pass, then the relaxation if there is one.
    pub(crate) fn stage_count(&self) -> usize {
        self.params.passes + usize::from(self.params.tangential.is_some())
    }

    /// One tile of one stage of a run with `plan` over `store`, the stages before it
    /// recorded in `history`: its results kept in the store, its outcome returned.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a stage or tile out of range or a history that does
    /// not hold every stage before `stage`; the stage's errors.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn run_tile_stage(
        &self,
        plan: &DenoisePlan,
        store: &mut dyn TileStore,
        history: &StageHistory,
        stage: usize,
        tile: usize,
    ) -> Result<TileOutcome> {
        let stages = self.stage_count();
        if !(1..=stages).contains(&stage) {
            let value = format_args!("{stage} of {stages}");
            return Err(Error::invalid("stage", value, "must be one of the run's stages, from 1"));
        }
        let tiles = store.tiles().len();
        if tile >= tiles {
            return Err(Error::invalid(
                "tile",
                format_args!("{tile} of {tiles}"),
                "must be below the tile count",
            ));
        }
        history.check(stage - 1, tiles)?;
        TiledRun::new(self, plan, store, None, history).stage_tile(stage, tile)
    }

    /// What a run whose stages are all in `history` reports, over `n` points.
    pub(crate) fn tiles_run(&self, history: &StageHistory, n: usize) -> TilesRun {
        let outcomes = history.outcomes();
        let all = || outcomes.iter().flatten();
        let passes = outcomes.iter().take(self.params.passes);
        let code_sizes: Vec<f64> = passes
            .clone()
            .map(|s| {
                let (atoms, coded) = s.iter().fold((0, 0), |(a, c), o| (a + o.atoms, c + o.coded));
                atoms as f64 / coded.max(1) as f64
            })
            .collect();
        let skipped = passes.clone().next_back().map_or(0, |s| s.iter().map(|o| o.skipped).sum::<usize>());
        let timings = all().fold(Timings::default(), |t, o| add_timings(t, o.timings));
        TilesRun {
            tiles: outcomes.first().map_or(0, Vec::len),
            skipped,
            code_sizes,
            halo_growths: all().map(|o| o.halo_growths).sum(),
            largest_load: all().map(|o| o.largest_load).max().unwrap_or(0),
            load_factor: all().map(|o| o.loaded).sum::<usize>() as f64 / (n * outcomes.len()).max(1) as f64,
            patch_factor: all().map(|o| o.patches).sum::<usize>() as f64 / (n * outcomes.len()).max(1) as f64,
            timings,
        }
    }
}

/// Two timings added stage by stage.
fn add_timings(a: Timings, b: Timings) -> Timings {
    Timings {
        estimate: a.estimate + b.estimate,
        learn: a.learn + b.learn,
        extract: a.extract + b.extract,
        code: a.code + b.code,
        average: a.average + b.average,
        relax: a.relax + b.relax,
        outliers: a.outliers + b.outliers,
        total: a.total + b.total,
    }
}

/// What [`Denoiser::run_tiles`] reports besides what it left in the store.
pub(crate) struct TilesRun {
    pub(crate) tiles: usize,
    pub(crate) skipped: usize,
    pub(crate) code_sizes: Vec<f64>,
    pub(crate) halo_growths: usize,
    pub(crate) largest_load: usize,
    pub(crate) load_factor: f64,
    pub(crate) patch_factor: f64,
    /// The tile stages' times, added up.
    pub(crate) timings: Timings,
}

impl TilesRun {
    /// `base` with the stages the tiles ran (extraction, coding, averaging, relaxation)
    /// filled in.
    pub(crate) fn timings(&self, base: Timings) -> Timings {
        let t = &self.timings;
        Timings { extract: t.extract, code: t.code, average: t.average, relax: t.relax, ..base }
    }

    /// The [`TiledReport`] of this run with its `report`.
    pub(crate) fn report(&self, report: DenoiseReport) -> TiledReport {
        TiledReport {
            report,
            tiles: self.tiles,
            halo_growths: self.halo_growths,
            largest_load: self.largest_load,
            load_factor: self.load_factor,
            patch_factor: self.patch_factor,
        }
    }
}

struct TiledRun<'a> {
    denoiser: &'a Denoiser,
    plan: &'a DenoisePlan,
    store: &'a mut dyn TileStore,
    first_halo: Option<f64>,
    /// The stages done so far.
    history: &'a StageHistory,
    /// The tile stage running: its loads and times.
    outcome: TileOutcome,
    clock: StageClock,
}

/// The passes whose outputs a tile stage reads (0: the input): the positions its patches
/// are extracted from, and for the relaxation the last pass's.
#[derive(Debug, Clone, Copy, Default)]
struct Reads {
    neighbourhoods: usize,
    last: usize,
}

/// A tile's own points where a stage found them: their input, and the positions the stage
/// moved them from.
struct OwnPositions {
    input: Vec<Point3<f64>>,
    read: Vec<Point3<f64>>,
}

impl OwnPositions {
    fn of(own: &[usize], input: &[Point3<f64>], read: &[Point3<f64>]) -> Self {
        Self { input: own.iter().map(|&k| input[k]).collect(), read: own.iter().map(|&k| read[k]).collect() }
    }
}

/// A tile stage's points and the box they fill.
struct Load {
    points: Loaded,
    room: Room,
}

impl<'a> TiledRun<'a> {
    fn new(
        denoiser: &'a Denoiser,
        plan: &'a DenoisePlan,
        store: &'a mut dyn TileStore,
        first_halo: Option<f64>,
        history: &'a StageHistory,
    ) -> Self {
        let (outcome, clock) = (TileOutcome::default(), StageClock::default());
        Self { denoiser, plan, store, first_halo, history, outcome, clock }
    }

    fn dictionary(&self) -> Option<&'a dyn ContinuousDictionary<f64>> {
        let plan: &'a DenoisePlan = self.plan;
        plan.dictionary.as_ref().map(|d| d as &dyn ContinuousDictionary<f64>)
    }

    fn radius(&self, pass: usize) -> f64 {
        self.plan.pass_radius(pass)
    }

    /// One tile of `stage` (a pass, or the relaxation after the last): its results kept in
    /// the store, its outcome returned.
    fn stage_tile(&mut self, stage: usize, tile: usize) -> Result<TileOutcome> {
        let start = Instant::now();
        self.outcome = TileOutcome::default();
        self.clock = StageClock::default();
        let passes = self.denoiser.params.passes;
        let (own, share) = if stage <= passes {
            let reads = Reads { neighbourhoods: stage - 1, last: 0 };
            let halo = self.first_halo(stage);
            self.with_growing_halo(halo, |run, halo| run.pass_tile(stage, tile, halo, reads))?
        } else {
            let Some(relax) = self.denoiser.params.tangential else {
                return Err(Error::invalid("stage", stage, "must be a pass: the run does not relax"));
            };
            let reads = Reads { neighbourhoods: passes - 1, last: passes };
            let halo = self.first_halo(stage);
            self.with_growing_halo(halo, |run, halo| run.relax_tile(passes, tile, halo, reads, &relax))?
        };
        for record in share.codes.iter().flatten() {
            self.outcome.atoms += record.code.support.len();
            self.outcome.coded += 1;
        }
        for ((p, r), q) in own.input.iter().zip(&own.read).zip(&share.points) {
            self.outcome.moved = self.outcome.moved.max((p - q).norm());
            self.outcome.stepped = self.outcome.stepped.max((r - q).norm());
        }
        let mut extent = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        share.points.iter().for_each(|q| widen(&mut extent, q));
        (self.outcome.low, self.outcome.high) = extent;
        self.store.keep(tile, stage, share)?;
        self.outcome.timings = self.clock.fill(Timings { total: start.elapsed(), ..Default::default() });
        Ok(self.outcome)
    }

    /// Runs `stage` on a tile with a halo grown until the tile's points are exact (at the
    /// latest when the halo holds the whole cloud).
    fn with_growing_halo<R>(
        &mut self,
        mut halo: f64,
        mut stage: impl FnMut(&mut Self, f64) -> Result<Option<R>>,
    ) -> Result<R> {
        let (low, high) = self.store.bounds();
        let whole = (0..3).map(|a| high[a] - low[a]).fold(0.0, f64::max);
        loop {
            if let Some(share) = stage(self, halo)? {
                return Ok(share);
            }
            if halo > 2.0 * whole {
                // Unreachable: a halo over the whole cloud has open sides only.
                return Err(Error::invalid("halo", halo, "held the whole cloud and still missed points"));
            }
            self.outcome.halo_growths += 1;
            // A zero halo grows from a thousandth of the cloud.
            halo = (halo * HALO_GROWTH).max(whole / 1024.0);
        }
    }

    /// How far any point moved from the input at most in the passes a stage reads.
    fn farthest(&self, reads: Reads) -> f64 {
        self.history.farthest(reads.neighbourhoods).max(self.history.farthest(reads.last))
    }

    /// The halo `stage` starts from: the one given, or [`stage_halo`]'s.
    fn first_halo(&self, stage: usize) -> f64 {
        self.first_halo.unwrap_or_else(|| stage_halo(self.denoiser, self.plan, stage, self.last_step()))
    }

    /// How far the last pass moved any point at most from where it read it.
    fn last_step(&self) -> f64 {
        self.history.largest_step(self.denoiser.params.passes)
    }

    /// The box a stage's halo grows from: the bounding box of the tile's points where the
    /// stage reads them (the tile's box for the input), over both positions the
    /// relaxation reads. Halos grow from where the points are, not from the input's
    /// tile, so the motion of earlier passes does not widen them.
    fn core(&self, tile: usize, reads: Reads) -> Room {
        let own = self.store.tiles()[tile];
        let mut core = self.history.tile_extent(reads.neighbourhoods, tile).unwrap_or((own.low, own.high));
        self.history.tile_extent(reads.last, tile).into_iter().for_each(|e| enclose(&mut core, e));
        Room { low: core.0, high: core.1 }
    }

    /// Loads a tile with its halo for `stage` (reading `reads`): every point whose
    /// positions the stage searches lie in the box, recording the load.
    fn load(&mut self, tile: usize, halo: f64, stage: usize, reads: Reads) -> Result<Load> {
        let Room { low, high } = self.core(tile, reads).grown(halo);
        let points = self.store.load(tile, low, high, self.farthest(reads), stage)?;
        // Beyond the bounding box of every position the stage reads there is nothing to
        // miss.
        let mut everything = self.store.bounds();
        for output in [reads.neighbourhoods, reads.last] {
            self.history.extent(output).into_iter().for_each(|e| enclose(&mut everything, e));
        }
        let (bottom, top) = everything;
        let room = Room {
            low: [0, 1, 2].map(|a| if low[a] <= bottom[a] { f64::NEG_INFINITY } else { low[a] }),
            high: [0, 1, 2].map(|a| if high[a] >= top[a] { f64::INFINITY } else { high[a] }),
        };
        self.outcome.loaded += points.input.len();
        self.outcome.largest_load = self.outcome.largest_load.max(points.input.len());
        Ok(Load { points, room })
    }

    /// The fits of a pass around the loaded points `centre` chooses (by the positions the
    /// patches are extracted from), with their exactness; `None` if an own point may be
    /// in a patch that was not made or is inexact.
    fn fits(
        &mut self,
        pass: usize,
        load: &Load,
        centre: impl Fn(&Point3<f64>) -> bool,
        codes: &Codes<'_>,
    ) -> Result<Option<TileFits>> {
        let (input, room) = (&load.points.input, &load.room);
        let neighbourhoods = PointCloud::new(match &load.points.neighbourhoods {
            Some(p) => p.clone(),
            None => input.to_vec(),
        })?;
        let radius = self.radius(pass);
        let candidates: Vec<usize> =
            (0..input.len()).filter(|&k| centre(&neighbourhoods.points()[k])).collect();
        let covering = match *self.denoiser.params.pass_centres(pass) {
            CentreStrategy::Covering { patches_per_point, seed } => Some((patches_per_point, seed)),
            _ => None,
        };
        let cell_reach = covering.map_or(0.0, |(per_point, _)| covering_reach(radius, per_point));
        let centres = match covering {
            Some((per_point, seed)) => {
                covering_centres(&neighbourhoods, radius, &candidates, per_point, seed)
            }
            None => candidates.clone(),
        };
        let extractor = self.denoiser.extractor(radius, self.plan.estimates.noise)?;
        let source = extractor.bind(&neighbourhoods)?;
        let signal = (pass > 1).then_some(input.as_slice());
        let fits = self.clock.time(Stage::Patches, || {
            self.denoiser.fit_centres(&source, &centres, signal, codes, &self.clock, &mut |_| Ok(()))
        })?;
        self.outcome.patches += fits.len() + fits.skipped.len();
        let at = neighbourhoods.points();
        let reach = source.reach();
        // A patch is exact if its ball and every reached point's graph neighbours were held
        // (every point whose position lies in the room was loaded).
        let held = |q: usize, within: f64| room.holds(&at[q], within, 0.0);
        let graph_held = |q: usize| reach.is_none_or(|k| held(q, k[q]));
        let mut tainted = vec![false; input.len()];
        for (fit, points) in fits.iter() {
            let centre = fit.centre as usize;
            if !(held(centre, radius) && points.clone().all(graph_held)) {
                points.for_each(|q| tainted[q] = true);
            }
        }
        for skip in &fits.skipped {
            // A skipped patch's points are unknown; its Euclidean ball holds them all.
            let ball = neighbourhoods.within(&at[skip.centre], radius);
            if !(held(skip.centre, radius) && ball.iter().all(|&q| graph_held(q))) {
                ball.iter().for_each(|&q| tainted[q] = true);
            }
        }
        if covering.is_some() {
            // Whether a candidate centres a patch reads the points of its cell.
            for &c in candidates.iter().filter(|&&c| !held(c, cell_reach)) {
                neighbourhoods.within(&at[c], radius).into_iter().for_each(|q| tainted[q] = true);
            }
        }
        if load.points.own.iter().any(|&k| tainted[k] || !room.holds(&at[k], radius, 0.0)) {
            return Ok(None);
        }
        drop(source);
        Ok(Some(TileFits { neighbourhoods, fits, tainted }))
    }

    /// One pass over one tile: its points' input and their share; `None` if a tile point's
    /// result may have read beyond the halo.
    fn pass_tile(
        &mut self,
        pass: usize,
        tile: usize,
        halo: f64,
        reads: Reads,
    ) -> Result<Option<(OwnPositions, StageShare)>> {
        let load = self.load(tile, halo, pass, reads)?;
        let radius = self.radius(pass);
        let noise = self.plan.estimates.noise;
        let pursuit = self.denoiser.params.pursuit.for_patches(noise, radius)?;
        let codes = Codes::Coded {
            coding: Coding { radius, noise, dictionary: self.dictionary() },
            pursuit: pursuit.as_ref(),
        };
        // Centres whose patches may hold a tile point.
        let near = own_box(&load).grown(radius);
        let Some(TileFits { neighbourhoods, fits, .. }) =
            self.fits(pass, &load, |p| near.near(p, 0.0), &codes)?
        else {
            return Ok(None);
        };
        let input = &load.points.input;
        let out = self.clock.time(Stage::Average, || {
            self.denoiser.average(&fits, input, neighbourhoods.points(), None, noise, self.dictionary())
        })?;
        let own = &load.points.own;
        self.outcome.skipped = fits.skipped.iter().filter(|s| own.binary_search(&s.centre).is_ok()).count();
        // With what the relaxation moves each centre by (the store keeps it for the last
        // pass only).
        let mut codes: Vec<PatchCode> = vec![None; input.len()];
        for fit in fits.into_fits() {
            let (normal, offset) = (fit.frame.normal(), fit.offset);
            codes[fit.centre as usize] =
                Some(PatchRecord { code: fit.code, weight: fit.weight, normal, offset });
        }
        let read = load.points.neighbourhoods.as_deref().unwrap_or(input);
        Ok(Some((
            OwnPositions::of(own, input, read),
            StageShare {
                points: own.iter().map(|&k| out.points[k]).collect(),
                coverage: own.iter().map(|&k| out.coverage[k]).collect(),
                codes: own.iter().map(|&k| codes[k].take()).collect(),
            },
        )))
    }

    /// The relaxation and re-projection over one tile; `None` if a tile point's result may
    /// have read beyond the halo.
    fn relax_tile(
        &mut self,
        pass: usize,
        tile: usize,
        halo: f64,
        reads: Reads,
        relax: &RelaxParams,
    ) -> Result<Option<(OwnPositions, StageShare)>> {
        let load = self.load(tile, halo, pass + 1, reads)?;
        // The patches that may hold a tile point, with the last pass's codes and weights:
        // a patch that exists here but not in the pass (or the reverse) is inexact and
        // taints its points.
        let last_codes = &load.points.codes;
        let given = |centre: usize| {
            last_codes[centre].as_ref().map_or((SparseCode::new(), 1.0), |r| (r.code.clone(), r.weight))
        };
        // The patches around the points a tile point's relaxation reads too: a point that
        // centres none moves by the nearest centre's patch that holds it.
        // They lie within the relaxation's steps of the tile's points where the relaxation
        // reads them, near where the patches are made; a wider halo takes in more of them.
        let lent = lent_reach(self.denoiser, self.plan, relax, self.last_step());
        let around = (halo - patch_reach(self.plan, pass)).max(lent);
        let complete = self.core(tile, reads).grown(around);
        let near = complete.grown(self.radius(pass));
        let Some(mut patches) = self.fits(pass, &load, |p| near.near(p, 0.0), &Codes::Given(&given))? else {
            return Ok(None);
        };
        for (fit, points) in patches.fits.iter() {
            if last_codes[fit.centre as usize].is_none() {
                points.for_each(|q| patches.tainted[q] = true);
            }
        }
        for skip in &patches.fits.skipped {
            if last_codes[skip.centre].is_some() {
                let at = &patches.neighbourhoods.points()[skip.centre];
                let ball = patches.neighbourhoods.within(at, self.radius(pass));
                ball.into_iter().for_each(|q| patches.tainted[q] = true);
            }
        }
        let share = self.clock.time(Stage::Relax, || self.relax_loaded(&load, relax, patches, &complete))?;
        let own = || OwnPositions::of(&load.points.own, &load.points.input, &load.points.last);
        Ok(share.map(|share| (own(), share)))
    }

    /// The relaxation of a loaded tile, step by step, tracking which points moved exactly,
    /// and its re-projection; `None` if a tile point's result may have read beyond the
    /// halo. The points that centre no patch move by the patches made around them: those
    /// in `complete` have all of theirs.
    fn relax_loaded(
        &self,
        load: &Load,
        relax: &RelaxParams,
        patches: TileFits,
        complete: &Room,
    ) -> Result<Option<StageShare>> {
        let n = load.points.input.len();
        // Each point moves by the patch the last pass centred on it, as that pass kept it.
        let centred = load
            .points
            .codes
            .iter()
            .enumerate()
            .filter_map(|(k, r)| r.as_ref().map(|r| (k, r.normal, r.offset)));
        let (mut normals, mut mobility) = centre_motion(n, centred, relax.boundary_guard)?;
        // The others move by the nearest centre's patch that holds them, found among the
        // patches made: all of them for the points whose relaxation a tile point can read.
        let centring = patches.fits.centring(n)?;
        let last = &load.points.last;
        patches.fits.lend_motion(last, &centring, relax.boundary_guard, &mut normals, &mut mobility);
        let at = patches.neighbourhoods.points();
        let spacing = self.plan.spacing();
        let reach = relax_reach(self.plan, relax);
        let step = RelaxParams { iterations: 1, ..*relax };
        let mut exact: Vec<bool> =
            (0..n).map(|j| centring[j] || !patches.tainted[j] && complete.near(&at[j], 0.0)).collect();
        let mut current = load.points.last.clone();
        for iteration in 0..relax.iterations {
            // Every point whose last-pass position lies in the room was loaded.
            let moved = iteration as f64 * relax.step * reach;
            // A moving point stays exact if its neighbourhood was loaded and no inexact
            // point lies within a relaxation neighbour's reach (a superset of the
            // neighbours it reads): the inexact points are few, near the load's edge.
            let inexact: Vec<Point3<f64>> = (0..n).filter(|&j| !exact[j]).map(|j| current[j]).collect();
            let inexact = if inexact.is_empty() { None } else { Some(PointCloud::new(inexact)?) };
            let next: Vec<bool> = map_indices(n, |j| {
                exact[j]
                    && (mobility[j] <= 0.0
                        || load.room.holds(&current[j], reach, moved)
                            && inexact
                                .as_ref()
                                .is_none_or(|c| c.nearest(&current[j], 1).iter().all(|&(_, d)| d > reach)))
            });
            exact = next;
            current = relax_tangentially(&current, &normals, &mobility, spacing, &step)?;
        }
        // A point's re-projection reads its own relaxed position and the fits of the
        // patches around it (their frames, codes and weights, from the last pass's
        // positions), nothing of their other points.
        let own = &load.points.own;
        if own.iter().any(|&k| patches.tainted[k] || !exact[k]) {
            return Ok(None);
        }
        let out =
            self.denoiser.reproject(&patches.fits, &current, self.plan.estimates.noise, self.dictionary())?;
        Ok(Some(StageShare {
            points: own.iter().map(|&k| out.points[k]).collect(),
            coverage: own.iter().map(|&k| out.coverage[k]).collect(),
            codes: Vec::new(),
        }))
    }
}

/// The halo a stage of a run with `plan` starts from, around the tile's points where the
/// stage reads them ([`TiledRun::core`]).
///
/// - A pass: the centres of the patches around the tile's points (a radius), and what
///   those patches read ([`patch_reach`]).
/// - The relaxation: a tile point's result reads the patches around it (as a pass does)
///   and its own relaxed position, which reads the points its relaxation steps reach and
///   how each moves: the normal and offset of its own patch, which the last pass kept.
fn stage_halo(denoiser: &Denoiser, plan: &DenoisePlan, stage: usize, last_step: f64) -> f64 {
    let passes = denoiser.params.passes;
    match denoiser.params.tangential {
        Some(relax) if stage > passes => {
            let patches = plan.pass_radius(passes) + patch_reach(plan, passes);
            let lent = lent_reach(denoiser, plan, &relax, last_step);
            match last_centres(denoiser) {
                // A point that centres no patch moves by the patches around it.
                CentreStrategy::Covering { .. } => lent + patches,
                _ => lent.max(patches),
            }
        }
        _ => plan.pass_radius(stage) + patch_reach(plan, stage),
    }
}

/// How far a patch of pass `pass` reads from its centre: its points (a radius) and their
/// graph neighbours (a margin of spacings).
fn patch_reach(plan: &DenoisePlan, pass: usize) -> f64 {
    plan.pass_radius(pass) + 4.0 * plan.spacing()
}

/// How far the relaxation's steps read from a point: its neighbours, step after step.
fn relax_steps(plan: &DenoisePlan, relax: &RelaxParams) -> f64 {
    relax.iterations as f64 * (1.0 + relax.step) * relax_reach(plan, relax)
}

/// How far from a tile's points (where the last pass read them) the relaxation reads
/// points and what moves them: its steps; with thinned centres also the last pass's
/// largest step twice (a tile point's and a neighbour's), for a point that centres no
/// patch moves by the patches around where that pass put it.
fn lent_reach(denoiser: &Denoiser, plan: &DenoisePlan, relax: &RelaxParams, last_step: f64) -> f64 {
    let steps = relax_steps(plan, relax);
    match last_centres(denoiser) {
        CentreStrategy::Covering { .. } => steps + 2.0 * last_step,
        _ => steps,
    }
}

/// The centres of the last pass, whose patches the relaxation reads.
fn last_centres(denoiser: &Denoiser) -> &CentreStrategy {
    denoiser.params.pass_centres(denoiser.params.passes)
}

/// How far a relaxation neighbour can be.
fn relax_reach(plan: &DenoisePlan, relax: &RelaxParams) -> f64 {
    plan.spacing() * relax.kernel_width * RelaxParams::REACH_IN_WIDTHS
}
