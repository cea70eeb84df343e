//! Patch extraction: centres, neighbourhoods, canonical frames and patch signals.
//!
//! Second stage of the data flow: a [`PointCloud`] is covered by patches; each
//! [`Patch`] carries the indices of its points, its [`LocalFrame`], the grid `G` (local
//! `(u, v)` divided by the radius, inside the unit disk) and the signal `y` (the normal
//! displacements `w`, divided by the radius too, so patches of clouds in any unit look
//! alike to a dictionary).

use crate::error::{check_count, Error, Result};
use crate::geometry::grid::CellGrid;
use crate::geometry::sheet::centre_sheet_gated;
use crate::geometry::PointCloud;
use crate::geometry::{fit_frame, split_local, Degeneracy, LocalFrame, NormalOrientation};
use crate::scalar::{cst, to_f64, Real};
use crate::support::parallel::{blocks, fold_blocks, map_mut, map_with};
use crate::support::rng::Rng;
use nalgebra::{DVector, Point2, Point3};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::ops::Range;
use std::sync::Arc;

/// Which points around a centre form its patch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Neighbourhood {
    /// Every point within Euclidean distance `r` (the default).
    #[default]
    Euclidean,
    /// Points within distance `r` along shortest paths of the symmetrised
    /// `neighbours`-nearest-neighbour graph, restricted to the Euclidean ball: a patch no
    /// longer jumps across thin parts (the two sides of an ear).
    Geodesic {
        /// `k` of the k-NN graph (8 is a good start).
        neighbours: usize,
    },
}

impl Neighbourhood {
    /// The most graph neighbours accepted: the graph holds `16 · k` bytes per point.
    pub const MAX_NEIGHBOURS: usize = 256;

    /// Checks the neighbourhood: a geodesic one needs `1..=`[`Self::MAX_NEIGHBOURS`]
    /// neighbours (more than the cloud has are capped at `n − 1` when extracting).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for 0 neighbours, [`Error::TooLarge`] above the limit.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Neighbourhood::Geodesic { neighbours } => {
                check_count("neighbours", neighbours, Self::MAX_NEIGHBOURS)
            }
            Neighbourhood::Euclidean => Ok(()),
        }
    }
}

/// Where patches are centred.
#[derive(Debug, Clone, PartialEq)]
pub enum CentreStrategy {
    /// A patch around every point.
    Every,
    /// `count` distinct points drawn with `seed`, in ascending index order.
    Random {
        /// Number of centres (at most the number of points).
        count: usize,
        /// Seed of the draw.
        seed: u64,
    },
    /// Farthest-point sampling until every point is within `r` of a centre, started from a
    /// point drawn with `seed`; `rounds > 1` repeats it with seeds `seed, seed + 1, …` and
    /// joins the centres (the reference code used 2 rounds). Points that still end up in no
    /// patch (geodesic neighbourhoods, skipped patches) get a patch of their own.
    FarthestPointCover {
        /// Independent rounds, `1..`.
        rounds: usize,
        /// Seed of the first round.
        seed: u64,
    },
    /// The given point indices.
    Given(Vec<usize>),
    /// About `patches_per_point` patches around each point, spread evenly: space is cut
    /// into cubes of side `r·√(π / patches_per_point)` (from the origin), and in each the
    /// points with the smallest [position key](PointCloud::position_keys) under `seed`
    /// centre a patch. Where the points are sparser than the cubes every point centres
    /// one; where they are denser, the cost per point stops growing with the density. The
    /// choice depends on the positions alone, so a tiled run makes the same one.
    Covering {
        /// Patches wanted per point, `1..=`[`CentreStrategy::MAX_PATCHES_PER_POINT`].
        patches_per_point: usize,
        /// Seed of the position keys.
        seed: u64,
    },
}

impl CentreStrategy {
    /// The most farthest-point-cover rounds accepted.
    pub const MAX_ROUNDS: usize = 64;

    /// The largest [`Covering`](Self::Covering) target accepted.
    pub const MAX_PATCHES_PER_POINT: usize = 1 << 20;

    /// [`Covering`](Self::Covering) with `patches_per_point` and `seed`, or
    /// [`Every`](Self::Every) for 0 (the command line's and Python's convention).
    pub fn per_point(patches_per_point: usize, seed: u64) -> Self {
        match patches_per_point {
            0 => CentreStrategy::Every,
            n => CentreStrategy::Covering { patches_per_point: n, seed },
        }
    }

    /// Checks what can be checked without the cloud: `rounds` in `1..=`[`Self::MAX_ROUNDS`],
    /// `patches_per_point` in `1..=`[`Self::MAX_PATCHES_PER_POINT`].
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for 0 rounds or patches, [`Error::TooLarge`] above the
    /// limits.
    pub fn validate(&self) -> Result<()> {
        match self {
            CentreStrategy::FarthestPointCover { rounds, .. } => {
                check_count("rounds", *rounds, Self::MAX_ROUNDS)
            }
            CentreStrategy::Covering { patches_per_point, .. } => {
                check_count("patches_per_point", *patches_per_point, Self::MAX_PATCHES_PER_POINT)
            }
            _ => Ok(()),
        }
    }
}

/// The points among `candidates` that a [`CentreStrategy::Covering`] with
/// `patches_per_point` and `seed` makes centres of patches of `radius` on `cloud`, in the
/// candidates' order: space is cut into cubic cells of [`covering_cell`] (from the
/// origin, so the cells do not depend on which points are held), and in each cell the
/// points with the smallest position key are centres. A ball of `radius` on a surface
/// then holds about `patches_per_point` centres, spread evenly; where the points are
/// sparser than the cells, every point is a centre.
pub(crate) fn covering_centres<T: Real>(
    cloud: &PointCloud<T>,
    radius: T,
    candidates: &[usize],
    patches_per_point: usize,
    seed: u64,
) -> Vec<usize> {
    let side = covering_cell(to_f64(radius), patches_per_point);
    let coords = |p: &Point3<T>| [to_f64(p.x), to_f64(p.y), to_f64(p.z)];
    let cell = |p: &[f64; 3]| p.map(|c| (c / side).floor() as i64);
    let keys = cloud.position_keys(seed);
    let mut smallest: std::collections::HashMap<[i64; 3], u64> = std::collections::HashMap::new();
    for (p, &key) in cloud.points().iter().zip(&keys) {
        let slot = smallest.entry(cell(&coords(p))).or_insert(key);
        *slot = (*slot).min(key);
    }
    let is_centre = |i: usize| smallest.get(&cell(&coords(&cloud.points()[i]))) == Some(&keys[i]);
    candidates.iter().copied().filter(|&i| is_centre(i)).collect()
}

/// The side of the cells a [`CentreStrategy::Covering`] takes one centre from, for patches
/// of `radius`: `radius · √(π / patches_per_point)`, so a disc of `radius` covers
/// `patches_per_point` cells' faces.
fn covering_cell(radius: f64, patches_per_point: usize) -> f64 {
    radius * (std::f64::consts::PI / patches_per_point as f64).sqrt()
}

/// How far from a point [`covering_centres`] reads to decide whether it centres a patch:
/// the diagonal of its cell.
pub(crate) fn covering_reach(radius: f64, patches_per_point: usize) -> f64 {
    3f64.sqrt() * covering_cell(radius, patches_per_point)
}

/// Parameters of [`PatchExtractor`].
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `radius` | patch radius `r`, in cloud units | (required) | finite, `> 0` |
/// | `neighbourhood` | Euclidean or geodesic ball | Euclidean | geodesic `neighbours ≥ 1` |
/// | `min_points` | fewer points: the patch is skipped | 6 | `3..` |
/// | `orientation` | rule for the normal's sign | convex side | normals: one per point, finite |
/// | `canonical` | canonical frames (`false`: raw PCA axes) | `true` | - |
/// | `sheet_noise` | σ: keep only the points of the centre's sheet | `None` (the whole ball) | finite, `> 0` |
#[derive(Debug, Clone, PartialEq)]
pub struct PatchParams<T: Real> {
    /// Patch radius `r`.
    pub radius: T,
    /// Euclidean or geodesic neighbourhoods.
    pub neighbourhood: Neighbourhood,
    /// Minimum number of points in a patch.
    pub min_points: usize,
    /// How the normal's sign is fixed.
    pub orientation: NormalOrientation<T>,
    /// Canonical frames (the default); `false` keeps the PCA axes as the eigen-solver
    /// returns them, with no sign or rotation rule and `orientation` ignored (not
    /// invariant; for comparisons).
    pub canonical: bool,
    /// The noise level σ of the cloud, in its units: a patch keeps only the points within
    /// [`SHEET_BAND`](crate::geometry::SHEET_BAND) σ of a robust quadratic fit of its
    /// centre's sheet, so a ball across a thin part or a crease describes one side (the
    /// frame is fitted again to the points kept). `None`: every point of the ball.
    pub sheet_noise: Option<T>,
}

impl<T: Real> PatchParams<T> {
    /// Defaults for everything but the radius.
    pub fn with_radius(radius: T) -> Self {
        Self {
            radius,
            neighbourhood: Neighbourhood::Euclidean,
            min_points: 6,
            orientation: NormalOrientation::Convex,
            canonical: true,
            sheet_noise: None,
        }
    }
}

/// One patch: its points, frame, grid and signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Patch<T: Real> {
    /// Index of the centre point.
    pub centre: usize,
    /// Indices of the patch's points in the cloud, ascending.
    pub indices: Vec<usize>,
    /// The canonical local frame.
    pub frame: LocalFrame<T>,
    /// `G`: local `(u, v) / r` of each point, in the order of `indices`; `|(u, v)| ≤ 1`.
    pub grid: Vec<Point2<T>>,
    /// `y`: the normal displacement `w / r` of each point from the fitted plane.
    pub signal: DVector<T>,
}

impl<T: Real> Patch<T> {
    /// Number of points, `l`.
    pub fn n_points(&self) -> usize {
        self.indices.len()
    }

    /// The same points and frame orientation with the grid and signal taken from other
    /// positions of the same points, `points[indices[k]]`: for example patches whose
    /// neighbourhoods and normals come from a first estimate and whose signal is the
    /// original noisy data (the denoiser's refinement passes). The origin moves along the
    /// normal so that the plane passes through the new points' centroid again (signal of
    /// mean 0, as after extraction); the grid may reach slightly beyond the unit disk.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `points` has no point for one of the indices.
    pub fn relocated(&self, points: &[Point3<T>]) -> Result<Self> {
        if let Some(&bad) = self.indices.iter().find(|&&i| i >= points.len()) {
            return Err(Error::DimensionMismatch {
                what: "patch point vs points",
                expected: points.len(),
                found: bad,
            });
        }
        let (grid, mut heights): (Vec<_>, Vec<_>) =
            self.indices.iter().map(|&i| split_local(&self.frame, &points[i])).unzip();
        let mean = heights.iter().fold(T::zero(), |a, &h| a + h) / cst::<T>(heights.len().max(1) as f64);
        heights.iter_mut().for_each(|h| *h -= mean);
        let mut frame = self.frame;
        frame.origin += self.frame.normal() * (mean * frame.radius);
        Ok(Self {
            centre: self.centre,
            indices: self.indices.clone(),
            frame,
            grid,
            signal: DVector::from_vec(heights),
        })
    }
}

/// A patch that could not be formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkippedPatch {
    /// The centre point.
    pub centre: usize,
    /// Why.
    pub reason: Degeneracy,
}

/// The result of an extraction: the patches, in the order of their centres, and the
/// centres that were skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct PatchSet<T: Real> {
    /// The patches.
    pub patches: Vec<Patch<T>>,
    /// The degenerate neighbourhoods.
    pub skipped: Vec<SkippedPatch>,
}

impl<T: Real> PatchSet<T> {
    /// How many patches contain each of `n_points` points.
    pub fn coverage(&self, n_points: usize) -> Vec<u32> {
        let mut counts = vec![0u32; n_points];
        for patch in &self.patches {
            for &i in &patch.indices {
                if let Some(c) = counts.get_mut(i) {
                    *c += 1;
                }
            }
        }
        counts
    }
}

/// Extracts patches from a cloud with validated [`PatchParams`].
///
/// # Example
/// ```
/// use cloud_dictionary::{CentreStrategy, PatchExtractor, PatchParams, PointCloud};
/// use nalgebra::Point3;
/// let points: Vec<_> = (0..400).map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0)).collect();
/// let cloud = PointCloud::new(points)?;
/// let extractor = PatchExtractor::new(PatchParams::with_radius(2.5))?;
/// let set = extractor.extract(&cloud, &CentreStrategy::FarthestPointCover { rounds: 1, seed: 7 })?;
/// assert!(set.coverage(cloud.n_points()).iter().all(|&c| c > 0));
/// assert!(set.patches.iter().all(|p| p.signal.iter().all(|w| w.abs() < 1e-12))); // a plane
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PatchExtractor<T: Real> {
    params: PatchParams<T>,
}

impl<T: Real> PatchExtractor<T> {
    /// An extractor with validated parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a radius that is not finite and positive,
    /// `min_points < 3`, a geodesic neighbourhood with `neighbours == 0`, a sheet noise
    /// level that is not finite and positive; [`Error::NonFinite`] for non-finite
    /// orientation data.
    pub fn new(params: PatchParams<T>) -> Result<Self> {
        if !params.radius.is_finite() || params.radius <= T::zero() {
            return Err(Error::invalid("radius", params.radius, "must be finite and > 0"));
        }
        if params.min_points < 3 {
            return Err(Error::invalid("min_points", params.min_points, "must be at least 3"));
        }
        params.neighbourhood.validate()?;
        if let Some(sigma) = params.sheet_noise {
            if !sigma.is_finite() || sigma <= T::zero() {
                return Err(Error::invalid("sheet_noise", sigma, "must be finite and > 0"));
            }
        }
        match &params.orientation {
            NormalOrientation::Convex => {}
            NormalOrientation::Toward(p) => crate::error::check_finite("viewpoint", p.coords.iter())?,
            NormalOrientation::Normals(n) => {
                crate::error::check_finite("normals", n.iter().flat_map(|v| v.iter()))?
            }
        }
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &PatchParams<T> {
        &self.params
    }

    /// The centres a strategy picks on `cloud` (see [`CentreStrategy`]).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `Random` with `count` 0 or above the number of points,
    /// or `FarthestPointCover` with `rounds == 0`; [`Error::DimensionMismatch`] for a given
    /// index outside the cloud.
    pub fn centres(&self, cloud: &PointCloud<T>, strategy: &CentreStrategy) -> Result<Vec<usize>> {
        let n = cloud.n_points();
        match strategy {
            CentreStrategy::Every => Ok((0..n).collect()),
            CentreStrategy::Random { count, seed } => {
                if *count == 0 || *count > n {
                    return Err(Error::invalid("count", count, "must be in 1..=number of points"));
                }
                let mut all: Vec<usize> = (0..n).collect();
                Rng::new(*seed).shuffle(&mut all);
                all.truncate(*count);
                all.sort_unstable();
                Ok(all)
            }
            CentreStrategy::FarthestPointCover { rounds, seed } => {
                strategy.validate()?;
                let mut centres = Vec::new();
                for round in 0..*rounds {
                    centres.extend(farthest_point_cover(
                        cloud,
                        self.params.radius,
                        seed.wrapping_add(round as u64),
                    ));
                }
                Ok(centres)
            }
            CentreStrategy::Covering { patches_per_point, seed } => {
                strategy.validate()?;
                let all: Vec<usize> = (0..n).collect();
                Ok(covering_centres(cloud, self.params.radius, &all, *patches_per_point, *seed))
            }
            CentreStrategy::Given(list) => {
                if let Some(&bad) = list.iter().find(|&&i| i >= n) {
                    return Err(Error::DimensionMismatch {
                        what: "centre index vs points",
                        expected: n,
                        found: bad,
                    });
                }
                Ok(list.clone())
            }
        }
    }

    /// Picks the centres with `strategy` and extracts their patches; for
    /// [`CentreStrategy::FarthestPointCover`] it then adds a patch around every point that
    /// is still in none.
    ///
    /// # Errors
    /// As [`centres`](Self::centres) and [`extract_at`](Self::extract_at).
    pub fn extract(&self, cloud: &PointCloud<T>, strategy: &CentreStrategy) -> Result<PatchSet<T>> {
        let centres = self.centres(cloud, strategy)?;
        let source = self.bind(cloud)?;
        let mut set = self.extract_with(cloud, source.graph.as_deref(), &centres);
        if let CentreStrategy::FarthestPointCover { .. } = strategy {
            let mut covered: Vec<bool> = set.coverage(cloud.n_points()).iter().map(|&c| c > 0).collect();
            let rest = source.cover_rest(&mut covered);
            set.patches.extend(rest.patches);
            set.skipped.extend(rest.skipped);
        }
        Ok(set)
    }

    /// This extractor bound to `cloud`, its neighbourhood graph built once: patches around
    /// any centres, a block at a time ([`PatchSource`]).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for per-point normals whose count differs from the
    /// cloud's.
    pub(crate) fn bind<'a>(&'a self, cloud: &'a PointCloud<T>) -> Result<PatchSource<'a, T>> {
        self.bind_with(cloud, self.graph(cloud))
    }

    /// [`bind`](Self::bind) with the cloud's neighbourhood graph already built (for this
    /// extractor's neighbourhood; only the radius may differ, as the graph does not depend
    /// on it). The graph goes with the source.
    ///
    /// # Errors
    /// As [`bind`](Self::bind).
    pub(crate) fn bind_with<'a>(
        &'a self,
        cloud: &'a PointCloud<T>,
        graph: CloudGraph<T>,
    ) -> Result<PatchSource<'a, T>> {
        self.check_orientation(cloud)?;
        debug_assert_eq!(graph.neighbourhood, self.params.neighbourhood);
        Ok(PatchSource { extractor: self, cloud, graph: graph.graph, scratches: Default::default() })
    }

    /// The patches around the given centres, in order (in parallel under the `parallel`
    /// feature; the result is identical without it). Degenerate neighbourhoods are skipped
    /// and listed in [`PatchSet::skipped`].
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a centre index outside the cloud, or per-point
    /// normals whose count differs from the cloud's.
    pub fn extract_at(&self, cloud: &PointCloud<T>, centres: &[usize]) -> Result<PatchSet<T>> {
        let n = cloud.n_points();
        if let Some(&bad) = centres.iter().find(|&&i| i >= n) {
            return Err(Error::DimensionMismatch { what: "centre index vs points", expected: n, found: bad });
        }
        self.check_orientation(cloud)?;
        let local = matches!(self.params.neighbourhood, Neighbourhood::Geodesic { .. })
            && !matches!(self.params.orientation, NormalOrientation::Normals(_))
            && centres.len().saturating_mul(LOCAL_EXTRACTION_FACTOR) < n;
        if local {
            if let Some(set) = self.extract_locally(cloud, centres)? {
                return Ok(set);
            }
        }
        Ok(self.extract_with(cloud, self.graph(cloud).knn(), centres))
    }

    /// [`extract_at`](Self::extract_at) on the cloud's neighbourhood graph already built
    /// (the same patches).
    ///
    /// # Errors
    /// As [`extract_at`](Self::extract_at).
    pub(crate) fn extract_at_with(
        &self,
        cloud: &PointCloud<T>,
        graph: &CloudGraph<T>,
        centres: &[usize],
    ) -> Result<PatchSet<T>> {
        self.bind_with(cloud, graph.clone())?.patches_at(centres)
    }

    /// [`extract_at`](Self::extract_at) for a few centres of a large cloud: the patches
    /// extracted from the sub-cloud of the points within two radii of a centre (in the
    /// cloud's order), its neighbourhood graph built on those points only. `None` when
    /// that sub-cloud holds three quarters of the cloud or more (the whole cloud's graph is
    /// then about as cheap).
    ///
    /// The patches are those of the whole cloud. A geodesic path within the radius `r`
    /// stays in the ball `B(c, r)`, and every edge of the whole graph between two of its
    /// points is in the sub-cloud's graph (a neighbour keeps its rank among fewer
    /// candidates, ties broken by the same order). An edge `u–w` that only the sub-cloud
    /// makes needs a true neighbour of `u` outside the sub-cloud, so it is at least as long
    /// as `u`'s true `k`-th neighbour distance, which exceeds `2r − |u − c|`; a path of
    /// length at most `r` that used it would make `|u − w| ≤ r − |u − c|` (reached at `u`)
    /// or `|u − w| ≤ r` with `|u − c| ≤ r` (reached at `w`): both impossible.
    fn extract_locally(&self, cloud: &PointCloud<T>, centres: &[usize]) -> Result<Option<PatchSet<T>>> {
        let points = cloud.points();
        let radius = self.params.radius;
        let (mut near, mut ball) = (Vec::new(), Vec::new());
        for &c in centres {
            cloud.within_into(&points[c], radius + radius, &mut ball);
            near.extend_from_slice(&ball);
        }
        near.sort_unstable();
        near.dedup();
        if near.len().saturating_mul(4) >= cloud.n_points().saturating_mul(3) {
            return Ok(None);
        }
        let sub = PointCloud::new(near.iter().map(|&i| points[i]).collect())?;
        let local_centres: Vec<usize> =
            centres.iter().map(|c| near.binary_search(c).unwrap_or_default()).collect();
        let set = self.extract_with(&sub, self.graph(&sub).knn(), &local_centres);
        let global = |k: usize| near[k];
        let patches = set
            .patches
            .into_iter()
            .map(|p| Patch {
                centre: global(p.centre),
                indices: p.indices.into_iter().map(global).collect(),
                ..p
            })
            .collect();
        let skipped =
            set.skipped.into_iter().map(|s| SkippedPatch { centre: global(s.centre), ..s }).collect();
        Ok(Some(PatchSet { patches, skipped }))
    }

    /// Per-point normals must match the cloud.
    fn check_orientation(&self, cloud: &PointCloud<T>) -> Result<()> {
        if let NormalOrientation::Normals(normals) = &self.params.orientation {
            if normals.len() != cloud.n_points() {
                return Err(Error::DimensionMismatch {
                    what: "normals vs points",
                    expected: cloud.n_points(),
                    found: normals.len(),
                });
            }
        }
        Ok(())
    }

    /// The neighbourhood graph this extractor needs on `cloud`.
    fn graph(&self, cloud: &PointCloud<T>) -> CloudGraph<T> {
        CloudGraph::new(cloud, self.params.neighbourhood)
    }

    /// The patches of validated centres, in parallel under `parallel`.
    fn extract_with(
        &self,
        cloud: &PointCloud<T>,
        graph: Option<&KnnGraph<T>>,
        centres: &[usize],
    ) -> PatchSet<T> {
        let n = cloud.n_points();
        let build = |scratch: &mut Scratch<T>, &centre: &usize| self.patch_at(cloud, graph, centre, scratch);
        let results = map_with(centres, || Scratch::new(n), build);
        let mut set = PatchSet { patches: Vec::with_capacity(results.len()), skipped: Vec::new() };
        for result in results {
            match result {
                Ok(patch) => set.patches.push(patch),
                Err(skip) => set.skipped.push(skip),
            }
        }
        set
    }

    fn patch_at(
        &self,
        cloud: &PointCloud<T>,
        graph: Option<&KnnGraph<T>>,
        centre: usize,
        scratch: &mut Scratch<T>,
    ) -> std::result::Result<Patch<T>, SkippedPatch> {
        let points = cloud.points();
        let r = self.params.radius;
        let c = points[centre];
        // A path no longer than r stays within the Euclidean ball: no ball query needed.
        let indices = match graph {
            Some(graph) => graph.geodesic_ball(centre, r, scratch),
            None => {
                let mut indices = Vec::new();
                cloud.within_into(&c, r, &mut indices);
                indices
            }
        };
        let skip = |reason| SkippedPatch { centre, reason };
        if indices.len() < self.params.min_points {
            return Err(skip(Degeneracy::TooFewPoints {
                found: indices.len(),
                required: self.params.min_points,
            }));
        }
        let orientation = self.params.canonical.then_some(&self.params.orientation);
        let mut indices = indices;
        let mut frame = fit_frame(points, &indices, &c, r, orientation).map_err(skip)?;
        let (mut grid, mut heights) = local_coordinates(points, &indices, &frame);
        let at_centre = indices.binary_search(&centre).ok();
        if let (Some(sigma), Some(at)) = (self.params.sheet_noise, at_centre) {
            if let Some(keep) = centre_sheet_gated(&grid, &heights, at, sigma / r) {
                let mut kept = keep.iter();
                indices.retain(|_| *kept.next().unwrap_or(&true));
                if indices.len() < self.params.min_points {
                    return Err(skip(Degeneracy::TooFewPoints {
                        found: indices.len(),
                        required: self.params.min_points,
                    }));
                }
                frame = fit_frame(points, &indices, &c, r, orientation).map_err(skip)?;
                (grid, heights) = local_coordinates(points, &indices, &frame);
            }
        }
        Ok(Patch { centre, indices, frame, grid, signal: DVector::from_vec(heights) })
    }
}

/// The patch coordinates of `points[indices]` in `frame`: the grid `(u, v)` and heights.
fn local_coordinates<T: Real>(
    points: &[Point3<T>],
    indices: &[usize],
    frame: &LocalFrame<T>,
) -> (Vec<Point2<T>>, Vec<T>) {
    indices.iter().map(|&i| split_local(frame, &points[i])).unzip()
}

/// A [`PatchExtractor`] bound to one cloud with its neighbourhood graph: the patches of
/// any centres, one block at a time on the calling thread (callers run blocks in
/// parallel), so a run need not hold every patch at once.
pub(crate) struct PatchSource<'a, T: Real> {
    extractor: &'a PatchExtractor<T>,
    cloud: &'a PointCloud<T>,
    graph: Option<Arc<KnnGraph<T>>>,
    /// Search scratches (one per point each) returned by finished blocks for the next:
    /// at most one per block running at once, instead of one allocated per block.
    scratches: std::sync::Mutex<Vec<Scratch<T>>>,
}

impl<T: Real> PatchSource<'_, T> {
    /// The patches around `centres`, in order (degenerate ones in
    /// [`PatchSet::skipped`]).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a centre outside the cloud.
    pub(crate) fn patches_at(&self, centres: &[usize]) -> Result<PatchSet<T>> {
        let n = self.cloud.n_points();
        if let Some(&bad) = centres.iter().find(|&&i| i >= n) {
            return Err(Error::DimensionMismatch { what: "centre index vs points", expected: n, found: bad });
        }
        Ok(self.with_scratch(|scratch| {
            let mut set = PatchSet { patches: Vec::with_capacity(centres.len()), skipped: Vec::new() };
            for &centre in centres {
                match self.extractor.patch_at(self.cloud, self.graph.as_deref(), centre, scratch) {
                    Ok(patch) => set.patches.push(patch),
                    Err(skip) => set.skipped.push(skip),
                }
            }
            set
        }))
    }

    /// `job` with a search scratch from the pool (a new one if none is free), returned
    /// after. A scratch is reset by every search, so which one a job gets changes nothing.
    fn with_scratch<R>(&self, job: impl FnOnce(&mut Scratch<T>) -> R) -> R {
        let pooled = self.scratches.lock().ok().and_then(|mut pool| pool.pop());
        let mut scratch = pooled.unwrap_or_else(|| Scratch::new(self.cloud.n_points()));
        let out = job(&mut scratch);
        if let Ok(mut pool) = self.scratches.lock() {
            pool.push(scratch);
        }
        out
    }

    /// For geodesic neighbourhoods, each point's distance to its `neighbours`-th nearest
    /// other point in the graph (infinite with fewer others): what a patch read around each
    /// of its points, for callers that check that a subset of a cloud held everything a
    /// patch needs.
    pub(crate) fn reach(&self) -> Option<&[T]> {
        self.graph.as_ref().map(|g| g.kth.as_slice())
    }

    /// The [`CentreStrategy::FarthestPointCover`] fix-up: a patch around every point not
    /// yet `covered`, in index order, each new patch covering its points.
    pub(crate) fn cover_rest(&self, covered: &mut [bool]) -> PatchSet<T> {
        self.with_scratch(|scratch| {
            let mut set = PatchSet { patches: Vec::new(), skipped: Vec::new() };
            for i in 0..covered.len().min(self.cloud.n_points()) {
                if covered[i] {
                    continue;
                }
                covered[i] = true;
                match self.extractor.patch_at(self.cloud, self.graph.as_deref(), i, scratch) {
                    Ok(patch) => {
                        for &j in &patch.indices {
                            covered[j] = true;
                        }
                        set.patches.push(patch);
                    }
                    Err(skip) => set.skipped.push(skip),
                }
            }
            set
        })
    }
}

/// [`PatchExtractor::extract_at`] extracts around fewer centres than the points divided by
/// this from their neighbourhoods only.
const LOCAL_EXTRACTION_FACTOR: usize = 64;

/// Points per block of the neighbourhood graph's queries (each block's queries run in
/// order, each sized by the one before).
const GRAPH_BLOCK: usize = 1024;

/// Farthest-point sampling from a seeded start until the farthest point is within `radius`
/// of a centre. Distances only shrink, so a lazy max-heap finds the farthest point; adding a
/// centre updates only the points within the current farthest distance of it.
fn farthest_point_cover<T: Real>(cloud: &PointCloud<T>, radius: T, seed: u64) -> Vec<usize> {
    let points = cloud.points();
    let n = points.len();
    let mut distance = vec![T::max_value().unwrap_or_else(|| cst(f64::MAX)); n];
    let mut heap: BinaryHeap<ByDistance<T>> = BinaryHeap::new();
    let mut centres = Vec::new();
    let mut next = Rng::new(seed).below(n);
    let mut reach = T::max_value().unwrap_or_else(|| cst(f64::MAX));
    let mut nearby = Vec::new();
    loop {
        centres.push(next);
        distance[next] = T::zero();
        let c = points[next];
        if reach >= cst(f64::MAX) {
            nearby.clear();
            nearby.extend(0..n);
        } else {
            cloud.within_into(&c, reach, &mut nearby);
        }
        for &i in &nearby {
            let d = (points[i] - c).norm();
            if d < distance[i] {
                distance[i] = d;
                heap.push(ByDistance(d, i));
            }
        }
        // The farthest point not stale in the heap.
        let mut found = None;
        while let Some(ByDistance(d, i)) = heap.pop() {
            // Entries are pushed when a distance shrinks, so an entry is current exactly
            // when it is not larger than the point's distance.
            if d <= distance[i] {
                found = Some((d, i));
                break;
            }
        }
        match found {
            Some((d, i)) if d > radius => {
                heap.push(ByDistance(d, i));
                reach = d;
                next = i;
            }
            _ => return centres,
        }
    }
}

/// Heap entry ordered by distance, then by index (for determinism).
struct ByDistance<T>(T, usize);

impl<T: Real> PartialEq for ByDistance<T> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl<T: Real> Eq for ByDistance<T> {}
impl<T: Real> PartialOrd for ByDistance<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<T: Real> Ord for ByDistance<T> {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.partial_cmp(&other.0).unwrap_or(Ordering::Equal).then_with(|| other.1.cmp(&self.1))
    }
}

/// Per-thread scratch of the geodesic search: distances indexed by point, reset after use.
struct Scratch<T> {
    /// Tentative graph distances, `∞` for points not reached yet.
    distance: Vec<T>,
    /// Whether a point waits in `queue`.
    queued: Vec<bool>,
    queue: std::collections::VecDeque<usize>,
}

impl<T: Real> Scratch<T> {
    fn new(n: usize) -> Self {
        Self {
            distance: vec![T::max_value().unwrap_or_else(|| cst(f64::MAX)); n],
            queued: vec![false; n],
            queue: std::collections::VecDeque::new(),
        }
    }
}

/// A grid for the `k`-nearest queries of every point of `cloud`: cells 1.25 times the median
/// `k`-th distance of 64 points spread over the cloud (`None` when that is 0 or the points
/// are too spread out for a grid).
pub(crate) fn knn_grid<T: Real>(cloud: &PointCloud<T>, k: usize) -> Option<CellGrid> {
    let n = cloud.n_points();
    let mut kth: Vec<f64> = (0..64.min(n))
        .map(|s| {
            let i = s * n / 64.min(n);
            cloud.nearest(&cloud.points()[i], k).last().map_or(0.0, |f| to_f64(f.1))
        })
        .collect();
    kth.sort_by(f64::total_cmp);
    CellGrid::new(cloud.points(), 1.25 * kth.get(kth.len() / 2).copied().unwrap_or(0.0))
}

/// A cloud's neighbourhood graph for one [`Neighbourhood`] (none for Euclidean balls),
/// built once and shared by the extractors of any radius over that cloud.
#[derive(Clone)]
pub(crate) struct CloudGraph<T> {
    neighbourhood: Neighbourhood,
    graph: Option<Arc<KnnGraph<T>>>,
}

impl<T: Real> CloudGraph<T> {
    /// The graph `neighbourhood` needs on `cloud`.
    pub(crate) fn new(cloud: &PointCloud<T>, neighbourhood: Neighbourhood) -> Self {
        let graph = match neighbourhood {
            Neighbourhood::Geodesic { neighbours } => Some(Arc::new(KnnGraph::new(cloud, neighbours))),
            Neighbourhood::Euclidean => None,
        };
        Self { neighbourhood, graph }
    }

    /// The k-nearest-neighbour graph, if the neighbourhood needs one.
    fn knn(&self) -> Option<&KnnGraph<T>> {
        self.graph.as_deref()
    }
}

/// The symmetrised k-nearest-neighbour graph of a cloud, in compressed rows.
struct KnnGraph<T> {
    offsets: Vec<usize>,
    targets: Vec<(usize, T)>,
    /// Each point's distance to its `k`-th nearest other point (infinite with fewer).
    kth: Vec<T>,
}

impl<T: Real> KnnGraph<T> {
    fn new(cloud: &PointCloud<T>, k: usize) -> Self {
        let n = cloud.n_points();
        let wanted = k;
        // A point has at most n − 1 others: a larger k must not size the edge list.
        let k = k.min(n.saturating_sub(1));
        // Each point's k nearest others (it has at least k), row after row: blocks of
        // neighbouring points (the cloud is in spatial order), each query's ball sized by
        // the previous point's k-th distance and found in a grid of cells about that size
        // (the answers depend on neither), gathered as the blocks finish.
        let grid = knn_grid(cloud, k + 1);
        let queries = |range: Range<usize>| {
            let mut hint = 0.0;
            let mut rows = Vec::with_capacity(range.len() * k);
            for i in range {
                let (found, kth) =
                    cloud.nearest_hinted(grid.as_ref(), &cloud.points()[i], k + 1, hint * 1.25);
                hint = kth;
                let before = rows.len();
                rows.extend(found.into_iter().filter(|&(j, _)| j != i).take(k));
                debug_assert_eq!(rows.len() - before, k);
            }
            rows
        };
        let mut nearest: Vec<(usize, T)> = Vec::with_capacity(n * k);
        // The gathering never fails.
        let _ = fold_blocks(n, GRAPH_BLOCK, queries, |rows| {
            nearest.extend(rows);
            Ok(())
        });
        let infinity = T::max_value().unwrap_or_else(|| cst(f64::MAX));
        let kth = (0..n).map(|i| if k < wanted { infinity } else { nearest[i * k + k - 1].1 }).collect();
        // Every edge both ways, row by row (rows sized by counting).
        let mut starts = vec![0usize; n + 1];
        for (i, row) in nearest.chunks(k.max(1)).enumerate() {
            starts[i + 1] += row.len();
            for &(j, _) in row {
                starts[j + 1] += 1;
            }
        }
        for i in 0..n {
            starts[i + 1] += starts[i];
        }
        let mut targets = vec![(0usize, T::zero()); starts[n]];
        let mut next = starts.clone();
        for (i, row) in nearest.chunks(k.max(1)).enumerate() {
            for &(j, d) in row {
                targets[next[i]] = (j, d);
                next[i] += 1;
                targets[next[j]] = (i, d);
                next[j] += 1;
            }
        }
        drop((nearest, next));
        // Each row sorted by target with duplicates dropped (an edge found from both ends
        // has one distance: the squared differences do not depend on the direction), in
        // place, block by block, then the blocks moved together.
        let ranges = blocks(n, GRAPH_BLOCK);
        let mut parts = Vec::with_capacity(ranges.len());
        let mut rest = targets.as_mut_slice();
        for range in &ranges {
            let (part, after) = rest.split_at_mut(starts[range.end] - starts[range.start]);
            parts.push((range.clone(), part));
            rest = after;
        }
        let lengths = map_mut(&mut parts, |(range, part)| {
            let base = starts[range.start];
            let mut kept = 0;
            range
                .clone()
                .map(|i| {
                    let row = &mut part[starts[i] - base..starts[i + 1] - base];
                    row.sort_unstable_by_key(|e| e.0);
                    let mut length = 0;
                    for r in 0..row.len() {
                        if length == 0 || row[r].0 != row[length - 1].0 {
                            row[length] = row[r];
                            length += 1;
                        }
                    }
                    part.copy_within(starts[i] - base..starts[i] - base + length, kept);
                    kept += length;
                    length
                })
                .collect::<Vec<usize>>()
        });
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for (range, lengths) in ranges.iter().zip(lengths) {
            let (from, to) = (starts[range.start], offsets[offsets.len() - 1]);
            let kept: usize = lengths.iter().sum();
            targets.copy_within(from..from + kept, to);
            offsets.extend(lengths.into_iter().scan(to, |end, length| {
                *end += length;
                Some(*end)
            }));
        }
        targets.truncate(offsets[n]);
        targets.shrink_to_fit();
        Self { offsets, targets, kth }
    }

    /// The points within graph distance `radius` of `centre`, ascending. Label-correcting
    /// search with a FIFO queue: on these small, local searches it settles the same exact
    /// distances as Dijkstra's algorithm without a priority queue.
    fn geodesic_ball(&self, centre: usize, radius: T, scratch: &mut Scratch<T>) -> Vec<usize> {
        let infinity = T::max_value().unwrap_or_else(|| cst(f64::MAX));
        let Scratch { distance, queued, queue } = scratch;
        queue.clear();
        distance[centre] = T::zero();
        let mut reached = vec![centre];
        queue.push_back(centre);
        queued[centre] = true;
        while let Some(i) = queue.pop_front() {
            queued[i] = false;
            let d = distance[i];
            for &(j, w) in &self.targets[self.offsets[i]..self.offsets[i + 1]] {
                let nd = d + w;
                if nd <= radius && nd < distance[j] {
                    if distance[j] == infinity {
                        reached.push(j);
                    }
                    distance[j] = nd;
                    if !queued[j] {
                        queued[j] = true;
                        queue.push_back(j);
                    }
                }
            }
        }
        for &i in &reached {
            distance[i] = infinity;
        }
        reached.sort_unstable();
        reached
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn plane(n: usize) -> PointCloud<f64> {
        PointCloud::new((0..n * n).map(|i| Point3::new((i % n) as f64, (i / n) as f64, 0.0)).collect())
            .unwrap()
    }

    /// A few centres of a large cloud are extracted from their neighbourhoods only, with
    /// exactly the patches the whole cloud's graph gives (a sparse strip, duplicates and a
    /// far point included).
    #[test]
    fn few_centres_are_extracted_locally_with_the_same_patches() {
        let mut rng = Rng::new(9);
        let mut points: Vec<Point3<f64>> = (0..30_000)
            .map(|_| {
                let (x, y) = (rng.uniform_in(0.0, 10.0), rng.uniform_in(0.0, 10.0));
                Point3::new(x, y, 0.3 * (x * 0.7).sin() + 0.02 * rng.normal())
            })
            .collect();
        // A sparse strip, exact duplicates and a far point with neighbours far away.
        points.extend((0..40).map(|i| Point3::new(12.0 + 0.4 * i as f64, 5.0, 0.0)));
        points.extend(points[..20].to_vec());
        points.push(Point3::new(30.0, 30.0, 30.0));
        let cloud = PointCloud::new(points).unwrap();
        let n = cloud.n_points();
        let mut centres: Vec<usize> = (0..80).map(|k| (k * 7919) % 30_000).collect();
        centres.extend([30_000, 30_020, 30_039, 30_040, n - 1]);
        let extractor = PatchExtractor::new(PatchParams {
            neighbourhood: Neighbourhood::Geodesic { neighbours: 6 },
            ..PatchParams::with_radius(0.2)
        })
        .unwrap();
        let local = extractor.extract_locally(&cloud, &centres).unwrap().expect("a local extraction");
        let whole = extractor.extract_with(&cloud, extractor.graph(&cloud).knn(), &centres);
        assert_eq!(local, whole);
        assert_eq!(extractor.extract_at(&cloud, &centres).unwrap(), whole);
        assert!(!whole.skipped.is_empty() && whole.patches.len() > 70);
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let bad = |p: PatchParams<f64>| PatchExtractor::new(p).is_err();
        assert!(bad(PatchParams::with_radius(0.0)));
        assert!(bad(PatchParams::with_radius(f64::NAN)));
        assert!(bad(PatchParams { min_points: 2, ..PatchParams::with_radius(1.0) }));
        assert!(bad(PatchParams {
            neighbourhood: Neighbourhood::Geodesic { neighbours: 0 },
            ..PatchParams::with_radius(1.0)
        }));
        let e = PatchExtractor::new(PatchParams::with_radius(1.5)).unwrap();
        let cloud = plane(5);
        assert!(e.centres(&cloud, &CentreStrategy::Random { count: 26, seed: 1 }).is_err());
        assert!(e.centres(&cloud, &CentreStrategy::FarthestPointCover { rounds: 0, seed: 1 }).is_err());
        assert!(e.extract_at(&cloud, &[25]).is_err());
        let normals =
            PatchParams { orientation: NormalOrientation::Normals(vec![]), ..PatchParams::with_radius(1.5) };
        assert!(PatchExtractor::new(normals).unwrap().extract_at(&cloud, &[0]).is_err());
    }

    #[test]
    fn farthest_point_cover_covers_and_thins_with_the_radius() {
        let cloud = plane(30);
        let mut counts = Vec::new();
        for r in [1.5, 3.0, 6.0] {
            let e = PatchExtractor::new(PatchParams::with_radius(r)).unwrap();
            let centres =
                e.centres(&cloud, &CentreStrategy::FarthestPointCover { rounds: 1, seed: 3 }).unwrap();
            for p in cloud.points() {
                assert!(centres.iter().any(|&c| (cloud.points()[c] - p).norm() <= r));
            }
            counts.push(centres.len());
        }
        assert!(counts[0] > counts[1] && counts[1] > counts[2], "{counts:?}");
    }

    /// Two noisy sheets six σ apart under Euclidean balls twice as wide: whole balls hold
    /// both, one-sheet patches (almost only) their centre's sheet; a sheet noise level must
    /// be finite and positive.
    #[test]
    fn one_sheet_patches_keep_their_centres_sheet() {
        let (gap, sigma) = (0.3, 0.05);
        let mut rng = Rng::new(2);
        let points: Vec<Point3<f64>> = (0..800)
            .map(|i| {
                let height = if i < 400 { 0.0 } else { gap };
                Point3::new(rng.uniform_in(0.0, 4.0), rng.uniform_in(0.0, 4.0), height + sigma * rng.normal())
            })
            .collect();
        let cloud = PointCloud::new(points).unwrap();
        let centres: Vec<usize> = (0..800).step_by(37).collect();
        let sheets = |sheet_noise| {
            let params = PatchParams { sheet_noise, ..PatchParams::with_radius(0.6) };
            let set = PatchExtractor::new(params).unwrap().extract_at(&cloud, &centres).unwrap();
            assert_eq!(set.patches.len(), centres.len());
            set.patches
                .iter()
                .map(|p| {
                    let own = |&i: &usize| (i < 400) == (p.centre < 400);
                    p.indices.iter().filter(|i| !own(i)).count()
                })
                .collect::<Vec<usize>>()
        };
        let (whole, one) = (sheets(None), sheets(Some(sigma)));
        assert!(whole.iter().all(|&other| other > 3), "{whole:?}");
        // Points of the noise tails between the sheets are ambiguous, and a quadratic
        // over a patch half made of the other sheet can bend toward a few of its points.
        let total = |counts: &[usize]| counts.iter().sum::<usize>();
        assert!(5 * total(&one) <= total(&whole), "{one:?} of {whole:?}");
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let params = PatchParams { sheet_noise: Some(bad), ..PatchParams::with_radius(0.6) };
            assert!(PatchExtractor::new(params).is_err());
        }
    }

    #[test]
    fn geodesic_balls_do_not_jump_across_a_thin_gap() {
        // Two parallel sheets 1.2 apart, spacing 0.5: a Euclidean ball of radius 2 reaches
        // both, the 4-NN graph joins only points of the same sheet.
        let points: Vec<Point3<f64>> = (0..200)
            .map(|i| {
                Point3::new(
                    0.5 * (i % 10) as f64,
                    0.5 * ((i / 10) % 10) as f64,
                    if i < 100 { 0.0 } else { 1.2 },
                )
            })
            .collect();
        let cloud = PointCloud::new(points).unwrap();
        let euclid = PatchExtractor::new(PatchParams::with_radius(2.0)).unwrap();
        let geo = PatchExtractor::new(PatchParams {
            neighbourhood: Neighbourhood::Geodesic { neighbours: 4 },
            ..PatchParams::with_radius(2.0)
        })
        .unwrap();
        let a = &euclid.extract_at(&cloud, &[55]).unwrap();
        let b = &geo.extract_at(&cloud, &[55]).unwrap();
        assert!(a.skipped.is_empty() && b.skipped.is_empty());
        assert!(a.patches[0].indices.iter().any(|&i| i >= 100));
        assert!(b.patches[0].indices.iter().all(|&i| i < 100));
    }

    /// Issue 12, item 5: a k-NN graph with `k` far above the number of points reserved
    /// memory for `2 n k` edges up front (9.6 GB for k = 100,000 on 2,000 points). Now `k`
    /// is at most `MAX_NEIGHBOURS`, and capped at `n − 1` by the cloud.
    #[test]
    fn a_huge_geodesic_k_is_refused_or_capped_by_the_cloud() {
        let with_k = |neighbours| {
            PatchExtractor::new(PatchParams {
                neighbourhood: Neighbourhood::Geodesic { neighbours },
                ..PatchParams::with_radius(2.5)
            })
        };
        assert!(matches!(with_k(usize::MAX / 4), Err(Error::TooLarge { what: "neighbours", .. })));
        let cloud = plane(10);
        let (most, all) = (with_k(Neighbourhood::MAX_NEIGHBOURS).unwrap(), with_k(99).unwrap());
        assert_eq!(most.extract_at(&cloud, &[45]).unwrap(), all.extract_at(&cloud, &[45]).unwrap());
    }

    #[test]
    fn covering_centres_thin_dense_parts_by_position_alone() {
        // A grid of spacing 0.01 on [0, 1]² whose left half is four times as dense, and a
        // sparse strip beside it: a ball of 0.05 holds about 79 points in the right half,
        // 314 in the left and a handful in the strip.
        let mut points: Vec<Point3<f64>> = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let (x, y) = (i as f64 * 0.01, j as f64 * 0.01);
                points.push(Point3::new(x, y, 0.0));
                if x < 0.5 {
                    points.extend(
                        [(0.005, 0.0), (0.0, 0.005), (0.005, 0.005)]
                            .map(|(a, b)| Point3::new(x + a, y + b, 0.0)),
                    );
                }
            }
        }
        points.extend((0..40).map(|k| Point3::new(1.5, k as f64 * 0.025, 0.0)));
        let cloud = PointCloud::new(points.clone()).unwrap();
        let extractor = PatchExtractor::new(PatchParams::with_radius(0.05)).unwrap();
        let strategy = CentreStrategy::Covering { patches_per_point: 40, seed: 3 };
        let centres = extractor.centres(&cloud, &strategy).unwrap();
        let share = |range: std::ops::Range<f64>| {
            let inside: Vec<usize> = (0..points.len()).filter(|&i| range.contains(&points[i].x)).collect();
            inside.iter().filter(|i| centres.binary_search(i).is_ok()).count() as f64 / inside.len() as f64
        };
        // About 40 / n of the points centre a patch away from the edges; all in the strip.
        let (dense, plain) = (share(0.1..0.4), share(0.6..0.9));
        assert!((0.10..0.16).contains(&dense), "dense share {dense}");
        assert!((0.44..0.58).contains(&plain), "plain share {plain}");
        assert!(share(1.4..1.6) > 0.999);
        // Every point lies in about 40 patches, whatever the density.
        let holding = |i: usize| centres.iter().filter(|&&c| (points[c] - points[i]).norm() <= 0.05).count();
        for i in [10_200, 22_550] {
            assert!((25..60).contains(&holding(i)), "point {i} in {} patches", holding(i));
        }
        // The same points in another order are chosen as the same positions.
        let mut order: Vec<usize> = (0..points.len()).collect();
        Rng::new(5).shuffle(&mut order);
        let shuffled = PointCloud::new(order.iter().map(|&i| points[i]).collect()).unwrap();
        let mut again: Vec<usize> =
            extractor.centres(&shuffled, &strategy).unwrap().into_iter().map(|k| order[k]).collect();
        again.sort_unstable();
        assert_eq!(again, centres);
        // Another seed draws other centres; 0 patches per point is refused.
        let other =
            extractor.centres(&cloud, &CentreStrategy::Covering { patches_per_point: 40, seed: 4 }).unwrap();
        assert_ne!(other, centres);
        let zero = CentreStrategy::Covering { patches_per_point: 0, seed: 3 };
        assert!(matches!(extractor.centres(&cloud, &zero), Err(Error::InvalidParameter { .. })));
    }
}
