//! Patch extraction and averaged reconstruction: invariance, analytic surfaces, covers,
//! exact identity reconstruction and hostile inputs.

use approx::assert_relative_eq;
use cloud_dictionary::rng::Rng;
use cloud_dictionary::{
    Accumulator, CentreStrategy, Degeneracy, Error, Neighbourhood, PatchExtractor, PatchParams, PatchSet,
    PointCloud, Weighting,
};
use nalgebra::{Point3, Rotation3, Translation3, Vector3};
use proptest::prelude::*;

/// `n` random points on a generic cubic height field over `[-1, 1]²`.
fn surface_points(seed: u64, n: usize) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(seed);
    let c: Vec<f64> = (0..5).map(|_| rng.uniform_in(-0.6, 0.6)).collect();
    (0..n)
        .map(|_| {
            let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
            Point3::new(
                x,
                y,
                c[0] * x * x + c[1] * x * y + c[2] * y * y + c[3] * x * x * x + c[4] * y * y * x,
            )
        })
        .collect()
}

fn extract(points: Vec<Point3<f64>>, radius: f64, centres: &[usize]) -> (PointCloud<f64>, PatchSet<f64>) {
    let cloud = PointCloud::new(points).unwrap();
    let set =
        PatchExtractor::new(PatchParams::with_radius(radius)).unwrap().extract_at(&cloud, centres).unwrap();
    (cloud, set)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The same piece of surface gives the same signal `(G, w)` wherever the cloud is
    /// moved and however it is ordered.
    #[test]
    fn patch_signals_are_invariant_under_rigid_motions_and_reordering(
        seed in 0..10_000u64,
        axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        angle in 0.0..std::f64::consts::TAU,
        shift in (-50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64),
    ) {
        let points = surface_points(seed, 400);
        let centres: Vec<usize> = (0..400).step_by(23).collect();
        let axis = Vector3::new(axis.0, axis.1, axis.2 + 1e-3);
        let motion = Translation3::new(shift.0, shift.1, shift.2) * Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
        let moved: Vec<Point3<f64>> = points.iter().map(|p| motion * p).collect();
        // Reversed order: new index of point i is 399 - i.
        let reordered: Vec<Point3<f64>> = points.iter().rev().copied().collect();
        let (_, a) = extract(points, 0.45, &centres);
        let (_, b) = extract(moved, 0.45, &centres);
        let reversed_centres: Vec<usize> = centres.iter().map(|&c| 399 - c).collect();
        let (_, c) = extract(reordered, 0.45, &reversed_centres);
        prop_assert_eq!(a.patches.len(), b.patches.len());
        prop_assert_eq!(a.patches.len(), c.patches.len());
        for ((pa, pb), pc) in a.patches.iter().zip(&b.patches).zip(&c.patches) {
            prop_assert_eq!(&pa.indices, &pb.indices);
            for k in 0..pa.n_points() {
                prop_assert!((pa.grid[k] - pb.grid[k]).norm() < 1e-9, "grid {:?} vs {:?}", pa.grid[k], pb.grid[k]);
                prop_assert!((pa.signal[k] - pb.signal[k]).abs() < 1e-9);
            }
            // Reordered cloud: match points through the index map.
            prop_assert_eq!(pa.n_points(), pc.n_points());
            for (k, &i) in pa.indices.iter().enumerate() {
                let kc = pc.indices.iter().position(|&j| j == 399 - i).unwrap();
                prop_assert!((pa.grid[k] - pc.grid[kc]).norm() < 1e-9);
                prop_assert!((pa.signal[k] - pc.signal[kc]).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn a_sampled_plane_has_zero_signal() {
    let mut rng = Rng::new(1);
    let (e1, e2) = (Vector3::new(1.0, 2.0, -0.5).normalize(), Vector3::new(0.3, -0.1, 0.2));
    let e2 = (e2 - e1 * e1.dot(&e2)).normalize();
    let points: Vec<Point3<f64>> = (0..500)
        .map(|_| {
            Point3::new(3.0, -1.0, 7.0) + e1 * rng.uniform_in(-5.0, 5.0) + e2 * rng.uniform_in(-5.0, 5.0)
        })
        .collect();
    let (_, set) = extract(points, 1.5, &(0..500).step_by(7).collect::<Vec<_>>());
    assert!(!set.patches.is_empty());
    for patch in &set.patches {
        assert!(patch.signal.iter().all(|w| w.abs() < 1e-12));
        assert!(patch.grid.iter().all(|g| g.coords.norm() <= 1.0 + 1e-12));
    }
}

#[test]
fn a_sampled_sphere_gives_the_analytic_height() {
    // Rings of 12 points around the north pole of a sphere of radius R = 2: the sample is
    // symmetric, so the fitted normal is exactly radial.
    let big_r = 2.0;
    let mut points = vec![Point3::new(0.0, 0.0, big_r)];
    for ring in 1..=20 {
        let polar = ring as f64 * 0.02;
        for k in 0..12 {
            let az = k as f64 * std::f64::consts::TAU / 12.0 + 0.1 * ring as f64;
            points.push(Point3::new(
                big_r * polar.sin() * az.cos(),
                big_r * polar.sin() * az.sin(),
                big_r * polar.cos(),
            ));
        }
    }
    let radius = 0.5;
    let (_, set) = extract(points.clone(), radius, &[0]);
    let patch = &set.patches[0];
    // w r + h(ρ) is the same for every point: h(ρ) = R − √(R² − ρ²), up to the centroid offset.
    let offsets: Vec<f64> = (0..patch.n_points())
        .map(|k| {
            let rho = patch.grid[k].coords.norm() * radius;
            patch.signal[k] * radius + (big_r - (big_r * big_r - rho * rho).sqrt())
        })
        .collect();
    for o in &offsets {
        assert_relative_eq!(*o, offsets[0], epsilon = 1e-12);
    }
    // The convex side is outward, so the apex lies above the fitted plane.
    assert!(patch.frame.normal().z > 0.999);
}

#[test]
fn a_sampled_paraboloid_gives_the_analytic_height() {
    let (a, b) = (0.3, 0.7);
    let points: Vec<Point3<f64>> = (-10..=10)
        .flat_map(|i| (-10..=10).map(move |j| (i as f64 * 0.05, j as f64 * 0.05)))
        .map(|(x, y)| Point3::new(x, y, a * x * x + b * y * y))
        .collect();
    let centre = points.iter().position(|p| p.x == 0.0 && p.y == 0.0).unwrap();
    let radius = 0.4;
    let (_, set) = extract(points.clone(), radius, &[centre]);
    let patch = &set.patches[0];
    let heights: Vec<f64> = patch.indices.iter().map(|&i| points[i].z).collect();
    let mean = heights.iter().sum::<f64>() / heights.len() as f64;
    // Convex side of the bowl is −z: w r = −(z − z̄).
    for (k, z) in heights.iter().enumerate() {
        assert_relative_eq!(patch.signal[k] * radius, -(z - mean), epsilon = 1e-12);
        let p = points[patch.indices[k]];
        assert_relative_eq!(
            patch.grid[k].coords.norm() * radius,
            (p.x * p.x + p.y * p.y).sqrt(),
            epsilon = 1e-12
        );
    }
}

#[test]
fn farthest_point_cover_covers_every_point_and_thins_as_r_grows() {
    let cloud = PointCloud::new(surface_points(3, 3000)).unwrap();
    let mut counts = Vec::new();
    for (radius, rounds) in [(0.15, 1), (0.3, 1), (0.3, 2), (0.6, 1)] {
        let extractor = PatchExtractor::new(PatchParams::with_radius(radius)).unwrap();
        let set =
            extractor.extract(&cloud, &CentreStrategy::FarthestPointCover { rounds, seed: 11 }).unwrap();
        assert!(set.coverage(cloud.n_points()).iter().all(|&c| c > 0), "r = {radius}");
        counts.push((radius, rounds, set.patches.len()));
    }
    assert!(counts[0].2 > counts[1].2 && counts[1].2 > counts[3].2, "{counts:?}");
    assert!(counts[2].2 > counts[1].2, "two rounds give more patches: {counts:?}");
    // Same seed, same centres.
    let e = PatchExtractor::new(PatchParams::with_radius(0.3)).unwrap();
    let s = CentreStrategy::FarthestPointCover { rounds: 2, seed: 5 };
    assert_eq!(e.centres(&cloud, &s).unwrap(), e.centres(&cloud, &s).unwrap());
}

#[test]
fn geodesic_cover_still_covers_every_point() {
    let cloud = PointCloud::new(surface_points(4, 2000)).unwrap();
    let params = PatchParams {
        neighbourhood: Neighbourhood::Geodesic { neighbours: 8 },
        ..PatchParams::with_radius(0.25)
    };
    let set = PatchExtractor::new(params)
        .unwrap()
        .extract(&cloud, &CentreStrategy::FarthestPointCover { rounds: 1, seed: 2 })
        .unwrap();
    assert!(set.coverage(cloud.n_points()).iter().all(|&c| c > 0));
}

#[test]
fn identity_reconstruction_returns_the_input_exactly() {
    let points = surface_points(8, 1500);
    let cloud = PointCloud::new(points).unwrap();
    let extractor = PatchExtractor::new(PatchParams::with_radius(0.2)).unwrap();
    for strategy in [CentreStrategy::Every, CentreStrategy::FarthestPointCover { rounds: 2, seed: 1 }] {
        let set = extractor.extract(&cloud, &strategy).unwrap();
        for weighting in [Weighting::Uniform, Weighting::DistanceToCentre] {
            let mut heights = Accumulator::new(cloud.n_points(), weighting).unwrap();
            let mut full = Accumulator::new(cloud.n_points(), weighting).unwrap();
            for patch in &set.patches {
                heights.add_heights(patch, patch.signal.as_slice()).unwrap();
                let local: Vec<Point3<f64>> = patch
                    .grid
                    .iter()
                    .zip(patch.signal.iter())
                    .map(|(g, &w)| Point3::new(g.x, g.y, w))
                    .collect();
                full.add_local_points(patch, &local).unwrap();
            }
            for acc in [heights, full] {
                let out = acc.finish(&cloud).unwrap();
                for (a, b) in out.points.iter().zip(cloud.points()) {
                    assert!((a - b).norm() < 1e-12, "{strategy:?} {weighting:?}: {}", (a - b).norm());
                }
                assert!(out.coverage.iter().all(|&c| c > 0));
            }
        }
    }
}

#[test]
fn uncovered_points_keep_their_position_and_bad_estimates_are_errors() {
    let cloud = PointCloud::new(surface_points(9, 300)).unwrap();
    let set = PatchExtractor::new(PatchParams::with_radius(0.3)).unwrap().extract_at(&cloud, &[0]).unwrap();
    let patch = &set.patches[0];
    let mut acc = Accumulator::new(cloud.n_points(), Weighting::Uniform).unwrap();
    let shifted: Vec<f64> = patch.signal.iter().map(|w| w + 0.1).collect();
    acc.add_heights(patch, &shifted).unwrap();
    assert!(matches!(acc.add_heights(patch, &shifted[1..]), Err(Error::DimensionMismatch { .. })));
    let mut nan = shifted.clone();
    nan[0] = f64::NAN;
    assert!(matches!(acc.add_heights(patch, &nan), Err(Error::NonFinite { .. })));
    let out = acc.finish(&cloud).unwrap();
    for i in 0..cloud.n_points() {
        let inside = patch.indices.contains(&i);
        assert_eq!(out.coverage[i], inside as u32);
        let moved = (out.points[i] - cloud.points()[i]).norm();
        if inside {
            assert_relative_eq!(moved, 0.1 * 0.3, epsilon = 1e-12); // 0.1 patch units of r = 0.3
        } else {
            assert_eq!(moved, 0.0);
        }
    }
    let other = PointCloud::new(surface_points(9, 10)).unwrap();
    assert!(Accumulator::<f64>::new(300, Weighting::Uniform).unwrap().finish(&other).is_err());
}

#[test]
fn hostile_inputs_give_errors_or_documented_skips() {
    let extractor = PatchExtractor::new(PatchParams::with_radius(1.0)).unwrap();
    // A single point: too few points.
    let one = PointCloud::<f64>::from_arrays(&[[1.0, 2.0, 3.0]]).unwrap();
    let set = extractor.extract(&one, &CentreStrategy::Every).unwrap();
    assert!(set.patches.is_empty());
    assert_eq!(set.skipped[0].reason, Degeneracy::TooFewPoints { found: 1, required: 6 });
    // All points equal.
    let same = PointCloud::<f64>::from_arrays(&[[1.0, 2.0, 3.0]; 20]).unwrap();
    let set = extractor.extract(&same, &CentreStrategy::FarthestPointCover { rounds: 1, seed: 0 }).unwrap();
    assert!(set.patches.is_empty() && set.skipped.iter().all(|s| s.reason == Degeneracy::ZeroSpread));
    // Collinear points.
    let line: Vec<[f64; 3]> = (0..20).map(|i| [0.1 * i as f64, 0.2 * i as f64, -0.1 * i as f64]).collect();
    let set = extractor.extract(&PointCloud::from_arrays(&line).unwrap(), &CentreStrategy::Every).unwrap();
    assert!(set.patches.is_empty());
    assert!(set.skipped.iter().any(|s| s.reason == Degeneracy::Collinear));
    // Near the ends of the line the ball holds fewer than 6 points.
    assert!(set
        .skipped
        .iter()
        .all(|s| s.reason == Degeneracy::Collinear || matches!(s.reason, Degeneracy::TooFewPoints { .. })));
    // Non-finite coordinates, empty clouds, bad radii.
    assert!(matches!(
        PointCloud::<f64>::from_arrays(&[[0.0, f64::INFINITY, 0.0]]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(PointCloud::<f64>::from_arrays(&[]), Err(Error::Empty { .. })));
    for radius in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            PatchExtractor::new(PatchParams::with_radius(radius)),
            Err(Error::InvalidParameter { .. })
        ));
    }
}

#[test]
fn extraction_is_identical_sequentially_and_in_parallel() {
    // The parallel path must give exactly the sequential result: compare against patches
    // extracted one centre at a time.
    let cloud = PointCloud::new(surface_points(12, 2000)).unwrap();
    let extractor = PatchExtractor::new(PatchParams::with_radius(0.2)).unwrap();
    let all = extractor.extract(&cloud, &CentreStrategy::Every).unwrap();
    for (i, patch) in all.patches.iter().enumerate().step_by(97) {
        let single = extractor.extract_at(&cloud, &[i]).unwrap();
        assert_eq!(&single.patches[0], patch);
    }
}

#[test]
fn patch_weights_robust_references_and_merging() {
    let cloud = PointCloud::new(surface_points(21, 400)).unwrap();
    let next = cloud.nearest(&cloud.points()[0], 2)[1].0;
    let set =
        PatchExtractor::new(PatchParams::with_radius(0.3)).unwrap().extract_at(&cloud, &[0, next]).unwrap();
    let (a, b) = (&set.patches[0], &set.patches[1]);
    let shared = a.indices.iter().copied().find(|i| b.indices.contains(i)).expect("overlapping patches");
    let lifted =
        |p: &cloud_dictionary::Patch<f64>, dw: f64| -> Vec<f64> { p.signal.iter().map(|w| w + dw).collect() };
    let estimate = |acc: Accumulator<f64>| acc.finish(&cloud).unwrap().points[shared];
    let single = |p, dw| {
        let mut acc = Accumulator::new(cloud.n_points(), Weighting::Uniform).unwrap();
        acc.add_heights(p, &lifted(p, dw)).unwrap();
        estimate(acc)
    };
    let (ea, eb) = (single(a, 0.0), single(b, 0.5));
    // A weight of 3 on patch a: the mean sits at 3/4 of the way from b's estimate to a's.
    let mut acc = Accumulator::new(cloud.n_points(), Weighting::Uniform).unwrap();
    acc.add_weighted_heights(a, &lifted(a, 0.0), 3.0).unwrap();
    acc.add_weighted_heights(b, &lifted(b, 0.5), 1.0).unwrap();
    assert!((estimate(acc) - (ea * 0.75 + eb.coords * 0.25)).norm() < 1e-12);
    // Around a reference at a's estimate, with a small scale, b's far estimate hardly counts.
    let mut reference = cloud.points().to_vec();
    reference[shared] = ea;
    let mut robust = Accumulator::new(cloud.n_points(), Weighting::Uniform)
        .unwrap()
        .with_reference(reference, 0.01)
        .unwrap();
    robust.add_heights(a, &lifted(a, 0.0)).unwrap();
    robust.add_heights(b, &lifted(b, 0.5)).unwrap();
    assert!((estimate(robust) - ea).norm() < 1e-9);
    // Merging two halves equals one accumulator with both patches.
    let mut one = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
    one.add_heights(a, &lifted(a, 0.0)).unwrap();
    one.add_heights(b, &lifted(b, 0.5)).unwrap();
    let mut left = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
    left.add_heights(a, &lifted(a, 0.0)).unwrap();
    let mut right = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
    right.add_heights(b, &lifted(b, 0.5)).unwrap();
    left.merge(&right).unwrap();
    assert_eq!(left.finish(&cloud).unwrap(), one.finish(&cloud).unwrap());
    // Errors.
    let mut acc = Accumulator::new(cloud.n_points(), Weighting::Uniform).unwrap();
    for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            acc.add_weighted_heights(a, &lifted(a, 0.0), w),
            Err(Error::InvalidParameter { .. })
        ));
    }
    let fresh = || Accumulator::<f64>::new(cloud.n_points(), Weighting::Uniform).unwrap();
    assert!(fresh().with_reference(vec![Point3::origin(); 3], 1.0).is_err());
    assert!(fresh().with_reference(cloud.points().to_vec(), 0.0).is_err());
    assert!(fresh().merge(&Accumulator::new(3, Weighting::Uniform).unwrap()).is_err());
    assert!(fresh()
        .merge(&Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap())
        .is_err());
}

#[test]
fn relocated_patches_keep_points_and_normal_and_recentre_the_plane() {
    let cloud = PointCloud::new(surface_points(23, 300)).unwrap();
    let set = PatchExtractor::new(PatchParams::with_radius(0.3)).unwrap().extract_at(&cloud, &[5]).unwrap();
    let patch = &set.patches[0];
    // The same positions: the same patch (up to rounding of the re-centring).
    let same = patch.relocated(cloud.points()).unwrap();
    assert_eq!(same.indices, patch.indices);
    for (a, b) in same.signal.iter().zip(patch.signal.iter()) {
        assert_relative_eq!(*a, *b, epsilon = 1e-12);
    }
    // Every point lifted along the normal by 0.05: same grid and signal, origin moved by it.
    let n = patch.frame.normal();
    let lifted: Vec<Point3<f64>> = cloud.points().iter().map(|p| p + n * 0.05).collect();
    let moved = patch.relocated(&lifted).unwrap();
    assert_eq!(moved.frame.rotation, patch.frame.rotation);
    assert!((moved.frame.origin - (patch.frame.origin + n * 0.05)).norm() < 1e-12);
    for (a, b) in moved.grid.iter().zip(&patch.grid) {
        assert!((a - b).norm() < 1e-12);
    }
    assert!(moved.signal.iter().sum::<f64>().abs() < 1e-10);
    assert!(patch.relocated(&lifted[..3]).is_err());
}

/// Issues 13 and 18: the robust mean averages ranges of points in parallel, each fed the
/// patches that hold its points in patch order (before issue 13, each of the n / 4,096
/// blocks of patches held a full-size accumulator until the merge: memory in n²; then
/// blocks recorded their estimates for a serial merge). Its sums are exactly those of one
/// accumulator fed every patch in order, so the result does not depend on the number of
/// threads.
#[test]
fn the_robust_mean_equals_adding_every_patch_in_order() {
    use cloud_dictionary::RobustMean;
    let (cloud, set) = {
        let points = surface_points(21, 9000);
        let cloud = PointCloud::new(points.clone()).unwrap();
        let radius = cloud.radius_for_points(40).unwrap();
        extract(points, radius, &(0..9000).collect::<Vec<_>>())
    };
    let heights = |k: usize| -> Vec<f64> { set.patches[k].signal.iter().map(|w| 0.5 * w).collect() };
    let mean = RobustMean { weighting: Weighting::DistanceToCentre, scale: None, rounds: 0 };
    let averaged = mean
        .average(
            set.patches.len(),
            cloud.points(),
            None,
            |k| set.patches[k].indices.iter().copied(),
            |acc, k| acc.add_weighted_heights(&set.patches[k], &heights(k), 1.0 + (k % 3) as f64),
        )
        .unwrap();
    let mut one = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
    for (k, patch) in set.patches.iter().enumerate() {
        one.add_weighted_heights(patch, &heights(k), 1.0 + (k % 3) as f64).unwrap();
    }
    let sequential = one.finish(&cloud).unwrap();
    assert!(set.patches.len() > 2 * 4096, "more than two blocks");
    assert_eq!(averaged.points, sequential.points);
    assert_eq!(averaged.coverage, sequential.coverage);
}

/// Issue 18: the robust rounds, which each range of points now does from its own cached
/// estimates, give exactly the rounds of whole accumulators, each weighted around the
/// previous round's mean (and the first around a given reference).
#[test]
fn the_robust_rounds_equal_whole_accumulators_round_by_round() {
    use cloud_dictionary::RobustMean;
    let points = surface_points(23, 9000);
    let cloud = PointCloud::new(points.clone()).unwrap();
    let radius = cloud.radius_for_points(40).unwrap();
    let (cloud, set) = extract(points, radius, &(0..9000).collect::<Vec<_>>());
    let heights = |k: usize| -> Vec<f64> {
        set.patches[k].signal.iter().enumerate().map(|(i, w)| 0.5 * w + 0.01 * ((k + i) % 3) as f64).collect()
    };
    let add = |acc: &mut Accumulator<f64>, k: usize| {
        acc.add_weighted_heights(&set.patches[k], &heights(k), 1.0 + (k % 3) as f64)
    };
    let scale = 0.5 * radius;
    let reference: Vec<Point3<f64>> =
        cloud.points().iter().map(|p| p + Vector3::new(0.0, 0.0, 0.1 * radius)).collect();
    for given in [None, Some(reference)] {
        let mean = RobustMean { weighting: Weighting::DistanceToCentre, scale: Some(scale), rounds: 2 };
        let averaged = mean
            .average(
                set.patches.len(),
                cloud.points(),
                given.clone(),
                |k| set.patches[k].indices.iter().copied(),
                add,
            )
            .unwrap();
        // The same rounds by hand, one whole accumulator each.
        let mut around = given;
        let mut out = None;
        for _ in 0..3 {
            let mut acc = Accumulator::new(cloud.n_points(), Weighting::DistanceToCentre).unwrap();
            if let Some(r) = around.take() {
                acc = acc.with_reference(r, scale).unwrap();
            }
            for k in 0..set.patches.len() {
                add(&mut acc, k).unwrap();
            }
            let round = acc.finish(&cloud).unwrap();
            around = Some(round.points.clone());
            out = Some(round);
        }
        let out = out.unwrap();
        assert_eq!(averaged.points, out.points);
        assert_eq!(averaged.coverage, out.coverage);
    }
}
