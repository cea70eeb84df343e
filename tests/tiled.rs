//! Tiled runs (issue 13): every output point identical to the untiled run's, bit for bit,
//! on many tiles, on seams through thin parts, with outliers and duplicates, for every
//! stage combination; and clear errors.

mod common;

use cloud_dictionary::denoise::{DenoiseParams, Denoiser, DictionaryChoice, TileLayout};
use cloud_dictionary::geometry::RelaxParams;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{rng::Rng, CentreStrategy, Error, Neighbourhood, PointCloud, Progress};
use nalgebra::Point3;
use std::ops::ControlFlow;

fn go(_: Progress) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// Runs `params` untiled and tiled with `layout`, asserts identical outputs, returns the
/// number of tiles.
fn assert_tiled_equals_untiled(cloud: &PointCloud<f64>, params: &DenoiseParams, layout: TileLayout) -> usize {
    let denoiser = Denoiser::new(params.clone()).unwrap();
    let whole = denoiser.denoise(cloud).unwrap();
    let tiled = denoiser.denoise_tiled(cloud, layout, &mut go).unwrap();
    let t = &tiled.report;
    for (i, (a, b)) in whole.points.iter().zip(&t.points).enumerate() {
        let same = a.coords.iter().zip(b.coords.iter()).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "{layout:?}: point {i} differs: {a} untiled, {b} tiled");
    }
    assert_eq!(whole.coverage, t.coverage, "{layout:?}: coverage");
    assert_eq!(whole.skipped_patches, t.skipped_patches);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&whole.mean_code_sizes), bits(&t.mean_code_sizes));
    assert_eq!(whole.noise.to_bits(), t.noise.to_bits());
    assert!(tiled.load_factor >= 1.0);
    tiled.tiles
}

fn quick() -> DenoiseParams {
    DenoiseParams { training_patches: 600, learning_iterations: 3, ..Default::default() }
}

fn bumpy(n: usize, sigma: f64, seed: u64) -> PointCloud<f64> {
    PointCloud::new(add_noise(&BumpySphere.sample(n, seed), sigma, seed + 1)).unwrap()
}

#[test]
fn many_tiles_give_the_untiled_output_bit_for_bit() {
    let cloud = bumpy(6000, 0.02, 3);
    for layout in [TileLayout::Side(0.5), TileLayout::Side(0.9), TileLayout::PointsPerTile(700)] {
        let tiles = assert_tiled_equals_untiled(&cloud, &quick(), layout);
        assert!(tiles >= 8, "{layout:?}: {tiles} tiles");
    }
    // One tile holding everything is the untiled run too.
    assert_eq!(assert_tiled_equals_untiled(&cloud, &quick(), TileLayout::Side(10.0)), 1);
    // The halos each stage starts from hold everything its tiles' points read: none grows.
    let tiled =
        Denoiser::new(quick()).unwrap().denoise_tiled(&cloud, TileLayout::PointsPerTile(700), &mut go);
    assert_eq!(tiled.unwrap().halo_growths, 0);
}

/// `PointsPerTile` fills tiles as asked on a surface that fills little of its bounding box
/// (a sphere: a box-filling estimate gives tiles of about a third of the points asked).
#[test]
fn points_per_tile_follows_the_occupancy() {
    let cloud = bumpy(20_000, 0.01, 5);
    let params = DenoiseParams { dictionary: DictionaryChoice::PlaneProjection, passes: 1, ..quick() };
    let denoiser = Denoiser::new(params).unwrap();
    for asked in [1500, 4000] {
        let tiled = denoiser.denoise_tiled(&cloud, TileLayout::PointsPerTile(asked), &mut go).unwrap();
        let per_tile = 20_000.0 / tiled.tiles as f64;
        let ratio = per_tile / asked as f64;
        assert!(
            (0.6..1.6).contains(&ratio),
            "asked {asked}, got {per_tile:.0} per tile over {} tiles",
            tiled.tiles
        );
    }
}

#[test]
fn every_stage_combination_is_exact() {
    let cloud = bumpy(3000, 0.015, 7);
    let base = quick();
    let variants = [
        DenoiseParams { passes: 1, ..base.clone() },
        DenoiseParams { passes: 3, ..base.clone() },
        DenoiseParams { tangential: None, ..base.clone() },
        DenoiseParams { dictionary: DictionaryChoice::PlaneProjection, ..base.clone() },
        DenoiseParams { dictionary: DictionaryChoice::Axiomatic, ..base.clone() },
        DenoiseParams { neighbourhood: Neighbourhood::Euclidean, ..base.clone() },
        DenoiseParams { neighbourhood: Neighbourhood::Geodesic { neighbours: 12 }, seed: 9, ..base.clone() },
        DenoiseParams { centres: CentreStrategy::Every, ..base.clone() },
        // Few centres: most points move by a neighbour's patch in the relaxation.
        DenoiseParams { centres: CentreStrategy::Covering { patches_per_point: 8, seed: 2 }, ..base.clone() },
        // Each pass its own centres: every point in the first, few in the refinement.
        DenoiseParams {
            centres: CentreStrategy::Every,
            refine_centres: CentreStrategy::Covering { patches_per_point: 8, seed: 2 },
            ..base.clone()
        },
        DenoiseParams { refine_centres: CentreStrategy::Every, passes: 3, ..base },
    ];
    for params in &variants {
        assert_tiled_equals_untiled(&cloud, params, TileLayout::Side(0.6));
    }
}

/// A thin plate (two sheets 0.04 apart, patch radius several times that) cut by seams
/// across and along it, with exact duplicates, a far outlier, a straggler, and the
/// points shuffled.
#[test]
fn seams_through_thin_parts_outliers_and_duplicates_are_exact() {
    let mut rng = Rng::new(11);
    let mut points: Vec<Point3<f64>> = (0..5000)
        .map(|i| {
            let (x, y) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-0.4, 0.4));
            let z = if i % 2 == 0 { 0.0 } else { 0.04 };
            Point3::new(x, y, z + 0.003 * rng.normal())
        })
        .collect();
    let duplicates: Vec<_> = points[..300].to_vec();
    points.extend(duplicates);
    points.push(Point3::new(0.02, 0.01, 0.6)); // far outlier
    points.push(Point3::new(-0.01, 0.0, 0.15)); // straggler within reach of the plate's patches
    let mut order: Vec<usize> = (0..points.len()).collect();
    rng.shuffle(&mut order);
    let cloud = PointCloud::new(order.iter().map(|&i| points[i]).collect()).unwrap();
    // Seams at x = -1 + k·0.25 cut across the plate; 0.2 cuts along y and z as well.
    for side in [0.25, 0.2] {
        let tiles = assert_tiled_equals_untiled(&cloud, &quick(), TileLayout::Side(side));
        assert!(tiles >= 8);
    }
    let thinned =
        DenoiseParams { centres: CentreStrategy::Covering { patches_per_point: 10, seed: 1 }, ..quick() };
    assert_tiled_equals_untiled(&cloud, &thinned, TileLayout::Side(0.25));
}

#[test]
fn the_plan_is_the_untiled_runs_choices() {
    let cloud = bumpy(3000, 0.02, 5);
    let denoiser = Denoiser::new(quick()).unwrap();
    let plan = denoiser.plan(&cloud).unwrap();
    let whole = denoiser.denoise(&cloud).unwrap();
    assert_eq!(plan.noise().to_bits(), whole.noise.to_bits());
    assert_eq!(plan.radius().to_bits(), whole.radius.to_bits());
    assert_eq!(plan.refine_radius().map(f64::to_bits), whole.refine_radius.map(f64::to_bits));
    assert_eq!(
        plan.dictionary().map(|d| d.coefficients().clone()),
        whole.dictionary.map(|d| d.coefficients().clone())
    );
    assert!(plan.spacing() > 0.0);
}

#[test]
fn bad_layouts_and_centres_are_clear_errors_and_tiles_can_be_cancelled() {
    let cloud = bumpy(1500, 0.02, 1);
    let denoiser = Denoiser::new(quick()).unwrap();
    for layout in [
        TileLayout::Side(0.0),
        TileLayout::Side(f64::NAN),
        TileLayout::Side(-1.0),
        TileLayout::PointsPerTile(0),
    ] {
        let result = denoiser.denoise_tiled(&cloud, layout, &mut go);
        assert!(matches!(result, Err(Error::InvalidParameter { .. })), "{layout:?}: {result:?}");
    }
    let cover =
        DenoiseParams { centres: CentreStrategy::FarthestPointCover { rounds: 2, seed: 1 }, ..quick() };
    let result = Denoiser::new(cover).unwrap().denoise_tiled(&cloud, TileLayout::Side(0.5), &mut go);
    assert!(matches!(result, Err(Error::InvalidParameter { name: "centres", .. })), "{result:?}");
    let cover = DenoiseParams {
        refine_centres: CentreStrategy::FarthestPointCover { rounds: 2, seed: 1 },
        ..quick()
    };
    let result = Denoiser::new(cover).unwrap().denoise_tiled(&cloud, TileLayout::Side(0.5), &mut go);
    assert!(matches!(result, Err(Error::InvalidParameter { name: "refine_centres", .. })), "{result:?}");
    let mut stop = |p: Progress| match p {
        Progress::Tile { stage: 2, .. } => ControlFlow::Break(()),
        _ => ControlFlow::Continue(()),
    };
    let result = denoiser.denoise_tiled(&cloud, TileLayout::Side(0.5), &mut stop);
    assert!(matches!(result, Err(Error::Cancelled { stage: "tiles" })), "{result:?}");
}

/// The Stanford bunny of the shared data folder (skipped with a message when it is
/// missing), with the full defaults, in 16 or more tiles.
#[test]
fn the_bunny_tiled_equals_the_bunny_untiled() {
    let Some(path) = common::shared_bunny() else { return };
    let points = cloud_dictionary::io::read(&path).unwrap().points;
    let noisy = add_noise(&points, 0.001, 3);
    let cloud = PointCloud::new(noisy).unwrap();
    let tiles =
        assert_tiled_equals_untiled(&cloud, &DenoiseParams::default(), TileLayout::PointsPerTile(2000));
    assert!(tiles >= 16, "{tiles} tiles");
}

/// The halo adapts: started at zero it grows where the points read beyond it, and the
/// output stays the same (this is what makes the completeness checks count: without them
/// a zero halo would cut every patch at the seams).
#[test]
fn a_halo_started_at_zero_grows_to_the_exact_output() {
    let cloud = bumpy(4000, 0.02, 13);
    let denoiser = Denoiser::new(quick()).unwrap();
    let whole = denoiser.denoise(&cloud).unwrap();
    let tiled = denoiser.denoise_tiled_with_halo(&cloud, TileLayout::Side(0.5), 0.0, &mut go).unwrap();
    assert!(tiled.halo_growths >= tiled.tiles, "{} growths, {} tiles", tiled.halo_growths, tiled.tiles);
    assert!(whole.points.iter().zip(&tiled.report.points).all(|(a, b)| a == b));
    assert_eq!(whole.coverage, tiled.report.coverage);
    // A relaxation whose neighbours reach farther than the patches (12 spacings).
    let wide = DenoiseParams {
        tangential: Some(RelaxParams { kernel_width: 4.0, ..Default::default() }),
        ..quick()
    };
    let wide = Denoiser::new(wide).unwrap();
    let whole = wide.denoise(&cloud).unwrap();
    let tiled = wide.denoise_tiled_with_halo(&cloud, TileLayout::Side(0.5), 0.0, &mut go).unwrap();
    assert!(whole.points.iter().zip(&tiled.report.points).all(|(a, b)| a == b));
    // A point in cube 11 of the tile grid but one ulp below that cube's corner as rebuilt
    // from the grid (`low + 11 · side`): a tile's own points are loaded whatever the box
    // says.
    let (low, side, edge) = (-8.168304251898528, 1.0895618472109856, 3.8168760674223132);
    let mut rng = Rng::new(21);
    let mut points: Vec<_> = (0..3000)
        .map(|_| Point3::new(rng.uniform_in(low, 4.5), rng.uniform_in(0.0, 3.0), 0.002 * rng.normal()))
        .collect();
    points.extend([Point3::new(low, 1.5, 0.0), Point3::new(edge, 1.5, 0.0)]);
    let strip = PointCloud::new(points).unwrap();
    let plane =
        Denoiser::new(DenoiseParams { dictionary: DictionaryChoice::PlaneProjection, ..quick() }).unwrap();
    let whole = plane.denoise(&strip).unwrap();
    let tiled = plane.denoise_tiled_with_halo(&strip, TileLayout::Side(side), 0.0, &mut go).unwrap();
    assert!(whole.points.iter().zip(&tiled.report.points).all(|(a, b)| a == b));
    for halo in [-1.0, f64::INFINITY] {
        let result = denoiser.denoise_tiled_with_halo(&cloud, TileLayout::Side(0.5), halo, &mut go);
        assert!(matches!(result, Err(Error::InvalidParameter { name: "first_halo", .. })));
    }
}

/// Noise of several point spacings (as in a dense scan) and halos wider than the tiles:
/// most points centre no patch and relax by the patches around them, found wherever the
/// passes moved them.
#[test]
fn dense_noisy_clouds_relax_exactly_with_few_centres() {
    let cloud = bumpy(5_000, 0.2, 13);
    let params = DenoiseParams { dictionary: DictionaryChoice::PlaneProjection, ..quick() };
    let tiles = assert_tiled_equals_untiled(&cloud, &params, TileLayout::Side(0.5));
    assert!(tiles >= 8);
}
