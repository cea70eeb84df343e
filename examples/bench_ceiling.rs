//! How much could *any* dictionary gain on the bunny benchmark? An oracle experiment at the
//! refinement scale of the automatic defaults.
//!
//! For each noisy bunny of `../shared/bench/inputs` the program runs the defaults' first
//! pass (`passes = 1`, no tangential step), chooses the refinement radius as the defaults
//! do ([`Denoiser::select_radius`]), and rebuilds the refinement pass in its plainest form: geodesic
//! patches around every point, neighbourhoods and frames from a *frame source*, signal from
//! the noisy input ([`Patch::relocated`]), one estimate per patch averaged with
//! `DistanceToCentre` weights (no fit weights, robust rounds or tangential step). Two frame
//! sources:
//! - the first pass's output (what the denoiser uses),
//! - the clean cloud (an oracle: neighbourhoods and normals of the true surface),
//!
//! and five shape models inside each patch:
//! - the plane (empty codes),
//! - OMP codes over the axiomatic cosines, over the dictionary the first pass learned (on
//!   its own patches, in frames of the noisy input, as the denoiser does), and over a
//!   dictionary learned with the same settings ([`Denoiser::learn_dictionary`]) on these
//!   very patches (in the frames it is used in),
//! - the oracle shape: the true surface over the patch plane (the smoothest
//!   [`ORACLE_FUNCTIONS`] basis functions fitted to the *clean* points by least squares),
//!   read at the input points' `(u, v)` and shifted to the input's mean height — what a
//!   dictionary that knew each patch's shape and never fitted noise would return (patches
//!   where the clean points fold over the plane keep the plane);
//! - the oracle plane: the least-squares plane of the clean points, the same way — only
//!   the true tilt of the patch, none of its bending;
//! - the oracle bending: the `u², uv, v²` terms of a least-squares quadratic fitted to the
//!   clean points, the same way — only the true bending, in the frame's own tilt;
//! - a group shape (issue 15's collaborative idea in its plainest form): each patch's
//!   bending (the `u², uv, v²` terms of a least-squares quadratic) is the mean of the
//!   noisy fits of its [`GROUP_SIZE`] most similar patches, similarity measured between
//!   quadratic fits to the frame source's points in canonical frames; its own height and
//!   tilt are then fitted under that bending.
//!
//! The gap between the plane and the oracle shape is what a shape model could add at this
//! scale; the gap between the two frame sources is what better frames would add; the gap
//! between the codes and the oracle is what is lost estimating the shape from noisy points.
//! Scores are the mean squared distance to the ground-truth mesh (P2F, x1e4).
//!
//! ```sh
//! cargo run --release --example bench_ceiling -- [--data ../shared/bench] [--points N]
//! ```
//!
//! `--points N` replaces the cross-validated refinement radius by
//! [`PointCloud::radius_for_points`]`(N)` on the noisy input.
//!
//! The mesh's triangles come from `MESHES/stanford-bunny/bun_zipper.ply` (`--meshes`)
//! (default `../shared/data`), its vertices from the benchmark's `clean.xyz` (the same
//! vertices, normalised).

use cloud_dictionary::denoise::{DenoiseParams, DynDictionary, PursuitRule};
use cloud_dictionary::metrics::TriangleMesh;
use cloud_dictionary::{
    io, Accumulator, AnyBasis, BasisDictionary, CentreStrategy, ContinuousDictionary, Denoiser, Error,
    GridSampler, Patch, PatchExtractor, PatchParams, PointCloud, Pursuit, SparseCode, Weighting, Workspace,
};
use nalgebra::{DMatrix, DVector, Point2, Point3};
use rayon::prelude::*;
use std::path::PathBuf;

/// The oracle's model of the true surface in a patch: the smoothest basis functions
/// (graded order; `k + j ≤ 3` for the cosines), fitted to the clean points.
const ORACLE_FUNCTIONS: usize = 10;

/// Patches per group (the patch itself included) for the group shape.
const GROUP_SIZE: usize = 16;

/// A quadratic height `h(u, v) = q · (1, u, v, u², uv, v²)` over a patch plane.
type Quadratic = [f64; 6];

/// What a patch returns for its points.
#[derive(Clone, Copy)]
enum Shape<'a> {
    Plane,
    Codes(&'a DynDictionary, &'a dyn Pursuit<f64>),
    /// The smooth functions that model the true surface, and the clean points.
    Oracle(&'a DynDictionary, &'a [Point3<f64>]),
    /// The least-squares plane of the clean points.
    OraclePlane(&'a [Point3<f64>]),
    /// The bending of a least-squares quadratic fitted to the clean points.
    OracleBending(&'a [Point3<f64>]),
    /// Each patch's quadratic, by patch (`None`: the plane).
    Group(&'a [Option<Quadratic>]),
}

/// The oracle experiment at the refinement scale on the shared bunny benchmark.
#[derive(clap::Parser)]
struct Args {
    /// The benchmark folder (with `inputs/clean.xyz` and `inputs/noisy_s0.0N.xyz`).
    #[arg(long, default_value = "../shared/bench")]
    data: PathBuf,
    /// The data folder (with `stanford-bunny/bun_zipper.ply`, for the mesh's triangles).
    #[arg(long, default_value = "../shared/data")]
    meshes: PathBuf,
    /// Points per refinement patch instead of the cross-validated radius.
    #[arg(long)]
    points: Option<usize>,
}

fn main() -> cloud_dictionary::Result<()> {
    let Args { data, meshes, points: points_per_patch } = clap::Parser::parse();
    let clean = io::read(data.join("inputs/clean.xyz"))?.points;
    let zipper = io::read(meshes.join("stanford-bunny/bun_zipper.ply"))?;
    if zipper.points.len() != clean.len() {
        return Err(Error::DimensionMismatch {
            what: "clean.xyz vs bun_zipper.ply vertices",
            expected: zipper.points.len(),
            found: clean.len(),
        });
    }
    let mesh = TriangleMesh::new(&clean, &zipper.triangles())?;
    let defaults = DenoiseParams::default();
    let first_pass = DenoiseParams { passes: 1, tangential: None, ..defaults.clone() };
    let learner = Denoiser::new(defaults.clone())?;
    let extractor = |radius| {
        PatchExtractor::new(PatchParams {
            neighbourhood: defaults.neighbourhood,
            ..PatchParams::with_radius(radius)
        })
    };
    println!("| noise | refinement points | frames from | plane | axiomatic | learned (first pass) | learned (these frames) | group shape | oracle shape | oracle plane | oracle bending | atoms per patch (codes) |");
    println!("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    for sigma in ["0.01", "0.02", "0.03"] {
        let noisy = io::read(data.join(format!("inputs/noisy_s{sigma}.xyz")))?.points;
        let cloud = PointCloud::new(noisy)?;
        let report = Denoiser::new(first_pass.clone())?.denoise(&cloud)?;
        let learned = report.dictionary.clone().ok_or(Error::Empty { what: "learned dictionary" })?;
        let mut axiomatic = BasisDictionary::identity(AnyBasis::new(defaults.basis)?, defaults.n_atoms)?;
        axiomatic.normalize()?;
        let radius = match points_per_patch {
            Some(n) => cloud.radius_for_points(n)?,
            None => learner.select_radius(&cloud, report.noise)?,
        };
        let surface = BasisDictionary::identity(AnyBasis::new(defaults.basis)?, ORACLE_FUNCTIONS)?;
        let omp = defaults.pursuit.at_noise(report.noise / radius)?;
        let omp = omp.as_ref();
        for (source, frames) in [("first pass", report.points.clone()), ("clean (oracle)", clean.clone())] {
            let patches: Vec<Patch<f64>> = extractor(radius)?
                .extract(&PointCloud::new(frames.clone())?, &CentreStrategy::Every)?
                .patches
                .iter()
                .map(|p| p.relocated(cloud.points()))
                .collect::<cloud_dictionary::Result<_>>()?;
            let here = learner.learn_dictionary(&patches, report.noise / radius)?;
            let groups = group_shapes(&patches, &frames);
            let mut scores = Vec::new();
            let mut atoms = Vec::new();
            for shape in [
                Shape::Plane,
                Shape::Codes(&axiomatic, omp),
                Shape::Codes(&learned, omp),
                Shape::Codes(&here, omp),
                Shape::Group(&groups),
                Shape::Oracle(&surface, &clean),
                Shape::OraclePlane(&clean),
                Shape::OracleBending(&clean),
            ] {
                let (points, mean_atoms) = reconstruct(&patches, cloud.points(), shape)?;
                scores.push(mesh.mean_squared_distance(&points)? * 1e4);
                if let Shape::Codes(..) = shape {
                    atoms.push(format!("{mean_atoms:.2}"));
                }
            }
            let points_per_patch =
                patches.iter().map(|p| p.n_points()).sum::<usize>() as f64 / patches.len() as f64;
            println!(
                "| {sigma} | {points_per_patch:.0} | {source} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
                scores[0],
                scores[1],
                scores[2],
                scores[3],
                scores[4],
                scores[5],
                scores[6],
                scores[7],
                atoms.join(" / ")
            );
        }
    }
    Ok(())
}

/// Every patch's estimate under `shape`, averaged with `DistanceToCentre` weights (points in
/// no patch keep their input position), and the mean number of atoms per code.
fn reconstruct(
    patches: &[Patch<f64>],
    input: &[Point3<f64>],
    shape: Shape<'_>,
) -> cloud_dictionary::Result<(Vec<Point3<f64>>, f64)> {
    let estimate = |(sampler, work): &mut (GridSampler<f64>, Workspace<f64>),
                    (k, patch): (usize, &Patch<f64>)|
     -> cloud_dictionary::Result<(Vec<f64>, usize)> {
        match shape {
            Shape::Group(quadratics) => Ok((centred(patch, quadratics[k].as_ref()), 0)),
            Shape::OraclePlane(clean) => {
                let (grid, heights) = local_heights(patch, clean);
                let plane = least_squares(&grid, &heights, 3).map(|c| [c[0], c[1], c[2], 0.0, 0.0, 0.0]);
                Ok((centred(patch, plane.as_ref()), 0))
            }
            Shape::OracleBending(clean) => {
                let (grid, heights) = local_heights(patch, clean);
                let bending = least_squares(&grid, &heights, 6).map(|q| [0.0, 0.0, 0.0, q[3], q[4], q[5]]);
                Ok((centred(patch, bending.as_ref()), 0))
            }
            Shape::Plane => Ok((vec![0.0; patch.n_points()], 0)),
            Shape::Codes(dictionary, omp) => {
                let mut code = SparseCode::new();
                omp.encode_into(
                    sampler.sample(dictionary, &patch.grid)?,
                    patch.signal.as_slice(),
                    work,
                    &mut code,
                )?;
                Ok((dictionary.synthesize(&patch.grid, &code)?.as_slice().to_vec(), code.n_nonzero()))
            }
            Shape::Oracle(surface, clean) => {
                // The true surface as a function over the patch plane: a least-squares fit
                // of the smooth functions to the clean points, read at the input's (u, v).
                let (grid, heights) = local_heights(patch, clean);
                let fit = surface
                    .sample(&grid)?
                    .svd(true, true)
                    .solve(&DVector::from_vec(heights), 1e-12)
                    .map_err(|_| Error::Empty { what: "oracle fit" })?;
                let at_input = surface.sample(&patch.grid)? * fit;
                // Where the clean points do not form a height field over this plane (a
                // fold, a thin part), the fit extrapolates wildly: keep the plane there.
                if at_input.amax() > 1.0 {
                    return Ok((vec![0.0; patch.n_points()], 0));
                }
                let mean = at_input.mean();
                Ok((at_input.iter().map(|h| h - mean).collect(), 0))
            }
        }
    };
    let estimates: Vec<(Vec<f64>, usize)> = patches
        .par_iter()
        .enumerate()
        .map_init(|| (GridSampler::new(), Workspace::new()), estimate)
        .collect::<cloud_dictionary::Result<_>>()?;
    let mut acc = Accumulator::new(input.len(), Weighting::DistanceToCentre).unwrap();
    for (patch, (heights, _)) in patches.iter().zip(&estimates) {
        acc.add_heights(patch, heights)?;
    }
    let atoms = estimates.iter().map(|(_, n)| n).sum::<usize>() as f64 / estimates.len().max(1) as f64;
    Ok((acc.finish_with(input)?.points, atoms))
}

/// The patch's points taken from `points`, in its frame: `(u, v)` and height.
fn local_heights(patch: &Patch<f64>, points: &[Point3<f64>]) -> (Vec<Point2<f64>>, Vec<f64>) {
    patch
        .indices
        .iter()
        .map(|&i| {
            let l = patch.frame.to_local(&points[i]);
            (Point2::new(l.x, l.y), l.z)
        })
        .unzip()
}

/// The first `terms` of `(1, u, v, u², uv, v²)` fitted to `heights` by least squares
/// (`None` when they are not determined), zero beyond.
fn least_squares(grid: &[Point2<f64>], heights: &[f64], terms: usize) -> Option<Quadratic> {
    let (mut gram, mut rhs) = (DMatrix::<f64>::zeros(terms, terms), DVector::<f64>::zeros(terms));
    for (g, &h) in grid.iter().zip(heights) {
        let t = monomials(g);
        for i in 0..terms {
            rhs[i] += t[i] * h;
            for j in 0..terms {
                gram[(i, j)] += t[i] * t[j];
            }
        }
    }
    let solution = gram.cholesky()?.solve(&rhs);
    let mut q = [0.0; 6];
    q[..terms].copy_from_slice(solution.as_slice());
    Some(q)
}

fn monomials(g: &Point2<f64>) -> Quadratic {
    [1.0, g.x, g.y, g.x * g.x, g.x * g.y, g.y * g.y]
}

/// `q` read at the patch's input points and shifted to their mean height (the signal's,
/// 0); the plane where `q` is `None` or leaves the patch's unit box (a fold).
fn centred(patch: &Patch<f64>, q: Option<&Quadratic>) -> Vec<f64> {
    let plane = vec![0.0; patch.n_points()];
    let Some(q) = q else { return plane };
    let mut heights: Vec<f64> =
        patch.grid.iter().map(|g| monomials(g).iter().zip(q).map(|(t, c)| t * c).sum()).collect();
    if heights.iter().any(|h| h.abs() > 1.0) {
        return plane;
    }
    let mean = heights.iter().sum::<f64>() / heights.len().max(1) as f64;
    heights.iter_mut().for_each(|h| *h -= mean);
    heights
}

/// Every patch's group shape: the mean bending of the noisy quadratic fits of the
/// [`GROUP_SIZE`] patches whose quadratic fits to `frames` (the frame source) bend most
/// alike, with the patch's own height and tilt fitted under it.
fn group_shapes(patches: &[Patch<f64>], frames: &[Point3<f64>]) -> Vec<Option<Quadratic>> {
    use rstar::primitives::GeomWithData;
    let noisy: Vec<Option<Quadratic>> =
        patches.par_iter().map(|p| least_squares(&p.grid, p.signal.as_slice(), 6)).collect();
    let bending: Vec<Option<[f64; 3]>> = patches
        .par_iter()
        .map(|p| {
            let (grid, heights) = local_heights(p, frames);
            least_squares(&grid, &heights, 6).map(|q| [q[3], q[4], q[5]])
        })
        .collect();
    let tree = rstar::RTree::bulk_load(
        bending.iter().enumerate().filter_map(|(k, b)| b.map(|b| GeomWithData::new(b, k))).collect(),
    );
    patches
        .par_iter()
        .zip(&bending)
        .map(|(patch, own)| {
            let (mut sum, mut members) = ([0.0; 3], 0.0);
            for member in tree.nearest_neighbor_iter(&(*own)?).take(GROUP_SIZE) {
                if let Some(q) = noisy[member.data] {
                    (0..3).for_each(|i| sum[i] += q[i + 3]);
                    members += 1.0;
                }
            }
            if members == 0.0 {
                return None;
            }
            let bend = sum.map(|s| s / members);
            let rest: Vec<f64> = patch
                .grid
                .iter()
                .zip(patch.signal.iter())
                .map(|(g, y)| y - (bend[0] * g.x * g.x + bend[1] * g.x * g.y + bend[2] * g.y * g.y))
                .collect();
            let tilt = least_squares(&patch.grid, &rest, 3)?;
            Some([tilt[0], tilt[1], tilt[2], bend[0], bend[1], bend[2]])
        })
        .collect()
}
