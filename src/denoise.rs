//! The denoising façade: the modules composed into one call with automatic defaults.
//!
//! `Denoiser::default().denoise(&cloud)` estimates the patch radius from the point spacing
//! and the noise level from the data, learns a dictionary on the noisy cloud itself
//! (self-similarity, as in the paper's experiment), codes a patch around every point with
//! OMP stopped at the noise level, and averages the reconstructions.

use crate::basis::{AnyBasis, BasisDescriptor};
use crate::cloud::PointCloud;
use crate::dictionary::{ContinuousDictionary, GridSampler};
use crate::error::{Error, Result};
use crate::frame::{fit_frame, split_local, NormalOrientation};
use crate::learn::{Initialization, IterationReport, Learner, LearnerParams, LearnerPursuit, TrainingSet};
use crate::patch::{CentreStrategy, Neighbourhood, Patch, PatchExtractor, PatchParams};
use crate::pursuit::{Omp, OmpParams, Pursuit, SparseCode, Workspace};
use crate::reconstruct::{Accumulator, Weighting};
use crate::rng::Rng;
use nalgebra::{DMatrix, DVector, Point3};
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// A dictionary over a basis chosen at run time.
pub type DynDictionary = ContinuousDictionary<f64, AnyBasis>;

/// Where the patch radius comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RadiusChoice {
    /// [`PointCloud::radius_for_points`] for this many points per patch (default 100).
    PointsPerPatch(usize),
    /// Chosen from the data by held-out prediction error ([`select_radius`]).
    CrossValidated,
    /// A radius in the cloud's units.
    Fixed(f64),
}

/// Patch sizes (points per patch) that [`select_radius`] compares.
pub const RADIUS_CANDIDATES: [usize; 8] = [16, 24, 36, 48, 64, 80, 100, 130];

/// Smallest radius [`select_radius`] considers, in units of the noise level: a ball
/// narrower than `±3σ` along the normal clips the noise distribution, which shrinks the
/// apparent residuals and would make tiny patches win the cross-validation.
pub const MIN_RADIUS_IN_SIGMAS: f64 = 3.0;

/// Where the noise level comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseChoice {
    /// [`estimate_noise`] on the input.
    Automatic,
    /// A known standard deviation, in the cloud's units.
    Fixed(f64),
}

/// Which dictionary codes the patches.
#[derive(Debug, Clone)]
pub enum DictionaryChoice {
    /// Learned on the noisy cloud itself (the default).
    Learned,
    /// The first `n_atoms` basis functions, no learning.
    Axiomatic,
    /// No coding: every point is projected onto its patches' PCA planes (the classical
    /// baseline).
    PlaneProjection,
    /// A given dictionary (for example learned on another cloud); its basis is used.
    Given(DynDictionary),
}

/// When OMP stops adding atoms to a patch code (besides the sparsity `L`), in units of
/// the noise variance `σ²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StoppingRule {
    /// Stop once the mean squared residual per point is at most `factor · σ²` (the paper's
    /// reference code uses 1.1).
    NoiseTarget(f64),
    /// Keep an atom only if it lowers the squared residual of the patch by at least
    /// `factor · σ²` (2 is Mallows' `C_p`).
    AtomPenalty(f64),
}

impl StoppingRule {
    /// The OMP parameters of this rule for sparsity `L` and noise `sigma` (patch units).
    pub fn omp_params(self, sparsity: usize, sigma: f64) -> OmpParams<f64> {
        match self {
            Self::NoiseTarget(f) => {
                OmpParams { sparsity, residual_tolerance: f * sigma * sigma, ..Default::default() }
            }
            Self::AtomPenalty(f) => OmpParams::penalized(sparsity, sigma, f),
        }
    }
}

/// Parameters of [`Denoiser`].
///
/// | field | meaning | default |
/// |---|---|---|
/// | `basis` | basis family and size | cosines, `K = 5` (`N = 25`, the paper's) |
/// | `n_atoms` | `M` | 25 |
/// | `sparsity` | OMP's `L` | 4 |
/// | `stopping` | OMP's stopping rule | noise target `1.1σ²` |
/// | `radius` | patch radius | 100 points per patch |
/// | `noise` | noise standard deviation | automatic |
/// | `dictionary` | learned, axiomatic, plane projection or given | learned |
/// | `training_patches` | patches the dictionary is learned on | 4000 |
/// | `learning_iterations` | K-SVD sweeps | 10 |
/// | `neighbourhood` | Euclidean or geodesic patches | Euclidean |
/// | `centres` | where the coded patches are | every point |
/// | `weighting` | averaging weights | distance to centre |
/// | `passes` | times the whole procedure runs, each on the previous output | 1 |
/// | `seed` | every random choice | 0 |
#[derive(Debug, Clone)]
pub struct DenoiseParams {
    /// Basis family and size.
    pub basis: BasisDescriptor,
    /// Number of atoms, `M`.
    pub n_atoms: usize,
    /// Most atoms per patch, `L`.
    pub sparsity: usize,
    /// When OMP stops before `L` atoms.
    pub stopping: StoppingRule,
    /// Patch radius.
    pub radius: RadiusChoice,
    /// Noise level.
    pub noise: NoiseChoice,
    /// Dictionary.
    pub dictionary: DictionaryChoice,
    /// Training patches for learning.
    pub training_patches: usize,
    /// Learning sweeps.
    pub learning_iterations: usize,
    /// Which points form a patch (learning and coding).
    pub neighbourhood: Neighbourhood,
    /// Centres of the coded patches.
    pub centres: CentreStrategy,
    /// Averaging weights.
    pub weighting: Weighting,
    /// Passes.
    pub passes: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for DenoiseParams {
    fn default() -> Self {
        Self {
            basis: BasisDescriptor::Cosine { order: 5 },
            n_atoms: 25,
            sparsity: 4,
            stopping: StoppingRule::NoiseTarget(1.1),
            radius: RadiusChoice::PointsPerPatch(100),
            noise: NoiseChoice::Automatic,
            dictionary: DictionaryChoice::Learned,
            training_patches: 4000,
            learning_iterations: 10,
            neighbourhood: Neighbourhood::Euclidean,
            centres: CentreStrategy::Every,
            weighting: Weighting::DistanceToCentre,
            passes: 1,
            seed: 0,
        }
    }
}

/// What a long operation reports.
#[derive(Debug, Clone, Copy, PartialEq)]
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
}

/// Wall times of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Radius and noise estimation.
    pub estimate: Duration,
    /// Dictionary learning.
    pub learn: Duration,
    /// Patch extraction, coding and averaging, all passes.
    pub code: Duration,
    /// Everything.
    pub total: Duration,
}

/// The result of [`Denoiser::denoise`].
#[derive(Debug, Clone)]
pub struct DenoiseReport {
    /// Denoised positions, in input order.
    pub points: Vec<Point3<f64>>,
    /// Patch estimates per point in the last pass (0: the point kept its position).
    pub coverage: Vec<u32>,
    /// Degenerate patches skipped in the last pass.
    pub skipped_patches: usize,
    /// The patch radius used.
    pub radius: f64,
    /// The noise level used in the first pass.
    pub noise: f64,
    /// The dictionary used (`None` for plane projection).
    pub dictionary: Option<DynDictionary>,
    /// Wall times.
    pub timings: Timings,
}

/// Denoises point clouds with continuous dictionaries (see the [module docs](self)).
///
/// # Example
/// ```
/// use cloud_dictionary::denoise::{Denoiser, DenoiseParams};
/// use cloud_dictionary::{rng::Rng, PointCloud};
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

impl Denoiser {
    /// A denoiser with validated parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `n_atoms`, `sparsity`, `passes` or
    /// `learning_iterations` 0, `training_patches < n_atoms` when learning, a radius or noise
    /// level that is not finite and positive (noise may be 0), a negative or non-finite
    /// stopping factor, fewer than 3 points per patch, or an invalid basis size.
    pub fn new(params: DenoiseParams) -> Result<Self> {
        let invalid = |name, reason| Err(Error::InvalidParameter { name, reason });
        AnyBasis::new(params.basis)?;
        if params.n_atoms == 0
            || params.sparsity == 0
            || params.passes == 0
            || params.learning_iterations == 0
        {
            return invalid("n_atoms/sparsity/passes/learning_iterations", "must be at least 1");
        }
        if matches!(params.dictionary, DictionaryChoice::Learned) && params.training_patches < params.n_atoms
        {
            return invalid("training_patches", "must be at least n_atoms");
        }
        match params.radius {
            RadiusChoice::Fixed(r) if !(r.is_finite() && r > 0.0) => {
                return invalid("radius", "must be finite and > 0")
            }
            RadiusChoice::PointsPerPatch(n) if n < 3 => {
                return invalid("points_per_patch", "must be at least 3")
            }
            _ => {}
        }
        let (StoppingRule::NoiseTarget(f) | StoppingRule::AtomPenalty(f)) = params.stopping;
        if !(f.is_finite() && f >= 0.0) {
            return invalid("stopping", "factor must be finite and >= 0");
        }
        if let NoiseChoice::Fixed(s) = params.noise {
            if !(s.is_finite() && s >= 0.0) {
                return invalid("noise", "must be finite and >= 0");
            }
        }
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &DenoiseParams {
        &self.params
    }

    /// Denoises `cloud`.
    ///
    /// # Errors
    /// [`Error::Empty`] for a cloud too small to estimate a spacing (fewer than 9 points) or
    /// to learn from; the learner's and extractor's errors.
    pub fn denoise(&self, cloud: &PointCloud<f64>) -> Result<DenoiseReport> {
        self.denoise_with_progress(cloud, &mut |_| {})
    }

    /// [`denoise`](Self::denoise), reporting progress to `progress`.
    ///
    /// # Errors
    /// As [`denoise`](Self::denoise).
    pub fn denoise_with_progress(
        &self,
        cloud: &PointCloud<f64>,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<DenoiseReport> {
        let p = &self.params;
        let start = Instant::now();
        // The noise is estimated at 100 points per patch (or the given radius), then the
        // radius is chosen knowing it.
        let probe = match p.radius {
            RadiusChoice::Fixed(r) => r,
            RadiusChoice::PointsPerPatch(n) => cloud.radius_for_points(n)?,
            RadiusChoice::CrossValidated => cloud.radius_for_points(100)?,
        };
        let noise = match p.noise {
            NoiseChoice::Fixed(s) => s,
            NoiseChoice::Automatic => estimate_noise(cloud, probe, p.seed)?,
        };
        let radius = match p.radius {
            RadiusChoice::CrossValidated => {
                let coding = (p.sparsity, p.stopping);
                select_radius(cloud, noise, AnyBasis::new(p.basis)?, p.n_atoms, coding, p.seed)?
            }
            _ => probe,
        };
        let estimate = start.elapsed();
        let learn_start = Instant::now();
        let dictionary = self.dictionary(cloud, radius, noise, progress)?;
        let learn = learn_start.elapsed();
        let code_start = Instant::now();
        let extractor = self.extractor(radius)?;
        let mut current = cloud.clone();
        let mut report = None;
        for pass in 1..=p.passes {
            let sigma = if pass == 1 || matches!(p.noise, NoiseChoice::Fixed(_)) {
                noise
            } else {
                estimate_noise(&current, radius, p.seed)?
            };
            let patches = extractor.extract(&current, &p.centres)?;
            let heights = code_patches(
                &patches.patches,
                dictionary.as_ref(),
                p.stopping.omp_params(p.sparsity, sigma / radius),
                pass,
                progress,
            )?;
            let mut acc = Accumulator::new(current.n_points(), p.weighting);
            for (patch, h) in patches.patches.iter().zip(&heights) {
                acc.add_heights(patch, h)?;
            }
            let out = acc.finish(&current)?;
            current = PointCloud::new(out.points.clone())?;
            report = Some((out, patches.skipped.len()));
        }
        let (out, skipped) = report.expect("passes >= 1");
        let code = code_start.elapsed();
        Ok(DenoiseReport {
            points: out.points,
            coverage: out.coverage,
            skipped_patches: skipped,
            radius,
            noise,
            dictionary,
            timings: Timings { estimate, learn, code, total: start.elapsed() },
        })
    }

    fn extractor(&self, radius: f64) -> Result<PatchExtractor<f64>> {
        PatchExtractor::new(PatchParams {
            neighbourhood: self.params.neighbourhood,
            ..PatchParams::with_radius(radius)
        })
    }

    fn dictionary(
        &self,
        cloud: &PointCloud<f64>,
        radius: f64,
        noise: f64,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<Option<DynDictionary>> {
        let p = &self.params;
        match &p.dictionary {
            DictionaryChoice::PlaneProjection => Ok(None),
            DictionaryChoice::Given(d) => Ok(Some(d.clone())),
            DictionaryChoice::Axiomatic => {
                let mut d = ContinuousDictionary::identity(AnyBasis::new(p.basis)?, p.n_atoms)?;
                d.normalize()?;
                Ok(Some(d))
            }
            DictionaryChoice::Learned => {
                let extractor = self.extractor(radius)?;
                let count = p.training_patches.min(cloud.n_points());
                let patches = extractor.extract(cloud, &CentreStrategy::Random { count, seed: p.seed })?;
                let data = TrainingSet::from_patches(&patches.patches);
                let sigma = noise / radius;
                let params = LearnerParams {
                    n_atoms: p.n_atoms,
                    pursuit: LearnerPursuit::Omp(p.stopping.omp_params(p.sparsity, sigma)),
                    init: Initialization::Random { seed: p.seed },
                    max_iterations: p.learning_iterations,
                    tolerance: 1e-4,
                    ..Default::default()
                };
                let total = p.learning_iterations;
                let fitted = Learner::new(params)?.fit(
                    AnyBasis::new(p.basis)?,
                    &data,
                    &mut |r: &IterationReport<f64>| {
                        progress(Progress::Learning {
                            iteration: r.iteration,
                            total,
                            rms_error: r.rms_error,
                        });
                        ControlFlow::Continue(())
                    },
                )?;
                Ok(Some(fitted.dictionary))
            }
        }
    }
}

/// Codes every patch and returns its new heights `ŵ(u_i)` (patch units); with no
/// dictionary, heights 0 (projection onto the patch plane).
fn code_patches(
    patches: &[Patch<f64>],
    dictionary: Option<&DynDictionary>,
    omp: OmpParams<f64>,
    pass: usize,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<Vec<f64>>> {
    let Some(dictionary) = dictionary else {
        return Ok(patches.iter().map(|p| vec![0.0; p.n_points()]).collect());
    };
    let omp = Omp::new(omp)?;
    let total = patches.len();
    let mut out = Vec::with_capacity(total);
    // Chunks keep progress reports flowing; within a chunk patches run in parallel.
    for (k, chunk) in patches.chunks(4096).enumerate() {
        let job = |(sampler, work, code): &mut (GridSampler<f64>, Workspace<f64>, SparseCode<f64>),
                   patch: &Patch<f64>| {
            let atoms = sampler.sample(dictionary, &patch.grid)?;
            omp.encode_into(atoms, patch.signal.as_slice(), work, code)?;
            let atoms = sampler.atoms();
            let mut h = vec![0.0; patch.n_points()];
            for (&m, &z) in code.support.iter().zip(&code.values) {
                for (hi, d) in h.iter_mut().zip(atoms.column(m).iter()) {
                    *hi += z * d;
                }
            }
            Ok(h)
        };
        let init = || (GridSampler::new(), Workspace::new(), SparseCode::new());
        #[cfg(feature = "parallel")]
        let heights: Vec<Result<Vec<f64>>> = {
            use rayon::prelude::*;
            chunk.par_iter().map_init(init, job).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let heights: Vec<Result<Vec<f64>>> = {
            let mut state = init();
            chunk.iter().map(|p| job(&mut state, p)).collect()
        };
        for h in heights {
            out.push(h?);
        }
        progress(Progress::Coding { pass, done: (k * 4096 + chunk.len()).min(total), total });
    }
    Ok(out)
}

/// Chooses the patch radius by two-fold cross-validation of the patch fits.
///
/// For each size in [`RADIUS_CANDIDATES`] (radius from [`PointCloud::radius_for_points`]),
/// 300 patches around seeded random points are split into two halves (by point index
/// parity); each half gets its own frame and is coded with OMP (the axiomatic dictionary of
/// `n_atoms` functions of `basis`, `coding = (L, rule)` at the noise level `noise`) and the continuous fit is
/// evaluated at the *other* half's grid points — possible because atoms are functions, not
/// vectors. The radius with the least mean squared prediction error (in cloud units) wins:
/// small patches fit noise, large ones smooth away detail. Radii below
/// [`MIN_RADIUS_IN_SIGMAS`] `· noise` are not considered (the largest candidate always is).
///
/// # Errors
/// [`Error::Empty`] for a cloud too small to estimate a spacing or with no usable patch;
/// the dictionary's and extractor's errors.
pub fn select_radius(
    cloud: &PointCloud<f64>,
    noise: f64,
    basis: AnyBasis,
    n_atoms: usize,
    coding: (usize, StoppingRule),
    seed: u64,
) -> Result<f64> {
    let mut dictionary = ContinuousDictionary::identity(basis, n_atoms)?;
    dictionary.normalize()?;
    let mut centres: Vec<usize> = (0..cloud.n_points()).collect();
    Rng::new(seed ^ 0x7261_6469_7573).shuffle(&mut centres);
    centres.truncate(300);
    let mut best: Option<(f64, f64)> = None;
    let smallest = MIN_RADIUS_IN_SIGMAS * noise;
    // radius_for_points(n) = d_8 √(n/8): estimate d_8 (10,000 k-NN queries) once.
    let d8 = cloud.radius_for_points(8)?;
    for &n in &RADIUS_CANDIDATES {
        let radius = d8 * (n as f64 / 8.0).sqrt();
        if radius < smallest && n != RADIUS_CANDIDATES[RADIUS_CANDIDATES.len() - 1] {
            continue;
        }
        let omp = Omp::new(coding.1.omp_params(coding.0, noise / radius))?;
        let patches = PatchExtractor::new(PatchParams::with_radius(radius))?.extract_at(cloud, &centres)?;
        let (mut error, mut count) = (0.0, 0usize);
        let points = cloud.points();
        for patch in &patches.patches {
            for fold in 0..2 {
                // The held-out half must not shape the frame either: refit it on the
                // training half, or small patches would look better than they are.
                let (train, test): (Vec<usize>, Vec<usize>) =
                    patch.indices.iter().partition(|&&i| i % 2 == fold);
                if train.len() < 6 || test.is_empty() {
                    continue;
                }
                let centre = points[patch.centre];
                let Ok(frame) = fit_frame(points, &train, &centre, radius, &NormalOrientation::Convex) else {
                    continue;
                };
                let local = |idx: &[usize]| -> (Vec<nalgebra::Point2<f64>>, DVector<f64>) {
                    let (grid, heights): (Vec<_>, Vec<_>) =
                        idx.iter().map(|&i| split_local(&frame, &points[i])).unzip();
                    (grid, DVector::from_vec(heights))
                };
                let (grid, signal) = local(&train);
                let (held_out, truth) = local(&test);
                let code = omp.encode(&dictionary.sample(&grid)?, &signal)?;
                let predicted = dictionary.synthesize(&held_out, &code)?;
                for (t, w) in truth.iter().zip(predicted.iter()) {
                    error += ((t - w) * radius).powi(2);
                    count += 1;
                }
            }
        }
        if count == 0 {
            continue;
        }
        let score = error / count as f64;
        if best.is_none_or(|(s, _)| score < s) {
            best = Some((score, radius));
        }
    }
    best.map(|(_, r)| r).ok_or(Error::Empty { what: "patches for radius selection" })
}

/// Estimates the noise standard deviation of a sampled surface, in the cloud's units.
///
/// Around up to 1,000 centres drawn with `seed`, a quadratic height field
/// `w ≈ c₀ + c₁u + c₂v + c₃u² + c₄uv + c₅v²` is fitted by least squares in the patch frame;
/// the residuals of all patches are pooled and `σ = 1.4826 · median |r| · √(l̄ / (l̄ − 6))`
/// (the median absolute deviation of a Gaussian, corrected for the six fitted parameters).
/// Robust to outliers and to the few patches that straddle sharp features; it overestimates
/// on surfaces with strong detail at the patch scale.
///
/// # Errors
/// [`Error::InvalidParameter`] for a radius that is not finite and positive;
/// [`Error::Empty`] if no patch has enough points for the fit.
pub fn estimate_noise(cloud: &PointCloud<f64>, radius: f64, seed: u64) -> Result<f64> {
    let extractor = PatchExtractor::new(PatchParams { min_points: 10, ..PatchParams::with_radius(radius) })?;
    let count = cloud.n_points().min(1000);
    let mut centres: Vec<usize> = (0..cloud.n_points()).collect();
    Rng::new(seed ^ 0x006e_6f69_7365).shuffle(&mut centres);
    centres.truncate(count);
    let patches = extractor.extract_at(cloud, &centres)?;
    let mut residuals = Vec::new();
    let mut samples = 0usize;
    for patch in &patches.patches {
        let l = patch.n_points();
        let design = DMatrix::from_fn(l, 6, |i, j| {
            let g = patch.grid[i];
            [1.0, g.x, g.y, g.x * g.x, g.x * g.y, g.y * g.y][j]
        });
        let Some(fit) = (design.transpose() * &design).cholesky() else { continue };
        let coefficients: DVector<f64> = fit.solve(&(design.transpose() * &patch.signal));
        let r = &patch.signal - &design * coefficients;
        residuals.extend(r.iter().map(|v| (v * radius).abs()));
        samples += l;
    }
    if residuals.is_empty() {
        return Err(Error::Empty { what: "patches with enough points to estimate the noise" });
    }
    let mean_l = samples as f64 / patches.patches.len() as f64;
    residuals.sort_by(f64::total_cmp);
    let median = residuals[residuals.len() / 2];
    Ok(1.4826 * median * (mean_l / (mean_l - 6.0)).sqrt())
}
