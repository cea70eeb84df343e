//! Out-of-core runs: a point file denoised tile by tile through files on disk, in memory
//! bounded by the tile size, with every output point identical to the in-memory run's.
//!
//! A run streams the input twice: once for the bounding box and a sample that sizes the
//! tiles, once to bucket every point (its index and position) into one file per tile
//! (`tile_files`). Each tile file is then sorted in the cloud's spatial order. The plan
//! (spacing, noise, radii, dictionary) is measured on a bounded sample gathered from the
//! tile files (`denoise::sample`), and the stages of a tiled run
//! ([`Denoiser::denoise_tiled`]) read each tile and its halo from the tile files and write
//! their results to one file per tile and stage. A last stream writes the output in the
//! input's order, the file's other content kept.
//!
//! [`denoise_out_of_core`] does it all in one call. A [`TileJob`] does it in steps that
//! separate processes, or machines sharing the folder, can run: prepare once, run each
//! tile of each stage anywhere (a pure step: the same files give the same bytes, so a
//! step lost with its worker can simply run again), finish once.

use super::stream::PointFile;
use super::tile_files::{write_output, DiskStore, Survey};
use super::FileFormat;
use crate::basis::{AnyBasis, BasisDescriptor, KnownBasis};
use crate::denoise::{
    report, DenoiseParams, DenoisePlan, Denoiser, DynDictionary, PlanNumbers, Progress, StageHistory,
    TileBox, TileOutcome, Timings,
};
use crate::dictionary::BasisDictionary;
use crate::error::{check_count, Error, Result};
use nalgebra::{DMatrix, Vector3};
use std::fmt::Write as _;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How [`denoise_out_of_core`] works.
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfCore {
    /// The folder the tile files go in, inside a new folder of their own removed at the
    /// end (`None`: the output's folder; a system temporary folder may be held in memory).
    /// Needs free space for about 100 bytes per point.
    pub work_dir: Option<PathBuf>,
    /// About this many points per tile
    /// ([`TileLayout::PointsPerTile`](crate::TileLayout::PointsPerTile)); memory grows
    /// with it, the halos' overhead shrinks. `None`: chosen from the plan
    /// ([`AUTO_TILE_POINTS`]).
    pub points_per_tile: Option<usize>,
}

impl Default for OutOfCore {
    /// The output's folder, the tile size chosen from the plan.
    fn default() -> Self {
        Self { work_dir: None, points_per_tile: None }
    }
}

/// The tile sizes a run chooses from when it is given none, smallest first: the smallest
/// whose halos the plan predicts to add at most [`AUTO_OVERHEAD`] loaded points per
/// point and stage (the largest if none does). The halos are a few patch radii wide, so
/// a cloud whose noise is large beside its point spacing needs larger tiles. The largest
/// bounds a tile stage's memory at about 2.3 GB (about 1 KB per loaded point,
/// `docs/scaling.md`).
pub const AUTO_TILE_POINTS: [usize; 3] = [500_000, 1_000_000, 2_000_000];

/// The halos' overhead in loaded points (per point and stage) an automatic tile size keeps
/// under, as the plan predicts it ([`AUTO_TILE_POINTS`]).
pub const AUTO_OVERHEAD: f64 = 0.15;

/// What [`denoise_out_of_core`] did.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct OutOfCoreReport {
    /// Points read and written.
    pub points: usize,
    /// Tiles holding points.
    pub tiles: usize,
    /// The noise level (file units).
    pub noise: f64,
    /// The first pass's patch radius.
    pub radius: f64,
    /// The tile size the tiles were cut for (given, or chosen from the plan).
    pub points_per_tile: usize,
    /// The halos' overhead the plan predicted for them ([`TileJob::predicted_overhead`]),
    /// against the measured `load_factor − 1`.
    pub predicted_overhead: f64,
    /// The later passes' patch radius.
    pub refine_radius: Option<f64>,
    /// The dictionary (`None` for plane projection).
    pub dictionary: Option<DynDictionary>,
    /// Points without a patch in the last pass.
    pub skipped_patches: usize,
    /// Each pass's mean number of atoms per patch.
    pub mean_code_sizes: Vec<f64>,
    /// Points no patch covered, written where they were.
    pub left_in_place: usize,
    /// Tile stages run again with a wider halo.
    pub halo_growths: usize,
    /// The most points one tile stage loaded.
    pub largest_load: usize,
    /// Points loaded over all tile stages, divided by the points times the stages (the
    /// halos' overhead in memory and reading: 1 without halos).
    pub load_factor: f64,
    /// Patches fitted over all tile stages, divided by the points times the stages (the
    /// halos' overhead in work: 1 without halos).
    pub patch_factor: f64,
    /// The stages' wall times (`total` includes reading, bucketing and writing).
    pub timings: Timings,
}

/// Denoises the point file `input` into `output` (the same format) as
/// [`Denoiser::denoise_tiled`] does with [`TileLayout::PointsPerTile`](crate::TileLayout),
/// through tile files on disk: memory is bounded by the tile size (the largest tile with
/// its halo, and the plan's sample), not by the cloud. Every output point is identical,
/// bit for bit, to the in-memory run's ([`Denoiser::denoise`] on the file's points taken
/// relative to the rounded centre of their bounding box, as the command line does); points
/// no patch covered keep their input exactly. The output keeps everything else the input
/// holds (XYZ columns and header comments, every PLY property and element) and is written
/// in the input's order. Reads XYZ, binary PLY (`vertex` first, fixed-size records,
/// float or double positions) and, with the `las` feature, LAS and LAZ (every record's
/// fields, the header's scale, offset and VLRs kept; its bounds those of the output).
/// Progress is reported after each tile of each stage. The steps are those of a
/// [`TileJob`], run here one after the other in a folder removed at the end.
///
/// # Errors
/// As [`Denoiser::denoise_tiled`]; [`Error::InvalidParameter`] for an output of another
/// format than the input, a format that cannot be streamed or 0 points per tile;
/// [`Error::Io`] for files that cannot be read or written; the readers' errors, naming
/// the file.
pub fn denoise_out_of_core(
    denoiser: &Denoiser,
    input: &Path,
    output: &Path,
    options: &OutOfCore,
    progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
) -> Result<OutOfCoreReport> {
    let start = Instant::now();
    denoiser.check_tiled()?;
    if let Some(count) = options.points_per_tile {
        check_count("points_per_tile", count, usize::MAX)?;
    }
    check_output(&PointFile::open(input)?, output)?;
    let beside = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let work = WorkDir::new(options.work_dir.as_deref().unwrap_or(beside))?;
    let job = TileJob::prepare(denoiser, input, &work.path, options.points_per_tile, progress)?;
    let (stages, total) = (job.stages(), job.tiles());
    let mut history = StageHistory::new();
    for stage in 1..=stages {
        let mut outcomes = Vec::with_capacity(total);
        for tile in 0..total {
            outcomes.push(job.run_tile(stage, tile, &history)?);
            report(progress, Progress::Tile { stage, stages, done: tile + 1, total })?;
        }
        history.push(outcomes);
        job.prune(stage)?;
    }
    let mut report = job.finish(output, &history)?;
    report.timings.total = start.elapsed();
    Ok(report)
}

/// How a job without a tile size chooses one: the first of `sizes` whose predicted
/// overhead is at most `bound` ([`AUTO_TILE_POINTS`], [`AUTO_OVERHEAD`]).
#[derive(Clone, Copy)]
struct Automatic<'a> {
    sizes: &'a [usize],
    bound: f64,
}

/// The tile size `given` or, without one, the smallest of `automatic`'s whose halos
/// `plan` predicts within its bound on the survey's sample (the largest if none); with
/// the predicted overhead.
fn tile_points(
    denoiser: &Denoiser,
    plan: &DenoisePlan,
    survey: &Survey,
    given: Option<usize>,
    automatic: Automatic<'_>,
) -> Result<(usize, f64)> {
    // One tile (a count of at least the points) predicts no overhead.
    let predict = |count| denoiser.predicted_overhead(plan, survey.sample(), survey.n, survey.bounds, count);
    match given {
        Some(count) => Ok((count, predict(count)?)),
        None => smallest_within(automatic.sizes, automatic.bound, predict),
    }
}

/// The first of `sizes` whose `overhead` is at most `bound` (the last if none), with its
/// overhead.
fn smallest_within(
    sizes: &[usize],
    bound: f64,
    overhead: impl Fn(usize) -> Result<f64>,
) -> Result<(usize, f64)> {
    let mut chosen = (0, f64::INFINITY);
    for &count in sizes {
        chosen = (count, overhead(count)?);
        if chosen.1 <= bound {
            break;
        }
    }
    Ok(chosen)
}

/// The error for an output of another format than the input's.
fn check_output(file: &PointFile, output: &Path) -> Result<()> {
    if FileFormat::of(output)? != file.format() {
        return Err(Error::invalid("output", output.display(), "must have the input's format"));
    }
    Ok(())
}

/// An out-of-core run ([`denoise_out_of_core`]) in steps, for runs spread over processes
/// or machines that share its folder (the Python package's Dask integration runs one task
/// per step):
///
/// 1. [`prepare`](Self::prepare), once: buckets the input into tile files in the job's
///    folder, measures the plan on a bounded sample, and records both in the folder's
///    manifest (`job`);
/// 2. [`run_tile`](Self::run_tile) for every tile of stage 1, then of stage 2, … (the
///    tiles of a stage in any order and on any process that [`open`](Self::open)s the
///    folder), each given the [`StageHistory`] of the stages before;
/// 3. [`finish`](Self::finish), once: writes the output in the input's order.
///
/// Every step is pure: it reads files the steps before it wrote and replaces its own
/// results whole (written beside and renamed), so a step stopped halfway, or run twice,
/// leaves the same bytes. The output is that of [`denoise_out_of_core`], bit for bit,
/// whatever the processes and their thread counts. The job does not remove its folder.
///
/// # Example
/// ```
/// use cloud_dictionary::{io, rng::Rng, DenoiseParams, Denoiser, StageHistory};
/// use nalgebra::Point3;
/// let dir = std::env::temp_dir().join(format!("cd-job-doc-{}", std::process::id()));
/// let mut rng = Rng::new(3);
/// let points: Vec<_> = (0..3000)
///     .map(|_| {
///         let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
///         Point3::new(x, y, 0.2 * (2.0 * x).sin() + 0.01 * rng.normal())
///     })
///     .collect();
/// std::fs::create_dir_all(&dir).map_err(|e| cloud_dictionary::Error::io("create", &dir, e))?;
/// let input = dir.join("in.xyz");
/// io::write(&input, &points)?;
/// let denoiser = Denoiser::new(DenoiseParams { learning_iterations: 2, ..Default::default() })?;
/// let job = io::TileJob::prepare(&denoiser, &input, &dir.join("job"), Some(1000), &mut |_| std::ops::ControlFlow::Continue(()))?;
/// let mut history = StageHistory::new();
/// for stage in 1..=job.stages() {
///     // Each step could run in another process: `TileJob::open(&denoiser, folder)`.
///     let outcomes = (0..job.tiles()).map(|t| job.run_tile(stage, t, &history)).collect::<Result<_, _>>()?;
///     history.push(outcomes);
/// }
/// let report = job.finish(&dir.join("out.xyz"), &history)?;
/// assert_eq!(report.points, 3000);
/// # std::fs::remove_dir_all(&dir).ok();
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct TileJob {
    denoiser: Denoiser,
    input: PathBuf,
    stamp: InputStamp,
    centre: Vector3<f64>,
    points_per_tile: usize,
    predicted_overhead: f64,
    store: DiskStore,
    plan: DenoisePlan,
}

/// The name of a job's manifest in its folder.
const MANIFEST: &str = "job";

/// The first line of a manifest.
const MANIFEST_FORMAT: &str = "cloud-dictionary tile job 3";

impl TileJob {
    /// Prepares a job denoising the point file `input` (XYZ, binary PLY, LAS or LAZ, as
    /// [`denoise_out_of_core`]) in tiles of about `points_per_tile` points (`None`: chosen
    /// from the plan, [`AUTO_TILE_POINTS`]), in the folder `dir` (created if missing; it
    /// must be empty). Progress is reported for the plan's learning.
    ///
    /// # Errors
    /// As [`denoise_out_of_core`]; [`Error::InvalidParameter`] for a folder that holds
    /// files or an input path that is not UTF-8 or holds a line break.
    pub fn prepare(
        denoiser: &Denoiser,
        input: &Path,
        dir: &Path,
        points_per_tile: Option<usize>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<Self> {
        let automatic = Automatic { sizes: &AUTO_TILE_POINTS, bound: AUTO_OVERHEAD };
        Self::prepare_with(denoiser, input, dir, points_per_tile, automatic, progress)
    }

    /// [`prepare`](Self::prepare) choosing an automatic tile size by `automatic`.
    fn prepare_with(
        denoiser: &Denoiser,
        input: &Path,
        dir: &Path,
        points_per_tile: Option<usize>,
        automatic: Automatic<'_>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<Self> {
        denoiser.check_tiled()?;
        if let Some(count) = points_per_tile {
            check_count("points_per_tile", count, usize::MAX)?;
        }
        let file = PointFile::open(input)?;
        let input = std::path::absolute(input).map_err(|e| Error::io("read", input, e))?;
        if input.to_str().is_none_or(|s| s.contains(['\n', '\r'])) {
            return Err(Error::invalid("input", input.display(), "must be a UTF-8 path without line breaks"));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io("create", dir, e))?;
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::io("read", dir, e))?;
        if entries.next().is_some() {
            return Err(Error::invalid(
                "job folder",
                dir.display(),
                "must be empty (a job writes over nothing)",
            ));
        }
        let stamp = InputStamp::of(&input)?;
        let survey = Survey::of(&file)?;
        let passes = denoiser.params().passes;
        let first = points_per_tile.unwrap_or(automatic.sizes[0]);
        let mut store = DiskStore::bucket(&file, &survey, first, dir, passes)?;
        // The plan does not depend on the tiles: measured on the first, it holds for any.
        let plan = denoiser.plan_streamed(&mut store, progress)?;
        let (chosen, predicted_overhead) = tile_points(denoiser, &plan, &survey, points_per_tile, automatic)?;
        if chosen != first {
            store.remove_inputs()?;
            store = DiskStore::bucket(&file, &survey, chosen, dir, passes)?;
        }
        let centre = survey.centre;
        let job = Self {
            denoiser: denoiser.clone(),
            input,
            stamp,
            centre,
            points_per_tile: chosen,
            predicted_overhead,
            store,
            plan,
        };
        job.write_manifest()?;
        Ok(job)
    }

    /// Opens the job prepared in `dir`, for `denoiser` (the parameters it was prepared
    /// with).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for other parameters than the job's or an input file
    /// changed since (its size or modification time); [`Error::Malformed`] for a manifest
    /// this version did not write; [`Error::Io`] for files that cannot be read.
    pub fn open(denoiser: &Denoiser, dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io("read", &path, e))?;
        let job = Self::parse(denoiser, dir, &text).map_err(|e| e.in_file(&path))?;
        job.check_input()?;
        Ok(job)
    }

    /// The tiles (holding points), in their fixed order.
    pub fn tiles(&self) -> usize {
        self.store.tiles.len()
    }

    /// The points of each tile.
    pub fn tile_points(&self) -> &[usize] {
        &self.store.sizes
    }

    /// The stages: one per pass, then the relaxation (if the parameters relax).
    pub fn stages(&self) -> usize {
        self.denoiser.stage_count()
    }

    /// The tile size the tiles were cut for (given to [`prepare`](Self::prepare), or
    /// chosen from the plan).
    pub fn points_per_tile(&self) -> usize {
        self.points_per_tile
    }

    /// The halos' overhead in loaded points (per point and stage, minus one) the plan
    /// predicted for the tiles at [`prepare`](Self::prepare) (each stage's first halo
    /// around each tile's box, counted on a sample); the run measures it
    /// ([`OutOfCoreReport::load_factor`]).
    pub fn predicted_overhead(&self) -> f64 {
        self.predicted_overhead
    }

    /// The input's points.
    pub fn points(&self) -> usize {
        self.store.n
    }

    /// The run's global choices, fixed at [`prepare`](Self::prepare).
    pub fn plan(&self) -> &DenoisePlan {
        &self.plan
    }

    /// Runs `tile` of `stage` (both from 1 and 0: `1..=stages()`, `0..tiles()`), reading
    /// the tile files and the stages before it, and writes its results into the folder;
    /// `history` holds the outcomes of every tile of every stage before `stage`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a stage or tile out of range or an incomplete
    /// history; [`Error::Io`] and [`Error::MalformedBinary`] for missing or damaged files
    /// (a stage before this one not run for every tile); the stage's errors.
    pub fn run_tile(&self, stage: usize, tile: usize, history: &StageHistory) -> Result<TileOutcome> {
        let mut store = self.store.clone();
        self.denoiser.run_tile_stage(&self.plan, &mut store, history, stage, tile)
    }

    /// Removes the files no stage after `done` reads (call it once every tile of stage
    /// `done` has run; a stage run again after it would miss them).
    ///
    /// # Errors
    /// [`Error::Io`] for a folder that cannot be read or files that cannot be removed.
    pub fn prune(&self, done: usize) -> Result<()> {
        self.store.prune(done)
    }

    /// Writes the output: the input file with the last stage's positions, in the input's
    /// order and format (everything else it holds kept, as [`denoise_out_of_core`]), once
    /// `history` holds every stage. `timings.total` is the time of the steps added up
    /// (more than the wall time when they ran side by side).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an incomplete history, an output of another format
    /// than the input or an input changed since the job was prepared; [`Error::Io`] for
    /// files that cannot be read or written.
    pub fn finish(&self, output: &Path, history: &StageHistory) -> Result<OutOfCoreReport> {
        let start = Instant::now();
        history.check(self.stages(), self.tiles())?;
        let file = PointFile::open(&self.input)?;
        check_output(&file, output)?;
        self.check_input()?;
        let results = self.store.dir.join("results");
        let left_in_place = self.store.write_results(&results, self.stages())?;
        write_output(&file, output, &results, self.centre)?;
        std::fs::remove_file(&results).map_err(|e| Error::io("remove", &results, e))?;
        let run = self.denoiser.tiles_run(history, self.points());
        let plan = &self.plan;
        let steps = plan.timings.estimate + plan.timings.learn + run.timings.total + start.elapsed();
        Ok(OutOfCoreReport {
            points: self.points(),
            tiles: run.tiles,
            noise: plan.noise(),
            radius: plan.radius(),
            points_per_tile: self.points_per_tile,
            predicted_overhead: self.predicted_overhead,
            refine_radius: plan.refine_radius(),
            dictionary: plan.dictionary().cloned(),
            skipped_patches: run.skipped,
            mean_code_sizes: run.code_sizes.clone(),
            left_in_place,
            halo_growths: run.halo_growths,
            largest_load: run.largest_load,
            load_factor: run.load_factor,
            patch_factor: run.patch_factor,
            timings: run.timings(Timings { total: steps, ..plan.timings }),
        })
    }

    /// The error for an input changed since the job was prepared.
    fn check_input(&self) -> Result<()> {
        if InputStamp::of(&self.input)? != self.stamp {
            return Err(Error::invalid(
                "input",
                self.input.display(),
                "changed since the job was prepared (size or modification time)",
            ));
        }
        Ok(())
    }

    /// Writes the manifest (beside, then renamed).
    fn write_manifest(&self) -> Result<()> {
        let mut text = String::new();
        let mut line = |args: std::fmt::Arguments<'_>| {
            let _ = writeln!(text, "{args}");
        };
        let joined = |xs: &[f64]| xs.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ");
        let s = &self.store;
        line(format_args!("{MANIFEST_FORMAT}"));
        line(format_args!("params {:016x}", fingerprint(self.denoiser.params())));
        line(format_args!("input {} {} {}", self.stamp.len, self.stamp.modified, self.input.display()));
        line(format_args!("points {}", s.n));
        line(format_args!("passes {}", s.passes));
        line(format_args!("centre {}", joined(self.centre.as_slice())));
        line(format_args!("bounds {} {}", joined(&s.bounds.0), joined(&s.bounds.1)));
        let n = self.plan.numbers();
        let refine = n.refine_radius.map_or("none".to_string(), |r| format!("{r:?}"));
        line(format_args!(
            "plan {} {refine} {}",
            joined(&[n.mean_nearest, n.median_kth, n.noise, n.radius]),
            joined(&[n.estimate_seconds, n.learn_seconds])
        ));
        match self.plan.dictionary() {
            None => line(format_args!("dictionary none")),
            Some(d) => {
                let (family, size) = match d.basis().descriptor() {
                    BasisDescriptor::Cosine { order } => ("cosine", order),
                    BasisDescriptor::Legendre { order } => ("legendre", order),
                    BasisDescriptor::Zernike { n_functions } => ("zernike", n_functions),
                };
                let a = d.coefficients();
                line(format_args!(
                    "dictionary {family} {size} {} {} {}",
                    a.nrows(),
                    a.ncols(),
                    joined(a.as_slice())
                ));
            }
        }
        line(format_args!("tile_points {} {:?}", self.points_per_tile, self.predicted_overhead));
        line(format_args!("tiles {}", s.tiles.len()));
        for (b, size) in s.tiles.iter().zip(&s.sizes) {
            line(format_args!("{} {} {size}", joined(&b.low), joined(&b.high)));
        }
        line(format_args!("end"));
        let path = s.dir.join(MANIFEST);
        let partial = s.dir.join(format!("{MANIFEST}.partial"));
        std::fs::write(&partial, text).map_err(|e| Error::io("write", &partial, e))?;
        std::fs::rename(&partial, &path).map_err(|e| Error::io("rename", &path, e))
    }

    /// The job a manifest's `text` describes, in `dir`, checked.
    fn parse(denoiser: &Denoiser, dir: &Path, text: &str) -> Result<Self> {
        let mut lines = Lines { lines: text.lines().enumerate() };
        lines.expect_line(MANIFEST_FORMAT)?;
        let (_, params) = lines.field("params")?;
        if params != format!("{:016x}", fingerprint(denoiser.params())) {
            return Err(Error::invalid("parameters", params, "are not those the job was prepared with"));
        }
        let (number, input) = lines.field("input")?;
        let mut parts = input.splitn(3, ' ');
        let mut next = || parts.next().ok_or_else(|| Error::malformed(number + 1, 0, "input line too short"));
        let len = parse_number::<u64>(next()?, number)?;
        let modified = parse_number::<u128>(next()?, number)?;
        let input = PathBuf::from(next()?);
        let n = lines.count("points", 1, u32::MAX as usize)?;
        let passes = lines.count("passes", 1, usize::MAX)?;
        if passes != denoiser.params().passes {
            return Err(Error::malformed(lines.at(), 0, "passes differ from the parameters'"));
        }
        let centre = lines.numbers::<3>("centre")?;
        let bounds = lines.numbers::<6>("bounds")?;
        let (number, plan) = lines.field("plan")?;
        let fields: Vec<&str> = plan.split(' ').collect();
        let [mean_nearest, median_kth, noise, radius, refine, estimate, learn] = fields[..] else {
            return Err(Error::malformed(number + 1, 0, "plan line needs 7 fields"));
        };
        let f = |s: &str| parse_finite(s, number);
        let refine_radius = if refine == "none" { None } else { Some(f(refine)?) };
        let numbers = PlanNumbers {
            mean_nearest: f(mean_nearest)?,
            median_kth: f(median_kth)?,
            noise: f(noise)?,
            radius: f(radius)?,
            refine_radius,
            estimate_seconds: f(estimate)?,
            learn_seconds: f(learn)?,
        };
        let dictionary = lines.dictionary()?;
        let (number, sizing) = lines.field("tile_points")?;
        let (points_per_tile, predicted_overhead) = match sizing.split_once(' ') {
            Some((count, predicted)) => {
                (parse_number::<usize>(count, number)?, parse_finite(predicted, number)?)
            }
            None => return Err(Error::malformed(number + 1, 0, "tile_points line needs 2 fields")),
        };
        if points_per_tile == 0 || predicted_overhead < 0.0 {
            return Err(Error::malformed(number + 1, 0, "tile_points must be positive, the overhead >= 0"));
        }
        let count = lines.count("tiles", 1, n)?;
        let (mut tiles, mut sizes) = (Vec::with_capacity(count), Vec::with_capacity(count));
        let mut total = 0usize;
        for _ in 0..count {
            let (number, row) = lines.next_line()?;
            let values: Vec<&str> = row.split(' ').collect();
            if values.len() != 7 {
                return Err(Error::malformed(number + 1, 0, "tile line needs 7 fields"));
            }
            let c: Vec<f64> = values[..6].iter().map(|s| parse_finite(s, number)).collect::<Result<_>>()?;
            let size = parse_number::<usize>(values[6], number)?;
            total = total.saturating_add(size);
            if size == 0 || total > n {
                return Err(Error::malformed(
                    number + 1,
                    0,
                    "tile sizes must be positive and add up to the points",
                ));
            }
            tiles.push(TileBox { low: [c[0], c[1], c[2]], high: [c[3], c[4], c[5]] });
            sizes.push(size);
        }
        if total != n {
            return Err(Error::malformed(lines.at(), 0, "tile sizes must add up to the points"));
        }
        lines.expect_line("end")?;
        let bounds = ([bounds[0], bounds[1], bounds[2]], [bounds[3], bounds[4], bounds[5]]);
        let store = DiskStore { dir: dir.to_path_buf(), tiles, sizes, bounds, n, passes };
        Ok(Self {
            denoiser: denoiser.clone(),
            input,
            stamp: InputStamp { len, modified },
            centre: Vector3::from(centre),
            points_per_tile,
            predicted_overhead,
            store,
            plan: DenoisePlan::from_numbers(numbers, dictionary),
        })
    }
}

/// A fingerprint of `params` (FNV-1a of their debug form, which writes every number
/// exactly).
fn fingerprint(params: &DenoiseParams) -> u64 {
    format!("{params:?}")
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// What tells an input file changed: its size and modification time (nanoseconds).
#[derive(Debug, Clone, Copy, PartialEq)]
struct InputStamp {
    len: u64,
    modified: u128,
}

impl InputStamp {
    fn of(path: &Path) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io("read", path, e))?;
        let modified = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
        Ok(Self { len: meta.len(), modified: modified.map_or(0, |d| d.as_nanos()) })
    }
}

/// A manifest's lines, numbered from 0.
struct Lines<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
}

/// Values a manifest line may hold at most (a dictionary's coefficients).
const MAX_VALUES: usize = 1 << 24;

impl<'a> Lines<'a> {
    fn next_line(&mut self) -> Result<(usize, &'a str)> {
        self.lines.next().ok_or_else(|| Error::malformed(0, 0, "manifest ends early"))
    }

    /// The number of the line read last (1-based).
    fn at(&self) -> usize {
        self.lines.clone().next().map_or(0, |(n, _)| n)
    }

    fn expect_line(&mut self, expected: &'static str) -> Result<()> {
        let (number, line) = self.next_line()?;
        if line != expected {
            return Err(Error::malformed(number + 1, 0, "not a tile job manifest of this version"));
        }
        Ok(())
    }

    /// The rest of the next line, which must start with `key` and a space.
    fn field(&mut self, key: &'static str) -> Result<(usize, &'a str)> {
        let (number, line) = self.next_line()?;
        let rest = line.strip_prefix(key).and_then(|r| r.strip_prefix(' '));
        rest.map(|r| (number, r)).ok_or_else(|| Error::malformed(number + 1, 0, "unexpected manifest line"))
    }

    fn count(&mut self, key: &'static str, least: usize, most: usize) -> Result<usize> {
        let (number, value) = self.field(key)?;
        let count = parse_number::<usize>(value, number)?;
        if count < least || count > most {
            return Err(Error::malformed(number + 1, 0, "count out of range"));
        }
        Ok(count)
    }

    fn numbers<const N: usize>(&mut self, key: &'static str) -> Result<[f64; N]> {
        let (number, value) = self.field(key)?;
        let values: Vec<f64> = value.split(' ').map(|s| parse_finite(s, number)).collect::<Result<_>>()?;
        <[f64; N]>::try_from(values).map_err(|_| Error::malformed(number + 1, 0, "wrong number of values"))
    }

    fn dictionary(&mut self) -> Result<Option<DynDictionary>> {
        let (number, value) = self.field("dictionary")?;
        if value == "none" {
            return Ok(None);
        }
        let bad = |reason| Error::malformed(number + 1, 0, reason);
        let mut parts = value.split(' ');
        let family = parts.next().unwrap_or_default();
        let mut size = || parse_number::<usize>(parts.next().unwrap_or_default(), number);
        let (size, rows, cols) = (size()?, size()?, size()?);
        let descriptor = match family {
            "cosine" => BasisDescriptor::Cosine { order: size },
            "legendre" => BasisDescriptor::Legendre { order: size },
            "zernike" => BasisDescriptor::Zernike { n_functions: size },
            _ => return Err(bad("unknown basis family")),
        };
        if rows.checked_mul(cols).is_none_or(|c| c > MAX_VALUES) {
            return Err(bad("dictionary too large"));
        }
        let values: Vec<f64> = parts.map(|s| parse_finite(s, number)).collect::<Result<_>>()?;
        if values.len() != rows * cols {
            return Err(bad("dictionary coefficients do not match its size"));
        }
        let basis = AnyBasis::new(descriptor)?;
        Ok(Some(BasisDictionary::new(basis, DMatrix::from_vec(rows, cols, values))?))
    }
}

/// A number of a manifest line.
fn parse_number<T: std::str::FromStr>(s: &str, number: usize) -> Result<T> {
    s.parse().map_err(|_| Error::malformed(number + 1, 0, "not a number"))
}

/// A finite number of a manifest line.
fn parse_finite(s: &str, number: usize) -> Result<f64> {
    let x: f64 = parse_number(s, number)?;
    if !x.is_finite() {
        return Err(Error::malformed(number + 1, 0, "not a finite number"));
    }
    Ok(x)
}

/// The run's own folder inside the work folder, removed with everything in it when
/// dropped.
struct WorkDir {
    path: PathBuf,
}

impl WorkDir {
    fn new(parent: &Path) -> Result<Self> {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let path = parent.join(format!("cloud-dictionary-{}-{nanos}", std::process::id()));
        std::fs::create_dir(&path).map_err(|e| Error::io("create", &path, e))?;
        Ok(Self { path })
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PointCloud;
    use nalgebra::Point3;

    #[test]
    fn a_tile_size_chosen_after_the_plan_cuts_the_tiles_again_and_changes_no_output() {
        let dir = std::env::temp_dir().join(format!("cd-auto-tiles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rng = crate::rng::Rng::new(11);
        let points: Vec<_> = (0..6000)
            .map(|_| {
                let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
                Point3::new(x, y, 0.2 * (2.0 * x).sin() + 0.01 * rng.normal())
            })
            .collect();
        let input = dir.join("in.xyz");
        super::super::write(&input, &points).unwrap();
        let denoiser = Denoiser::new(DenoiseParams { learning_iterations: 2, ..Default::default() }).unwrap();
        let go = &mut |_: Progress| ControlFlow::Continue(());
        let run = |job: &TileJob, output: &Path| {
            let mut history = StageHistory::new();
            for stage in 1..=job.stages() {
                let outcomes =
                    (0..job.tiles()).map(|t| job.run_tile(stage, t, &history)).collect::<Result<_>>()?;
                history.push(outcomes);
            }
            job.finish(output, &history)
        };
        // No overhead is small enough: the largest size, bucketed after the plan.
        let automatic = Automatic { sizes: &[700, 2500], bound: 0.0 };
        let chosen =
            TileJob::prepare_with(&denoiser, &input, &dir.join("auto"), None, automatic, go).unwrap();
        assert_eq!(chosen.points_per_tile(), 2500);
        let given = TileJob::prepare(&denoiser, &input, &dir.join("given"), Some(2500), go).unwrap();
        assert!(chosen.tiles() > 1);
        assert_eq!(chosen.tile_points(), given.tile_points());
        assert_eq!(chosen.predicted_overhead().to_bits(), given.predicted_overhead().to_bits());
        assert!(chosen.predicted_overhead() > 0.0);
        // Only the chosen size's tile files are left.
        let inputs = |d: &Path| {
            let names =
                std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned());
            names.filter(|n| n.starts_with("input-")).count()
        };
        assert_eq!(inputs(&dir.join("auto")), chosen.tiles());
        let (a, b) = (dir.join("auto.xyz"), dir.join("given.xyz"));
        let (from_auto, from_given) = (run(&chosen, &a).unwrap(), run(&given, &b).unwrap());
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(from_auto.points_per_tile, 2500);
        assert_eq!(from_auto.load_factor.to_bits(), from_given.load_factor.to_bits());
        // And the in-memory run's points, bit for bit.
        let memory = denoiser.denoise(&PointCloud::new(points).unwrap()).unwrap();
        let written = super::super::read(&a).unwrap().points;
        assert!(memory
            .points
            .iter()
            .zip(&written)
            .all(|(p, q)| p.coords.map(f64::to_bits) == q.coords.map(f64::to_bits)));
        assert_eq!(memory.points.len(), written.len());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_automatic_tile_size_is_the_smallest_whose_halos_are_small() {
        // Overheads falling with the size, as the halos' do.
        let overhead = |count: usize| Ok(50_000.0 / count as f64);
        let sizes = [100_000, 200_000, 400_000];
        assert_eq!(smallest_within(&sizes, 0.3, overhead).unwrap(), (200_000, 0.25));
        assert_eq!(smallest_within(&sizes, 0.5, overhead).unwrap(), (100_000, 0.5));
        // None small enough: the largest.
        assert_eq!(smallest_within(&sizes, 0.01, overhead).unwrap(), (400_000, 0.125));
        let failing = |_: usize| Err(Error::Empty { what: "sample" });
        assert!(smallest_within(&sizes, 0.3, failing).is_err());
    }
}
