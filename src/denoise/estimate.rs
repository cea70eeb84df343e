//! The estimates a run fixes before coding: the input's spacing, its noise level and the
//! patch radii.

use super::params::{DenoiseParams, NoiseChoice, PatchPursuit, RadiusChoice};
use super::units::NoiseLevel;
use crate::basis::AnyBasis;
use crate::dictionary::{BasisDictionary, ContinuousDictionary};
use crate::error::{Error, Result};
use crate::geometry::{fit_frame, split_local, Neighbourhood, NormalOrientation, Patch, PatchExtractor};
use crate::geometry::{PatchParams, PointCloud, Spacing};
use crate::pursuit::Pursuit;
use crate::support::parallel::map;
use nalgebra::{DMatrix, DVector, Point2};

/// Patch sizes (points per patch) the radius cross-validation compares.
pub(crate) const RADIUS_CANDIDATES: [usize; 8] = [16, 24, 36, 48, 64, 80, 100, 130];

/// Smallest radius the cross-validation considers, in units of the noise level: a ball
/// narrower than `±3σ` along the normal clips the noise distribution, which shrinks the
/// apparent residuals and would make tiny patches win.
const MIN_RADIUS_IN_SIGMAS: f64 = 3.0;

/// Patches the cross-validation scores per candidate radius.
pub(crate) const RADIUS_PATCHES: usize = 300;

/// The seed (xor the run's) of the radius cross-validation's centres.
pub(crate) const RADIUS_SEED: u64 = 0x7261_6469_7573;

/// Centres the noise estimate fits.
pub(crate) const NOISE_PATCHES: usize = 1000;

/// The seed (xor the run's) of the noise estimate's centres.
pub(crate) const NOISE_SEED: u64 = 0x006e_6f69_7365;

/// Points per patch of the noise estimate when the radius is not fixed.
const NOISE_POINTS_PER_PATCH: usize = 100;

/// What a run fixes before coding.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Estimates {
    /// The input's point spacing (radii, relaxation range).
    pub(crate) spacing: Spacing<f64>,
    /// The noise level.
    pub(crate) noise: NoiseLevel,
    /// The first pass's patch radius.
    pub(crate) radius: f64,
    /// The later passes' patch radius (`None` with one pass).
    pub(crate) refine_radius: Option<f64>,
}

impl Estimates {
    /// The spacing, then the noise at the first pass's radius (100 points per patch when
    /// that is cross-validated), then the cross-validated radii knowing the noise.
    pub(crate) fn measure(params: &DenoiseParams, cloud: &PointCloud<f64>) -> Result<Self> {
        let spacing = cloud.spacing()?;
        let (noise, probe) = Self::noise(params, cloud, &spacing)?;
        // The cross-validation's dictionary is built only if a radius is cross-validated.
        let cross_validated = || RadiusSelection::new(params)?.select(cloud, &spacing, noise);
        let radius = match params.radius {
            RadiusChoice::CrossValidated => cross_validated()?,
            RadiusChoice::PointsPerPatch(_) | RadiusChoice::Fixed(_) => probe,
        };
        let refine_radius = match (params.passes, params.refine_radius) {
            (1, _) => None,
            (_, RadiusChoice::CrossValidated) if params.radius == RadiusChoice::CrossValidated => {
                Some(radius)
            }
            (_, RadiusChoice::CrossValidated) => Some(cross_validated()?),
            (_, RadiusChoice::PointsPerPatch(n)) => Some(spacing.radius_for_points(n)?),
            (_, RadiusChoice::Fixed(r)) => Some(r),
        };
        Ok(Self { spacing, noise, radius, refine_radius })
    }

    /// The first pass's radius when it is not cross-validated, else the noise estimate's
    /// (100 points per patch).
    pub(crate) fn probe(params: &DenoiseParams, spacing: &Spacing<f64>) -> Result<f64> {
        match params.radius {
            RadiusChoice::Fixed(r) => Ok(r),
            RadiusChoice::PointsPerPatch(n) => spacing.radius_for_points(n),
            RadiusChoice::CrossValidated => spacing.radius_for_points(NOISE_POINTS_PER_PATCH),
        }
    }

    /// Whether `params` cross-validate a radius (the first pass's or the later passes').
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn cross_validates(params: &DenoiseParams) -> bool {
        params.radius == RadiusChoice::CrossValidated
            || params.passes > 1 && params.refine_radius == RadiusChoice::CrossValidated
    }

    /// The noise level of `params` (estimated unless fixed) and the first pass's radius
    /// when it is not cross-validated (the probe radius of the estimate otherwise).
    pub(crate) fn noise(
        params: &DenoiseParams,
        cloud: &PointCloud<f64>,
        spacing: &Spacing<f64>,
    ) -> Result<(NoiseLevel, f64)> {
        let probe = Self::probe(params, spacing)?;
        let noise = NoiseLevel::in_cloud_units(match params.noise {
            NoiseChoice::Fixed(s) => s,
            // Euclidean balls: geodesic ones shrink with the noise and clip it (measured on
            // the bunny: 0.0103 / 0.0190 / 0.0258 for 0.01 / 0.02 / 0.03, worse scores).
            NoiseChoice::Automatic => estimate_noise(cloud, probe, Neighbourhood::Euclidean, params.seed)?,
        });
        Ok((noise, probe))
    }
}

/// The radius cross-validation of a parameter set: the axiomatic dictionary of its basis
/// (at most `n_atoms` functions), its pursuit and seed.
pub(crate) struct RadiusSelection<'a> {
    dictionary: BasisDictionary<f64, AnyBasis>,
    pursuit: &'a PatchPursuit,
    seed: u64,
}

impl<'a> RadiusSelection<'a> {
    pub(crate) fn new(params: &'a DenoiseParams) -> Result<Self> {
        let basis = AnyBasis::new(params.basis)?;
        let n_atoms = params.n_atoms.min(crate::basis::Basis::<f64>::n_functions(&basis));
        let mut dictionary = BasisDictionary::identity(basis, n_atoms)?;
        dictionary.normalize()?;
        Ok(Self { dictionary, pursuit: &params.pursuit, seed: params.seed })
    }

    /// The candidate radius with the least held-out prediction error (see
    /// [`Denoiser::select_radius`](super::Denoiser::select_radius)).
    pub(crate) fn select(
        &self,
        cloud: &PointCloud<f64>,
        spacing: &Spacing<f64>,
        noise: NoiseLevel,
    ) -> Result<f64> {
        let centres = cloud.sample_by_position(RADIUS_PATCHES, self.seed ^ RADIUS_SEED);
        let fold_seed = self.seed ^ 0x666f_6c64;
        let folds: Vec<u8> = cloud.position_keys(fold_seed).into_iter().map(|k| (k & 1) as u8).collect();
        let smallest = noise.times(MIN_RADIUS_IN_SIGMAS);
        let largest = RADIUS_CANDIDATES[RADIUS_CANDIDATES.len() - 1];
        let mut best: Option<(f64, f64)> = None;
        for &n in &RADIUS_CANDIDATES {
            let radius = spacing.radius_for_points(n)?;
            if radius < smallest && n != largest {
                continue;
            }
            let pursuit = self.pursuit.for_patches(noise, radius)?;
            let patches =
                PatchExtractor::new(PatchParams::with_radius(radius))?.extract_at(cloud, &centres)?;
            let Some(score) =
                self.held_out_error(cloud.points(), &folds, &patches.patches, pursuit.as_ref(), radius)?
            else {
                continue;
            };
            if best.is_none_or(|(s, _)| score < s) {
                best = Some((score, radius));
            }
        }
        best.map(|(_, r)| r).ok_or(Error::Empty { what: "patches for radius selection" })
    }

    /// Mean squared prediction error (cloud units) of two-fold fits over `patches`: each
    /// half (by `folds`, from the points' position keys, so exact duplicates fall in the same
    /// half and the split does not depend on the point order) gets its own frame and code,
    /// scored at the other half.
    fn held_out_error(
        &self,
        points: &[nalgebra::Point3<f64>],
        folds: &[u8],
        patches: &[Patch<f64>],
        pursuit: &dyn Pursuit<f64>,
        radius: f64,
    ) -> Result<Option<f64>> {
        // Each patch's squared errors in parallel, summed in patch order (the same sum as
        // one loop over the patches).
        let terms = map(patches, |patch| -> Result<Vec<f64>> {
            let mut terms = Vec::new();
            for fold in 0..2 {
                // The held-out half must not shape the frame either: refit it on the
                // training half, or small patches would look better than they are.
                let (train, test): (Vec<usize>, Vec<usize>) =
                    patch.indices.iter().partition(|&&i| folds[i] == fold);
                if train.len() < 6 || test.is_empty() {
                    continue;
                }
                let centre = points[patch.centre];
                let Ok(frame) = fit_frame(points, &train, &centre, radius, Some(&NormalOrientation::Convex))
                else {
                    continue;
                };
                let local = |idx: &[usize]| -> (Vec<Point2<f64>>, DVector<f64>) {
                    let (grid, heights): (Vec<_>, Vec<_>) =
                        idx.iter().map(|&i| split_local(&frame, &points[i])).unzip();
                    (grid, DVector::from_vec(heights))
                };
                let (grid, signal) = local(&train);
                let (held_out, truth) = local(&test);
                let code = pursuit.encode(&self.dictionary.sample(&grid)?, &signal)?;
                let predicted = self.dictionary.synthesize(&held_out, &code)?;
                terms.extend(truth.iter().zip(predicted.iter()).map(|(t, w)| ((t - w) * radius).powi(2)));
            }
            Ok(terms)
        });
        let (mut error, mut count) = (0.0, 0usize);
        for patch_terms in terms {
            for term in patch_terms? {
                error += term;
                count += 1;
            }
        }
        Ok((count > 0).then(|| error / count as f64))
    }
}

/// Estimates the noise standard deviation of a sampled surface, in the cloud's units.
///
/// Around up to 1,000 centres chosen by their position keys under `seed`
/// ([`PointCloud::sample_by_position`], so the estimate does not depend on the point
/// order), in patches of radius `radius` formed by
/// `neighbourhood` (geodesic patches do not mix the two sides of a thin part, whose
/// distance would read as noise, but they shrink with the noise and clip it: the
/// [`Denoiser`](super::Denoiser) uses Euclidean ones), a quadratic height field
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
    let centres = cloud.sample_by_position(NOISE_PATCHES, seed ^ NOISE_SEED);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PointCloud;
    use crate::support::rng::Rng;
    use nalgebra::Point3;

    /// A plane with Gaussian noise of standard deviation `sigma` along its normal.
    fn noisy_plane(sigma: f64) -> PointCloud<f64> {
        let mut rng = Rng::new(5);
        let points = (0..6000)
            .map(|_| Point3::new(rng.uniform_in(0.0, 4.0), rng.uniform_in(0.0, 4.0), sigma * rng.normal()))
            .collect();
        PointCloud::new(points).unwrap()
    }

    #[test]
    fn the_noise_estimate_finds_the_noise_of_a_plane() {
        let cloud = noisy_plane(0.01);
        let radius = cloud.spacing().unwrap().radius_for_points(100).unwrap();
        let sigma = estimate_noise(&cloud, radius, Neighbourhood::Euclidean, 0).unwrap();
        assert!((sigma / 0.01 - 1.0).abs() < 0.1, "{sigma}");
        assert!(estimate_noise(&cloud, -1.0, Neighbourhood::Euclidean, 0).is_err());
    }

    #[test]
    fn given_choices_are_kept_and_radii_respect_the_noise_floor() {
        let cloud = noisy_plane(0.02);
        let fixed = DenoiseParams {
            radius: RadiusChoice::Fixed(0.3),
            refine_radius: RadiusChoice::PointsPerPatch(50),
            noise: NoiseChoice::Fixed(0.02),
            ..Default::default()
        };
        let e = Estimates::measure(&fixed, &cloud).unwrap();
        assert_eq!((e.radius.to_bits(), e.noise.cloud().to_bits()), (0.3f64.to_bits(), 0.02f64.to_bits()));
        assert_eq!(e.refine_radius, Some(e.spacing.radius_for_points(50).unwrap()));
        let one_pass = Estimates::measure(&DenoiseParams { passes: 1, ..fixed }, &cloud).unwrap();
        assert_eq!(one_pass.refine_radius, None);
        // Cross-validated at a large noise level: never below 3σ.
        let cv = DenoiseParams {
            radius: RadiusChoice::CrossValidated,
            noise: NoiseChoice::Fixed(0.1),
            ..Default::default()
        };
        let e = Estimates::measure(&cv, &cloud).unwrap();
        assert!(e.radius >= 0.3, "{}", e.radius);
        assert_eq!(e.refine_radius, Some(e.radius), "both passes share one cross-validation");
    }
}
