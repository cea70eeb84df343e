//! The command line: subcommands, flags and their checks (clap), and their translation
//! into the library's parameters.

use clap::{Args, Parser, Subcommand};
use cloud_dictionary::{
    BasisDescriptor, CentreStrategy, DenoiseParams, DictionaryChoice, NoiseChoice, RadiusChoice, RelaxParams,
    PATCHES_PER_POINT, REFINE_PATCHES_PER_POINT,
};
use std::path::PathBuf;

const EXIT_CODES: &str = "\
Exit status:
  0  success
  1  the work failed: an unreadable or malformed input, a cloud the denoiser refuses,
     an output that cannot be written (the message names the file and the reason)
  2  invalid command line: a bad flag or value, a missing input, an output path with an
     unknown extension, in a missing folder or equal to the input (checked before any work)";

/// Denoise point clouds with sparse codes over a continuous dictionary learned on the
/// cloud itself.
#[derive(Parser, Debug)]
#[command(name = "cloud-dictionary", version, after_help = EXIT_CODES)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Denoise a point cloud (PLY, XYZ, LAS or LAZ), keeping every attribute, face and
    /// comment of the file.
    #[command(after_help = EXIT_CODES)]
    Denoise(DenoiseArgs),
    /// Learn the dictionary a denoising run would use on a cloud and save it as JSON
    /// (for `denoise --dictionary FILE`).
    #[command(after_help = EXIT_CODES)]
    Learn(LearnArgs),
    /// Show what a point-cloud file holds: points, bounding box, spacing, attributes,
    /// other elements.
    #[command(after_help = EXIT_CODES)]
    Info(InfoArgs),
}

/// Choices shared by `denoise` and `learn`.
#[derive(Args, Debug)]
pub struct Method {
    /// Patch radius of the first pass, in the cloud's units, or `auto` (sized to hold
    /// --points-per-patch points).
    #[arg(long, value_name = "R|auto", default_value = "auto", value_parser = positive_or_auto)]
    pub radius: Auto,
    /// Points per first-pass patch when --radius is auto (at least 3).
    #[arg(long, value_name = "N", default_value_t = 100, value_parser = clap::value_parser!(u64).range(3..=1_000_000))]
    pub points_per_patch: u64,
    /// Noise level (standard deviation, the cloud's units), or `auto` (estimated from the
    /// cloud).
    #[arg(long, value_name = "SIGMA|auto", default_value = "auto", value_parser = non_negative_or_auto)]
    pub noise: Auto,
    /// Basis of the continuous dictionary: `cosine:K`, `legendre:K` (K×K functions) or
    /// `zernike:N` (N functions).
    #[arg(long, value_name = "FAMILY:SIZE", default_value = "cosine:5", value_parser = basis)]
    pub basis: BasisDescriptor,
    /// Atoms of the learned dictionary.
    #[arg(long, value_name = "M", default_value_t = 25, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub atoms: u64,
    /// Training patches for the learning.
    #[arg(long, value_name = "N", default_value_t = 4000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub training_patches: u64,
    /// Learning sweeps.
    #[arg(long, value_name = "N", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub learning_iterations: u64,
    /// Seed of every random choice (the output is the same for the same seed, whatever
    /// the thread count).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0: one per core).
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1024))]
    pub threads: u64,
    /// No progress bars.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct DenoiseArgs {
    /// The cloud to denoise (.ply, .xyz, .txt, .las or .laz).
    pub input: PathBuf,
    /// Where to write the denoised cloud (.ply, .xyz, .txt, .las or .laz); the input's
    /// attributes, faces and comments come along (a LAS input's header, with its scale,
    /// offset and coordinate system, when the output is LAS or LAZ too).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    #[command(flatten)]
    pub method: Method,
    /// Dictionary: `learned` (on the cloud), `axiomatic` (the basis itself), `plane`
    /// (PCA-plane projection, no dictionary) or a JSON file saved by `learn`.
    #[arg(long, value_name = "KIND|FILE", default_value = "learned")]
    pub dictionary: String,
    /// Passes: each pass after the first takes its patches from the previous output.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub passes: u64,
    /// Patch radius of the passes after the first, or `auto` (cross-validated).
    #[arg(long, value_name = "R|auto", default_value = "auto", value_parser = positive_or_auto)]
    pub refine_radius: Auto,
    /// No tangential relaxation: points move only along the surface normal, so their
    /// attributes keep describing their place exactly.
    #[arg(long)]
    pub no_relax: bool,
    /// Patches keep every point of their ball, instead of only the points of their
    /// centre's sheet (which keeps thin parts and creases from being averaged across).
    #[arg(long)]
    pub whole_balls: bool,
    /// Patches wanted per point in the first pass: where a patch's ball holds more points
    /// than this, only a share of them (chosen by position, seeded) centre a patch, so the
    /// cost per point stops growing with the density; 0 puts a patch around every point.
    #[arg(long, value_name = "N", default_value_t = PATCHES_PER_POINT as u64,
          value_parser = clap::value_parser!(u64).range(0..=CentreStrategy::MAX_PATCHES_PER_POINT as u64))]
    pub patches_per_point: u64,
    /// Patches wanted per point in the passes after the first, which make the output (as
    /// --patches-per-point).
    #[arg(long, value_name = "N", default_value_t = REFINE_PATCHES_PER_POINT as u64,
          value_parser = clap::value_parser!(u64).range(0..=CentreStrategy::MAX_PATCHES_PER_POINT as u64))]
    pub refine_patches_per_point: u64,
    /// Also write each point's estimated normal (`nx ny nz`, consistently oriented).
    #[arg(long)]
    pub normals: bool,
    /// Drop the outliers flagged (input points more than six noise levels off the surface
    /// the denoised points around them describe) from the output, with their attributes;
    /// faces using them go too. Not with --out-of-core.
    #[arg(long)]
    pub drop_outliers: bool,
    /// Write the points alone, without the input's attributes, faces and comments (for
    /// an output format that cannot hold them).
    #[arg(long)]
    pub points_only: bool,
    /// Write a JSON report: the estimates, timings, the points no patch covered and the
    /// outliers flagged (input points more than six noise levels off the surface).
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Denoise through tile files on disk, for clouds larger than memory: memory grows
    /// with --tile-points, not with the cloud; the output is the same, bit for bit.
    /// Reads .xyz/.txt, binary .ply, .las and .laz; not with --normals or --points-only.
    #[arg(long)]
    pub out_of_core: bool,
    /// With --out-of-core: about this many points per tile (more: faster, more memory,
    /// about 1.5 KB per point of the largest tile with its halo); default chosen from the
    /// noise and the patch radius: 500000, or up to 2000000 where the halos are wide.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=u32::MAX as u64))]
    pub tile_points: Option<u64>,
    /// With --out-of-core: the folder for the tile files (about 100 bytes per point),
    /// default the output's.
    #[arg(long, value_name = "DIR")]
    pub work_dir: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct LearnArgs {
    /// The cloud to learn on (.ply, .xyz, .txt, .las or .laz).
    pub input: PathBuf,
    /// Where to save the dictionary (.json).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    #[command(flatten)]
    pub method: Method,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The file to describe (.ply, .xyz, .txt, .las or .laz).
    pub input: PathBuf,
}

/// A number, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Auto {
    Auto,
    Value(f64),
}

fn number_or_auto(text: &str, ok: impl Fn(f64) -> bool, what: &str) -> Result<Auto, String> {
    if text.eq_ignore_ascii_case("auto") {
        return Ok(Auto::Auto);
    }
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && ok(v) => Ok(Auto::Value(v)),
        _ => Err(format!("expected `auto` or a finite number {what}")),
    }
}

fn positive_or_auto(text: &str) -> Result<Auto, String> {
    number_or_auto(text, |v| v > 0.0, "> 0")
}

fn non_negative_or_auto(text: &str) -> Result<Auto, String> {
    number_or_auto(text, |v| v >= 0.0, ">= 0")
}

fn basis(text: &str) -> Result<BasisDescriptor, String> {
    let bad = || format!("expected cosine:K, legendre:K or zernike:N with a whole size >= 1, got `{text}`");
    let (family, size) = text.split_once(':').ok_or_else(bad)?;
    let size: usize = size.parse().ok().filter(|&s| (1..=64).contains(&s)).ok_or_else(bad)?;
    match family.to_ascii_lowercase().as_str() {
        "cosine" => Ok(BasisDescriptor::Cosine { order: size }),
        "legendre" => Ok(BasisDescriptor::Legendre { order: size }),
        "zernike" => Ok(BasisDescriptor::Zernike { n_functions: size }),
        _ => Err(bad()),
    }
}

impl Method {
    /// The library's parameters for these choices (validated by `Denoiser::new`).
    pub fn params(&self) -> DenoiseParams {
        DenoiseParams {
            radius: match self.radius {
                Auto::Auto => RadiusChoice::PointsPerPatch(self.points_per_patch as usize),
                Auto::Value(r) => RadiusChoice::Fixed(r),
            },
            noise: match self.noise {
                Auto::Auto => NoiseChoice::Automatic,
                Auto::Value(s) => NoiseChoice::Fixed(s),
            },
            basis: self.basis,
            n_atoms: self.atoms as usize,
            training_patches: self.training_patches as usize,
            learning_iterations: self.learning_iterations as usize,
            seed: self.seed,
            ..Default::default()
        }
    }
}

impl DenoiseArgs {
    /// The library's parameters, with `dictionary` as chosen.
    pub fn params(&self, dictionary: DictionaryChoice) -> DenoiseParams {
        let defaults = self.method.params();
        DenoiseParams {
            dictionary,
            passes: self.passes as usize,
            refine_radius: match self.refine_radius {
                Auto::Auto => defaults.refine_radius,
                Auto::Value(r) => RadiusChoice::Fixed(r),
            },
            tangential: (!self.no_relax).then(RelaxParams::default),
            one_sheet: !self.whole_balls,
            centres: CentreStrategy::per_point(self.patches_per_point as usize, defaults.seed),
            refine_centres: CentreStrategy::per_point(self.refine_patches_per_point as usize, defaults.seed),
            normals: self.normals,
            ..defaults
        }
    }
}
