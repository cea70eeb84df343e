//! Patch fits: what a pass keeps of each coded patch — its points, frame, code and
//! weight, not its grid or signal — and the fitted surface's estimate of any point.
//!
//! A pass's estimate of a point from a patch is the point moved along the patch normal
//! onto the patch's continuous fit `ŵ(u, v)`; the relaxation's re-projection is the same
//! operation at the moved points. So one compact record per patch serves both: its frame,
//! code and weight (about 190 bytes) and its point indices as runs of consecutive indices
//! (a patch's points are ascending and lie close in the cloud's spatial order, so a few
//! dozen runs of a few bytes each hold hundreds of points), instead of every patch's grid,
//! signal and heights (40 bytes per point).

use crate::code::SparseCode;
use crate::dictionary::ContinuousDictionary;
use crate::error::{Error, Result};
use crate::geometry::{
    centre_motion, grid_offset, mobility_at_offset, Accumulator, LocalFrame, Patch, SkippedPatch,
};
use nalgebra::{Point2, Point3, Vector3};

/// One coded patch.
pub(crate) struct Fit {
    /// The centre point.
    pub(crate) centre: u32,
    /// The patch frame (after relocation onto the signal).
    pub(crate) frame: LocalFrame<f64>,
    /// The code of the patch's continuous fit (empty: its plane).
    pub(crate) code: SparseCode<f64>,
    /// How much the patch's estimates count.
    pub(crate) weight: f64,
    /// `|ḡ|`, the patch's mean grid point's distance from its centre (patch units).
    pub(crate) offset: f64,
    /// End of the patch's encoded points in [`Fits::indices`].
    end: usize,
}

/// A patch's point indices, decoded from [`Fits::indices`]: runs of consecutive
/// ascending indices, each a zigzag LEB128 difference from the end of the run before
/// (the centre for the first) and an LEB128 length minus one.
#[derive(Clone)]
pub(crate) struct Points<'a> {
    bytes: &'a [u8],
    /// The next index of the current run.
    next: u64,
    /// The indices left in the current run.
    left: u64,
}

impl Points<'_> {
    /// The next LEB128 value.
    fn value(&mut self) -> Option<u64> {
        let mut value = 0u64;
        let mut shift = 0;
        loop {
            let (&byte, rest) = self.bytes.split_first()?;
            self.bytes = rest;
            value |= u64::from(byte & 0x7f) << shift;
            shift += 7;
            if byte & 0x80 == 0 {
                return Some(value);
            }
        }
    }
}

impl Iterator for Points<'_> {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        if self.left == 0 {
            // Zigzag: even values are non-negative differences, odd ones negative.
            let gap = self.value()?;
            let difference = (gap >> 1) as i64 ^ -((gap & 1) as i64);
            self.next = self.next.wrapping_add(difference as u64);
            self.left = self.value()? + 1;
        }
        let index = self.next;
        self.next += 1;
        self.left -= 1;
        Some(index as usize)
    }
}

/// Appends `value` to `bytes` in LEB128.
fn push_value(bytes: &mut Vec<u8>, mut value: u64) {
    while value >= 0x80 {
        bytes.push((value as u8) | 0x80);
        value >>= 7;
    }
    bytes.push(value as u8);
}

/// The fits of a pass's patches, in the order of their centres, with their points in one
/// flat list, and the centres that were skipped.
#[derive(Default)]
pub(crate) struct Fits {
    fits: Vec<Fit>,
    indices: Vec<u8>,
    /// The degenerate neighbourhoods.
    pub(crate) skipped: Vec<SkippedPatch>,
}

impl Fits {
    /// Adds `patch`'s fit.
    ///
    /// # Errors
    /// [`Error::TooLarge`] for a centre beyond `u32` (the façade refuses such clouds
    /// before).
    pub(crate) fn push(&mut self, patch: &Patch<f64>, code: SparseCode<f64>, weight: f64) -> Result<()> {
        let centre = u32::try_from(patch.centre).map_err(|_| Error::TooLarge {
            what: "points",
            requested: patch.centre as u128,
            limit: u32::MAX as u128,
        })?;
        let mut end = patch.centre as u64;
        for run in patch.indices.chunk_by(|&a, &b| b == a + 1) {
            let difference = (run[0] as u64).wrapping_sub(end) as i64;
            push_value(&mut self.indices, ((difference << 1) ^ (difference >> 63)) as u64);
            push_value(&mut self.indices, run.len() as u64 - 1);
            end = run[0] as u64 + run.len() as u64;
        }
        let offset = grid_offset(patch);
        self.fits.push(Fit { centre, frame: patch.frame, code, weight, offset, end: self.indices.len() });
        Ok(())
    }

    /// Appends `other`'s fits and skips after these.
    pub(crate) fn append(&mut self, other: Fits) {
        let base = self.indices.len();
        self.indices.extend(other.indices);
        self.fits.extend(other.fits.into_iter().map(|f| Fit { end: f.end + base, ..f }));
        self.skipped.extend(other.skipped);
    }

    /// Number of fits.
    pub(crate) fn len(&self) -> usize {
        self.fits.len()
    }

    /// Fit `k` and its points.
    pub(crate) fn get(&self, k: usize) -> (&Fit, Points<'_>) {
        let start = if k == 0 { 0 } else { self.fits[k - 1].end };
        let fit = &self.fits[k];
        (fit, Points { bytes: &self.indices[start..fit.end], next: u64::from(fit.centre), left: 0 })
    }

    /// Every fit with its points, in order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (&Fit, Points<'_>)> {
        (0..self.len()).map(|k| self.get(k))
    }

    /// Each point's normal: that of the patch whose centre is nearest to it (first in
    /// patch order on ties), zero where no patch holds the point; `positions` gives the
    /// points and centres their places.
    pub(crate) fn nearest_centre_normals(&self, positions: &[Point3<f64>]) -> Vec<Vector3<f64>> {
        let mut normals = vec![Vector3::zeros(); positions.len()];
        let mut nearest = vec![f64::INFINITY; positions.len()];
        for (fit, points) in self.iter() {
            let centre = positions[fit.centre as usize];
            let normal = fit.frame.rotation * Vector3::z();
            for i in points {
                let d2 = (positions[i] - centre).norm_squared();
                if d2 < nearest[i] {
                    nearest[i] = d2;
                    normals[i] = normal;
                }
            }
        }
        normals
    }

    /// The fits, their points dropped.
    pub(crate) fn into_fits(self) -> Vec<Fit> {
        self.fits
    }

    /// Adds fit `k`'s estimate of each of its points `i` to `acc`: `at[i]` moved along the
    /// patch normal onto the fitted surface, `(u, v, ŵ(u, v))` with `(u, v)` the in-plane
    /// coordinates of `at[i]` (the continuous atoms are evaluated wherever the points are).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a point outside `at` or the accumulator; the
    /// dictionary's synthesis errors; [`Error::NonFinite`] for a non-finite estimate.
    pub(crate) fn add_estimates(
        &self,
        k: usize,
        at: &[Point3<f64>],
        dictionary: Option<&dyn ContinuousDictionary<f64>>,
        acc: &mut Accumulator<f64>,
    ) -> Result<()> {
        let (fit, points) = self.get(k);
        // Only the points the accumulator holds (one range of them in a parallel average).
        let range = acc.held();
        let held = |i: &usize| range.contains(i);
        let in_plane = |i: usize| -> Result<Point2<f64>> {
            let p = at.get(i).ok_or(Error::DimensionMismatch {
                what: "patch point vs points",
                expected: at.len(),
                found: i,
            })?;
            let l = fit.frame.to_local(p);
            Ok(Point2::new(l.x, l.y))
        };
        let mut add = |i: usize, g: Point2<f64>, h: f64| {
            let world = fit.frame.to_world(&Point3::new(g.x, g.y, h));
            acc.add_estimate_of(i, world, g.coords.norm_squared(), fit.weight)
        };
        let Some(d) = dictionary.filter(|_| !fit.code.is_empty()) else {
            // The plane (most codes): heights 0, nothing to evaluate or hold.
            return points.filter(held).try_for_each(|i| add(i, in_plane(i)?, 0.0));
        };
        let points: Vec<usize> = points.filter(held).collect();
        if points.is_empty() {
            return Ok(());
        }
        let grid = points.iter().map(|&i| in_plane(i)).collect::<Result<Vec<_>>>()?;
        let mut heights = vec![0.0; grid.len()];
        d.synthesize_into(&grid, &fit.code, &mut Vec::new(), &mut heights)?;
        points.into_iter().zip(grid).zip(heights).try_for_each(|((i, g), h)| add(i, g, h))
    }

    /// The normal and mobility ([`patch_mobility`](crate::geometry::patch_mobility) with
    /// `guard`) of the patch centred on each of `n_points` points (zero for points that
    /// centre none), for the relaxation.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a centre outside the points.
    pub(crate) fn centre_motion(
        &self,
        positions: &[Point3<f64>],
        guard: f64,
    ) -> Result<(Vec<Vector3<f64>>, Vec<f64>)> {
        let centred = self.fits.iter().map(|f| (f.centre as usize, f.frame.normal(), f.offset));
        let (mut normals, mut mobility) = centre_motion(positions.len(), centred, guard)?;
        let centring = self.centring(positions.len())?;
        self.lend_motion(positions, &centring, guard, &mut normals, &mut mobility);
        Ok((normals, mobility))
    }

    /// Which of `n_points` points centre a patch, made or skipped.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a centre outside the points.
    pub(crate) fn centring(&self, n_points: usize) -> Result<Vec<bool>> {
        let mut centring = vec![false; n_points];
        let centres =
            self.fits.iter().map(|f| f.centre as usize).chain(self.skipped.iter().map(|s| s.centre));
        for c in centres {
            let slot = centring.get_mut(c);
            let slot = slot.ok_or(Error::DimensionMismatch {
                what: "patch centre vs points",
                expected: n_points,
                found: c,
            })?;
            *slot = true;
        }
        Ok(centring)
    }

    /// Gives each point that centres no patch (`!centring[i]`, thinned centres) the
    /// normal and mobility of the patch holding it whose centre lies nearest to it by
    /// `positions` (first in patch order on ties); points in no patch keep theirs.
    pub(crate) fn lend_motion(
        &self,
        positions: &[Point3<f64>],
        centring: &[bool],
        guard: f64,
        normals: &mut [Vector3<f64>],
        mobility: &mut [f64],
    ) {
        if centring.iter().all(|&c| c) {
            return;
        }
        let mut nearest = vec![f64::INFINITY; positions.len()];
        for (fit, points) in self.iter() {
            let centre = positions[fit.centre as usize];
            for i in points.filter(|&i| !centring[i]) {
                let d2 = (positions[i] - centre).norm_squared();
                if d2 < nearest[i] {
                    nearest[i] = d2;
                    normals[i] = fit.frame.normal();
                    mobility[i] = mobility_at_offset(fit.offset, guard);
                }
            }
        }
    }

    /// Mean number of atoms per code.
    pub(crate) fn mean_code_size(&self) -> f64 {
        let atoms: usize = self.fits.iter().map(|f| f.code.support.len()).sum();
        atoms as f64 / self.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::CosineBasis;
    use crate::dictionary::BasisDictionary;
    use crate::geometry::{
        mobility_at_offset, patch_mobility, CentreStrategy, PatchExtractor, PatchParams, PointCloud,
        Weighting,
    };
    use nalgebra::{DVector, Rotation3};

    #[test]
    fn estimates_lie_on_the_fit_and_match_the_patch_records() {
        let points: Vec<Point3<f64>> = (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1);
                Point3::new(x, y, 0.3 * x * x)
            })
            .collect();
        let cloud = PointCloud::new(points.clone()).unwrap();
        let set = PatchExtractor::new(PatchParams::with_radius(0.35))
            .unwrap()
            .extract(&cloud, &CentreStrategy::Given(vec![105, 210, 315]))
            .unwrap();
        let dictionary = BasisDictionary::identity(CosineBasis::new(5).unwrap(), 25).unwrap();
        let code = SparseCode { support: vec![1, 5], values: vec![0.02, -0.01], residual_norm: 0.0 };
        let mut fits = Fits::default();
        for patch in &set.patches {
            fits.push(patch, code.clone(), 0.5).unwrap();
        }
        assert_eq!(fits.len(), 3);
        for (k, patch) in set.patches.iter().enumerate() {
            let (fit, indices) = fits.get(k);
            assert!(indices.eq(patch.indices.iter().copied()));
            assert!(mobility_at_offset(fit.offset, 0.3).to_bits() == patch_mobility(patch, 0.3).to_bits());
            // One patch alone: every estimate is its point moved onto the fitted surface.
            let mut acc = Accumulator::new(400, Weighting::Uniform).unwrap();
            fits.add_estimates(k, &points, Some(&dictionary), &mut acc).unwrap();
            let out = acc.finish_with(&points).unwrap();
            let mut heights = vec![0.0; patch.n_points()];
            dictionary.synthesize_into(&patch.grid, &code, &mut Vec::new(), &mut heights).unwrap();
            for ((&i, g), h) in patch.indices.iter().zip(&patch.grid).zip(&heights) {
                let expected = patch.frame.to_world(&Point3::new(g.x, g.y, *h));
                assert!((out.points[i] - expected).norm() < 1e-12);
                assert_eq!(out.coverage[i], 1);
            }
        }
        let (normals, mobility) = fits.centre_motion(&points, 0.3).unwrap();
        assert!((normals[210] - set.patches[1].frame.normal()).norm() < 1e-15 && mobility[210] > 0.9);
        assert!(normals[0].norm() == 0.0 && mobility[0] == 0.0);
        // A point that centres no patch moves by the patch holding it whose centre is nearest.
        assert_eq!((normals[211], mobility[211]), (normals[210], mobility[210]));
        assert!(fits.centre_motion(&points[..100], 0.3).is_err());
        assert!((fits.mean_code_size() - 2.0).abs() < 1e-15);
        // Appending keeps every fit's points.
        let mut twice = Fits::default();
        twice.append(fits);
        let mut again = Fits::default();
        again.push(&set.patches[0], SparseCode::new(), 1.0).unwrap();
        twice.append(again);
        assert!(twice.get(3).1.eq(twice.get(0).1));
        assert!(twice.get(3).0.code.is_empty());
    }

    #[test]
    fn points_come_back_in_order_in_runs_of_a_few_bytes() {
        let frame = LocalFrame { origin: Point3::origin(), rotation: Rotation3::identity(), radius: 1.0 };
        let mut fits = Fits::default();
        let cases: [(usize, Vec<usize>); 4] = [
            (50, vec![52, 3, 51, 50, 4, 5, 1 << 40, 49, 7]),
            (0, vec![0]),
            (1 << 33, vec![9, (1 << 33) + 1, 9, 8]),
            (7, (0..300).rev().collect()),
        ];
        for (centre, indices) in &cases {
            let patch = Patch {
                centre: *centre,
                indices: indices.clone(),
                frame,
                grid: vec![],
                signal: DVector::zeros(0),
            };
            if *centre > u32::MAX as usize {
                assert!(matches!(fits.push(&patch, SparseCode::new(), 1.0), Err(Error::TooLarge { .. })));
                continue;
            }
            fits.push(&patch, SparseCode::new(), 1.0).unwrap();
            assert!(fits.get(fits.len() - 1).1.eq(indices.iter().copied()));
        }
        // 300 consecutive points: one run, a difference and a length (three bytes).
        let ascending =
            Patch { centre: 7, indices: (0..300).collect(), frame, grid: vec![], signal: DVector::zeros(0) };
        fits.push(&ascending, SparseCode::new(), 1.0).unwrap();
        assert_eq!(fits.fits[3].end - fits.fits[2].end, 3);
        assert!(fits.get(3).1.eq(0..300));
    }
}
