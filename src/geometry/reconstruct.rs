//! Averaged reconstruction: patch estimates mapped back to 3-D and averaged per point.
//!
//! Last stage of the data flow. Each patch returns, for its own points, new heights (or
//! whole local points); the [`Accumulator`] maps them through the patch frame and every
//! point ends as the weighted mean of its estimates.

use crate::error::{check_finite, try_filled, Error, Result};
use crate::geometry::Patch;
use crate::geometry::PointCloud;
use crate::scalar::{cst, Real};
use crate::support::parallel::{map_blocks, map_indices, PATCH_BLOCK};
use nalgebra::{Point3, Vector3};
use std::ops::Range;
use std::sync::Arc;

/// How much each patch's estimate of a point counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weighting {
    /// Every estimate counts the same (the default).
    #[default]
    Uniform,
    /// Estimates near the patch centre count more: `exp(−2 ρ²)`, `ρ = |(u, v)|` in patch
    /// units (1 at the centre, about 0.14 at the rim), so patch borders, where a fit is
    /// least reliable, weigh least.
    DistanceToCentre,
}

/// The averaged cloud and how many patches each point received.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconstruction<T: Real> {
    /// One position per input point; points in no patch keep their input position.
    pub points: Vec<Point3<T>>,
    /// Number of patch estimates per point.
    pub coverage: Vec<u32>,
}

/// Accumulates patch estimates and averages them per point.
///
/// # Example
/// ```
/// use cloud_dictionary::{Accumulator, CentreStrategy, PatchExtractor, PatchParams, PointCloud, Weighting};
/// use nalgebra::Point3;
/// let points: Vec<_> = (0..100).map(|i| Point3::new((i % 10) as f64, (i / 10) as f64, 0.01 * (i % 3) as f64)).collect();
/// let cloud = PointCloud::new(points)?;
/// let set = PatchExtractor::new(PatchParams::with_radius(2.0))?.extract(&cloud, &CentreStrategy::Every)?;
/// let mut acc = Accumulator::new(cloud.n_points(), Weighting::Uniform)?;
/// for patch in &set.patches {
///     acc.add_heights(patch, patch.signal.as_slice())?; // identity: each patch returns its own w
/// }
/// let out = acc.finish(&cloud)?;
/// for (a, b) in out.points.iter().zip(cloud.points()) {
///     assert!((a - b).norm() < 1e-12);
/// }
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Accumulator<T: Real> {
    n_points: usize,
    /// The points whose estimates are summed (all of them, or one range of
    /// [`RobustMean`]'s); estimates of the others are skipped.
    held: Range<usize>,
    sums: Vec<Vector3<T>>,
    weights: Vec<T>,
    counts: Vec<u32>,
    weighting: Weighting,
    reference: Option<(Arc<Vec<Point3<T>>>, T)>,
    /// For [`RobustMean`]'s ranges: the estimates kept instead of summed, for every
    /// round, as `(point − first held point, estimate, weight before the robust factor)`.
    cache: Option<Vec<(usize, Point3<T>, T)>>,
}

impl<T: Real> Accumulator<T> {
    /// An empty accumulator for a cloud of `n_points` points.
    ///
    /// # Errors
    /// [`Error::TooLarge`] if the sums for that many points cannot be allocated.
    pub fn new(n_points: usize, weighting: Weighting) -> Result<Self> {
        Ok(Self {
            n_points,
            held: 0..n_points,
            sums: try_filled("accumulator points", n_points, Vector3::zeros())?,
            weights: try_filled("accumulator points", n_points, T::zero())?,
            counts: try_filled("accumulator points", n_points, 0)?,
            weighting,
            reference: None,
            cache: None,
        })
    }

    /// An empty accumulator that keeps the estimates of the points `held` (of a cloud of
    /// `n_points` points) for [`RobustMean`]'s rounds instead of summing them.
    fn caching(n_points: usize, held: Range<usize>, weighting: Weighting) -> Self {
        Self {
            n_points,
            held,
            sums: Vec::new(),
            weights: Vec::new(),
            counts: Vec::new(),
            weighting,
            reference: None,
            cache: Some(Vec::new()),
        }
    }

    /// Whether estimates of point `i` are summed here. An accumulator made by
    /// [`Accumulator::new`] holds every point; those [`RobustMean`] passes to its `add`
    /// hold one range of points each and skip the estimates of the others, which `add`
    /// may therefore skip computing.
    #[inline]
    pub fn holds(&self, i: usize) -> bool {
        self.held.contains(&i)
    }

    /// The points whose estimates are summed here ([`holds`](Self::holds)).
    pub fn held(&self) -> Range<usize> {
        self.held.clone()
    }

    /// Makes the average robust: every estimate of point `i` is also weighted by
    /// `exp(−(|x − reference[i]| / scale)²)`, so estimates far from a first average (for
    /// example from patches that straddle two sheets of a thin part) hardly count. The
    /// factor is floored at `1e-30`, so the mean stays defined when all of a point's
    /// estimates lie far from its reference.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `reference` does not have one point per accumulator
    /// point; [`Error::InvalidParameter`] for a scale that is not finite and positive;
    /// [`Error::NonFinite`] for a non-finite reference point.
    pub fn with_reference(mut self, reference: Vec<Point3<T>>, scale: T) -> Result<Self> {
        self.reference = Some(checked_reference(self.n_points, reference, scale)?);
        Ok(self)
    }

    /// Adds a patch estimate that replaces only the normal coordinate: `heights[k]` is the
    /// new `w / r` of the patch's `k`-th point (the default update).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `heights` does not have one value per patch point
    /// or the patch names a point outside the accumulator; [`Error::NonFinite`] for a
    /// non-finite height.
    pub fn add_heights(&mut self, patch: &Patch<T>, heights: &[T]) -> Result<()> {
        self.add_weighted_heights(patch, heights, T::one())
    }

    /// [`add_heights`](Self::add_heights) with all of the patch's estimates counting
    /// `weight` times (for example by how well the patch was fitted).
    ///
    /// # Errors
    /// As [`add_heights`](Self::add_heights), and [`Error::InvalidParameter`] for a weight
    /// that is not finite and positive.
    pub fn add_weighted_heights(&mut self, patch: &Patch<T>, heights: &[T], weight: T) -> Result<()> {
        self.check(patch, heights.len())?;
        check_finite("heights", heights.iter())?;
        check_weight(weight)?;
        for ((&i, uv), &h) in patch.indices.iter().zip(&patch.grid).zip(heights) {
            let world = patch.frame.to_world(&Point3::new(uv.x, uv.y, h));
            self.accumulate(i, world, uv.coords.norm_squared(), weight);
        }
        Ok(())
    }

    /// Adds a patch estimate that replaces whole local points (patch units, `(u, v, w)`
    /// divided by the radius), for methods that also move points tangentially.
    ///
    /// # Errors
    /// As [`add_heights`](Self::add_heights).
    pub fn add_local_points(&mut self, patch: &Patch<T>, local: &[Point3<T>]) -> Result<()> {
        self.add_weighted_local_points(patch, local, T::one())
    }

    /// [`add_local_points`](Self::add_local_points) with all of the patch's estimates
    /// counting `weight` times. The distance-to-centre weights use the patch's grid.
    ///
    /// # Errors
    /// As [`add_weighted_heights`](Self::add_weighted_heights).
    pub fn add_weighted_local_points(
        &mut self,
        patch: &Patch<T>,
        local: &[Point3<T>],
        weight: T,
    ) -> Result<()> {
        self.check(patch, local.len())?;
        check_finite("local points", local.iter().flat_map(|p| p.coords.iter()))?;
        check_weight(weight)?;
        for ((&i, uv), p) in patch.indices.iter().zip(&patch.grid).zip(local) {
            self.accumulate(i, patch.frame.to_world(p), uv.coords.norm_squared(), weight);
        }
        Ok(())
    }

    /// Adds the estimates gathered by `other` (an accumulator with the same settings, for
    /// example one per block of patches filled in parallel): merging blocks in a fixed
    /// order gives the same result on any number of threads. (`RobustMean`'s blocks record
    /// their estimates, so its sums are those of adding every patch in order.)
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `other` has a different number of points;
    /// [`Error::InvalidParameter`] if it uses another weighting.
    pub fn merge(&mut self, other: &Self) -> Result<()> {
        if other.n_points != self.n_points {
            return Err(Error::DimensionMismatch {
                what: "merged accumulator points",
                expected: self.n_points,
                found: other.n_points,
            });
        }
        if other.weighting != self.weighting {
            return Err(Error::invalid(
                "weighting",
                format_args!("{:?}", other.weighting),
                "merged accumulators must agree",
            ));
        }
        if other.held != self.held {
            return Err(Error::invalid(
                "held points",
                format_args!("{:?}", other.held),
                "merged accumulators must hold the same points",
            ));
        }
        for k in 0..self.sums.len() {
            self.sums[k] += other.sums[k];
            self.weights[k] += other.weights[k];
            self.counts[k] += other.counts[k];
        }
        Ok(())
    }

    /// The weighted mean per point; points without estimates keep their position in `cloud`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `cloud` has a different number of points.
    pub fn finish(self, cloud: &PointCloud<T>) -> Result<Reconstruction<T>> {
        self.finish_with(cloud.points())
    }

    /// [`finish`](Self::finish) with the positions that points without estimates keep
    /// given directly (no spatial index needed).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `fallback` has a different number of points.
    pub fn finish_with(self, fallback: &[Point3<T>]) -> Result<Reconstruction<T>> {
        if fallback.len() != self.n_points {
            return Err(Error::DimensionMismatch {
                what: "cloud vs accumulator points",
                expected: self.n_points,
                found: fallback.len(),
            });
        }
        let points = weighted_means(&self.sums, &self.weights, &fallback[self.held]);
        Ok(Reconstruction { points, coverage: self.counts })
    }

    /// Adds one estimate `world` of point `i` from a patch counting `weight` (checked
    /// finite and positive by the caller), `rho2` its squared in-plane distance from the
    /// patch centre (patch units).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a point outside the accumulator; [`Error::NonFinite`]
    /// for a non-finite estimate.
    pub(crate) fn add_estimate_of(&mut self, i: usize, world: Point3<T>, rho2: T, weight: T) -> Result<()> {
        if i >= self.n_points {
            let expected = self.n_points;
            return Err(Error::DimensionMismatch {
                what: "patch point vs accumulator points",
                expected,
                found: i,
            });
        }
        check_finite("estimate", world.coords.iter())?;
        self.accumulate(i, world, rho2, weight);
        Ok(())
    }

    fn check(&self, patch: &Patch<T>, len: usize) -> Result<()> {
        if len != patch.n_points() {
            return Err(Error::DimensionMismatch {
                what: "estimates vs patch points",
                expected: patch.n_points(),
                found: len,
            });
        }
        if let Some(&bad) = patch.indices.iter().find(|&&i| i >= self.n_points) {
            return Err(Error::DimensionMismatch {
                what: "patch point vs accumulator points",
                expected: self.n_points,
                found: bad,
            });
        }
        Ok(())
    }

    #[inline]
    fn accumulate(&mut self, i: usize, world: Point3<T>, rho2: T, patch_weight: T) {
        if !self.holds(i) {
            return;
        }
        let mut w = patch_weight
            * match self.weighting {
                Weighting::Uniform => T::one(),
                Weighting::DistanceToCentre => (-cst::<T>(2.0) * rho2).exp(),
            };
        let k = i - self.held.start;
        if let Some(cache) = &mut self.cache {
            cache.push((k, world, w));
            return;
        }
        if let Some((reference, scale)) = &self.reference {
            w *= robust_factor(&world, &reference[i], *scale);
        }
        self.sums[k] += world.coords * w;
        self.weights[k] += w;
        self.counts[k] += 1;
    }
}

/// The robust weight of an estimate at `world` of a point whose reference is `reference`:
/// `exp(−(|world − reference| / scale)²)`, floored at `1e-30` (so that the mean stays
/// defined when every estimate lies far away).
#[inline]
fn robust_factor<T: Real>(world: &Point3<T>, reference: &Point3<T>, scale: T) -> T {
    let d2 = (world - reference).norm_squared() / (scale * scale);
    (-d2).exp().max(cst(1e-30))
}

/// The weighted means of a range's cached estimates (`len` points, `fallback` for those
/// without any), robust around `reference` (one per range point) with `scale` if given.
fn cached_mean<T: Real>(
    cache: &[(usize, Point3<T>, T)],
    fallback: &[Point3<T>],
    reference: Option<(&[Point3<T>], T)>,
) -> Reconstruction<T> {
    let len = fallback.len();
    let mut sums = vec![Vector3::zeros(); len];
    let mut weights = vec![T::zero(); len];
    let mut counts = vec![0u32; len];
    for &(k, world, w0) in cache {
        let w = match reference {
            Some((reference, scale)) => w0 * robust_factor(&world, &reference[k], scale),
            None => w0,
        };
        sums[k] += world.coords * w;
        weights[k] += w;
        counts[k] += 1;
    }
    Reconstruction { points: weighted_means(&sums, &weights, fallback), coverage: counts }
}

/// Each point's weighted mean `sum / weight`, or its `fallback` position when no estimate
/// weighs anything.
fn weighted_means<T: Real>(sums: &[Vector3<T>], weights: &[T], fallback: &[Point3<T>]) -> Vec<Point3<T>> {
    fallback
        .iter()
        .zip(sums.iter().zip(weights))
        .map(|(p, (s, &w))| if w > T::zero() { Point3::from(s / w) } else { *p })
        .collect()
}

/// The robust weighted mean of patch estimates: a plain weighted mean, then `rounds`
/// re-weightings around the previous mean ([`Accumulator::with_reference`], scale
/// `scale`); `scale: None` keeps the plain mean.
///
/// The points are split into ranges averaged in parallel: each range's accumulator is fed,
/// in patch order, the patches that hold any of its points (`points(k)` lists patch
/// `k`'s), and keeps only its own points' estimates ([`Accumulator::holds`]). So every
/// point's sums are exactly those of adding every patch in order to one accumulator — the
/// same on any number of threads — with no estimate recorded or merged, and memory in the
/// points, not in the estimates.
///
/// # Example
/// ```
/// use cloud_dictionary::geometry::{CentreStrategy, PatchExtractor, PatchParams, RobustMean, Weighting};
/// use cloud_dictionary::PointCloud;
/// use nalgebra::Point3;
/// let points: Vec<_> = (0..100).map(|i| Point3::new((i % 10) as f64, (i / 10) as f64, 0.0)).collect();
/// let cloud = PointCloud::new(points)?;
/// let set = PatchExtractor::new(PatchParams::with_radius(2.0))?.extract(&cloud, &CentreStrategy::Every)?;
/// let mean = RobustMean { weighting: Weighting::Uniform, scale: Some(0.5), rounds: 2 };
/// let patches = &set.patches;
/// let out = mean.average(
///     patches.len(),
///     cloud.points(),
///     None,
///     |k| patches[k].indices.iter().copied(),
///     |acc, k| acc.add_heights(&patches[k], patches[k].signal.as_slice()),
/// )?;
/// assert!(out.points.iter().zip(cloud.points()).all(|(a, b)| (a - b).norm() < 1e-12));
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustMean<T> {
    /// Weights within a patch.
    pub weighting: Weighting,
    /// Scale of the robust weights, in the cloud's units (`None`: plain mean).
    pub scale: Option<T>,
    /// Re-weightings after the plain mean.
    pub rounds: usize,
}

/// Fewest points in one of [`RobustMean`]'s ranges (fewer, larger ranges on small clouds:
/// a patch that straddles ranges is visited by each of them), unless its estimates would
/// exceed [`RANGE_ESTIMATES`].
const RANGE_POINTS: usize = 4096;

/// Most estimates a range keeps for its rounds (40 bytes each: 2.5 MiB, so that the rounds
/// read them from the caches), which bounds a range's points by the patches' overlap. On
/// the bunny at 3% noise (one thread) the averaging took 0.90 s with 2^20, 0.60–0.70 s
/// with 2^16–2^18.
const RANGE_ESTIMATES: usize = 1 << 16;

/// Patches whose sizes estimate the estimates per point that size the ranges.
const RANGE_SAMPLE: usize = 1024;

/// The ranges of points averaged in parallel and, for each, the patches that hold any of
/// its points, in patch order.
struct PointRanges {
    size: usize,
    patches: Vec<Vec<usize>>,
}

impl PointRanges {
    /// Ranges of `n_points` points for the threads at hand (the result does not depend on
    /// them), from `points(k)`, the points of each of `n_patches` patches.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a patch point outside the cloud.
    fn new<I: Iterator<Item = usize>>(
        n_points: usize,
        n_patches: usize,
        points: &(impl Fn(usize) -> I + Sync),
    ) -> Result<Self> {
        #[cfg(feature = "parallel")]
        let threads = rayon::current_num_threads().max(1);
        #[cfg(not(feature = "parallel"))]
        let threads = 1;
        // Estimates per point from a sample of the patches (the sizing does not change the
        // result, so it need not read them all).
        let sampled: Vec<usize> =
            (0..n_patches.min(RANGE_SAMPLE)).map(|s| s * n_patches / n_patches.min(RANGE_SAMPLE)).collect();
        let sampled_points: usize = sampled.iter().map(|&k| points(k).count()).sum();
        let estimates = sampled_points.saturating_mul(n_patches) / sampled.len().max(1);
        let per_point = estimates.div_ceil(n_points.max(1)).max(1);
        let size = (n_points / (4 * threads)).max(RANGE_POINTS).min((RANGE_ESTIMATES / per_point).max(64));
        let count = n_points.div_ceil(size).max(1);
        let mut patches = vec![Vec::new(); count];
        // Blocks of patches list theirs in parallel; the lists are joined in block order.
        for block in map_blocks(n_patches, PATCH_BLOCK, |range| -> Result<Vec<Vec<usize>>> {
            let mut lists = vec![Vec::new(); count];
            for k in range {
                for i in points(k) {
                    if i >= n_points {
                        return Err(Error::DimensionMismatch {
                            what: "patch point vs accumulator points",
                            expected: n_points,
                            found: i,
                        });
                    }
                    let list: &mut Vec<usize> = &mut lists[i / size];
                    if list.last() != Some(&k) {
                        list.push(k);
                    }
                }
            }
            Ok(lists)
        }) {
            for (all, some) in patches.iter_mut().zip(block?) {
                all.extend(some);
            }
        }
        Ok(Self { size, patches })
    }
}

impl<T: Real> RobustMean<T> {
    /// Averages the estimates of `n_patches` patches, `add(acc, k)` adding patch `k`'s to
    /// the points `points(k)` (every point it may give an estimate; others are ignored);
    /// the first round is weighted around `reference` if given (otherwise plain); points
    /// without estimates keep `fallback`'s position.
    ///
    /// # Errors
    /// `add`'s errors; [`Error::DimensionMismatch`] if `reference` does not have one point
    /// per `fallback` point or a patch lists a point outside them;
    /// [`Error::InvalidParameter`] for a scale that is not finite and positive.
    pub fn average<I: Iterator<Item = usize>>(
        &self,
        n_patches: usize,
        fallback: &[Point3<T>],
        reference: Option<Vec<Point3<T>>>,
        points: impl Fn(usize) -> I + Sync,
        add: impl Fn(&mut Accumulator<T>, usize) -> Result<()> + Sync,
    ) -> Result<Reconstruction<T>> {
        let n = fallback.len();
        let ranges = PointRanges::new(n, n_patches, &points)?;
        let reference = match self.scale {
            Some(scale) => reference.map(|r| checked_reference(n, r, scale)).transpose()?,
            None => None,
        };
        // A point's rounds read its own estimates and means only: each range does all of
        // its rounds from its estimates, computed once.
        let parts = map_indices(ranges.patches.len(), |r| -> Result<Reconstruction<T>> {
            let held = (r * ranges.size).min(n)..((r + 1) * ranges.size).min(n);
            let mut acc = Accumulator::caching(n, held.clone(), self.weighting);
            for &k in &ranges.patches[r] {
                add(&mut acc, k)?;
            }
            let cache = acc.cache.unwrap_or_default();
            let fallback = &fallback[held.clone()];
            let first = reference.as_ref().map(|(points, scale)| (&points[held], *scale));
            let mut out = cached_mean(&cache, fallback, first);
            if let Some(scale) = self.scale {
                for _ in 0..self.rounds {
                    out = cached_mean(&cache, fallback, Some((&out.points, scale)));
                }
            }
            Ok(out)
        });
        let mut out = Reconstruction { points: Vec::with_capacity(n), coverage: Vec::with_capacity(n) };
        for part in parts {
            let part = part?;
            out.points.extend(part.points);
            out.coverage.extend(part.coverage);
        }
        Ok(out)
    }
}

/// A robust reference of `n_points` finite points and a finite positive scale.
fn checked_reference<T: Real>(
    n_points: usize,
    reference: Vec<Point3<T>>,
    scale: T,
) -> Result<(Arc<Vec<Point3<T>>>, T)> {
    if reference.len() != n_points {
        return Err(Error::DimensionMismatch {
            what: "reference vs accumulator points",
            expected: n_points,
            found: reference.len(),
        });
    }
    if !(scale.is_finite() && scale > T::zero()) {
        return Err(Error::invalid("scale", scale, "must be finite and > 0"));
    }
    check_finite("reference", reference.iter().flat_map(|p| p.coords.iter()))?;
    Ok((Arc::new(reference), scale))
}

/// A patch weight must be finite and positive.
fn check_weight<T: Real>(weight: T) -> Result<()> {
    if weight.is_finite() && weight > T::zero() {
        Ok(())
    } else {
        Err(Error::invalid("weight", weight, "must be finite and > 0"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::geometry::{CentreStrategy, PatchExtractor, PatchParams};
    use nalgebra::Point3;

    fn plane() -> (PointCloud<f64>, Vec<Patch<f64>>) {
        let points: Vec<_> = (0..144).map(|i| Point3::new((i % 12) as f64, (i / 12) as f64, 0.0)).collect();
        let cloud = PointCloud::new(points).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(2.5))
            .unwrap()
            .extract(&cloud, &CentreStrategy::Every)
            .unwrap();
        (cloud, set.patches)
    }

    #[test]
    fn the_robust_mean_discounts_an_estimate_far_from_the_others() {
        let (cloud, patches) = plane();
        // Patch 0 lifts all its points by 5 (patch units), the others keep them in the plane.
        let add = |acc: &mut Accumulator<f64>, k: usize| {
            let lift = if k == 0 { 5.0 } else { 0.0 };
            acc.add_heights(&patches[k], &vec![lift; patches[k].n_points()])
        };
        let of = |k: usize| patches[k].indices.iter().copied();
        let plain = RobustMean { weighting: Weighting::Uniform, scale: None, rounds: 2 };
        let robust = RobustMean { scale: Some(0.5), ..plain };
        let point = patches[0].indices[0];
        let (p, r) = (
            plain.average(patches.len(), cloud.points(), None, of, add).unwrap(),
            robust.average(patches.len(), cloud.points(), None, of, add).unwrap(),
        );
        assert!(p.points[point].z.abs() > 0.1, "the plain mean follows the outlier: {}", p.points[point].z);
        assert!(r.points[point].z.abs() < 1e-6, "the robust mean does not: {}", r.points[point].z);
        assert_eq!(p.coverage, r.coverage);
        // A reference given up front weights the first round around it.
        let far = vec![Point3::new(0.0, 0.0, 100.0); cloud.n_points()];
        assert!(robust.average(patches.len(), cloud.points(), Some(far[..3].to_vec()), of, add).is_err());
    }

    #[test]
    fn blocks_are_merged_in_order_whatever_the_threads() {
        let (cloud, patches) = plane();
        let mean = RobustMean { weighting: Weighting::DistanceToCentre, scale: Some(1.0), rounds: 2 };
        let add = |acc: &mut Accumulator<f64>, k: usize| {
            let heights: Vec<f64> =
                (0..patches[k].n_points()).map(|i| ((k * 7 + i) % 5) as f64 * 0.01).collect();
            acc.add_heights(&patches[k], &heights)
        };
        let of = |k: usize| patches[k].indices.iter().copied();
        let all = mean.average(patches.len(), cloud.points(), None, of, add).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let one = pool.install(|| mean.average(patches.len(), cloud.points(), None, of, add).unwrap());
        assert_eq!(all, one);
    }
}
