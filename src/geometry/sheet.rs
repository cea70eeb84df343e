//! One sheet per patch: the points of a neighbourhood that lie on its centre's own sheet.
//!
//! A ball around a point of a thin part (the two sides of a wall, a leg beside a leg) holds
//! points of two sheets, and a ball across a crease points of two faces. A patch whose
//! plain quadratic fits within [`SHEET_GATE`] σ² holds one sheet ([`centre_sheet_gated`]).
//! For the others ([`centre_sheet`]), a robust quadratic height field, started at the
//! centre's height and re-weighted by its residuals (Tukey's biweight), settles on the
//! centre's sheet; when at least [`SHEET_EVIDENCE`] of the points lie farther from it than
//! a band of [`SHEET_BAND`] noise levels, they belong to another sheet and leave the patch.
//! A single noisy sheet puts 0.27% of its points beyond the band, so its patches stay
//! whole, noise tails included.

use crate::scalar::{to_f64, Real};
use nalgebra::{Point2, SMatrix, SVector};

/// Half-width of the band of the centre's sheet, in noise levels: the biweight's cut-off
/// and the distance beyond which a point leaves the patch.
pub const SHEET_BAND: f64 = 3.0;

/// A patch holds another sheet when more than this share of its points lies beyond the
/// band (and at least [`SHEET_MIN_POINTS`]): Gaussian noise puts 0.27% of them there, so a
/// patch on one noisy sheet keeps every point, its noise tails included.
pub const SHEET_EVIDENCE: f64 = 0.05;

/// A patch whose plain least-squares quadratic leaves a mean squared residual within this
/// many σ² holds one sheet, and extraction skips the robust fit: a second sheet or face
/// raises it well above (two sheets five σ apart: to about 7σ²), and the averaging's fit
/// weight `min(1, σ²/mse)^8` makes patches above it count for little as they are.
pub const SHEET_GATE: f64 = 1.5;

/// The fewest points beyond the band that make another sheet.
const SHEET_MIN_POINTS: usize = 2;

/// Re-weighting rounds of the robust fit after the first (weighted around the centre's
/// height).
const SHEET_ROUNDS: usize = 3;

/// [`centre_sheet`] for a patch that does not plainly hold one sheet, on its grid and
/// heights: `None` too when its least-squares quadratic leaves a mean squared residual
/// within [`SHEET_GATE`] σ² (most patches do, and need no robust fit).
pub(crate) fn centre_sheet_gated<T: Real>(
    grid: &[Point2<T>],
    heights: &[T],
    centre: usize,
    sigma: T,
) -> Option<Vec<bool>> {
    let (local, sigma) = (to_local(grid, heights), to_f64(sigma));
    let plain = least_squares_quadratic(&local)?;
    let squares = local.iter().map(|&(u, v, w)| (w - plain.at(u, v)).powi(2)).sum::<f64>();
    if squares <= SHEET_GATE * sigma * sigma * local.len() as f64 {
        return None;
    }
    centre_sheet(&local, centre, sigma)
}

/// Which points of a patch lie on its centre's sheet: `local` holds the points' patch
/// coordinates `(u, v, w)` (divided by the radius), `centre` the centre's position among
/// them and `sigma` the noise level in the same units. `None` when every point is kept (or
/// the fit is degenerate: fewer than six points with weight in general position), else a
/// mask with the centre always kept.
pub(crate) fn centre_sheet(local: &[(f64, f64, f64)], centre: usize, sigma: f64) -> Option<Vec<bool>> {
    if !(sigma > 0.0 && sigma.is_finite()) || centre >= local.len() {
        return None;
    }
    let band = SHEET_BAND * sigma;
    let biweight = |r: f64, band: f64| {
        let t = r / band;
        if t.abs() < 1.0 {
            (1.0 - t * t) * (1.0 - t * t)
        } else {
            0.0
        }
    };
    // First round: the centre's height stands for the fit, in a band twice as wide (the
    // centre is a noisy point itself: a straggler must not pull its patch off the sheet).
    let start = local[centre].2;
    // Quadratics from the first round: planes first cut the rims of curved patches (the
    // bunny at 1%: P2F 0.069 → 0.072), though they bend less toward a second sheet.
    let mut fit = quadratic_fit(local, |&(_, _, w)| biweight(w - start, 2.0 * band))?;
    for _ in 0..SHEET_ROUNDS {
        fit = quadratic_fit(local, |&(u, v, w)| biweight(w - fit.at(u, v), band))?;
    }
    let keep: Vec<bool> = local
        .iter()
        .enumerate()
        .map(|(k, &(u, v, w))| k == centre || (w - fit.at(u, v)).abs() <= band)
        .collect();
    let beyond = keep.iter().filter(|&&k| !k).count();
    let evidence = (SHEET_EVIDENCE * local.len() as f64).max(SHEET_MIN_POINTS as f64);
    (beyond as f64 >= evidence).then_some(keep)
}

fn to_local<T: Real>(grid: &[Point2<T>], heights: &[T]) -> Vec<(f64, f64, f64)> {
    grid.iter().zip(heights).map(|(g, &w)| (to_f64(g.x), to_f64(g.y), to_f64(w))).collect()
}

/// A quadratic height field `w = c · (1, u, v, u², uv, v²)`.
pub(crate) struct Quadratic(SVector<f64, 6>);

impl Quadratic {
    /// The height at `(u, v)`.
    pub(crate) fn at(&self, u: f64, v: f64) -> f64 {
        terms(u, v).dot(&self.0)
    }
}

/// The least-squares quadratic through `local` `(u, v, w)`; `None` when the points do not
/// determine it.
pub(crate) fn least_squares_quadratic(local: &[(f64, f64, f64)]) -> Option<Quadratic> {
    quadratic_fit(local, |_| 1.0)
}

fn terms(u: f64, v: f64) -> SVector<f64, 6> {
    SVector::<f64, 6>::from([1.0, u, v, u * u, u * v, v * v])
}

/// The weighted least-squares quadratic through `local` `(u, v, w)`; `None` when the
/// points with weight do not determine it.
fn quadratic_fit(local: &[(f64, f64, f64)], weight: impl Fn(&(f64, f64, f64)) -> f64) -> Option<Quadratic> {
    // The Gram matrix's upper triangle, row by row (every patch fits at least once).
    let mut upper = [0.0; 21];
    let mut moment = [0.0; 6];
    for point in local {
        let weight = weight(point);
        if weight > 0.0 {
            let t = terms(point.0, point.1);
            let mut k = 0;
            for i in 0..6 {
                let ti = t[i] * weight;
                moment[i] += ti * point.2;
                for j in i..6 {
                    upper[k] += ti * t[j];
                    k += 1;
                }
            }
        }
    }
    let mut gram = SMatrix::<f64, 6, 6>::zeros();
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            gram[(i, j)] = upper[k];
            gram[(j, i)] = upper[k];
            k += 1;
        }
    }
    Some(Quadratic(gram.cholesky()?.solve(&SVector::from(moment))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::rng::Rng;

    /// Points of two parallel sheets in a patch's coordinates: `n` per sheet on the unit
    /// disk, heights `0` and `gap` plus noise `sigma`.
    fn two_sheets(n: usize, gap: f64, sigma: f64, seed: u64) -> (Vec<Point2<f64>>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        let mut grid = Vec::new();
        let mut heights = Vec::new();
        for sheet in [0.0, gap] {
            for _ in 0..n {
                let (rho, angle) = (rng.uniform().sqrt(), std::f64::consts::TAU * rng.uniform());
                grid.push(Point2::new(rho * angle.cos(), rho * angle.sin()));
                heights.push(sheet + 0.05 * grid.last().unwrap().x.powi(2) + sigma * rng.normal());
            }
        }
        (grid, heights)
    }

    /// [`centre_sheet`] on a grid and heights.
    fn sheet(grid: &[Point2<f64>], heights: &[f64], centre: usize, sigma: f64) -> Option<Vec<bool>> {
        centre_sheet(&to_local(grid, heights), centre, sigma)
    }

    /// Five noise levels apart, each sheet's centre keeps its own sheet: almost none of
    /// the other's points, almost all of its own.
    #[test]
    fn a_patch_across_two_sheets_keeps_the_centres() {
        let (sigma, gap) = (0.02, 0.1);
        let (grid, heights) = two_sheets(200, gap, sigma, 3);
        for centre in [0, 1, 2, 200, 201, 202] {
            let keep = sheet(&grid, &heights, centre, sigma).unwrap();
            let own = if centre < 200 { 0..200 } else { 200..400 };
            let other = if centre < 200 { 200..400 } else { 0..200 };
            let kept_own = own.filter(|&k| keep[k]).count();
            let kept_other = other.filter(|&k| keep[k]).count();
            assert!(keep[centre]);
            assert!(kept_own >= 190, "centre {centre}: {kept_own} of its own sheet");
            assert!(kept_other <= 10, "centre {centre}: {kept_other} of the other sheet");
        }
    }

    /// One noisy sheet keeps every point, a far outlier among them too (one point is no
    /// sheet); twenty far points are one, and leave (a patch centred on one of them keeps
    /// them instead); a degenerate patch stays whole.
    #[test]
    fn one_sheet_stays_whole_and_a_second_one_leaves() {
        let sigma = 0.02;
        let (mut grid, mut heights) = two_sheets(300, 0.0, sigma, 5);
        grid.truncate(300);
        heights.truncate(300);
        heights[7] += 0.5;
        assert_eq!(sheet(&grid, &heights, 0, sigma), None);
        heights[10..30].iter_mut().for_each(|h| *h += 0.5);
        let keep = sheet(&grid, &heights, 0, sigma).unwrap();
        assert!(!keep[7] && keep[10..30].iter().all(|&k| !k));
        assert!(keep.iter().filter(|&&k| k).count() >= 275);
        // Seen from the far points, the far points are the sheet.
        let keep = sheet(&grid, &heights, 7, sigma).unwrap();
        assert!(keep[7] && keep[10..30].iter().all(|&k| k) && !keep[0]);
        assert_eq!(sheet(&grid[..3], &heights[..3], 0, sigma), None);
        assert_eq!(sheet(&grid, &heights, 0, f64::NAN), None);
    }
}
