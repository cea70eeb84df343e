//! The façade's parameters, their choices and their validation.

use super::units::NoiseLevel;
use crate::basis::{AnyBasis, BasisDescriptor};
use crate::dictionary::BasisDictionary;
use crate::error::{check_count, Error, Result};
use crate::geometry::{CentreStrategy, Neighbourhood, RelaxParams, Weighting};
use crate::pursuit::{Lasso, LassoParams, Omp, OmpParams, Pursuit};
use std::fmt::Debug;
use std::sync::Arc;

/// A dictionary over a basis chosen at run time.
pub type DynDictionary = BasisDictionary<f64, AnyBasis>;

/// Where the patch radius comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RadiusChoice {
    /// [`Spacing::radius_for_points`](crate::geometry::Spacing::radius_for_points) for this
    /// many points per patch (default 100).
    PointsPerPatch(usize),
    /// Chosen from the data by held-out prediction error ([`Denoiser::select_radius`](super::Denoiser::select_radius)).
    CrossValidated,
    /// A radius in the cloud's units.
    Fixed(f64),
}

/// Where the noise level comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseChoice {
    /// [`estimate_noise`](super::estimate_noise) on the input.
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

    /// The factor, in units of `σ²`.
    fn factor(self) -> f64 {
        let (Self::NoiseTarget(f) | Self::AtomPenalty(f)) = self;
        f
    }
}

/// A pursuit whose parameters follow the noise level of the patches it codes: the
/// façade asks for one per pass (patch radii differ between passes, so does `σ / r`).
pub trait PursuitRule: Debug + Send + Sync {
    /// The pursuit for patches with noise level `sigma`, in patch units (the noise divided
    /// by the patch radius).
    ///
    /// # Errors
    /// The solver's parameter errors.
    fn at_noise(&self, sigma: f64) -> Result<Box<dyn Pursuit<f64>>>;
}

/// Which pursuit codes the patches (and the training patches when learning).
#[derive(Debug, Clone)]
pub enum PatchPursuit {
    /// OMP with at most `sparsity` atoms, stopping by `stopping` (the default: `L = 4`,
    /// `12σ²` per atom).
    Omp {
        /// Most atoms per patch, `L`.
        sparsity: usize,
        /// When OMP stops before `L` atoms.
        stopping: StoppingRule,
    },
    /// LASSO by FISTA, `λ = lambda · σ` in patch units (`√(2 ln M) ≈ 2.5` for `M = 25` is
    /// the universal threshold), 200 iterations at most, duality-gap tolerance `1e-4`.
    Lasso {
        /// `λ` in units of the noise level.
        lambda: f64,
    },
    /// A rule of the user's.
    Custom(Arc<dyn PursuitRule>),
}

impl Default for PatchPursuit {
    fn default() -> Self {
        Self::Omp { sparsity: 4, stopping: StoppingRule::AtomPenalty(12.0) }
    }
}

impl PursuitRule for PatchPursuit {
    /// # Errors
    /// [`Error::InvalidParameter`] naming `sigma` unless it is finite, `>= 0` and small
    /// enough that the stopping threshold (`factor · σ²`, or `λ = lambda · σ`) is finite;
    /// a custom rule's errors.
    fn at_noise(&self, sigma: f64) -> Result<Box<dyn Pursuit<f64>>> {
        let threshold = match self {
            Self::Omp { stopping, .. } => stopping.factor() * sigma * sigma,
            Self::Lasso { lambda } => lambda * sigma,
            Self::Custom(_) => sigma,
        };
        if !(sigma.is_finite() && sigma >= 0.0 && threshold.is_finite()) {
            return Err(Error::invalid(
                "sigma",
                sigma,
                "must be finite, >= 0 and keep the stopping threshold finite",
            ));
        }
        Ok(match self {
            Self::Omp { sparsity, stopping } => Box::new(Omp::new(stopping.omp_params(*sparsity, sigma))?),
            Self::Lasso { lambda } => Box::new(Lasso::new(LassoParams {
                lambda: lambda * sigma.max(f64::MIN_POSITIVE),
                max_iterations: 200,
                tolerance: 1e-4,
                ..Default::default()
            })?),
            Self::Custom(rule) => rule.at_noise(sigma)?,
        })
    }
}

impl PatchPursuit {
    /// The pursuit for patches of radius `radius` at noise level `noise`.
    pub(crate) fn for_patches(&self, noise: NoiseLevel, radius: f64) -> Result<Box<dyn Pursuit<f64>>> {
        self.at_noise(noise.in_patch_units(radius))
    }
}

/// The patches wanted per point by the first pass's default centres
/// ([`CentreStrategy::Covering`]): where a patch's ball holds more points, only a share of
/// them centre one. (Half as many makes the run faster and scores a little better on most
/// shapes, but merges thin parts more often: `docs/benchmarks.md`, "Each pass its own
/// centres".)
pub const PATCHES_PER_POINT: usize = 100;

/// The patches wanted per point by the default centres of the passes after the first
/// ([`CentreStrategy::Covering`]), which make the output.
pub const REFINE_PATCHES_PER_POINT: usize = 100;

/// Parameters of [`Denoiser`](super::Denoiser).
///
/// | field | meaning | default |
/// |---|---|---|
/// | `basis` | basis family and size | cosines, `K = 5` (`N = 25`, the paper's) |
/// | `n_atoms` | `M` | 25 |
/// | `pursuit` | OMP (`L`, stopping rule), LASSO (FISTA) or a rule of the user's | OMP, `L = 4`, `12σ²` per atom |
/// | `radius` | patch radius | 100 points per patch |
/// | `noise` | noise standard deviation | automatic |
/// | `dictionary` | learned, axiomatic, plane projection or given | learned |
/// | `training_patches` | patches the dictionary is learned on | 4000 |
/// | `learning_iterations` | K-SVD sweeps | 10 |
/// | `neighbourhood` | Euclidean or geodesic patches | geodesic, 6-NN graph |
/// | `canonical_frames` | canonical patch frames (`false`: raw PCA axes) | `true` |
/// | `centres` | where the first pass's coded patches are | about [`PATCHES_PER_POINT`] (100) patches per point ([`CentreStrategy::Covering`]) |
/// | `refine_centres` | where the refinement passes' coded patches are | about [`REFINE_PATCHES_PER_POINT`] (100) patches per point |
/// | `weighting` | averaging weights within a patch | distance to centre |
/// | `fit_weight_exponent` | `γ`: a patch counts `min(1, σ²/mse)^γ` | 8 |
/// | `robust_scale` | robust averaging scale in units of `σ` (`None`: plain mean) | 1 |
/// | `passes` | 1 + refinement passes (see [`Denoiser`](super::Denoiser)) | 2 |
/// | `refine_radius` | patch radius of the refinement passes | cross-validated |
/// | `tangential` | tangential relaxation after the last pass (`None`: off) | on, [`RelaxParams::default`] |
/// | `seed` | every random choice | 0 |
/// | `normals` | also return each point's normal ([`DenoiseReport::normals`](super::DenoiseReport::normals)) | off |
///
/// Build it with struct update syntax from [`Default`]
/// (`DenoiseParams { passes: 1, ..Default::default() }`), so code keeps compiling when
/// fields are added; [`Denoiser::new`](super::Denoiser::new) validates it.
#[derive(Debug, Clone)]
pub struct DenoiseParams {
    /// Basis family and size.
    pub basis: BasisDescriptor,
    /// Number of atoms, `M`.
    pub n_atoms: usize,
    /// The pursuit, for coding and learning.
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
    /// Canonical patch frames ([`PatchParams::canonical`](crate::geometry::PatchParams::canonical)).
    pub canonical_frames: bool,
    /// One sheet per patch: a patch keeps only the points within
    /// [`SHEET_BAND`](crate::geometry::SHEET_BAND) noise levels of a robust fit of its
    /// centre's sheet ([`PatchParams::sheet_noise`](crate::geometry::PatchParams::sheet_noise)),
    /// so thin parts and creases are not averaged across.
    pub one_sheet: bool,
    /// Centres of the first pass's coded patches.
    pub centres: CentreStrategy,
    /// Centres of the coded patches of the passes after the first.
    pub refine_centres: CentreStrategy,
    /// Averaging weights within a patch.
    pub weighting: Weighting,
    /// `γ`: the estimates of a patch with mean squared residual `mse` count
    /// `min(1, σ²/mse)^γ` (0: all patches alike). Patches that fit badly — straddling two
    /// sheets of a thin part, or a crease — hardly count.
    pub fit_weight_exponent: f64,
    /// Robust averaging: after the plain weighted mean, each estimate is re-weighted by
    /// `exp(−(d / (scale·σ))²)`, `d` its distance to the current mean, twice
    /// ([`RobustMean`](crate::geometry::RobustMean)). `None`: plain weighted mean.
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
    /// Also return each point's normal, from the last pass's patch frames, consistently
    /// oriented ([`DenoiseReport::normals`](super::DenoiseReport::normals)).
    pub normals: bool,
    /// Flag the outliers: input points farther than [`OUTLIER_SIGMAS`](super::OUTLIER_SIGMAS)
    /// noise levels from the plane of their nearest other outputs
    /// ([`DenoiseReport::outliers`](super::DenoiseReport::outliers); the points stay in the
    /// output, [`DenoiseReport::without_outliers`](super::DenoiseReport::without_outliers)
    /// drops them). In-memory runs only: tiled runs do not flag.
    pub outliers: bool,
}

impl Default for DenoiseParams {
    fn default() -> Self {
        Self {
            basis: BasisDescriptor::Cosine { order: 5 },
            n_atoms: 25,
            pursuit: PatchPursuit::default(),
            radius: RadiusChoice::PointsPerPatch(100),
            noise: NoiseChoice::Automatic,
            dictionary: DictionaryChoice::Learned,
            training_patches: 4000,
            learning_iterations: 10,
            neighbourhood: Neighbourhood::Geodesic { neighbours: 6 },
            canonical_frames: true,
            one_sheet: true,
            centres: CentreStrategy::Covering { patches_per_point: PATCHES_PER_POINT, seed: 0 },
            refine_centres: CentreStrategy::Covering { patches_per_point: REFINE_PATCHES_PER_POINT, seed: 0 },
            weighting: Weighting::DistanceToCentre,
            fit_weight_exponent: 8.0,
            robust_scale: Some(1.0),
            passes: 2,
            refine_radius: RadiusChoice::CrossValidated,
            tangential: Some(RelaxParams::default()),
            seed: 0,
            normals: false,
            outliers: true,
        }
    }
}

impl DenoiseParams {
    /// The most passes accepted.
    pub const MAX_PASSES: usize = 16;

    /// Checks every field against its range (what [`Denoiser::new`](super::Denoiser::new) runs).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first field out of range: `n_atoms`, `passes`
    /// or `learning_iterations` 0, an OMP sparsity of 0 or above `n_atoms`,
    /// `training_patches < n_atoms` when learning, a radius that is not finite and positive,
    /// a noise level that is not finite and `>= 0` or above
    /// [`PointCloud::max_coordinate`](crate::geometry::PointCloud::max_coordinate), a negative or non-finite stopping factor
    /// or fit-weight exponent, a LASSO `λ` or robust scale that is not finite and positive,
    /// fewer than 3 points per patch, invalid [`RelaxParams`], neighbourhood or centres (an
    /// invalid `refine_centres` named as such), or
    /// an invalid basis size; [`Error::TooLarge`] for more than [`Self::MAX_PASSES`] passes,
    /// [`LearnerParams::MAX_ITERATIONS`](crate::learn::LearnerParams::MAX_ITERATIONS)
    /// learning sweeps, [`BasisDictionary::MAX_ATOMS`] atoms, or a neighbourhood, centre
    /// strategy or relaxation beyond its limit.
    pub fn validate(&self) -> Result<()> {
        AnyBasis::new(self.basis)?;
        check_count("n_atoms", self.n_atoms, BasisDictionary::<f64, AnyBasis>::MAX_ATOMS)?;
        check_count("passes", self.passes, Self::MAX_PASSES)?;
        check_count(
            "learning_iterations",
            self.learning_iterations,
            crate::learn::LearnerParams::<f64>::MAX_ITERATIONS,
        )?;
        if matches!(self.dictionary, DictionaryChoice::Learned) && self.training_patches < self.n_atoms {
            return Err(Error::invalid(
                "training_patches",
                self.training_patches,
                "must be at least n_atoms",
            ));
        }
        for (name, radius) in [("radius", self.radius), ("refine_radius", self.refine_radius)] {
            match radius {
                RadiusChoice::Fixed(r) if !(r.is_finite() && r > 0.0) => {
                    return Err(Error::invalid(name, r, "must be finite and > 0"))
                }
                RadiusChoice::PointsPerPatch(n) if n < 3 => {
                    return Err(Error::invalid(
                        name,
                        format_args!("PointsPerPatch({n})"),
                        "must be at least 3 points",
                    ))
                }
                _ => {}
            }
        }
        self.validate_pursuit()?;
        if !(self.fit_weight_exponent.is_finite() && self.fit_weight_exponent >= 0.0) {
            return Err(Error::invalid(
                "fit_weight_exponent",
                self.fit_weight_exponent,
                "must be finite and >= 0",
            ));
        }
        if let Some(s) = self.robust_scale.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::invalid("robust_scale", s, "must be finite and > 0"));
        }
        if let Some(relax) = &self.tangential {
            relax.validate()?;
        }
        self.neighbourhood.validate()?;
        self.centres.validate()?;
        // Named as the field, so that a bad refinement target is told from the first pass's.
        self.refine_centres.validate().map_err(|e| e.for_parameter("refine_centres"))?;
        if let NoiseChoice::Fixed(s) = self.noise {
            if !(s.is_finite() && s >= 0.0) {
                return Err(Error::invalid("noise", s, "must be finite and >= 0"));
            }
            let limit = crate::geometry::PointCloud::<f64>::max_coordinate();
            if s > limit {
                return Err(Error::invalid("noise", s, "must be at most the largest coordinate accepted"));
            }
        }
        Ok(())
    }

    /// The centres of pass `pass` (from 1): [`Self::centres`] for the first,
    /// [`Self::refine_centres`] for the others.
    pub fn pass_centres(&self, pass: usize) -> &CentreStrategy {
        match pass {
            0 | 1 => &self.centres,
            _ => &self.refine_centres,
        }
    }

    fn validate_pursuit(&self) -> Result<()> {
        match &self.pursuit {
            PatchPursuit::Omp { sparsity, .. } if *sparsity == 0 || *sparsity > self.n_atoms => {
                Err(Error::invalid("sparsity", sparsity, "must be in 1..=n_atoms"))
            }
            PatchPursuit::Omp { stopping, .. }
                if !(stopping.factor().is_finite() && stopping.factor() >= 0.0) =>
            {
                Err(Error::invalid(
                    "stopping",
                    format_args!("{stopping:?}"),
                    "factor must be finite and >= 0",
                ))
            }
            PatchPursuit::Lasso { lambda } if !(lambda.is_finite() && *lambda > 0.0) => {
                Err(Error::invalid("lambda", lambda, "must be finite and > 0"))
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pursuit_rule_scales_with_the_noise() {
        use crate::pursuit::NormalEquations;
        // One orthonormal atom and a signal of energy 1: OMP's 12σ² penalty keeps the atom
        // at σ = 0.1 (gain 1 > 0.12) and drops it at σ = 0.5 (gain 1 < 3).
        let gram = [1.0];
        let problem =
            NormalEquations::new(crate::pursuit::Gram::Full(&gram), &[1.0], &[1.0], 1.0, 10).unwrap();
        let code_size = |rule: &PatchPursuit, sigma: f64| {
            let mut code = crate::SparseCode::new();
            let pursuit = rule.at_noise(sigma).unwrap();
            pursuit.encode_normal(&problem, &mut crate::Scratch::new(), &mut code).unwrap();
            code.n_nonzero()
        };
        let omp = PatchPursuit::default();
        assert_eq!((code_size(&omp, 0.1), code_size(&omp, 0.5)), (1, 0));
        // LASSO, λ = 2.5 σ: the soft threshold keeps the atom at σ = 0.1, not at σ = 0.5.
        let lasso = PatchPursuit::Lasso { lambda: 2.5 };
        assert_eq!((code_size(&lasso, 0.1), code_size(&lasso, 0.5)), (1, 0));
        // A rule of the user's is asked for the pursuit at the patches' noise level.
        #[derive(Debug)]
        struct Never;
        impl PursuitRule for Never {
            fn at_noise(&self, sigma: f64) -> Result<Box<dyn Pursuit<f64>>> {
                Err(Error::invalid("never", sigma, "always fails"))
            }
        }
        let custom = PatchPursuit::Custom(Arc::new(Never));
        assert!(matches!(custom.at_noise(0.1), Err(Error::InvalidParameter { name: "never", .. })));
        assert!(DenoiseParams { pursuit: custom, ..Default::default() }.validate().is_ok());
    }

    #[test]
    fn validation_names_the_parameter() {
        let name = |p: DenoiseParams| match p.validate() {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("expected an invalid parameter, got {other:?}"),
        };
        let d = DenoiseParams::default;
        assert_eq!(
            name(DenoiseParams {
                pursuit: PatchPursuit::Omp { sparsity: 0, stopping: StoppingRule::AtomPenalty(1.0) },
                ..d()
            }),
            "sparsity"
        );
        assert_eq!(
            name(DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: f64::NAN }, ..d() }),
            "lambda"
        );
        assert_eq!(name(DenoiseParams { training_patches: 3, ..d() }), "training_patches");
        // Issue 12, item 5: `L = 1000` passed construction and failed in the learner.
        let omp = |sparsity| PatchPursuit::Omp { sparsity, stopping: StoppingRule::AtomPenalty(12.0) };
        assert_eq!(name(DenoiseParams { pursuit: omp(1000), ..d() }), "sparsity");
        assert!(DenoiseParams { pursuit: omp(25), ..d() }.validate().is_ok());
        assert_eq!(name(DenoiseParams { radius: RadiusChoice::Fixed(0.0), ..d() }), "radius");
        assert_eq!(name(DenoiseParams { noise: NoiseChoice::Fixed(-1.0), ..d() }), "noise");
        assert_eq!(name(DenoiseParams { robust_scale: Some(f64::INFINITY), ..d() }), "robust_scale");
        let none = CentreStrategy::Covering { patches_per_point: 0, seed: 0 };
        assert_eq!(name(DenoiseParams { centres: none.clone(), ..d() }), "patches_per_point");
        assert_eq!(name(DenoiseParams { refine_centres: none, ..d() }), "refine_centres");
        let huge = CentreStrategy::Covering { patches_per_point: usize::MAX, seed: 0 };
        assert!(matches!(
            DenoiseParams { refine_centres: huge, ..d() }.validate(),
            Err(Error::TooLarge { what: "refine_centres", .. })
        ));
        assert!(DenoiseParams { dictionary: DictionaryChoice::Axiomatic, training_patches: 0, ..d() }
            .validate()
            .is_ok());
    }
}
