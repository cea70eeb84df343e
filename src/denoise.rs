//! The denoising façade: the modules composed into one call with automatic defaults.
//!
//! `Denoiser::default().denoise(&cloud)` estimates the noise level and the patch radii from
//! the data, learns a dictionary on the noisy cloud itself (self-similarity, as in the
//! paper's experiment), codes a geodesic patch around every point, averages the patch
//! estimates with fit and robust weights, refines at a cross-validated radius in the first
//! estimate's frames, and evens the points out along the surface (`docs/algorithm.md`).

use crate::basis::{AnyBasis, Basis, BasisDescriptor};
use crate::cloud::PointCloud;
use crate::dictionary::{ContinuousDictionary, GridSampler};
use crate::error::{Error, Result};
use crate::frame::{fit_frame, split_local, NormalOrientation};
use crate::learn::{Initialization, IterationReport, Learner, LearnerParams, LearnerPursuit, TrainingSet};
use crate::patch::{CentreStrategy, Neighbourhood, Patch, PatchExtractor, PatchParams};
use crate::pursuit::{Lasso, LassoParams, Omp, OmpParams, Pursuit, SparseCode, Workspace};
use crate::reconstruct::{Accumulator, Reconstruction, Weighting};
use crate::rng::Rng;
use crate::tangential::{patch_mobility, relax_tangentially, RelaxParams};
use nalgebra::{DMatrix, DVector, Point2, Point3, Vector3};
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

/// Patches per block of the parallel averaging (fixed, so results do not depend on the
/// number of threads).
const AGGREGATION_BLOCK: usize = 4096;

/// Robust re-weightings after the plain mean (see [`DenoiseParams::robust_scale`]).
pub const ROBUST_ROUNDS: usize = 2;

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

/// Which pursuit codes the patches (and the training patches when learning).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PatchPursuit {
    /// OMP with [`DenoiseParams::sparsity`] and [`DenoiseParams::stopping`] (the default).
    Omp,
    /// LASSO by FISTA, `λ = lambda · σ` in patch units (`√(2 ln M) ≈ 2.5` for `M = 25` is
    /// the universal threshold); sparsity and stopping rule are not used.
    Lasso {
        /// `λ` in units of the noise level.
        lambda: f64,
    },
}

/// Parameters of [`Denoiser`].
///
/// | field | meaning | default |
/// |---|---|---|
/// | `basis` | basis family and size | cosines, `K = 5` (`N = 25`, the paper's) |
/// | `n_atoms` | `M` | 25 |
/// | `sparsity` | OMP's `L` | 4 |
/// | `stopping` | OMP's stopping rule | `12σ²` per atom |
/// | `pursuit` | OMP or LASSO (FISTA) | OMP |
/// | `radius` | patch radius | 100 points per patch |
/// | `noise` | noise standard deviation | automatic |
/// | `dictionary` | learned, axiomatic, plane projection or given | learned |
/// | `training_patches` | patches the dictionary is learned on | 4000 |
/// | `learning_iterations` | K-SVD sweeps | 10 |
/// | `neighbourhood` | Euclidean or geodesic patches | geodesic, 6-NN graph |
/// | `canonical_frames` | canonical patch frames (`false`: raw PCA axes) | `true` |
/// | `centres` | where the coded patches are | every point |
/// | `weighting` | averaging weights within a patch | distance to centre |
/// | `fit_weight_exponent` | `γ`: a patch counts `min(1, σ²/mse)^γ` | 8 |
/// | `robust_scale` | robust averaging scale in units of `σ` (`None`: plain mean) | 1 |
/// | `passes` | 1 + refinement passes (see [`Denoiser`]) | 2 |
/// | `refine_radius` | patch radius of the refinement passes | cross-validated |
/// | `tangential` | tangential relaxation after the last pass (`None`: off) | on, [`RelaxParams::default`] |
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
    /// The pursuit.
    pub pursuit: PatchPursuit,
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
    /// Canonical patch frames ([`PatchParams::canonical`]).
    pub canonical_frames: bool,
    /// Centres of the coded patches.
    pub centres: CentreStrategy,
    /// Averaging weights within a patch.
    pub weighting: Weighting,
    /// `γ`: the estimates of a patch with mean squared residual `mse` count
    /// `min(1, σ²/mse)^γ` (0: all patches alike). Patches that fit badly — straddling two
    /// sheets of a thin part, or a crease — hardly count.
    pub fit_weight_exponent: f64,
    /// Robust averaging: after the plain weighted mean, each estimate is re-weighted by
    /// `exp(−(d / (scale·σ))²)`, `d` its distance to the current mean, twice
    /// ([`Accumulator::with_reference`]). `None`: plain weighted mean.
    pub robust_scale: Option<f64>,
    /// Passes: the first codes patches of the input; each further pass takes neighbourhoods
    /// and frames from the previous output and codes the input's points in them.
    pub passes: usize,
    /// Patch radius of the passes after the first.
    pub refine_radius: RadiusChoice,
    /// Tangential relaxation of the final points, then re-projection onto the fitted patch
    /// surfaces (`None`: only normal coordinates change).
    pub tangential: Option<RelaxParams>,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for DenoiseParams {
    fn default() -> Self {
        Self {
            basis: BasisDescriptor::Cosine { order: 5 },
            n_atoms: 25,
            sparsity: 4,
            stopping: StoppingRule::AtomPenalty(12.0),
            pursuit: PatchPursuit::Omp,
            radius: RadiusChoice::PointsPerPatch(100),
            noise: NoiseChoice::Automatic,
            dictionary: DictionaryChoice::Learned,
            training_patches: 4000,
            learning_iterations: 10,
            neighbourhood: Neighbourhood::Geodesic { neighbours: 6 },
            canonical_frames: true,
            centres: CentreStrategy::Every,
            weighting: Weighting::DistanceToCentre,
            fit_weight_exponent: 8.0,
            robust_scale: Some(1.0),
            passes: 2,
            refine_radius: RadiusChoice::CrossValidated,
            tangential: Some(RelaxParams::default()),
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
    /// Mean number of atoms per patch code, per pass (0 for plane projection).
    pub mean_code_sizes: Vec<f64>,
    /// The patch radius of the first pass.
    pub radius: f64,
    /// The patch radius of the later passes (`None` with one pass).
    pub refine_radius: Option<f64>,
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
    /// stopping factor or fit-weight exponent, a LASSO `λ` or robust scale that is not
    /// finite and positive, fewer than 3 points per patch, invalid [`RelaxParams`], or an
    /// invalid basis size.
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
        for radius in [params.radius, params.refine_radius] {
            match radius {
                RadiusChoice::Fixed(r) if !(r.is_finite() && r > 0.0) => {
                    return invalid("radius", "must be finite and > 0")
                }
                RadiusChoice::PointsPerPatch(n) if n < 3 => {
                    return invalid("points_per_patch", "must be at least 3")
                }
                _ => {}
            }
        }
        if let PatchPursuit::Lasso { lambda } = params.pursuit {
            if !(lambda.is_finite() && lambda > 0.0) {
                return invalid("lambda", "must be finite and > 0");
            }
        }
        if !(params.fit_weight_exponent.is_finite() && params.fit_weight_exponent >= 0.0) {
            return invalid("fit_weight_exponent", "must be finite and >= 0");
        }
        if params.robust_scale.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
            return invalid("robust_scale", "must be finite and > 0");
        }
        if let Some(relax) = &params.tangential {
            relax.validate()?;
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
            // Euclidean balls: geodesic ones shrink with the noise and clip it (measured on
            // the bunny: 0.0103 / 0.0190 / 0.0258 for 0.01 / 0.02 / 0.03, worse scores).
            NoiseChoice::Automatic => estimate_noise(cloud, probe, Neighbourhood::Euclidean, p.seed)?,
        };
        let radius = match p.radius {
            RadiusChoice::CrossValidated => self.cross_validated_radius(cloud, noise)?,
            _ => probe,
        };
        let estimate = start.elapsed();
        let extract_start = Instant::now();
        // The first pass's patches also provide the training set.
        let first_patches = self.extractor(radius)?.extract(cloud, &p.centres)?;
        let extract_first = extract_start.elapsed();
        let learn_start = Instant::now();
        let dictionary = self.dictionary(&first_patches.patches, radius, noise, progress)?;
        let learn = learn_start.elapsed();
        let code_start = Instant::now();
        let refine_radius = match (p.passes, p.refine_radius) {
            (1, _) => None,
            (_, RadiusChoice::CrossValidated) if p.radius == RadiusChoice::CrossValidated => Some(radius),
            (_, RadiusChoice::CrossValidated) => Some(self.cross_validated_radius(cloud, noise)?),
            (_, RadiusChoice::PointsPerPatch(n)) => Some(cloud.radius_for_points(n)?),
            (_, RadiusChoice::Fixed(r)) => Some(r),
        };
        let mut current = cloud.clone();
        let mut patches = first_patches;
        let mut last = None;
        let mut mean_code_sizes = Vec::with_capacity(p.passes);
        for pass in 1..=p.passes {
            let r = if pass == 1 { radius } else { refine_radius.unwrap_or(radius) };
            if pass > 1 {
                // Neighbourhoods and frames from the current estimate, signal from the input.
                patches = self.extractor(r)?.extract(&current, &p.centres)?;
                for patch in &mut patches.patches {
                    *patch = patch.relocated(cloud.points())?;
                }
            }
            let pursuit = self.pursuit(noise / r)?;
            let coded =
                code_patches(&patches.patches, dictionary.as_ref(), pursuit.as_ref(), pass, progress)?;
            let weights = self.patch_weights(&coded, noise / r);
            let atoms: usize = coded.iter().map(|c| c.code.support.len()).sum();
            mean_code_sizes.push(atoms as f64 / coded.len().max(1) as f64);
            let out = self.aggregate(patches.patches.len(), noise, current.points(), None, |acc, k| {
                acc.add_weighted_heights(&patches.patches[k], &coded[k].heights, weights[k])
            })?;
            if pass < p.passes {
                current = PointCloud::new(out.points.clone())?;
            }
            last = Some((coded, weights, out));
        }
        let (coded, weights, mut out) = last.expect("passes >= 1");
        if let Some(relax) = &p.tangential {
            let moved = relax_points(cloud, &patches.patches, &out.points, relax)?;
            let local = surface_points(&patches.patches, &coded, dictionary.as_ref(), &moved)?;
            // The robust weights start around the moved points themselves.
            let reference = Some(moved.clone());
            out = self.aggregate(patches.patches.len(), noise, &moved, reference, |acc, k| {
                acc.add_weighted_local_points(&patches.patches[k], &local[k], weights[k])
            })?;
        }
        let code = extract_first + code_start.elapsed();
        Ok(DenoiseReport {
            points: out.points,
            coverage: out.coverage,
            skipped_patches: patches.skipped.len(),
            mean_code_sizes,
            radius,
            refine_radius,
            noise,
            dictionary,
            timings: Timings { estimate, learn, code, total: start.elapsed() },
        })
    }

    /// How much each patch counts: `min(1, σ²/mse)^γ`, floored at `1e-12` (all 1 for
    /// `σ = 0` or `γ = 0`).
    fn patch_weights(&self, coded: &[CodedPatch], sigma: f64) -> Vec<f64> {
        let (s2, gamma) = (sigma * sigma, self.params.fit_weight_exponent);
        coded
            .iter()
            .map(|c| if s2 > 0.0 && gamma > 0.0 { (s2 / c.mse.max(s2)).powf(gamma).max(1e-12) } else { 1.0 })
            .collect()
    }

    /// The weighted mean of every patch's estimates (`add(acc, k)` adds patch `k`), then
    /// [`ROBUST_ROUNDS`] robust re-weightings around the current mean (or around
    /// `reference` first, if given); points without estimates keep `fallback`'s position.
    fn aggregate(
        &self,
        n_patches: usize,
        noise: f64,
        fallback: &[Point3<f64>],
        reference: Option<Vec<Point3<f64>>>,
        add: impl Fn(&mut Accumulator<f64>, usize) -> Result<()> + Sync,
    ) -> Result<Reconstruction<f64>> {
        let n = fallback.len();
        let run = |reference: Option<(Vec<Point3<f64>>, f64)>| -> Result<Reconstruction<f64>> {
            let mut template = Accumulator::new(n, self.params.weighting);
            if let Some((points, scale)) = reference {
                template = template.with_reference(points, scale)?;
            }
            // Fixed blocks filled in parallel, merged in order: the same sums on any
            // number of threads.
            let blocks: Vec<std::ops::Range<usize>> = (0..n_patches)
                .step_by(AGGREGATION_BLOCK)
                .map(|s| s..(s + AGGREGATION_BLOCK).min(n_patches))
                .collect();
            let fill = |range: &std::ops::Range<usize>| -> Result<Accumulator<f64>> {
                let mut acc = template.clone();
                for k in range.clone() {
                    add(&mut acc, k)?;
                }
                Ok(acc)
            };
            #[cfg(feature = "parallel")]
            let filled: Vec<Result<Accumulator<f64>>> = {
                use rayon::prelude::*;
                blocks.par_iter().map(fill).collect()
            };
            #[cfg(not(feature = "parallel"))]
            let filled: Vec<Result<Accumulator<f64>>> = blocks.iter().map(fill).collect();
            let mut total = template;
            for block in filled {
                total.merge(&block?)?;
            }
            total.finish_with(fallback)
        };
        let scale = self.params.robust_scale.map(|s| s * noise).filter(|&s| s > 0.0);
        let Some(scale) = scale else { return run(None) };
        let mut out = run(reference.map(|points| (points, scale)))?;
        for _ in 0..ROBUST_ROUNDS {
            out = run(Some((out.points, scale)))?;
        }
        Ok(out)
    }

    /// The pursuit parameters at noise level `sigma` (patch units), for coding and learning.
    fn pursuit_params(&self, sigma: f64) -> LearnerPursuit<f64> {
        let p = &self.params;
        match p.pursuit {
            PatchPursuit::Omp => LearnerPursuit::Omp(p.stopping.omp_params(p.sparsity, sigma)),
            PatchPursuit::Lasso { lambda } => LearnerPursuit::Lasso(LassoParams {
                lambda: lambda * sigma.max(f64::MIN_POSITIVE),
                max_iterations: 200,
                tolerance: 1e-4,
                ..Default::default()
            }),
        }
    }

    /// The patch pursuit at noise level `sigma` (patch units).
    fn pursuit(&self, sigma: f64) -> Result<Box<dyn Pursuit<f64> + Sync>> {
        Ok(match self.pursuit_params(sigma) {
            LearnerPursuit::Omp(params) => Box::new(Omp::new(params)?),
            LearnerPursuit::Lasso(params) => Box::new(Lasso::new(params)?),
        })
    }

    /// [`select_radius`] with this denoiser's basis, atoms and coding rule.
    fn cross_validated_radius(&self, cloud: &PointCloud<f64>, noise: f64) -> Result<f64> {
        let p = &self.params;
        select_radius(cloud, noise, AnyBasis::new(p.basis)?, p.n_atoms, (p.sparsity, p.stopping), p.seed)
    }

    fn extractor(&self, radius: f64) -> Result<PatchExtractor<f64>> {
        PatchExtractor::new(PatchParams {
            neighbourhood: self.params.neighbourhood,
            canonical: self.params.canonical_frames,
            ..PatchParams::with_radius(radius)
        })
    }

    fn dictionary(
        &self,
        patches: &[Patch<f64>],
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
            DictionaryChoice::Learned => Ok(Some(self.learn(patches, noise / radius, progress)?)),
        }
    }

    /// Learns a dictionary on `patches` with this denoiser's settings — `training_patches`
    /// of them drawn with the seed, `n_atoms` atoms over `basis`, `learning_iterations`
    /// sweeps, the patch pursuit at noise `sigma` (patch units: the noise divided by the
    /// patch radius) — as the first pass does with its own patches. Pass the result back
    /// as [`DictionaryChoice::Given`], or use it on patches of another scale or frame.
    ///
    /// # Errors
    /// The learner's errors, e.g. [`Error::Empty`] for no patches.
    pub fn learn_dictionary(&self, patches: &[Patch<f64>], sigma: f64) -> Result<DynDictionary> {
        self.learn(patches, sigma, &mut |_| {})
    }

    /// [`learn_dictionary`](Self::learn_dictionary), reporting each sweep to `progress`.
    fn learn(
        &self,
        patches: &[Patch<f64>],
        sigma: f64,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<DynDictionary> {
        let p = &self.params;
        let mut chosen: Vec<usize> = (0..patches.len()).collect();
        Rng::new(p.seed ^ 0x006c_6561_726e).shuffle(&mut chosen);
        chosen.truncate(p.training_patches);
        chosen.sort_unstable();
        let training: Vec<Patch<f64>> = chosen.iter().map(|&k| patches[k].clone()).collect();
        let params = LearnerParams {
            n_atoms: p.n_atoms,
            pursuit: self.pursuit_params(sigma),
            init: Initialization::Random { seed: p.seed },
            max_iterations: p.learning_iterations,
            tolerance: 1e-4,
            ..Default::default()
        };
        let total = p.learning_iterations;
        let fitted = Learner::new(params)?.fit(
            AnyBasis::new(p.basis)?,
            &TrainingSet::from_patches(&training),
            &mut |r: &IterationReport<f64>| {
                progress(Progress::Learning { iteration: r.iteration, total, rms_error: r.rms_error });
                ControlFlow::Continue(())
            },
        )?;
        Ok(fitted.dictionary)
    }
}

/// A coded patch: its code, new heights `ŵ(u_i)` (patch units) and mean squared residual.
struct CodedPatch {
    code: SparseCode<f64>,
    heights: Vec<f64>,
    mse: f64,
}

/// Codes every patch; with no dictionary every code is empty (projection onto the patch
/// plane, heights 0).
fn code_patches(
    patches: &[Patch<f64>],
    dictionary: Option<&DynDictionary>,
    pursuit: &(dyn Pursuit<f64> + Sync),
    pass: usize,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<CodedPatch>> {
    let Some(dictionary) = dictionary else {
        return Ok(patches
            .iter()
            .map(|p| CodedPatch {
                code: SparseCode::new(),
                heights: vec![0.0; p.n_points()],
                mse: p.signal.norm_squared() / p.n_points() as f64,
            })
            .collect());
    };
    let total = patches.len();
    let mut out = Vec::with_capacity(total);
    // Chunks keep progress reports flowing; within a chunk patches run in parallel.
    for (k, chunk) in patches.chunks(4096).enumerate() {
        let job = |(sampler, work): &mut (GridSampler<f64>, Workspace<f64>), patch: &Patch<f64>| {
            let atoms = sampler.sample(dictionary, &patch.grid)?;
            let mut code = SparseCode::new();
            pursuit.encode_into(atoms, patch.signal.as_slice(), work, &mut code)?;
            let atoms = sampler.atoms();
            let mut heights = vec![0.0; patch.n_points()];
            for (&m, &z) in code.support.iter().zip(&code.values) {
                for (hi, d) in heights.iter_mut().zip(atoms.column(m).iter()) {
                    *hi += z * d;
                }
            }
            let mse = code.residual_norm * code.residual_norm / patch.n_points() as f64;
            Ok(CodedPatch { code, heights, mse })
        };
        let init = || (GridSampler::new(), Workspace::new());
        #[cfg(feature = "parallel")]
        let coded: Vec<Result<CodedPatch>> = {
            use rayon::prelude::*;
            chunk.par_iter().map_init(init, job).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let coded: Vec<Result<CodedPatch>> = {
            let mut state = init();
            chunk.iter().map(|p| job(&mut state, p)).collect()
        };
        for c in coded {
            out.push(c?);
        }
        progress(Progress::Coding { pass, done: (k * 4096 + chunk.len()).min(total), total });
    }
    Ok(out)
}

/// Tangential relaxation of `points`, each moving in the tangent plane of the patch
/// centred on it (points that centre no patch stay put), repulsion range from the input's
/// point spacing.
fn relax_points(
    cloud: &PointCloud<f64>,
    patches: &[Patch<f64>],
    points: &[Point3<f64>],
    relax: &RelaxParams,
) -> Result<Vec<Point3<f64>>> {
    let mut normals = vec![Vector3::zeros(); points.len()];
    let mut mobility = vec![0.0; points.len()];
    for patch in patches {
        normals[patch.centre] = patch.frame.normal();
        mobility[patch.centre] = patch_mobility(patch, relax.boundary_guard);
    }
    relax_tangentially(points, &normals, &mobility, cloud.mean_spacing(1)?, relax)
}

/// Each patch's fitted surface at the in-plane positions of the moved points: local points
/// `(u', v', ŵ(u', v'))` — the continuous atoms are evaluated where the points now are.
fn surface_points(
    patches: &[Patch<f64>],
    coded: &[CodedPatch],
    dictionary: Option<&DynDictionary>,
    moved: &[Point3<f64>],
) -> Result<Vec<Vec<Point3<f64>>>> {
    let job = |scratch: &mut Vec<f64>, (patch, c): (&Patch<f64>, &CodedPatch)| -> Result<Vec<Point3<f64>>> {
        let grid: Vec<Point2<f64>> = patch
            .indices
            .iter()
            .map(|&i| {
                let l = patch.frame.to_local(&moved[i]);
                Point2::new(l.x, l.y)
            })
            .collect();
        let mut heights = vec![0.0; grid.len()];
        if let Some(d) = dictionary.filter(|_| !c.code.is_empty()) {
            scratch.resize(2 * d.n_functions(), 0.0);
            d.synthesize_into(&grid, &c.code, scratch, &mut heights)?;
        }
        Ok(grid.iter().zip(heights).map(|(g, h)| Point3::new(g.x, g.y, h)).collect())
    };
    #[cfg(feature = "parallel")]
    let local: Vec<Result<Vec<Point3<f64>>>> = {
        use rayon::prelude::*;
        patches.par_iter().zip(coded).map_init(Vec::new, job).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let local: Vec<Result<Vec<Point3<f64>>>> = {
        let mut scratch = Vec::new();
        patches.iter().zip(coded).map(|pc| job(&mut scratch, pc)).collect()
    };
    local.into_iter().collect()
}

/// Chooses the patch radius by two-fold cross-validation of the patch fits.
///
/// For each size in [`RADIUS_CANDIDATES`] (radius from [`PointCloud::radius_for_points`]),
/// 300 patches around seeded random points are split into two halves (by point index
/// parity); each half gets its own frame and is coded with OMP (the axiomatic dictionary of
/// the first `n_atoms` functions of `basis`, all of them if `n_atoms` exceeds `N`,
/// `coding = (L, rule)` at the noise level `noise`) and the continuous fit is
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
    let n_atoms = n_atoms.min(Basis::<f64>::n_functions(&basis));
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
                let Ok(frame) = fit_frame(points, &train, &centre, radius, Some(&NormalOrientation::Convex))
                else {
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
/// Around up to 1,000 centres drawn with `seed`, in patches of radius `radius` formed by
/// `neighbourhood` (geodesic patches do not mix the two sides of a thin part, whose
/// distance would read as noise, but they shrink with the noise and clip it: the
/// [`Denoiser`] uses Euclidean ones), a quadratic height field
/// `w ≈ c₀ + c₁u + c₂v + c₃u² + c₄uv + c₅v²` is fitted by least squares in the patch frame;
/// the residuals of all patches are pooled and `σ = 1.4826 · median |r| · √(l̄ / (l̄ − 6))`
/// (the median absolute deviation of a Gaussian, corrected for the six fitted parameters).
/// Robust to outliers and to the few patches that straddle sharp features; it overestimates
/// on surfaces with strong detail at the patch scale.
///
/// # Errors
/// [`Error::InvalidParameter`] for a radius that is not finite and positive;
/// [`Error::Empty`] if no patch has enough points for the fit.
pub fn estimate_noise(
    cloud: &PointCloud<f64>,
    radius: f64,
    neighbourhood: Neighbourhood,
    seed: u64,
) -> Result<f64> {
    let extractor = PatchExtractor::new(PatchParams {
        min_points: 10,
        neighbourhood,
        ..PatchParams::with_radius(radius)
    })?;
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
