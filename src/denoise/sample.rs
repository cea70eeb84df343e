//! Plans from a bounded sample: the [`DenoisePlan`] of a cloud that is not in memory,
//! equal to the one [`Denoiser::plan`] measures on the whole cloud, read from the few
//! neighbourhoods the plan looks at.
//!
//! Every estimate of a plan reads the cloud only around centres chosen by their position
//! keys ([`PointCloud::sample_by_position`]): the spacing the 8 nearest neighbours of
//! 10,000 points, the noise estimate Euclidean balls around 1,000 (at each radius its
//! search reads, `noise::NoiseSearch`), the radius
//! cross-validation Euclidean balls around 300, the learner geodesic patches around
//! `training_patches` (which the points within two radii of each centre determine, see
//! `PatchExtractor::extract_at`). So a plan streams the cloud a few times: once to choose
//! the centres (the smallest keys, kept in bounded heaps), then to gather the balls around
//! them in stages (the spacing first, as the radii follow from it; the spacing balls
//! widened until each holds its centre's 8 neighbours). The gathered points, sorted in the
//! cloud's spatial order, are a cloud on which every estimate reads exactly what it reads
//! on the whole cloud, and whose smallest keys are the whole cloud's: the same plan, bit
//! for bit, in memory proportional to the sample.

use super::estimate::{Estimates, RADIUS_CANDIDATES, RADIUS_PATCHES, RADIUS_SEED};
use super::noise::{NoiseSearch, NOISE_PATCHES, NOISE_SEED};
use super::params::{DictionaryChoice, NoiseChoice};
use super::tiled::DenoisePlan;
use super::units::NoiseLevel;
use super::{Denoiser, Progress, Timings, TRAINING_SEED};
use crate::error::Result;
use crate::geometry::{
    position_key, Neighbourhood, OrderKey, Patch, PointCloud, Spacing, RADIUS_NEIGHBOURS, SPACING_SAMPLE,
    SPACING_SEED,
};
use nalgebra::Point3;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::ops::ControlFlow;
use std::time::Instant;

/// A cloud that can be read point by point, as many times as needed.
pub(crate) trait PointStream {
    /// The low and high corners of the cloud's bounding box.
    fn bounds(&self) -> ([f64; 3], [f64; 3]);

    /// The number of points.
    fn n_points(&self) -> usize;

    /// Visits every point once, as its key in the cloud's spatial order (in any order).
    fn stream(&mut self, visit: &mut dyn FnMut(OrderKey)) -> Result<()>;
}

/// Training centres whose neighbourhoods are held at a time.
const TRAINING_GROUP: usize = 256;

/// Balls are gathered this much wider than asked, so that the rounding of a distance at
/// a ball's edge never leaves out a point an estimate reads.
const BALL_SLACK: f64 = 1e-6;

/// The noise estimate's balls are gathered this many times wider than its search reads.
const NOISE_BALL_MARGIN: f64 = 1.25;

/// The `count` points with the smallest position keys under `seed` (as
/// [`PointCloud::sample_by_position`], ties by the spatial order).
struct Selection {
    seed: u64,
    count: usize,
    heap: BinaryHeap<(u64, OrderKey)>,
}

impl Selection {
    fn new(count: usize, seed: u64) -> Self {
        Self { seed, count, heap: BinaryHeap::with_capacity(count.min(1 << 20) + 1) }
    }

    fn offer(&mut self, point: OrderKey) {
        if self.count == 0 {
            return;
        }
        let entry = (position_key(self.seed, point.point().coords.into()), point);
        if self.heap.len() < self.count {
            self.heap.push(entry);
        } else if self.heap.peek().is_some_and(|top| entry < *top) {
            self.heap.pop();
            self.heap.push(entry);
        }
    }

    fn centres(&self) -> Vec<Point3<f64>> {
        self.heap.iter().map(|(_, k)| k.point()).collect()
    }

    /// The chosen points in spatial order.
    fn keys(&self) -> Vec<OrderKey> {
        let mut keys: Vec<OrderKey> = self.heap.iter().map(|&(_, k)| k).collect();
        keys.sort_unstable();
        keys
    }
}

/// Every point within its ball's radius (widened by [`BALL_SLACK`]) of some ball's centre,
/// in spatial order, and the number of points in each ball.
fn gather(stream: &mut dyn PointStream, balls: &[(Point3<f64>, f64)]) -> Result<(Vec<OrderKey>, Vec<usize>)> {
    let (mut found, counts) = gather_groups(stream, balls, |_| 0, 1)?;
    Ok((found.pop().unwrap_or_default(), counts))
}

/// [`gather`] with the balls in `groups` groups (`group(j)` is ball `j`'s): the points of
/// each group's balls, each group's in spatial order.
fn gather_groups(
    stream: &mut dyn PointStream,
    balls: &[(Point3<f64>, f64)],
    group: impl Fn(usize) -> usize,
    groups: usize,
) -> Result<(Vec<Vec<OrderKey>>, Vec<usize>)> {
    let (low, high) = stream.bounds();
    let extent = (0..3).map(|a| high[a] - low[a]).fold(0.0, f64::max);
    let widest = balls.iter().map(|b| b.1).fold(0.0, f64::max) * (1.0 + BALL_SLACK);
    // Cells at least as wide as the widest ball (and at most 2^20 per side).
    let cell = match widest.max(extent / f64::from(1u32 << 20)) {
        c if c > 0.0 && c.is_finite() => c,
        _ => 1.0,
    };
    let cell_of = |p: &Point3<f64>| [0, 1, 2].map(|a| ((p[a] - low[a]) / cell).floor() as i64);
    let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    let mut near: HashSet<[i64; 3]> = HashSet::new();
    for (j, (centre, _)) in balls.iter().enumerate() {
        let c = cell_of(centre);
        cells.entry(c).or_default().push(j);
        for d in 0..27 {
            near.insert([c[0] + d % 3 - 1, c[1] + d / 3 % 3 - 1, c[2] + d / 9 - 1]);
        }
    }
    let mut counts = vec![0usize; balls.len()];
    let mut found = vec![Vec::new(); groups];
    let mut last_in = vec![None; groups];
    stream.stream(&mut |key| {
        let p = key.point();
        let c = cell_of(&p);
        if !near.contains(&c) {
            return;
        }
        for d in 0..27 {
            let Some(list) = cells.get(&[c[0] + d % 3 - 1, c[1] + d / 3 % 3 - 1, c[2] + d / 9 - 1]) else {
                continue;
            };
            for &j in list {
                let (centre, radius) = balls[j];
                let reach = radius * (1.0 + BALL_SLACK);
                if (p - centre).norm_squared() <= reach * reach {
                    counts[j] += 1;
                    // Once per group a point falls in.
                    let g = group(j);
                    if last_in[g] != Some(key) {
                        last_in[g] = Some(key);
                        found[g].push(key);
                    }
                }
            }
        }
    })?;
    for keys in &mut found {
        keys.sort_unstable();
        keys.dedup();
    }
    Ok((found, counts))
}

/// The noise estimate of the cloud `stream` reads (`noise::noise_of`, bit for bit), its
/// search stepped on `sample` (sorted keys) widened by the balls around `centres` at each
/// radius the search reads; returns the widened sample as a cloud, and the estimate.
fn noise_streamed(
    stream: &mut dyn PointStream,
    centres: &[Point3<f64>],
    spacing: &Spacing<f64>,
    seed: u64,
    mut sample: Vec<OrderKey>,
) -> Result<(PointCloud<f64>, f64)> {
    let mut search = NoiseSearch::new(spacing, seed)?;
    // The balls at `radius`, gathered wider than asked, so that a step rarely needs a new
    // pass: the widened sample as a cloud, and the radius gathered.
    let mut widen = |radius: f64, sample: &mut Vec<OrderKey>| -> Result<(PointCloud<f64>, f64)> {
        let reach = radius * NOISE_BALL_MARGIN;
        let balls: Vec<_> = centres.iter().map(|&c| (c, reach)).collect();
        *sample = merge(gather(stream, &balls)?.0, sample);
        Ok((cloud_of(sample)?, reach))
    };
    let (mut cloud, mut gathered) = widen(search.radius(), &mut sample)?;
    loop {
        if let Some(sigma) = search.step(&cloud)? {
            return Ok((cloud, sigma));
        }
        if search.radius() > gathered {
            (cloud, gathered) = widen(search.radius(), &mut sample)?;
        }
    }
}

/// The union of sorted key lists, sorted.
fn merge(mut a: Vec<OrderKey>, b: &[OrderKey]) -> Vec<OrderKey> {
    a.extend_from_slice(b);
    a.sort_unstable();
    a.dedup();
    a
}

/// The cloud of sorted keys.
fn cloud_of(keys: &[OrderKey]) -> Result<PointCloud<f64>> {
    PointCloud::new(keys.iter().map(OrderKey::point).collect())
}

impl Denoiser {
    /// The plan of the cloud `stream` reads ([`Denoiser::plan`] of it, bit for bit), from
    /// a bounded sample of it (module `sample`).
    pub(crate) fn plan_streamed(
        &self,
        stream: &mut dyn PointStream,
        progress: &mut dyn FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<DenoisePlan> {
        let start = Instant::now();
        let p = &self.params;
        let mut spaced = Selection::new(SPACING_SAMPLE, SPACING_SEED);
        let automatic = p.noise == NoiseChoice::Automatic;
        let mut noise = Selection::new(if automatic { NOISE_PATCHES } else { 0 }, p.seed ^ NOISE_SEED);
        let validated = Estimates::cross_validates(p);
        let mut radius = Selection::new(if validated { RADIUS_PATCHES } else { 0 }, p.seed ^ RADIUS_SEED);
        let learned = matches!(p.dictionary, DictionaryChoice::Learned);
        let count = if learned { p.training_patches } else { 0 };
        let mut training = Selection::new(count, p.seed ^ TRAINING_SEED);
        stream.stream(&mut |key| {
            for selection in [&mut spaced, &mut noise, &mut radius, &mut training] {
                selection.offer(key);
            }
        })?;
        let mut sample = self.spacing_sample(stream, &spaced.centres())?;
        let spacing = cloud_of(&sample)?.spacing()?;
        // The cross-validation's balls, then the noise estimate's at every radius its
        // search reads.
        if validated {
            let widest = spacing.radius_for_points(RADIUS_CANDIDATES[RADIUS_CANDIDATES.len() - 1])?;
            let balls: Vec<_> = radius.centres().into_iter().map(|c| (c, widest)).collect();
            sample = merge(gather(stream, &balls)?.0, &sample);
        }
        let (sample, sigma) = match p.noise {
            NoiseChoice::Fixed(sigma) => (cloud_of(&sample)?, sigma),
            NoiseChoice::Automatic => noise_streamed(stream, &noise.centres(), &spacing, p.seed, sample)?,
        };
        let estimates = Estimates::with_noise(p, &sample, spacing, NoiseLevel::in_cloud_units(sigma))?;
        let estimate = start.elapsed();
        let learn_start = Instant::now();
        let dictionary = if learned {
            let patches = self.training_patches(stream, &training.keys(), &estimates)?;
            Some(self.learn_on(&patches, &estimates, progress)?)
        } else {
            self.dictionary(&sample, &estimates, None, progress)?
        };
        let timings = Timings { estimate, learn: learn_start.elapsed(), ..Default::default() };
        Ok(DenoisePlan { estimates, dictionary, timings })
    }

    /// The first pass's patches around the training centres `keys` (in spatial order),
    /// extracted group by group of [`TRAINING_GROUP`] centres from the points within two
    /// radii of the group's centres (what a geodesic patch depends on): the patches of the
    /// whole cloud. One stream gathers every group's points (40 bytes each); the cloud and
    /// graph are built for one group at a time.
    fn training_patches(
        &self,
        stream: &mut dyn PointStream,
        keys: &[OrderKey],
        estimates: &Estimates,
    ) -> Result<Vec<Patch<f64>>> {
        let reach = match self.params.neighbourhood {
            Neighbourhood::Geodesic { .. } => 2.0 * estimates.radius,
            Neighbourhood::Euclidean => estimates.radius,
        };
        let balls: Vec<_> = keys.iter().map(|k| (k.point(), reach)).collect();
        let groups = keys.len().div_ceil(TRAINING_GROUP);
        let (samples, _) = gather_groups(stream, &balls, |j| j / TRAINING_GROUP, groups)?;
        let extractor = self.extractor(estimates.radius, estimates.noise)?;
        let mut patches = Vec::with_capacity(keys.len());
        for (sample, centres) in samples.into_iter().zip(keys.chunks(TRAINING_GROUP)) {
            let local: Vec<usize> = centres.iter().filter_map(|c| sample.binary_search(c).ok()).collect();
            patches.extend(extractor.extract_at(&cloud_of(&sample)?, &local)?.patches);
        }
        Ok(patches)
    }

    /// The points the spacing reads: balls around `centres` widened until each holds its
    /// centre's [`RADIUS_NEIGHBOURS`] nearest others (or the whole cloud).
    fn spacing_sample(&self, stream: &mut dyn PointStream, centres: &[Point3<f64>]) -> Result<Vec<OrderKey>> {
        let (low, high) = stream.bounds();
        let diagonal = (0..3).map(|a| (high[a] - low[a]).powi(2)).sum::<f64>().sqrt();
        let n = stream.n_points().max(1) as f64;
        // About three spacings of a surface filling the box's largest face.
        let extent = (0..3).map(|a| high[a] - low[a]).fold(0.0, f64::max);
        let mut radius = if extent > 0.0 { 3.0 * extent / n.sqrt() } else { 1.0 };
        let mut pending: Vec<Point3<f64>> = centres.to_vec();
        let mut sample = Vec::new();
        while !pending.is_empty() {
            let balls: Vec<_> = pending.iter().map(|&c| (c, radius)).collect();
            let (found, counts) = gather(stream, &balls)?;
            sample = merge(sample, &found);
            if radius > diagonal {
                break;
            }
            pending = pending
                .into_iter()
                .zip(counts)
                .filter(|&(_, k)| k <= RADIUS_NEIGHBOURS)
                .map(|(c, _)| c)
                .collect();
            radius *= 2.0;
        }
        Ok(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::denoise::DenoiseParams;
    use crate::tools::synthetic::{add_noise, BumpySphere};

    /// A cloud in memory read as a stream, in reverse input order, counting its passes.
    struct Streamed<'a> {
        cloud: &'a PointCloud<f64>,
        passes: usize,
    }

    impl PointStream for Streamed<'_> {
        fn bounds(&self) -> ([f64; 3], [f64; 3]) {
            self.cloud.bounding_box()
        }

        fn n_points(&self) -> usize {
            self.cloud.n_points()
        }

        fn stream(&mut self, visit: &mut dyn FnMut(OrderKey)) -> Result<()> {
            self.passes += 1;
            let bounds = self.bounds();
            for (i, p) in self.cloud.points().iter().enumerate().rev() {
                visit(OrderKey::new([p.x, p.y, p.z], bounds, i as u64));
            }
            Ok(())
        }
    }

    fn assert_same_plan(cloud: &PointCloud<f64>, params: DenoiseParams) {
        let denoiser = Denoiser::new(params).unwrap();
        let whole = denoiser.plan(cloud).unwrap();
        let mut stream = Streamed { cloud, passes: 0 };
        let streamed = denoiser.plan_streamed(&mut stream, &mut |_| ControlFlow::Continue(())).unwrap();
        let bits = |p: &DenoisePlan| {
            [p.noise(), p.radius(), p.refine_radius().unwrap_or(-1.0), p.spacing()].map(f64::to_bits)
        };
        assert_eq!(bits(&whole), bits(&streamed));
        let atoms = |p: &DenoisePlan| {
            p.dictionary().map(|d| d.coefficients().iter().map(|x| x.to_bits()).collect::<Vec<_>>())
        };
        assert_eq!(atoms(&whole), atoms(&streamed));
        assert!(stream.passes >= 3, "{} passes", stream.passes);
    }

    /// Far more points than the sample: the plan reads a small part of the cloud and finds
    /// the whole cloud's plan, bit for bit, for every estimate and a learned dictionary.
    #[test]
    fn a_streamed_plan_is_the_whole_clouds_plan() {
        let cloud = PointCloud::new(add_noise(&BumpySphere.sample(400_000, 4), 0.01, 5)).unwrap();
        let quick = DenoiseParams { training_patches: 400, learning_iterations: 2, ..Default::default() };
        assert_same_plan(&cloud, quick.clone());
        // Fixed choices read less, and a duplicate-heavy cloud of a few points reads it all.
        let fixed = DenoiseParams {
            noise: NoiseChoice::Fixed(0.01),
            radius: super::super::RadiusChoice::PointsPerPatch(40),
            dictionary: DictionaryChoice::Axiomatic,
            ..quick.clone()
        };
        assert_same_plan(&cloud, fixed);
        let few: Vec<_> = cloud.points()[..300].iter().flat_map(|&p| [p, p]).collect();
        assert_same_plan(&PointCloud::new(few).unwrap(), quick);
    }
}
