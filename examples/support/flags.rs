//! The denoiser's parameters as command-line flags, shared by the benchmark programs
//! (`--help` lists them). No flag: the automatic defaults.

use cloud_dictionary::denoise::{DictionaryChoice, PatchPursuit, RadiusChoice, StoppingRule};
use cloud_dictionary::geometry::RelaxParams;
use cloud_dictionary::{BasisDescriptor, CentreStrategy, DenoiseParams, Neighbourhood};

/// A patch size: a number of points per patch, or `cv` (cross-validated).
#[derive(Debug, Clone, Copy)]
pub struct PatchSize(pub RadiusChoice);

impl std::str::FromStr for PatchSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cv" => Ok(Self(RadiusChoice::CrossValidated)),
            n => n
                .parse()
                .map(|n| Self(RadiusChoice::PointsPerPatch(n)))
                .map_err(|_| format!("`{s}` is neither a number of points nor `cv`")),
        }
    }
}

/// Which dictionary codes the patches.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Dictionary {
    Learned,
    Axiomatic,
    Plane,
}

/// A basis family.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Family {
    Cosine,
    Legendre,
    Zernike,
}

/// Neighbourhoods of the patches.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Ball {
    Euclidean,
    Geodesic,
}

/// Overrides of the automatic defaults, for ablations (the documented benchmark rows use
/// none).
#[derive(Debug, Clone, clap::Args)]
pub struct DenoiseFlags {
    /// First-pass patch size: points per patch, or `cv`.
    #[arg(long, value_name = "N|cv")]
    pub points_per_patch: Option<PatchSize>,
    /// Refinement patch size: points per patch, or `cv`.
    #[arg(long, value_name = "N|cv")]
    pub refine: Option<PatchSize>,
    /// Passes (1 + refinement passes).
    #[arg(long)]
    pub passes: Option<usize>,
    /// Seed of every random choice (default 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dictionary.
    #[arg(long, value_enum)]
    pub dictionary: Option<Dictionary>,
    /// Basis family (with --basis-size).
    #[arg(long, value_enum, requires = "basis_size")]
    pub basis: Option<Family>,
    /// Basis size: K for cosines and Legendre, N for Zernike.
    #[arg(long, requires = "basis")]
    pub basis_size: Option<usize>,
    /// Atoms, M.
    #[arg(long)]
    pub atoms: Option<usize>,
    /// OMP sparsity, L.
    #[arg(long)]
    pub sparsity: Option<usize>,
    /// OMP stops at a mean residual of f σ² per point.
    #[arg(long, value_name = "f", conflicts_with = "stop_penalty")]
    pub stop_target: Option<f64>,
    /// OMP keeps an atom only if it lowers the residual by f σ².
    #[arg(long, value_name = "f")]
    pub stop_penalty: Option<f64>,
    /// LASSO by FISTA with λ = f σ instead of OMP.
    #[arg(long, value_name = "f", conflicts_with_all = ["sparsity", "stop_target", "stop_penalty"])]
    pub lasso: Option<f64>,
    /// Patch neighbourhoods (with --neighbours for geodesic ones).
    #[arg(long, value_enum)]
    pub neighbourhood: Option<Ball>,
    /// k of the geodesic k-NN graph.
    #[arg(long, default_value_t = 6)]
    pub neighbours: usize,
    /// Raw PCA frames instead of canonical ones.
    #[arg(long)]
    pub raw_frames: bool,
    /// Patches keep every point of their ball (no one-sheet selection).
    #[arg(long)]
    pub whole_balls: bool,
    /// Farthest-point cover with this many rounds instead of a patch at every point.
    #[arg(long, value_name = "ROUNDS")]
    pub fps: Option<usize>,
    /// Fit-weight exponent γ (0: off).
    #[arg(long, value_name = "γ")]
    pub fit_weight: Option<f64>,
    /// Robust averaging scale in units of σ; `--no-robust`: plain mean.
    #[arg(long, value_name = "SCALE", conflicts_with = "no_robust")]
    pub robust: Option<f64>,
    /// Plain weighted mean instead of robust averaging.
    #[arg(long)]
    pub no_robust: bool,
    /// Tangential relaxation steps; `--no-tangential`: off.
    #[arg(long, value_name = "STEPS", conflicts_with = "no_tangential")]
    pub tangential: Option<usize>,
    /// No tangential relaxation.
    #[arg(long)]
    pub no_tangential: bool,
}

impl DenoiseFlags {
    /// The defaults with these overrides.
    pub fn params(&self) -> DenoiseParams {
        let mut p = DenoiseParams::default();
        if let Some(PatchSize(r)) = self.points_per_patch {
            p.radius = r;
        }
        if let Some(PatchSize(r)) = self.refine {
            p.refine_radius = r;
        }
        if let Some(n) = self.passes {
            p.passes = n;
        }
        if let Some(seed) = self.seed {
            p.seed = seed;
        }
        if let Some(d) = self.dictionary {
            p.dictionary = match d {
                Dictionary::Learned => DictionaryChoice::Learned,
                Dictionary::Axiomatic => DictionaryChoice::Axiomatic,
                Dictionary::Plane => DictionaryChoice::PlaneProjection,
            };
        }
        if let (Some(family), Some(size)) = (self.basis, self.basis_size) {
            p.basis = match family {
                Family::Cosine => BasisDescriptor::Cosine { order: size },
                Family::Legendre => BasisDescriptor::Legendre { order: size },
                Family::Zernike => BasisDescriptor::Zernike { n_functions: size },
            };
        }
        if let Some(m) = self.atoms {
            p.n_atoms = m;
        }
        p.pursuit = self.pursuit(p.pursuit);
        if let Some(b) = self.neighbourhood {
            p.neighbourhood = match b {
                Ball::Euclidean => Neighbourhood::Euclidean,
                Ball::Geodesic => Neighbourhood::Geodesic { neighbours: self.neighbours },
            };
        }
        p.canonical_frames = !self.raw_frames;
        p.one_sheet = !self.whole_balls;
        if let Some(rounds) = self.fps {
            p.centres = CentreStrategy::FarthestPointCover { rounds, seed: 0 };
        }
        if let Some(g) = self.fit_weight {
            p.fit_weight_exponent = g;
        }
        if self.no_robust {
            p.robust_scale = None;
        } else if let Some(s) = self.robust {
            p.robust_scale = Some(s);
        }
        if self.no_tangential {
            p.tangential = None;
        } else if let Some(iterations) = self.tangential {
            p.tangential = Some(RelaxParams { iterations, ..RelaxParams::default() });
        }
        p
    }

    /// The pursuit: LASSO if asked for, else OMP with the given sparsity and stopping rule.
    fn pursuit(&self, default: PatchPursuit) -> PatchPursuit {
        if let Some(lambda) = self.lasso {
            return PatchPursuit::Lasso { lambda };
        }
        let PatchPursuit::Omp { sparsity, stopping } = default else { return default };
        let stopping = match (self.stop_target, self.stop_penalty) {
            (Some(f), _) => StoppingRule::NoiseTarget(f),
            (_, Some(f)) => StoppingRule::AtomPenalty(f),
            _ => stopping,
        };
        PatchPursuit::Omp { sparsity: self.sparsity.unwrap_or(sparsity), stopping }
    }
}
