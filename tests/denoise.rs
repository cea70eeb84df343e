//! End-to-end denoising on the synthetic default, I/O round trips and bad inputs.

mod common;

use cloud_dictionary::denoise::{
    estimate_noise, DenoiseParams, Denoiser, DictionaryChoice, NoiseChoice, StoppingRule,
};
use cloud_dictionary::metrics::TriangleMesh;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, CentreStrategy, Error, PatchExtractor, PatchParams, PointCloud};
use nalgebra::Point3;

fn run(noisy: &[Point3<f64>], dictionary: DictionaryChoice) -> Vec<Point3<f64>> {
    let cloud = PointCloud::new(noisy.to_vec()).unwrap();
    let params =
        DenoiseParams { dictionary, training_patches: 2000, learning_iterations: 6, ..Default::default() };
    Denoiser::new(params).unwrap().denoise(&cloud).unwrap().points
}

/// At 1% and 2% noise the learned dictionary cuts the point-to-surface error of the noisy
/// input by at least 5x (the `denoise` example measures about 18x at 1% on 30,000 points),
/// and beats the PCA-plane projection.
#[test]
fn denoising_the_synthetic_default_at_two_noise_levels() {
    let clean = BumpySphere.sample(12_000, 3);
    let (v, t) = BumpySphere.mesh(300, 600);
    let mesh = TriangleMesh::new(&v, &t).unwrap();
    for (sigma, seed) in [(0.01, 4), (0.02, 5)] {
        let noisy = add_noise(&clean, sigma, seed);
        let before = mesh.mean_squared_distance(&noisy).unwrap();
        let learned = mesh.mean_squared_distance(&run(&noisy, DictionaryChoice::Learned)).unwrap();
        let plane = mesh.mean_squared_distance(&run(&noisy, DictionaryChoice::PlaneProjection)).unwrap();
        assert!(learned < before / 5.0, "σ = {sigma}: {learned:e} vs noisy {before:e}");
        assert!(learned < plane, "σ = {sigma}: learned {learned:e} vs plane {plane:e}");
    }
}

/// Issue 12, item 3: with about a third of the points exact duplicates (merged scans), the
/// run failed at its very end (the relaxation's spacing read 0).
#[test]
fn clouds_with_many_exact_duplicates_are_denoised() {
    let clean = BumpySphere.sample(3000, 31);
    let mut noisy = add_noise(&clean, 0.01, 32);
    let copies: Vec<Point3<f64>> = noisy.iter().step_by(2).copied().collect();
    noisy.extend(copies);
    let cloud = PointCloud::new(noisy.clone()).unwrap();
    let params = DenoiseParams { training_patches: 500, learning_iterations: 2, ..Default::default() };
    let report = Denoiser::new(params).unwrap().denoise(&cloud).unwrap();
    assert_eq!(report.points.len(), noisy.len());
    assert!(report.points.iter().all(|p| p.coords.iter().all(|c| c.is_finite())));
}

/// Issue 18: the report times every stage, and the stages (which do not overlap) add up to
/// no more than the whole run.
#[test]
fn the_stage_timings_cover_the_run() {
    let noisy = add_noise(&BumpySphere.sample(4000, 1), 0.01, 2);
    let params = DenoiseParams { training_patches: 500, learning_iterations: 2, ..Default::default() };
    let t = Denoiser::new(params).unwrap().denoise(&PointCloud::new(noisy).unwrap()).unwrap().timings;
    let stages = [t.estimate, t.learn, t.extract, t.code, t.average, t.relax];
    assert!(stages.iter().all(|d| !d.is_zero()), "{t:?}");
    assert!(stages.iter().sum::<std::time::Duration>() <= t.total, "{t:?}");
}

#[test]
fn denoising_is_deterministic() {
    let noisy = add_noise(&BumpySphere.sample(4000, 1), 0.01, 2);
    assert_eq!(run(&noisy, DictionaryChoice::Learned), run(&noisy, DictionaryChoice::Learned));
}

#[test]
fn the_noise_estimate_tracks_the_true_level() {
    let clean = BumpySphere.sample(20_000, 8);
    // Issue 14: surface detail no longer inflates the estimate at low noise (it was +27%
    // at σ = 0.005 with one quadratic fit per 100-point patch).
    let mut previous = 0.0;
    for sigma in [0.0025, 0.005, 0.01, 0.02] {
        let noisy = PointCloud::new(add_noise(&clean, sigma, 9)).unwrap();
        let estimate = estimate_noise(&noisy, 0).unwrap();
        assert!((estimate / sigma - 1.0).abs() < 0.1, "σ = {sigma}: estimated {estimate}");
        assert!(estimate > previous);
        previous = estimate;
    }
}

#[test]
fn files_round_trip_and_bad_inputs_are_errors() {
    let points = BumpySphere.sample(100, 1);
    let dir = std::env::temp_dir().join(format!("cloud-dictionary-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["a.ply", "a.xyz"] {
        io::write(dir.join(name), &points).unwrap();
        assert_eq!(io::read(dir.join(name)).unwrap().points, points);
    }
    std::fs::write(dir.join("empty.xyz"), "").unwrap();
    let empty = io::read(dir.join("empty.xyz")).unwrap();
    assert!(matches!(PointCloud::new(empty.points), Err(Error::Empty { .. })));
    std::fs::write(dir.join("nan.xyz"), "0 0 0\n1 nan 2\n").unwrap();
    assert!(matches!(io::read(dir.join("nan.xyz")), Err(Error::Malformed { line: 2, .. })));
    assert!(matches!(io::read(dir.join("missing.ply")), Err(Error::Io { .. })));
    assert!(matches!(io::write(dir.join("a.obj"), &points), Err(Error::InvalidParameter { .. })));
    std::fs::remove_dir_all(&dir).ok();
    // A tiny cloud cannot give a point spacing.
    let tiny = PointCloud::new(points[..5].to_vec()).unwrap();
    assert!(matches!(Denoiser::default().denoise(&tiny), Err(Error::Empty { .. })));
    // Invalid parameters.
    assert!(Denoiser::new(DenoiseParams { n_atoms: 0, ..Default::default() }).is_err());
    assert!(Denoiser::new(DenoiseParams {
        radius: cloud_dictionary::denoise::RadiusChoice::Fixed(-1.0),
        ..Default::default()
    })
    .is_err());
}

#[test]
fn invalid_denoising_parameters_are_errors() {
    use cloud_dictionary::denoise::{PatchPursuit, RadiusChoice};
    use cloud_dictionary::geometry::RelaxParams;
    let bad = |p: DenoiseParams| matches!(Denoiser::new(p), Err(Error::InvalidParameter { .. }));
    let d = DenoiseParams::default;
    assert!(bad(DenoiseParams { refine_radius: RadiusChoice::PointsPerPatch(2), ..d() }));
    assert!(bad(DenoiseParams { refine_radius: RadiusChoice::Fixed(f64::NAN), ..d() }));
    let omp = |sparsity, stopping| PatchPursuit::Omp { sparsity, stopping };
    assert!(bad(DenoiseParams { pursuit: omp(4, StoppingRule::AtomPenalty(-1.0)), ..d() }));
    assert!(bad(DenoiseParams { pursuit: omp(4, StoppingRule::NoiseTarget(f64::INFINITY)), ..d() }));
    assert!(bad(DenoiseParams { pursuit: omp(0, StoppingRule::AtomPenalty(2.0)), ..d() }));
    assert!(bad(DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: 0.0 }, ..d() }));
    assert!(bad(DenoiseParams { fit_weight_exponent: -1.0, ..d() }));
    assert!(bad(DenoiseParams { robust_scale: Some(0.0), ..d() }));
    assert!(bad(DenoiseParams { tangential: Some(RelaxParams { step: 2.0, ..Default::default() }), ..d() }));
    assert!(bad(DenoiseParams { passes: 0, ..d() }));
    let none = CentreStrategy::Covering { patches_per_point: 0, seed: 0 };
    assert!(bad(DenoiseParams { centres: none.clone(), ..d() }));
    assert!(bad(DenoiseParams { refine_centres: none, ..d() }));
    assert!(Denoiser::new(DenoiseParams { robust_scale: None, tangential: None, passes: 1, ..d() }).is_ok());
}

/// The first pass codes around `centres`, the others around `refine_centres`: with one
/// pass the refinement's centres change nothing; with two, each choice changes the output.
#[test]
fn each_pass_codes_around_its_own_centres() {
    let cloud = PointCloud::new(add_noise(&BumpySphere.sample(3000, 41), 0.01, 42)).unwrap();
    let quick = DenoiseParams { training_patches: 500, learning_iterations: 2, ..Default::default() };
    let out = |p: DenoiseParams| Denoiser::new(p).unwrap().denoise(&cloud).unwrap().points;
    let few = CentreStrategy::Covering { patches_per_point: 5, seed: 0 };
    let one = DenoiseParams { passes: 1, ..quick.clone() };
    assert_eq!(out(one.clone()), out(DenoiseParams { refine_centres: few.clone(), ..one }));
    let default = out(quick.clone());
    assert_ne!(default, out(DenoiseParams { centres: few.clone(), ..quick.clone() }));
    assert_ne!(default, out(DenoiseParams { refine_centres: few, ..quick }));
}

/// The averaging runs in fixed blocks merged in order, coding and extraction one patch per
/// task: one thread and all threads give the same bits.
#[test]
fn denoising_does_not_depend_on_the_thread_count() {
    let noisy = add_noise(&BumpySphere.sample(5000, 21), 0.01, 22);
    let all = run(&noisy, DictionaryChoice::Learned);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let one = pool.install(|| run(&noisy, DictionaryChoice::Learned));
    assert_eq!(all, one);
}

/// Two parallel sheets 8σ apart, closer than a patch radius: Euclidean balls straddle them
/// and pull both toward the middle; geodesic balls and one-sheet patches each keep them
/// apart, and the defaults (both, with the automatic noise estimate) do.
#[test]
fn geodesic_and_one_sheet_patches_keep_a_thin_part_apart() {
    use cloud_dictionary::rng::Rng;
    use cloud_dictionary::Neighbourhood;
    let mut rng = Rng::new(5);
    let (gap, sigma) = (0.08, 0.01);
    let clean: Vec<Point3<f64>> = (0..8000)
        .map(|i| {
            let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
            Point3::new(x, y, if i % 2 == 0 { 0.0 } else { gap })
        })
        .collect();
    let noisy: Vec<Point3<f64>> = clean
        .iter()
        .map(|p| {
            Point3::new(p.x + sigma * rng.normal(), p.y + sigma * rng.normal(), p.z + sigma * rng.normal())
        })
        .collect();
    let cloud = PointCloud::new(noisy).unwrap();
    let error = |neighbourhood, one_sheet, noise| {
        let params = DenoiseParams {
            neighbourhood,
            one_sheet,
            noise,
            training_patches: 1000,
            learning_iterations: 3,
            ..Default::default()
        };
        let out = Denoiser::new(params).unwrap().denoise(&cloud).unwrap().points;
        // Squared distance to the nearer sheet, away from the open border.
        let inner: Vec<f64> = out
            .iter()
            .filter(|p| p.x.abs() < 0.8 && p.y.abs() < 0.8)
            .map(|p| p.z.abs().min((p.z - gap).abs()).powi(2))
            .collect();
        inner.iter().sum::<f64>() / inner.len() as f64
    };
    let (geodesic, fixed) = (Neighbourhood::Geodesic { neighbours: 6 }, NoiseChoice::Fixed(sigma));
    let euclidean = error(Neighbourhood::Euclidean, false, fixed);
    let geodesic_balls = error(geodesic, false, fixed);
    let one_sheet = error(Neighbourhood::Euclidean, true, fixed);
    let defaults = error(geodesic, true, NoiseChoice::Automatic);
    assert!(geodesic_balls < 0.5 * euclidean, "geodesic {geodesic_balls:e} vs Euclidean {euclidean:e}");
    assert!(one_sheet < 0.5 * euclidean, "one sheet {one_sheet:e} vs Euclidean {euclidean:e}");
    assert!(defaults < 0.2 * sigma * sigma, "defaults {defaults:e}");
}

/// The Stanford bunny from the shared data folder parses with all its faces (skipped with a
/// message when the folder is absent).
#[test]
fn the_stanford_bunny_parses() {
    let Some(path) = common::shared_bunny() else { return };
    let file = io::read(&path).unwrap();
    assert_eq!(file.points.len(), 35_947);
    assert_eq!(file.triangles().len(), 69_451);
}

#[test]
fn cross_validated_radius_grows_with_the_noise_and_respects_the_floor() {
    use cloud_dictionary::denoise::PatchPursuit;
    let clean = BumpySphere.sample(15_000, 11);
    let pursuit = PatchPursuit::Omp { sparsity: 4, stopping: StoppingRule::NoiseTarget(1.1) };
    let denoiser = Denoiser::new(DenoiseParams { pursuit, ..Default::default() }).unwrap();
    let mut previous = 0.0;
    for (sigma, seed) in [(0.005, 12), (0.02, 13), (0.04, 14)] {
        let cloud = PointCloud::new(add_noise(&clean, sigma, seed)).unwrap();
        let radius = denoiser.select_radius(&cloud, sigma).unwrap();
        // The documented floor: no radius below 3σ.
        assert!(radius >= 3.0 * sigma, "σ = {sigma}: r = {radius}");
        assert!(radius > previous, "σ = {sigma}: r = {radius} after {previous}");
        previous = radius;
    }
    let tiny = PointCloud::new(clean[..5].to_vec()).unwrap();
    assert!(denoiser.select_radius(&tiny, 0.01).is_err());
}

#[test]
fn learn_dictionary_is_the_first_pass_learner() {
    let clean = BumpySphere.sample(4_000, 3);
    let cloud = PointCloud::new(add_noise(&clean, 0.01, 4)).unwrap();
    let params =
        DenoiseParams { passes: 1, tangential: None, training_patches: 500, ..DenoiseParams::default() };
    let denoiser = Denoiser::new(params.clone()).unwrap();
    let report = denoiser.denoise(&cloud).unwrap();
    // The denoiser works on the cloud in spatial order.
    let cloud = PointCloud::new(cloud.spatial_order().iter().map(|&i| cloud.points()[i]).collect()).unwrap();
    let patches = PatchExtractor::new(PatchParams {
        neighbourhood: params.neighbourhood,
        sheet_noise: Some(report.noise),
        ..PatchParams::with_radius(report.radius)
    })
    .unwrap()
    .extract_at(&cloud, &denoiser.training_centres(&cloud))
    .unwrap();
    assert!(patches.patches.len() <= 500);
    let learned = denoiser.learn_dictionary(&patches.patches, report.noise / report.radius).unwrap();
    assert_eq!(Some(learned.coefficients()), report.dictionary.as_ref().map(|d| d.coefficients()));
    assert!(denoiser.learn_dictionary(&[], 0.1).is_err());
}

/// Issue 12, item 4: the radius cross-validation split held-out points by index parity, so
/// two clusters interleaved by index failed (`patches for radius selection is empty`) while
/// the same points shuffled succeeded. Samples and folds now come from the points' positions:
/// the spacing is identical, and the noise estimate and the chosen radius are the same up to
/// rounding, in any order.
#[test]
fn the_estimates_do_not_depend_on_the_point_order() {
    let far = BumpySphere.sample(1500, 9);
    let interleaved: Vec<Point3<f64>> = (0..3000)
        .map(|i| if i % 2 == 0 { far[i / 2] } else { far[i / 2] + nalgebra::Vector3::new(10.0, 0.0, 0.0) })
        .collect();
    let noisy = add_noise(&interleaved, 0.01, 3);
    let mut shuffled = noisy.clone();
    cloud_dictionary::rng::Rng::new(4).shuffle(&mut shuffled);
    let (a, b) = (PointCloud::new(noisy).unwrap(), PointCloud::new(shuffled).unwrap());
    assert_eq!(a.spacing().unwrap(), b.spacing().unwrap());
    let sigma = |c: &PointCloud<f64>| estimate_noise(c, 1).unwrap();
    assert!((sigma(&a) - sigma(&b)).abs() <= 1e-12 * sigma(&a), "{} vs {}", sigma(&a), sigma(&b));
    let denoiser = Denoiser::default();
    let (ra, rb) = (denoiser.select_radius(&a, 0.01).unwrap(), denoiser.select_radius(&b, 0.01).unwrap());
    assert!((ra - rb).abs() <= 1e-12 * ra, "{ra} vs {rb}");
}

/// Issue 13: the denoiser works on the points in spatial (Morton) order and maps the
/// result back, so the same points in another order give the same output, point for point
/// and bit for bit (and a patch's points lie close in memory).
#[test]
fn the_output_does_not_depend_on_the_point_order() {
    let noisy = add_noise(&BumpySphere.sample(5000, 11), 0.01, 12);
    let mut order: Vec<usize> = (0..noisy.len()).collect();
    cloud_dictionary::rng::Rng::new(13).shuffle(&mut order);
    let shuffled: Vec<Point3<f64>> = order.iter().map(|&i| noisy[i]).collect();
    let params = DenoiseParams { training_patches: 500, learning_iterations: 3, ..Default::default() };
    let denoiser = Denoiser::new(params).unwrap();
    let a = denoiser.denoise(&PointCloud::new(noisy).unwrap()).unwrap();
    let b = denoiser.denoise(&PointCloud::new(shuffled).unwrap()).unwrap();
    for (k, &i) in order.iter().enumerate() {
        assert_eq!(b.points[k], a.points[i], "point {i}");
        assert_eq!(b.coverage[k], a.coverage[i]);
    }
}

/// Issue 16: normals from the last pass's frames, consistently oriented: on a noisy
/// sphere every one points outward and lies within a few degrees of the true normal, the
/// same whatever the point order; tiled runs refuse them.
#[test]
fn normals_point_outward_and_follow_the_surface() {
    let mut rng = cloud_dictionary::rng::Rng::new(21);
    let clean: Vec<Point3<f64>> = (0..6000)
        .map(|_| {
            let v = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            Point3::from(v)
        })
        .collect();
    let noisy = add_noise(&clean, 0.01, 22);
    let params =
        DenoiseParams { normals: true, training_patches: 500, learning_iterations: 3, ..Default::default() };
    let denoiser = Denoiser::new(params).unwrap();
    let report = denoiser.denoise(&PointCloud::new(noisy.clone()).unwrap()).unwrap();
    let normals = report.normals.expect("normals asked for");
    let mut angles: Vec<f64> = normals
        .iter()
        .zip(&clean)
        .map(|(n, c)| n.dot(&c.coords).clamp(-1.0, 1.0).acos().to_degrees())
        .collect();
    angles.sort_by(f64::total_cmp);
    assert!(angles[angles.len() - 1] < 90.0, "a normal points inward: {}°", angles[angles.len() - 1]);
    assert!(angles[angles.len() / 2] < 5.0, "median angle {}°", angles[angles.len() / 2]);
    assert!(normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-9));
    let mut order: Vec<usize> = (0..noisy.len()).collect();
    cloud_dictionary::rng::Rng::new(23).shuffle(&mut order);
    let shuffled: Vec<Point3<f64>> = order.iter().map(|&i| noisy[i]).collect();
    let again = denoiser.denoise(&PointCloud::new(shuffled).unwrap()).unwrap().normals.unwrap();
    assert!(order.iter().enumerate().all(|(k, &i)| again[k] == normals[i]));
    let none = Denoiser::default().denoise(&PointCloud::new(noisy.clone()).unwrap()).unwrap();
    assert!(none.normals.is_none());
    let tiled = denoiser.denoise_tiled(
        &PointCloud::new(noisy).unwrap(),
        cloud_dictionary::TileLayout::Side(0.5),
        &mut |_| std::ops::ControlFlow::Continue(()),
    );
    assert!(matches!(tiled, Err(Error::InvalidParameter { name: "normals", .. })));
}

/// Issue 14: far stray points are flagged, noisy points (stragglers 4σ off included) are
/// not, the points stay in the output unless dropped, and flagging can be turned off.
#[test]
fn far_outliers_are_flagged_and_noisy_points_are_not() {
    let mut points = add_noise(&BumpySphere.sample(6000, 21), 0.01, 22);
    // Stragglers: 4σ along the radius.
    for p in points.iter_mut().step_by(500) {
        *p = Point3::from(p.coords * (1.0 + 0.04 / p.coords.norm()));
    }
    let n = points.len();
    let strays: Vec<Point3<f64>> = (0..8)
        .map(|i| {
            let a = i as f64 * 0.8;
            Point3::new(a.cos(), a.sin(), 0.3 * (i as f64 - 4.0) / 4.0) * (1.25 + 0.05 * i as f64)
        })
        .collect();
    points.extend(&strays);
    let cloud = PointCloud::new(points).unwrap();
    let quick = DenoiseParams { dictionary: DictionaryChoice::Axiomatic, ..Default::default() };
    let report = Denoiser::new(quick.clone()).unwrap().denoise(&cloud).unwrap();
    let flags = report.outliers.as_ref().expect("flagged by default");
    let flagged: Vec<usize> = (0..flags.len()).filter(|&i| flags[i]).collect();
    assert_eq!(flagged, (n..n + strays.len()).collect::<Vec<_>>());
    assert_eq!(report.points.len(), n + strays.len());
    assert_eq!(report.without_outliers(), report.points[..n].to_vec());
    let off = Denoiser::new(DenoiseParams { outliers: false, ..quick }).unwrap().denoise(&cloud).unwrap();
    assert!(off.outliers.is_none());
    assert_eq!(off.points, report.points, "flagging does not move a point");
}
