//! The automatic noise estimate: the floor of the local residual scales, calibrated on a
//! simulated noisy plane.
//!
//! Around up to [`NOISE_PATCHES`] centres chosen by their position keys, a quadratic
//! height field is fitted by least squares to the points of a Euclidean ball, in the
//! ball's PCA frame; the ball's *scale* is its median absolute residual. Surface detail
//! the quadratic does not follow (creases, thin parts, strong curvature) only adds to a
//! ball's scale, so the estimate reads the low tail of the scales, their
//! [`SCALE_QUANTILE`] quantile. The value that quantile takes on pure noise depends on
//! how many points each ball holds (the fit's degrees of freedom, the quantile's own
//! spread) and on the ball's radius in units of σ (a small ball clips the noise), so it is
//! calibrated by a seeded simulation: the same fit on balls of a noisy plane with the same
//! point counts and the same radius in units of σ. The ball radius follows the estimate:
//! [`BALL_SIGMAS`] σ, never below the radius of [`MIN_BALL_POINTS`] points (nor above that
//! of [`MAX_BALL_POINTS`]), iterated from that smallest radius up until the radius and the
//! estimate settle: where several radii are consistent (a thin part, whose two sides a
//! wide ball reads as noise), the search stops at the smallest. After the first step each
//! ball keeps only its centre's sheet (`geometry::sheet`), at the estimate before. The
//! sampling density enters only through
//! the points per ball, which the calibration matches, so the estimate holds on dense,
//! sparse and unevenly sampled clouds alike (`examples/bench_noise.rs`).

use crate::error::{Error, Result};
use crate::geometry::{centre_sheet, fit_frame, least_squares_quadratic, split_local, PointCloud, Spacing};
use crate::support::parallel::{map, map_indices};
use crate::support::rng::{hash_key, Rng};
use nalgebra::Point3;

/// Centres the noise estimate fits.
pub(crate) const NOISE_PATCHES: usize = 1000;

/// The seed (xor the run's) of the noise estimate's centres.
pub(crate) const NOISE_SEED: u64 = 0x006e_6f69_7365;

/// The quantile of the balls' scales the estimate reads: balls on detail the quadratic
/// misses score high, so a low quantile reads the noise where the surface is smooth.
pub(crate) const SCALE_QUANTILE: f64 = 0.1;

/// The ball radius in units of the estimated σ: the balls hold the noise's ±3σ.
pub(crate) const BALL_SIGMAS: f64 = 3.0;

/// Points the smallest ball holds on a locally uniform sampling.
pub(crate) const MIN_BALL_POINTS: usize = 16;

/// Points the widest ball holds on a locally uniform sampling: a bound on the search's
/// cost where the estimate keeps growing with the radius (a cloud that fills a volume
/// rather than a surface).
const MAX_BALL_POINTS: usize = 2000;

/// Points a ball needs for its fit (six parameters).
const FIT_POINTS: usize = 10;

/// The radius has settled when a step changes it by at most this fraction.
const SETTLED: f64 = 0.02;

/// Steps of the radius iteration at most.
const MAX_STEPS: usize = 12;

/// Steps of the calibration's fixed point `σ = m / g(r / σ)` per radius.
const CALIBRATION_STEPS: usize = 3;

/// The seed of the calibration's simulated plane.
const CALIBRATION_SEED: u64 = 0x0063_616c_6962;

/// The iteration over ball radii: [`radius`](Self::radius) is the radius the next
/// [`step`](Self::step) reads around the centres, so a caller can make sure its cloud
/// holds those balls (the streamed plan gathers them) before each step.
#[derive(Debug, Clone)]
pub(crate) struct NoiseSearch {
    seed: u64,
    floor: f64,
    ceiling: f64,
    radius: f64,
    sigma: Option<f64>,
    steps: usize,
    /// The centres, chosen on the first step's cloud.
    centres: Vec<Point3<f64>>,
}

impl NoiseSearch {
    /// The search on a cloud of `spacing`, its centres drawn under `seed`.
    pub(crate) fn new(spacing: &Spacing<f64>, seed: u64) -> Result<Self> {
        Ok(Self {
            seed,
            floor: spacing.radius_for_points(MIN_BALL_POINTS)?,
            ceiling: spacing.radius_for_points(MAX_BALL_POINTS)?,
            radius: spacing.radius_for_points(MIN_BALL_POINTS)?,
            sigma: None,
            steps: 0,
            centres: Vec::new(),
        })
    }

    /// The ball radius the next step reads.
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn radius(&self) -> f64 {
        self.radius
    }

    /// One step at [`radius`](Self::radius): the estimate once the radius has settled,
    /// `None` while it moves. `cloud` must hold every point within the radius of the
    /// centres (the `NOISE_PATCHES` smallest position keys under the seed, chosen on the
    /// first step's cloud).
    ///
    /// # Errors
    /// [`Error::Empty`] if no ball has enough points for the fit.
    pub(crate) fn step(&mut self, cloud: &PointCloud<f64>) -> Result<Option<f64>> {
        let points = cloud.points();
        if self.steps == 0 {
            let chosen = cloud.sample_by_position(NOISE_PATCHES, self.seed ^ NOISE_SEED);
            self.centres = chosen.into_iter().map(|i| points[i]).collect();
        }
        let radius = self.radius;
        // After the first step, each ball keeps its centre's sheet at the last estimate.
        let sheet = self.sigma;
        let balls = map(&self.centres, |centre| {
            let ball = cloud.within(centre, radius);
            Some((ball_scale(points, &ball, centre, radius, sheet)?, ball.len()))
        });
        let (scales, counts): (Vec<f64>, Vec<usize>) = balls.into_iter().flatten().unzip();
        if scales.is_empty() {
            return Err(Error::Empty { what: "balls with enough points to estimate the noise" });
        }
        let measured = quantile(scales);
        // σ = m / g(r / σ), from the Gaussian's median absolute deviation.
        let mut sigma = self.sigma.unwrap_or(1.4826 * measured);
        for _ in 0..CALIBRATION_STEPS {
            if !(sigma > 0.0 && sigma.is_finite()) {
                break;
            }
            let calibration = simulated_quantile(radius / sigma, &counts, sheet.is_some(), self.seed);
            if calibration > 0.0 {
                sigma = measured / calibration;
            }
        }
        let previous = self.sigma.replace(sigma);
        self.steps += 1;
        let next = (BALL_SIGMAS * sigma).clamp(self.floor, self.ceiling);
        // Settled once a step that kept the centres' sheets (in the band of the estimate
        // before) left the radius and the estimate in place.
        let still = |a: f64, b: f64| (a - b).abs() <= SETTLED * b;
        let settled = previous.is_some_and(|p| still(sigma, p)) && still(next, radius) || !next.is_finite();
        if settled || self.steps >= MAX_STEPS {
            return Ok(Some(sigma));
        }
        self.radius = next;
        Ok(None)
    }
}

/// Estimates the noise standard deviation of a sampled surface, in the cloud's units: the
/// calibrated floor of the local residual scales (module `noise`), around up to 1,000
/// centres chosen by their position keys under `seed`
/// ([`PointCloud::sample_by_position`], so the estimate does not depend on the point
/// order). Robust to outliers, duplicates and the sampling density; where most of the
/// surface has detail finer than about three σ (thin tubes, dense creases) it reads high.
///
/// # Errors
/// [`Error::Empty`] if the cloud is too small to measure its spacing or no ball has enough
/// points for the fit.
pub fn estimate_noise(cloud: &PointCloud<f64>, seed: u64) -> Result<f64> {
    noise_of(cloud, &cloud.spacing()?, seed)
}

/// [`estimate_noise`] with the cloud's spacing known.
pub(crate) fn noise_of(cloud: &PointCloud<f64>, spacing: &Spacing<f64>, seed: u64) -> Result<f64> {
    let mut search = NoiseSearch::new(spacing, seed)?;
    loop {
        if let Some(sigma) = search.step(cloud)? {
            return Ok(sigma);
        }
    }
}

/// The [`SCALE_QUANTILE`] quantile of `values` (not empty).
fn quantile(mut values: Vec<f64>) -> f64 {
    let k = ((values.len() - 1) as f64 * SCALE_QUANTILE).round() as usize;
    *values.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The median absolute residual of a least-squares quadratic height field fitted to the
/// points `ball` of `points` in their PCA frame at `centre`, in the cloud's units; `None`
/// for fewer than [`FIT_POINTS`] points or a degenerate ball. Given a noise level `sheet`
/// (cloud units), only the points of the centre's sheet count ([`centre_sheet`]: a ball
/// across a thin part would read the gap as noise).
fn ball_scale(
    points: &[Point3<f64>],
    ball: &[usize],
    centre: &Point3<f64>,
    radius: f64,
    sheet: Option<f64>,
) -> Option<f64> {
    if ball.len() < FIT_POINTS {
        return None;
    }
    let frame = fit_frame(points, ball, centre, radius, None).ok()?;
    let mut local: Vec<(f64, f64, f64)> = ball
        .iter()
        .map(|&i| {
            let (g, w) = split_local(&frame, &points[i]);
            (g.x, g.y, w)
        })
        .collect();
    let at_centre = ball.iter().position(|&i| points[i] == *centre);
    if let Some(keep) = sheet.zip(at_centre).and_then(|(sigma, at)| centre_sheet(&local, at, sigma / radius))
    {
        let mut kept = keep.iter();
        local.retain(|_| *kept.next().unwrap_or(&true));
        if local.len() < FIT_POINTS {
            return None;
        }
    }
    let fit = least_squares_quadratic(&local)?;
    let mut residuals: Vec<f64> = local.iter().map(|&(u, v, w)| (w - fit.at(u, v)).abs() * radius).collect();
    let k = residuals.len() / 2;
    Some(*residuals.select_nth_unstable_by(k, f64::total_cmp).1)
}

/// The [`SCALE_QUANTILE`] quantile of the scales of balls of radius `a` centred on points
/// of a plane with unit Gaussian noise, ball `j` holding `counts[j]` points (seeded per
/// ball, so every call draws the same deviates); `sheet`: each ball keeps its centre's
/// sheet, as the measured balls do once the estimate is known.
fn simulated_quantile(a: f64, counts: &[usize], sheet: bool, seed: u64) -> f64 {
    let unit = sheet.then_some(1.0);
    let scales = map_indices(counts.len(), |j| {
        let mut rng = Rng::new(hash_key(seed ^ CALIBRATION_SEED, &[j as u64]));
        let points = noisy_plane_ball(a, counts[j], &mut rng)?;
        let ball: Vec<usize> = (0..points.len()).collect();
        ball_scale(&points, &ball, &points[0], a, unit)
    });
    let scales: Vec<f64> = scales.into_iter().flatten().collect();
    if scales.is_empty() {
        return 0.0;
    }
    quantile(scales)
}

/// `count` points of the ball of radius `a` around a point of the plane `z = 0` with unit
/// Gaussian noise along `z` (uniform density along the plane): the centre first. `None` if
/// the ball is too narrow to fill in a bounded number of draws.
fn noisy_plane_ball(a: f64, count: usize, rng: &mut Rng) -> Option<Vec<Point3<f64>>> {
    let centre = Point3::new(0.0, 0.0, rng.normal());
    let mut points = vec![centre];
    let mut draws = 0usize;
    while points.len() < count {
        draws += 1;
        if draws > 1000 * count {
            return None;
        }
        let rho = a * rng.uniform().sqrt();
        let angle = std::f64::consts::TAU * rng.uniform();
        let p = Point3::new(rho * angle.cos(), rho * angle.sin(), rng.normal());
        if (p - centre).norm_squared() < a * a {
            points.push(p);
        }
    }
    Some(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tools::synthetic::{add_noise, BumpySphere};

    /// Within 10% on the bumpy sphere at three noise levels and two densities ten times
    /// apart: the estimate does not follow the sampling density.
    #[test]
    fn the_estimate_holds_across_noise_levels_and_densities() {
        for n in [8_000, 80_000] {
            for sigma in [0.005, 0.01, 0.02] {
                let cloud = PointCloud::new(add_noise(&BumpySphere.sample(n, 3), sigma, 4)).unwrap();
                let estimate = estimate_noise(&cloud, 0).unwrap();
                assert!((estimate / sigma - 1.0).abs() < 0.1, "{n} points, σ {sigma}: {estimate}");
            }
        }
    }

    /// Two parallel sheets ten σ apart, closer than a 100-point ball: a ball that spans
    /// both reads the gap as noise (the search started there used to settle at 9.5σ), the
    /// search from the smallest ball finds the noise.
    #[test]
    fn two_close_sheets_are_not_read_as_noise() {
        let (gap, sigma) = (0.05, 0.005);
        let mut rng = Rng::new(8);
        let points = (0..5000)
            .map(|i| {
                let height = if i % 2 == 0 { 0.0 } else { gap };
                Point3::new(rng.uniform(), rng.uniform(), height + sigma * rng.normal())
            })
            .collect();
        let estimate = estimate_noise(&PointCloud::new(points).unwrap(), 0).unwrap();
        assert!((estimate / sigma - 1.0).abs() < 0.15, "{estimate}");
    }

    /// A cloud that fills a cube has no surface: the estimate follows the ball's size, and
    /// the search still ends in a bounded number of steps with a finite value, its balls
    /// never wider than the cap.
    #[test]
    fn a_volume_gets_a_finite_estimate_in_bounded_steps() {
        let mut rng = Rng::new(6);
        let points = (0..20_000).map(|_| Point3::new(rng.uniform(), rng.uniform(), rng.uniform())).collect();
        let cloud = PointCloud::new(points).unwrap();
        let spacing = cloud.spacing().unwrap();
        let mut search = NoiseSearch::new(&spacing, 0).unwrap();
        let ceiling = spacing.radius_for_points(MAX_BALL_POINTS).unwrap();
        let sigma = loop {
            assert!(search.radius() <= ceiling);
            if let Some(sigma) = search.step(&cloud).unwrap() {
                break sigma;
            }
        };
        assert!(search.steps <= MAX_STEPS);
        // About a third of the ball it settled in: the volume reads as noise.
        assert!(sigma.is_finite() && sigma > 0.05, "{sigma}");
    }

    /// The calibration is the estimator itself on simulated balls: a plane's noise comes
    /// back, and a ball too narrow to fill gives no scale rather than a hang.
    #[test]
    fn the_calibration_reads_the_plane_it_simulates() {
        let mut rng = Rng::new(1);
        assert!(noisy_plane_ball(1e-9, 20, &mut rng).is_none());
        let counts = vec![40; 400];
        let wide = simulated_quantile(30.0, &counts, false, 0);
        let narrow = simulated_quantile(1.5, &counts, false, 0);
        // The 10% quantile of the median |r| of 40 unit Gaussian residuals: below the
        // Gaussian's 0.674, and clipped further by a narrow ball.
        assert!(wide > 0.45 && wide < 0.674, "{wide}");
        assert!(narrow < 0.8 * wide, "{narrow} vs {wide}");
    }
}
