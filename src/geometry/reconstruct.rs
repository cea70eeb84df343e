//! Averaged reconstruction: patch estimates mapped back to 3-D and averaged per point.
//!
//! Last stage of the data flow. Each patch returns, for its own points, new heights (or
//! whole local points); the [`Accumulator`] maps them through the patch frame and every
//! point ends as the weighted mean of its estimates.

use crate::error::{check_finite, try_filled, Error, Result};
use crate::geometry::Patch;
use crate::geometry::PointCloud;
use crate::scalar::{cst, Real};
use crate::support::parallel::{fold_blocks, PATCH_BLOCK};
use nalgebra::{Point3, Vector3};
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
    sums: Vec<Vector3<T>>,
    weights: Vec<T>,
    counts: Vec<u32>,
    /// Estimates kept in arrival order instead of summed (a block of [`RobustMean`]):
    /// `(point, w · x, w)`. Merged into a summing accumulator they give exactly the sums
    /// of adding the same patches to it directly.
    recorded: Option<Vec<(usize, Vector3<T>, T)>>,
    weighting: Weighting,
    reference: Option<(Arc<Vec<Point3<T>>>, T)>,
}

impl<T: Real> Accumulator<T> {
    /// An empty accumulator for a cloud of `n_points` points.
    ///
    /// # Errors
    /// [`Error::TooLarge`] if the sums for that many points cannot be allocated.
    pub fn new(n_points: usize, weighting: Weighting) -> Result<Self> {
        Ok(Self {
            n_points,
            sums: try_filled("accumulator points", n_points, Vector3::zeros())?,
            weights: try_filled("accumulator points", n_points, T::zero())?,
            counts: try_filled("accumulator points", n_points, 0)?,
            recorded: None,
            weighting,
            reference: None,
        })
    }

    /// An empty accumulator with the same settings that records its estimates instead of
    /// summing them: memory in the estimates added, not in the points.
    fn recorder(&self) -> Self {
        Self {
            n_points: self.n_points,
            sums: Vec::new(),
            weights: Vec::new(),
            counts: Vec::new(),
            recorded: Some(Vec::new()),
            weighting: self.weighting,
            reference: self.reference.clone(),
        }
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
        if reference.len() != self.n_points {
            return Err(Error::DimensionMismatch {
                what: "reference vs accumulator points",
                expected: self.n_points,
                found: reference.len(),
            });
        }
        if !(scale.is_finite() && scale > T::zero()) {
            return Err(Error::invalid("scale", scale, "must be finite and > 0"));
        }
        check_finite("reference", reference.iter().flat_map(|p| p.coords.iter()))?;
        self.reference = Some((Arc::new(reference), scale));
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
        self.replay()?;
        match &other.recorded {
            Some(theirs) => {
                for &(i, weighted, w) in theirs {
                    self.add_estimate(i, weighted, w);
                }
            }
            None => {
                for i in 0..self.n_points {
                    self.sums[i] += other.sums[i];
                    self.weights[i] += other.weights[i];
                    self.counts[i] += other.counts[i];
                }
            }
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
    pub fn finish_with(mut self, fallback: &[Point3<T>]) -> Result<Reconstruction<T>> {
        if fallback.len() != self.n_points {
            return Err(Error::DimensionMismatch {
                what: "cloud vs accumulator points",
                expected: self.n_points,
                found: fallback.len(),
            });
        }
        self.replay()?;
        let points = fallback
            .iter()
            .zip(self.sums.iter().zip(&self.weights))
            .map(|(p, (s, &w))| if w > T::zero() { Point3::from(s / w) } else { *p })
            .collect();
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
        let mut w = patch_weight
            * match self.weighting {
                Weighting::Uniform => T::one(),
                Weighting::DistanceToCentre => (-cst::<T>(2.0) * rho2).exp(),
            };
        if let Some((reference, scale)) = &self.reference {
            // Floor keeps the mean defined when every estimate is far away.
            let d2 = (world - reference[i]).norm_squared() / (*scale * *scale);
            w *= (-d2).exp().max(cst(1e-30));
        }
        match &mut self.recorded {
            Some(recorded) => recorded.push((i, world.coords * w, w)),
            None => self.add_estimate(i, world.coords * w, w),
        }
    }

    #[inline]
    fn add_estimate(&mut self, i: usize, weighted: Vector3<T>, w: T) {
        self.sums[i] += weighted;
        self.weights[i] += w;
        self.counts[i] += 1;
    }

    /// Turns a recording accumulator into a summing one, adding its estimates in order.
    fn replay(&mut self) -> Result<()> {
        let Some(recorded) = self.recorded.take() else { return Ok(()) };
        self.sums = try_filled("accumulator points", self.n_points, Vector3::zeros())?;
        self.weights = try_filled("accumulator points", self.n_points, T::zero())?;
        self.counts = try_filled("accumulator points", self.n_points, 0)?;
        for (i, weighted, w) in recorded {
            self.add_estimate(i, weighted, w);
        }
        Ok(())
    }
}

/// The robust weighted mean of patch estimates: a plain weighted mean, then `rounds`
/// re-weightings around the previous mean ([`Accumulator::with_reference`], scale
/// `scale`); `scale: None` keeps the plain mean.
///
/// Patches are added in fixed blocks of 4,096 filled in parallel; each block records its
/// estimates and is summed into the total in block order as it finishes, so the sums are
/// exactly those of adding every patch in order — the same on any number of threads and
/// for any block size — and memory grows with one wave of blocks, not with blocks × points.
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
/// let out = mean.average(set.patches.len(), cloud.points(), None, |acc, k| {
///     let patch = &set.patches[k];
///     acc.add_heights(patch, patch.signal.as_slice())
/// })?;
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

impl<T: Real> RobustMean<T> {
    /// Averages the estimates of `n_patches` patches, `add(acc, k)` adding patch `k`'s;
    /// the first round is weighted around `reference` if given (otherwise plain); points
    /// without estimates keep `fallback`'s position.
    ///
    /// # Errors
    /// `add`'s errors; [`Error::DimensionMismatch`] if `reference` does not have one point
    /// per `fallback` point; [`Error::InvalidParameter`] for a scale that is not finite and
    /// positive.
    pub fn average(
        &self,
        n_patches: usize,
        fallback: &[Point3<T>],
        reference: Option<Vec<Point3<T>>>,
        add: impl Fn(&mut Accumulator<T>, usize) -> Result<()> + Sync,
    ) -> Result<Reconstruction<T>> {
        let Some(scale) = self.scale else { return self.round(n_patches, fallback, None, &add) };
        let mut out = self.round(n_patches, fallback, reference.map(|r| (r, scale)), &add)?;
        for _ in 0..self.rounds {
            out = self.round(n_patches, fallback, Some((out.points, scale)), &add)?;
        }
        Ok(out)
    }

    /// One weighted mean, robust around `reference` if given.
    fn round(
        &self,
        n_patches: usize,
        fallback: &[Point3<T>],
        reference: Option<(Vec<Point3<T>>, T)>,
        add: &(impl Fn(&mut Accumulator<T>, usize) -> Result<()> + Sync),
    ) -> Result<Reconstruction<T>> {
        let mut template = Accumulator::new(fallback.len(), self.weighting)?;
        if let Some((points, scale)) = reference {
            template = template.with_reference(points, scale)?;
        }
        // Blocks record their estimates in parallel; each is summed into the total in
        // block order as soon as it is done, so memory is in one wave of blocks, not in
        // blocks times points, and the sums are those of adding every patch in order.
        // Merged blocks go back to a pool, emptied: their buffers serve the next blocks
        // instead of growing fresh ones for every block.
        let recorder = template.recorder();
        let pool = std::sync::Mutex::new(Vec::new());
        let mut total = template;
        fold_blocks(
            n_patches,
            PATCH_BLOCK,
            |range| -> Result<Accumulator<T>> {
                let pooled = pool.lock().ok().and_then(|mut p| p.pop());
                let mut block = pooled.unwrap_or_else(|| recorder.clone());
                for k in range {
                    add(&mut block, k)?;
                }
                Ok(block)
            },
            |block| {
                let mut block = block?;
                total.merge(&block)?;
                if let Some(recorded) = &mut block.recorded {
                    recorded.clear();
                }
                if let Ok(mut p) = pool.lock() {
                    p.push(block);
                }
                Ok(())
            },
        )?;
        total.finish_with(fallback)
    }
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
        let plain = RobustMean { weighting: Weighting::Uniform, scale: None, rounds: 2 };
        let robust = RobustMean { scale: Some(0.5), ..plain };
        let point = patches[0].indices[0];
        let (p, r) = (
            plain.average(patches.len(), cloud.points(), None, add).unwrap(),
            robust.average(patches.len(), cloud.points(), None, add).unwrap(),
        );
        assert!(p.points[point].z.abs() > 0.1, "the plain mean follows the outlier: {}", p.points[point].z);
        assert!(r.points[point].z.abs() < 1e-6, "the robust mean does not: {}", r.points[point].z);
        assert_eq!(p.coverage, r.coverage);
        // A reference given up front weights the first round around it.
        let far = vec![Point3::new(0.0, 0.0, 100.0); cloud.n_points()];
        assert!(robust.average(patches.len(), cloud.points(), Some(far[..3].to_vec()), add).is_err());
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
        let all = mean.average(patches.len(), cloud.points(), None, add).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let one = pool.install(|| mean.average(patches.len(), cloud.points(), None, add).unwrap());
        assert_eq!(all, one);
    }
}
