//! End-to-end denoising on the synthetic default, I/O round trips and bad inputs.

use cloud_dictionary::denoise::{estimate_noise, DenoiseParams, Denoiser, DictionaryChoice, StoppingRule};
use cloud_dictionary::metrics::TriangleMesh;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{io, Error, PointCloud};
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

#[test]
fn denoising_is_deterministic() {
    let noisy = add_noise(&BumpySphere.sample(4000, 1), 0.01, 2);
    assert_eq!(run(&noisy, DictionaryChoice::Learned), run(&noisy, DictionaryChoice::Learned));
}

#[test]
fn the_noise_estimate_tracks_the_true_level() {
    let clean = BumpySphere.sample(20_000, 8);
    let cloud = PointCloud::new(clean.clone()).unwrap();
    let radius = cloud.radius_for_points(100).unwrap();
    // Surface detail beyond a quadratic at the patch scale inflates the estimate at low
    // noise (measured: +27% at σ = 0.005), so the tolerance grows as σ falls.
    let mut previous = 0.0;
    for (sigma, tolerance) in [(0.005, 0.35), (0.01, 0.15), (0.02, 0.15)] {
        let noisy = PointCloud::new(add_noise(&clean, sigma, 9)).unwrap();
        let estimate = estimate_noise(&noisy, radius, 0).unwrap();
        assert!((estimate / sigma - 1.0).abs() < tolerance, "σ = {sigma}: estimated {estimate}");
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

/// The Stanford bunny from the shared data folder parses with all its faces (skipped with a
/// message when the folder is absent).
#[test]
fn the_stanford_bunny_parses() {
    let dir = std::env::var("CLOUD_DICTIONARY_DATA").unwrap_or_else(|_| "../shared/data".into());
    let path = std::path::Path::new(&dir).join("stanford-bunny/bun_zipper.ply");
    if !path.exists() {
        eprintln!("skipping: {} not found (set CLOUD_DICTIONARY_DATA)", path.display());
        return;
    }
    let file = io::read(&path).unwrap();
    assert_eq!(file.points.len(), 35_947);
    assert_eq!(file.triangles.len(), 69_451);
}

#[test]
fn cross_validated_radius_grows_with_the_noise_and_respects_the_floor() {
    use cloud_dictionary::denoise::{select_radius, MIN_RADIUS_IN_SIGMAS};
    use cloud_dictionary::{AnyBasis, BasisDescriptor};
    let clean = BumpySphere.sample(15_000, 11);
    let basis = || AnyBasis::new(BasisDescriptor::Cosine { order: 5 }).unwrap();
    let mut previous = 0.0;
    for (sigma, seed) in [(0.005, 12), (0.02, 13), (0.04, 14)] {
        let cloud = PointCloud::new(add_noise(&clean, sigma, seed)).unwrap();
        let radius =
            select_radius(&cloud, sigma, basis(), 25, (4, StoppingRule::NoiseTarget(1.1)), 0).unwrap();
        assert!(radius >= MIN_RADIUS_IN_SIGMAS * sigma, "σ = {sigma}: r = {radius}");
        assert!(radius > previous, "σ = {sigma}: r = {radius} after {previous}");
        previous = radius;
    }
    let tiny = PointCloud::new(clean[..5].to_vec()).unwrap();
    assert!(select_radius(&tiny, 0.01, basis(), 25, (4, StoppingRule::NoiseTarget(1.1)), 0).is_err());
}
