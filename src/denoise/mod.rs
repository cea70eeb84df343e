//! The denoising façade: the stages composed into one call with automatic defaults.
//!
//! `Denoiser::default().denoise(&cloud)` estimates the spacing, the noise level and the
//! patch radii from the data (stage `estimate`), learns a dictionary on the noisy cloud
//! itself (self-similarity, as in the paper's experiment), codes a geodesic patch around
//! every point (stage `coding`), averages the patch estimates with fit and robust weights
//! ([`RobustMean`]), refines at a cross-validated radius in the first estimate's frames,
//! and evens the points out along the surface ([`relax_tangentially`]), then re-projects
//! them onto the continuous patch fits (`docs/algorithm.md`). The parameters and their
//! choices live in stage `params`, the noise's units in `units`; [`Denoiser`] only
//! composes the stages. It works on the cloud in spatial order
//! ([`PointCloud::spatial_order`]) and maps the result back: a patch's points lie close in
//! memory, and the output does not depend on the input's order.

mod units;
mod noise;
mod params;
mod estimate;
mod coding;
mod fits;
mod store;
mod tiled;
#[cfg(feature = "io")]
mod sample;

pub use noise::estimate_noise;
pub use params::{
    DenoiseParams, DictionaryChoice, DynDictionary, NoiseChoice, PatchPursuit, PursuitRule, RadiusChoice,
    StoppingRule, PATCHES_PER_POINT, REFINE_PATCHES_PER_POINT,
};
// For the out-of-core driver (`io`).
#[cfg(feature = "io")]
pub(crate) use sample::PointStream;
#[cfg(feature = "io")]
pub(crate) use store::{
    in_box, stage_reads, Loaded, Partition, PatchCode, PatchRecord, StageShare, TileBox, TileStore,
};
#[cfg(feature = "io")]
pub(crate) use tiled::PlanNumbers;
pub use tiled::{DenoisePlan, StageHistory, TileLayout, TileOutcome, TiledReport};

use crate::basis::AnyBasis;
use crate::dictionary::{BasisDictionary, ContinuousDictionary};
use crate::error::check_at_most;
use crate::error::Result;
use crate::geometry::{
    far_from_surface, orient_normals, CentreStrategy, CloudGraph, Reconstruction, RobustMean,
    ORIENTATION_NEIGHBOURS,
};
use crate::geometry::{
    relax_tangentially, Patch, PatchExtractor, PatchParams, PatchSet, PatchSource, PointCloud,
};
use crate::learn::{Initialization, IterationReport, KSvd, KSvdParams, Learner, LearnerParams, TrainingSet};
use crate::support::parallel::{fold_blocks, PATCH_BLOCK};
use crate::support::rng::Rng;
use coding::{fit_weight, Coder};
use estimate::{Estimates, RadiusSelection};
use fits::Fits;
use nalgebra::{Point3, Vector3};
use std::ops::ControlFlow;
use std::time::{Duration, Instant};
use units::NoiseLevel;

/// The seed (xor the run's) of the training patches' centres.
const TRAINING_SEED: u64 = 0x006c_6561_726e;

/// Robust re-weightings after the plain mean (see [`DenoiseParams::robust_scale`]).
const ROBUST_ROUNDS: usize = 2;

/// What a long operation reports; the callback's answer, `Continue` or `Break`, says
/// whether the run goes on.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Progress {
    /// A learning sweep finished.
    Learning {
        /// Sweep number.
        iteration: usize,
        /// Sweeps in all.
        total: usize,
        /// RMS representation error (patch units).
        rms_error: f64,
    },
    /// Patches coded so far in this pass.
    Coding {
        /// Pass number, from 1.
        pass: usize,
        /// Patches done.
        done: usize,
        /// Patches in all.
        total: usize,
    },
    /// The tangential relaxation is about to start.
    Relaxing,
    /// A tiled run finished a tile of one of its stages ([`Denoiser::denoise_tiled`]).
    Tile {
        /// Stage number, from 1: one per pass, then the relaxation.
        stage: usize,
        /// Stages in all.
        stages: usize,
        /// Tiles done in this stage.
        done: usize,
        /// Tiles in all.
        total: usize,
    },
}

/// The centres of a run's passes, for the cloud in spatial order.
struct PassCentres {
    /// The first pass's.
    first: CentreStrategy,
    /// The later passes'.
    refine: CentreStrategy,
}

/// The centres of `strategy` for the cloud reordered by `order` (new point `k` is old point
/// `order[k]`): given indices are mapped, the others do not name points.
fn sorted_centres(strategy: &CentreStrategy, order: &[usize]) -> Result<CentreStrategy> {
    let CentreStrategy::Given(given) = strategy else { return Ok(strategy.clone()) };
    if given.is_empty() {
        return Err(crate::error::Error::Empty { what: "given centres" });
    }
    let mut position = vec![0; order.len()];
    for (k, &i) in order.iter().enumerate() {
        position[i] = k;
    }
    let mapped = given.iter().map(|&i| {
        position.get(i).copied().ok_or(crate::error::Error::DimensionMismatch {
            what: "centre index vs points",
            expected: order.len(),
            found: i,
        })
    });
    Ok(CentreStrategy::Given(mapped.collect::<Result<_>>()?))
}

/// The cloud in spatial order ([`PointCloud::spatial_order`]) and that order: sorted
/// point `k` is input point `order[k]`.
fn in_spatial_order(cloud: &PointCloud<f64>) -> Result<(Vec<usize>, PointCloud<f64>)> {
    // A run names points with 32 bits in its per-patch records (`fits`).
    check_at_most("points", cloud.n_points(), u32::MAX as usize)?;
    let order = cloud.spatial_order();
    let sorted = PointCloud::new(order.iter().map(|&i| cloud.points()[i]).collect())?;
    Ok((order, sorted))
}

/// Values of the sorted points back in input order.
fn to_input_order<T: Copy>(order: &[usize], sorted: &[T]) -> Vec<T> {
    let mut values = sorted.to_vec();
    for (k, &i) in order.iter().enumerate() {
        values[i] = sorted[k];
    }
    values
}

/// Passes `event` to `progress`; a `Break` becomes [`Error::Cancelled`](crate::Error::Cancelled).
pub(crate) fn report(progress: &mut dyn FnMut(Progress) -> ControlFlow<()>, event: Progress) -> Result<()> {
    match progress(event) {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => {
            let stage = match event {
                Progress::Learning { .. } => "learning",
                Progress::Coding { .. } => "coding",
                Progress::Relaxing => "relaxation",
                Progress::Tile { .. } => "tiles",
            };
            Err(crate::error::Error::Cancelled { stage })
        }
    }
}

/// Wall times of a run, stage by stage.
///
/// Extraction and coding run fused, block by block on every thread; their wall time is
/// split between them in proportion to the threads' time in each.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub struct Timings {
    /// Spacing, noise and radius estimation.
    pub estimate: Duration,
    /// Dictionary learning.
    pub learn: Duration,
    /// Patch extraction (each pass's spatial index and neighbourhood graph, then the
    /// neighbourhoods, frames, grids and signals), all passes.
    pub extract: Duration,
    /// Sparse coding of the patches, all passes.
    pub code: Duration,
    /// Averaging the patch estimates into points, all passes.
    pub average: Duration,
    /// Tangential relaxation and its re-projection onto the fits.
    pub relax: Duration,
    /// Flagging the outliers ([`DenoiseParams::outliers`]).
    pub outliers: Duration,
    /// Everything, with the spatial ordering and what the stages above leave out.
    pub total: Duration,
}

/// A run's time per stage, added up from every thread ([`Timings`]).
#[derive(Debug, Default)]
pub(crate) struct StageClock {
    /// Nanoseconds: extraction (thread time), coding (thread time), the fused stage's
    /// wall time, averaging, relaxation and the passes' spatial indices and neighbourhood
    /// graphs (wall times).
    nanos: [std::sync::atomic::AtomicU64; 6],
}

/// The stages a [`StageClock`] times.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stage {
    Extract,
    Code,
    Patches,
    Average,
    Relax,
    Index,
}

impl StageClock {
    /// Runs `f`, adding its time to `stage`.
    pub(crate) fn time<R>(&self, stage: Stage, f: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let out = f();
        let nanos = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.nanos[stage as usize].fetch_add(nanos, std::sync::atomic::Ordering::Relaxed);
        out
    }

    /// `timings` with the stages of this clock filled in.
    pub(crate) fn fill(&self, timings: Timings) -> Timings {
        let read = |s: Stage| self.nanos[s as usize].load(std::sync::atomic::Ordering::Relaxed);
        let (extract, code, patches) = (read(Stage::Extract), read(Stage::Code), read(Stage::Patches));
        let share = extract as f64 / (extract + code).max(1) as f64;
        let patches = Duration::from_nanos(patches);
        let extract = patches.mul_f64(share);
        Timings {
            extract: extract + Duration::from_nanos(read(Stage::Index)),
            code: patches.saturating_sub(extract),
            average: Duration::from_nanos(read(Stage::Average)),
            relax: Duration::from_nanos(read(Stage::Relax)),
            ..timings
        }
    }
}

/// The result of [`Denoiser::denoise`].
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct DenoiseReport {
    /// Denoised positions, in input order.
    pub points: Vec<Point3<f64>>,
    /// Patch estimates per point in the last pass (0: the point kept its position).
    pub coverage: Vec<u32>,
    /// Degenerate patches skipped in the last pass.
    pub skipped_patches: usize,
    /// Mean number of atoms per patch code, per pass (0 for plane projection).
    pub mean_code_sizes: Vec<f64>,
    /// The patch radius of the first pass.
    pub radius: f64,
    /// The patch radius of the later passes (`None` with one pass).
    pub refine_radius: Option<f64>,
    /// The noise level used, in the cloud's units.
    pub noise: f64,
    /// The dictionary used (`None` for plane projection).
    pub dictionary: Option<DynDictionary>,
    /// Wall times.
    pub timings: Timings,
    /// With [`DenoiseParams::normals`]: each point's unit normal, in input order: the
    /// normal of the last pass's patch whose centre is nearest to the point (zero for a
    /// point no patch covered), oriented consistently ([`orient_normals`]).
    pub normals: Option<Vec<Vector3<f64>>>,
    /// With [`DenoiseParams::outliers`]: per point, in input order, whether the input point
    /// lies farther than [`OUTLIER_SIGMAS`] noise levels from the surface the outputs
    /// around it describe ([`surface_distances`](crate::geometry::surface_distances)): a stray point no patch explains.
    pub outliers: Option<Vec<bool>>,
}

/// Distance from the surface, in noise levels, beyond which an input point is an
/// outlier: a Gaussian deviate goes that far once in about 500 million draws.
pub const OUTLIER_SIGMAS: f64 = 6.0;

impl DenoiseReport {
    /// The denoised points without the flagged outliers, in input order (all points when
    /// none were flagged or flagging was off).
    pub fn without_outliers(&self) -> Vec<Point3<f64>> {
        match &self.outliers {
            Some(flags) => self.points.iter().zip(flags).filter(|(_, &out)| !out).map(|(p, _)| *p).collect(),
            None => self.points.clone(),
        }
    }
}

/// Denoises point clouds with continuous dictionaries (see the [module docs](self)).
///
/// # Example
/// ```
/// use cloud_dictionary::{rng::Rng, DenoiseParams, Denoiser, PointCloud};
/// use nalgebra::Point3;
/// let mut rng = Rng::new(1);
/// let points: Vec<_> = (0..3000)
///     .map(|_| {
///         let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
///         Point3::new(x, y, 0.2 * (2.0 * x).sin() + 0.01 * rng.normal())
///     })
///     .collect();
/// let cloud = PointCloud::new(points)?;
/// let params = DenoiseParams { training_patches: 500, learning_iterations: 3, ..Default::default() };
/// let report = Denoiser::new(params)?.denoise(&cloud)?;
/// assert_eq!(report.points.len(), 3000);
/// assert!(report.noise > 0.003 && report.noise < 0.03);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct Denoiser {
    params: DenoiseParams,
}

/// What a pass codes with: the patch radius, the noise level and the dictionary (`None`:
/// plane projection).
#[derive(Clone, Copy)]
struct Coding<'a> {
    radius: f64,
    noise: NoiseLevel,
    dictionary: Option<&'a dyn ContinuousDictionary<f64>>,
}

/// One pass's patch fits and averaged points.
struct Pass {
    fits: Fits,
    out: Reconstruction<f64>,
}

/// How patches get their codes and weights.
enum Codes<'a> {
    /// Coded with `pursuit`, weighted by their fit ([`DenoiseParams::fit_weight_exponent`]).
    Coded { coding: Coding<'a>, pursuit: &'a dyn crate::pursuit::Pursuit<f64> },
    /// Given per centre point (a tiled run's relaxation takes them from the last pass).
    Given(&'a (dyn Fn(usize) -> (crate::code::SparseCode<f64>, f64) + Sync)),
}

impl Denoiser {
    /// A denoiser with validated parameters.
    ///
    /// # Errors
    /// As [`DenoiseParams::validate`].
    pub fn new(params: DenoiseParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &DenoiseParams {
        &self.params
    }

    /// Denoises `cloud`.
    ///
    /// # Errors
    /// [`Error::Empty`](crate::Error::Empty) for a cloud too small to estimate a spacing
    /// (fewer than 9 points) or to learn from; the learner's and extractor's errors.
    pub fn denoise(&self, cloud: &PointCloud<f64>) -> Result<DenoiseReport> {
        self.denoise_with_progress(cloud, &mut |_| ControlFlow::Continue(()))
    }

    /// [`denoise`](Self::denoise), reporting progress to `progress` after each learning
    /// sweep, each block of coded patches and before the relaxation. Returning
    /// `ControlFlow::Break(())` stops the run there.
    ///
    /// # Example
    /// ```
    /// use cloud_dictionary::{Denoiser, Error, PointCloud, Progress};
    /// use std::ops::ControlFlow;
    /// let points: Vec<[f64; 3]> =
    ///     (0..400).map(|i| [(i % 20) as f64, (i / 20) as f64, 0.1 * ((i * 7) % 5) as f64]).collect();
    /// let cloud = PointCloud::from_arrays(&points)?;
    /// // Stop as soon as the first learning sweep is reported.
    /// let mut stop = |p: Progress| match p {
    ///     Progress::Learning { .. } => ControlFlow::Break(()),
    ///     _ => ControlFlow::Continue(()),
    /// };
    /// let result = Denoiser::default().denoise_with_progress(&cloud, &mut stop);
    /// assert!(matches!(result, Err(Error::Cancelled { stage: "learning" })));
    /// # Ok::<(), cloud_dictionary::Error>(())
    /// ```
    ///
    /// # Errors
    /// As [`denoise`](Self::denoise); [`Error::Cancelled`](crate::Error::Cancelled) when
    /// `progress` breaks.
    pub fn denoise_with_progress(
        &self,
        cloud: &PointCloud<f64>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DenoiseReport> {
        let start = Instant::now();
        // The run works on the points in spatial order: a patch's points then lie close
        // in memory, and the run depends on the positions only, not on the input order.
        let (order, sorted) = in_spatial_order(cloud)?;
        let centres = PassCentres {
            first: sorted_centres(&self.params.centres, &order)?,
            refine: sorted_centres(&self.params.refine_centres, &order)?,
        };
        let mut out = self.denoise_sorted(&sorted, &centres, start, progress)?;
        out.points = to_input_order(&order, &out.points);
        out.coverage = to_input_order(&order, &out.coverage);
        out.normals = out.normals.map(|normals| to_input_order(&order, &normals));
        out.outliers = out.outliers.map(|flags| to_input_order(&order, &flags));
        out.timings.total = start.elapsed();
        Ok(out)
    }

    /// [`denoise_with_progress`](Self::denoise_with_progress) on a cloud in spatial order.
    fn denoise_sorted(
        &self,
        cloud: &PointCloud<f64>,
        centres: &PassCentres,
        start: Instant,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DenoiseReport> {
        // The cloud's neighbourhood graph serves the learning and the first pass.
        let clock = StageClock::default();
        let graph = clock.time(Stage::Index, || CloudGraph::new(cloud, self.params.neighbourhood));
        let DenoisePlan { estimates, dictionary, timings } =
            self.plan_sorted(cloud, Some(&graph), progress)?;
        let atoms = dictionary.as_ref().map(|d| d as &dyn ContinuousDictionary<f64>);
        let (last, mean_code_sizes) =
            self.passes(cloud, graph, centres, &estimates, atoms, &clock, progress)?;
        let normals = match self.params.normals {
            true => {
                let mut normals = last.fits.nearest_centre_normals(cloud.points());
                orient_normals(cloud, &mut normals, ORIENTATION_NEIGHBOURS)?;
                Some(normals)
            }
            false => None,
        };
        let points = match &self.params.tangential {
            Some(relax) => {
                report(progress, Progress::Relaxing)?;
                clock.time(Stage::Relax, || self.relax(&last, &estimates, atoms, relax))?
            }
            None => last.out,
        };
        let outliers_start = Instant::now();
        let outliers = match self.params.outliers {
            true => {
                let limit = OUTLIER_SIGMAS * estimates.noise.cloud();
                Some(far_from_surface(cloud.points(), &points.points, limit)?)
            }
            false => None,
        };
        Ok(DenoiseReport {
            points: points.points,
            coverage: points.coverage,
            skipped_patches: last.fits.skipped.len(),
            mean_code_sizes,
            radius: estimates.radius,
            refine_radius: estimates.refine_radius,
            noise: estimates.noise.cloud(),
            dictionary,
            timings: clock.fill(Timings {
                outliers: outliers_start.elapsed(),
                total: start.elapsed(),
                ..timings
            }),
            normals,
            outliers,
        })
    }

    /// Every pass: the first takes neighbourhoods, frames and signal from the input; each
    /// later one takes neighbourhoods and frames from the previous output and the signal
    /// from the input. Returns the last pass and the mean code size of each.
    #[allow(clippy::too_many_arguments)] // the run's pieces, passed through to each pass
    fn passes(
        &self,
        cloud: &PointCloud<f64>,
        graph: CloudGraph<f64>,
        centres: &PassCentres,
        estimates: &Estimates,
        dictionary: Option<&dyn ContinuousDictionary<f64>>,
        clock: &StageClock,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<(Pass, Vec<f64>)> {
        let coding = Coding { radius: estimates.radius, noise: estimates.noise, dictionary };
        let first = &centres.first;
        let mut pass = self.pass(1, cloud, graph, cloud.points(), first, coding, clock, progress)?;
        let mut sizes = vec![pass.fits.mean_code_size()];
        let radius = estimates.refine_radius.unwrap_or(estimates.radius);
        for number in 2..=self.params.passes {
            // Only the previous output is needed from here: its fits go before the next
            // pass's are made.
            let Pass { fits, out } = pass;
            drop(fits);
            let (current, graph) = clock.time(Stage::Index, || {
                let current = PointCloud::new(out.points)?;
                let graph = CloudGraph::new(&current, self.params.neighbourhood);
                Ok::<_, crate::error::Error>((current, graph))
            })?;
            let coding = Coding { radius, ..coding };
            let refine = &centres.refine;
            pass = self.pass(number, &current, graph, cloud.points(), refine, coding, clock, progress)?;
            sizes.push(pass.fits.mean_code_size());
        }
        Ok((pass, sizes))
    }

    /// One pass: patches of `neighbourhoods` (with its neighbourhood `graph`) around the
    /// centres of `strategy` (their signal taken from `input` after the first pass), coded
    /// and averaged; points in no patch keep their position in `neighbourhoods`.
    #[allow(clippy::too_many_arguments)] // the run's pieces, as for `passes`
    fn pass(
        &self,
        number: usize,
        neighbourhoods: &PointCloud<f64>,
        graph: CloudGraph<f64>,
        input: &[Point3<f64>],
        strategy: &CentreStrategy,
        coding: Coding<'_>,
        clock: &StageClock,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<Pass> {
        let extractor = self.extractor(coding.radius, coding.noise)?;
        let centres = extractor.centres(neighbourhoods, strategy)?;
        let source = extractor.bind_with(neighbourhoods, graph)?;
        let signal = (number > 1).then_some(input);
        let pursuit = self.params.pursuit.for_patches(coding.noise, coding.radius)?;
        let codes = Codes::Coded { coding, pursuit: pursuit.as_ref() };
        let total = centres.len();
        let fits = clock.time(Stage::Patches, || {
            let mut fits = self.fit_centres(&source, &centres, signal, &codes, clock, &mut |done| {
                report(progress, Progress::Coding { pass: number, done, total })
            })?;
            if let CentreStrategy::FarthestPointCover { .. } = strategy {
                let mut covered = vec![false; neighbourhoods.n_points()];
                for (_, points) in fits.iter() {
                    points.for_each(|i| covered[i] = true);
                }
                let rest = clock.time(Stage::Extract, || source.cover_rest(&mut covered));
                fits.append(clock.time(Stage::Code, || self.fit_set(rest, signal, &codes))?);
            }
            Ok::<_, crate::error::Error>(fits)
        })?;
        // The neighbourhood graph goes before the averaging's sums are made.
        drop(source);
        let out = clock.time(Stage::Average, || {
            self.average(&fits, input, neighbourhoods.points(), None, coding.noise, coding.dictionary)
        })?;
        Ok(Pass { fits, out })
    }

    /// The fits of the patches of `source` around `centres`, relocated onto `signal` if
    /// given: extracted and coded block by block (blocks in parallel), gathered in order,
    /// `done(patches so far)` after each block. Only the fits stay, never every patch.
    fn fit_centres(
        &self,
        source: &PatchSource<'_, f64>,
        centres: &[usize],
        signal: Option<&[Point3<f64>]>,
        codes: &Codes<'_>,
        clock: &StageClock,
        done: &mut dyn FnMut(usize) -> Result<()>,
    ) -> Result<Fits> {
        let mut fits = Fits::default();
        fold_blocks(
            centres.len(),
            PATCH_BLOCK,
            |range| {
                let set = clock.time(Stage::Extract, || source.patches_at(&centres[range]))?;
                clock.time(Stage::Code, || self.fit_set(set, signal, codes))
            },
            |block| {
                fits.append(block?);
                done(fits.len() + fits.skipped.len())
            },
        )?;
        Ok(fits)
    }

    /// The fits of `set`'s patches (relocated onto `signal` if given), in order.
    fn fit_set(&self, set: PatchSet<f64>, signal: Option<&[Point3<f64>]>, codes: &Codes<'_>) -> Result<Fits> {
        let mut fits = Fits::default();
        let mut coder = None;
        for patch in &set.patches {
            let relocated;
            let patch = match signal {
                Some(points) => {
                    relocated = patch.relocated(points)?;
                    &relocated
                }
                None => patch,
            };
            let (code, weight) = match codes {
                Codes::Coded { coding, pursuit } => {
                    let coder = coder.get_or_insert_with(|| Coder::new(coding.dictionary, *pursuit));
                    let (code, mse) = coder.code(patch)?;
                    (code, fit_weight(mse, coding.noise, coding.radius, self.params.fit_weight_exponent))
                }
                Codes::Given(of) => of(patch.centre),
            };
            fits.push(patch, code, weight)?;
        }
        fits.skipped = set.skipped;
        Ok(fits)
    }

    /// The robust average of the fits' estimates of the points at `at` (points in no patch
    /// keep `fallback`; the first round weighted around `reference` if given).
    fn average(
        &self,
        fits: &Fits,
        at: &[Point3<f64>],
        fallback: &[Point3<f64>],
        reference: Option<Vec<Point3<f64>>>,
        noise: NoiseLevel,
        dictionary: Option<&dyn ContinuousDictionary<f64>>,
    ) -> Result<Reconstruction<f64>> {
        self.robust_mean(noise).average(
            fits.len(),
            fallback,
            reference,
            |k| fits.get(k).1,
            |acc, k| fits.add_estimates(k, at, dictionary, acc),
        )
    }

    /// Tangential relaxation of the last pass's points, re-projected onto its continuous
    /// patch fits and averaged again (robust weights start around the moved points).
    fn relax(
        &self,
        last: &Pass,
        estimates: &Estimates,
        dictionary: Option<&dyn ContinuousDictionary<f64>>,
        relax: &crate::geometry::RelaxParams,
    ) -> Result<Reconstruction<f64>> {
        let (normals, mobility) = last.fits.centre_motion(&last.out.points, relax.boundary_guard)?;
        let spacing = estimates.spacing.mean_nearest();
        let moved = relax_tangentially(&last.out.points, &normals, &mobility, spacing, relax)?;
        self.reproject(&last.fits, &moved, estimates.noise, dictionary)
    }

    /// The fits evaluated where their points `moved` to, averaged with robust weights
    /// around the moved points.
    fn reproject(
        &self,
        fits: &Fits,
        moved: &[Point3<f64>],
        noise: NoiseLevel,
        dictionary: Option<&dyn ContinuousDictionary<f64>>,
    ) -> Result<Reconstruction<f64>> {
        self.average(fits, moved, moved, Some(moved.to_vec()), noise, dictionary)
    }

    /// The averaging of [`DenoiseParams::weighting`] and [`DenoiseParams::robust_scale`].
    fn robust_mean(&self, noise: NoiseLevel) -> RobustMean<f64> {
        let scale = self.params.robust_scale.map(|s| noise.times(s)).filter(|&s| s > 0.0);
        RobustMean { weighting: self.params.weighting, scale, rounds: ROBUST_ROUNDS }
    }

    /// The extractor of patches of `radius` at noise level `noise` (the band of
    /// [`DenoiseParams::one_sheet`]).
    fn extractor(&self, radius: f64, noise: NoiseLevel) -> Result<PatchExtractor<f64>> {
        let sigma = noise.cloud();
        PatchExtractor::new(PatchParams {
            neighbourhood: self.params.neighbourhood,
            canonical: self.params.canonical_frames,
            sheet_noise: (self.params.one_sheet && sigma > 0.0).then_some(sigma),
            ..PatchParams::with_radius(radius)
        })
    }

    /// The dictionary of [`DenoiseParams::dictionary`]; a learned one is trained on the
    /// first pass's patches around `training_patches` centres chosen by their position keys
    /// ([`PointCloud::sample_by_position`]), in the cloud's order: the choice reads only
    /// those patches, whatever the cloud's size or split into tiles.
    fn dictionary(
        &self,
        cloud: &PointCloud<f64>,
        estimates: &Estimates,
        graph: Option<&CloudGraph<f64>>,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<Option<DynDictionary>> {
        let p = &self.params;
        match &p.dictionary {
            DictionaryChoice::PlaneProjection => Ok(None),
            DictionaryChoice::Given(d) => Ok(Some(d.clone())),
            DictionaryChoice::Axiomatic => {
                let mut d = BasisDictionary::identity(AnyBasis::new(p.basis)?, p.n_atoms)?;
                d.normalize()?;
                Ok(Some(d))
            }
            DictionaryChoice::Learned => {
                let centres = self.training_centres(cloud);
                let extractor = self.extractor(estimates.radius, estimates.noise)?;
                let patches = match graph {
                    Some(graph) => extractor.extract_at_with(cloud, graph, &centres)?,
                    None => extractor.extract_at(cloud, &centres)?,
                }
                .patches;
                Ok(Some(self.learn_on(&patches, estimates, progress)?))
            }
        }
    }

    /// The learned dictionary of a run on its training `patches` (the first pass's).
    fn learn_on(
        &self,
        patches: &[Patch<f64>],
        estimates: &Estimates,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DynDictionary> {
        self.learn(patches, estimates.noise.in_patch_units(estimates.radius), progress)
    }

    /// Chooses the patch radius by two-fold cross-validation of the patch fits, as the
    /// first pass does for [`RadiusChoice::CrossValidated`] (and the refinement passes by
    /// default), at noise level `noise` (cloud units).
    ///
    /// For each of 8 patch sizes from 16 to 130 points per patch (radius from
    /// [`Spacing::radius_for_points`](crate::geometry::Spacing::radius_for_points)), 300
    /// patches around points chosen by their position keys under the seed are split into two
    /// halves (by another position key, so that exact duplicates stay together and the
    /// choice does not depend on the point order); each half gets its own frame and is coded with this denoiser's pursuit
    /// against the axiomatic dictionary of the first `n_atoms` basis functions (all of them
    /// if `n_atoms` exceeds `N`), and the continuous fit is evaluated at the *other* half's
    /// grid points — possible because atoms are functions, not vectors. The radius with the
    /// least mean squared prediction error (in cloud units) wins: small patches fit noise,
    /// large ones smooth away detail. Radii below `3 · noise` are not considered (a ball
    /// narrower than `±3σ` clips the noise and would make tiny patches win); the largest
    /// candidate always is.
    ///
    /// # Errors
    /// [`Error::Empty`](crate::Error::Empty) for a cloud too small to estimate a spacing or
    /// with no usable patch; the dictionary's and extractor's errors.
    pub fn select_radius(&self, cloud: &PointCloud<f64>, noise: f64) -> Result<f64> {
        RadiusSelection::new(&self.params)?.select(
            cloud,
            &cloud.spacing()?,
            NoiseLevel::in_cloud_units(noise),
        )
    }

    /// The noise level a run of this denoiser uses on `cloud`, in the cloud's units:
    /// [`estimate_noise`] under the denoiser's seed with [`NoiseChoice::Automatic`], the
    /// given value under [`NoiseChoice::Fixed`].
    ///
    /// # Errors
    /// [`Error::Empty`](crate::Error::Empty) for a cloud too small to estimate a spacing or
    /// without patches to fit.
    pub fn estimated_noise(&self, cloud: &PointCloud<f64>) -> Result<f64> {
        let spacing = cloud.spacing()?;
        Ok(Estimates::noise(&self.params, cloud, &spacing)?.cloud())
    }

    /// The points whose first-pass patches a run learns its dictionary on, ascending:
    /// the `training_patches` points of `cloud` with the smallest position keys under the
    /// seed ([`PointCloud::sample_by_position`]). A run works on the cloud in
    /// [spatial order](PointCloud::spatial_order), so pass it that way to get the run's own.
    pub fn training_centres(&self, cloud: &PointCloud<f64>) -> Vec<usize> {
        let p = &self.params;
        let mut centres = cloud.sample_by_position(p.training_patches, p.seed ^ TRAINING_SEED);
        centres.sort_unstable();
        centres
    }

    /// Learns a dictionary on `patches` with this denoiser's settings — `training_patches`
    /// of them drawn with the seed, `n_atoms` atoms over `basis`, `learning_iterations`
    /// K-SVD sweeps, the patch pursuit at noise `sigma` (patch units: the noise divided by
    /// the patch radius). (A run picks its training patches by their centres' position
    /// keys instead, see [`Denoiser::plan`].) Pass the result back as
    /// [`DictionaryChoice::Given`], or use it on patches of another scale or frame.
    ///
    /// # Errors
    /// The learner's errors, e.g. [`Error::Empty`](crate::Error::Empty) for no patches.
    pub fn learn_dictionary(&self, patches: &[Patch<f64>], sigma: f64) -> Result<DynDictionary> {
        let mut chosen: Vec<usize> = (0..patches.len()).collect();
        Rng::new(self.params.seed ^ TRAINING_SEED).shuffle(&mut chosen);
        chosen.truncate(self.params.training_patches);
        chosen.sort_unstable();
        self.learn(chosen.iter().map(|&k| &patches[k]), sigma, &mut |_| ControlFlow::Continue(()))
    }

    /// Learns on every patch of `patches`, reporting each sweep to `progress`.
    fn learn<'p>(
        &self,
        patches: impl IntoIterator<Item = &'p Patch<f64>>,
        sigma: f64,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DynDictionary> {
        let p = &self.params;
        let training = TrainingSet::from_patches(patches)?;
        let learning = LearnerParams {
            n_atoms: p.n_atoms,
            init: Initialization::Random { seed: p.seed },
            max_iterations: p.learning_iterations,
            tolerance: 1e-4,
            ..Default::default()
        };
        let learner = KSvd::new(KSvdParams { learning, ..Default::default() }, p.pursuit.at_noise(sigma)?)?;
        let total = p.learning_iterations;
        let mut cancelled = None;
        let fitted = learner.fit(AnyBasis::new(p.basis)?, &training, &mut |r: &IterationReport<f64>| {
            let event = Progress::Learning { iteration: r.iteration, total, rms_error: r.rms_error };
            match report(progress, event) {
                Ok(()) => ControlFlow::Continue(()),
                Err(e) => {
                    cancelled = Some(e);
                    ControlFlow::Break(())
                }
            }
        })?;
        match cancelled {
            Some(e) => Err(e),
            None => Ok(fitted.dictionary),
        }
    }
}
