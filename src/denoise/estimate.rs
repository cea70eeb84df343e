//! The estimates a run fixes before coding: the input's spacing, its noise level and the
//! patch radii.

use super::noise::noise_of;
use super::params::{DenoiseParams, NoiseChoice, PatchPursuit, RadiusChoice};
use super::units::NoiseLevel;
use crate::basis::AnyBasis;
use crate::dictionary::{BasisDictionary, ContinuousDictionary};
use crate::error::{Error, Result};
use crate::geometry::{fit_frame, split_local, NormalOrientation, Patch, PatchExtractor};
use crate::geometry::{PatchParams, PointCloud, Spacing};
use crate::pursuit::Pursuit;
use crate::support::parallel::map;
use nalgebra::{DVector, Point2};

/// Patch sizes (points per patch) the radius cross-validation compares.
pub(crate) const RADIUS_CANDIDATES: [usize; 8] = [16, 24, 36, 48, 64, 80, 100, 130];

/// Smallest radius the cross-validation considers, in units of the noise level: a ball
/// narrower than `±3σ` along the normal clips the noise distribution, which shrinks the
/// apparent residuals and would make tiny patches win. Candidates below it are raised to
/// it (so the floor itself competes), up to the largest candidate.
const MIN_RADIUS_IN_SIGMAS: f64 = 3.0;

/// Patches the cross-validation scores per candidate radius.
pub(crate) const RADIUS_PATCHES: usize = 300;

/// The seed (xor the run's) of the radius cross-validation's centres.
pub(crate) const RADIUS_SEED: u64 = 0x7261_6469_7573;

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
    /// The spacing, then the noise level, then the radii knowing the noise.
    pub(crate) fn measure(params: &DenoiseParams, cloud: &PointCloud<f64>) -> Result<Self> {
        let spacing = cloud.spacing()?;
        let noise = Self::noise(params, cloud, &spacing)?;
        Self::with_noise(params, cloud, spacing, noise)
    }

    /// The radii of `params` on `cloud` of `spacing` at noise level `noise` (cross-validated
    /// where asked), with the spacing and the noise.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a radius too small for the noise level; the
    /// cross-validation's errors.
    pub(crate) fn with_noise(
        params: &DenoiseParams,
        cloud: &PointCloud<f64>,
        spacing: Spacing<f64>,
        noise: NoiseLevel,
    ) -> Result<Self> {
        // The cross-validation's dictionary is built only if a radius is cross-validated.
        let cross_validated = || RadiusSelection::new(params)?.select(cloud, &spacing, noise);
        let radius = match params.radius {
            RadiusChoice::CrossValidated => cross_validated()?,
            RadiusChoice::PointsPerPatch(n) => spacing.radius_for_points(n)?,
            RadiusChoice::Fixed(r) => r,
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
        for r in std::iter::once(radius).chain(refine_radius) {
            if !(noise.cloud() / r).is_finite() {
                return Err(Error::invalid(
                    "radius",
                    r,
                    "is too small for the noise level (σ / radius overflows)",
                ));
            }
        }
        Ok(Self { spacing, noise, radius, refine_radius })
    }

    /// Whether `params` cross-validate a radius (the first pass's or the later passes').
    #[cfg_attr(not(feature = "io"), allow(dead_code))]
    pub(crate) fn cross_validates(params: &DenoiseParams) -> bool {
        params.radius == RadiusChoice::CrossValidated
            || params.passes > 1 && params.refine_radius == RadiusChoice::CrossValidated
    }

    /// The noise level of `params`: estimated ([`noise_of`]) unless fixed.
    pub(crate) fn noise(
        params: &DenoiseParams,
        cloud: &PointCloud<f64>,
        spacing: &Spacing<f64>,
    ) -> Result<NoiseLevel> {
        Ok(NoiseLevel::in_cloud_units(match params.noise {
            NoiseChoice::Fixed(s) => s,
            NoiseChoice::Automatic => noise_of(cloud, spacing, params.seed)?,
        }))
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
        let widest = spacing.radius_for_points(RADIUS_CANDIDATES[RADIUS_CANDIDATES.len() - 1])?;
        let smallest = noise.times(MIN_RADIUS_IN_SIGMAS).min(widest);
        let mut best: Option<(f64, f64)> = None;
        let mut previous = None;
        for &n in &RADIUS_CANDIDATES {
            let radius = spacing.radius_for_points(n)?.max(smallest);
            if previous == Some(radius) {
                continue;
            }
            previous = Some(radius);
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
        let sigma = super::super::estimate_noise(&cloud, 0).unwrap();
        assert!((sigma / 0.01 - 1.0).abs() < 0.1, "{sigma}");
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
