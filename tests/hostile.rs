//! The hostile-input suite (issue 12): every public entry point against empty, tiny,
//! degenerate, non-finite, huge and mismatched inputs and absurd parameters. Each case
//! asserts a specific error kind or a documented result; the one test runs them all under
//! `catch_unwind` with an allocation cap per case, so a panic, a wrong outcome or an
//! allocation beyond the case's budget is reported by name (an allocation beyond the cap
//! that the crate does not handle aborts the run, after the case's name was printed).
//!
//! `HOSTILE_PRINT=1 cargo test --release --test hostile -- --nocapture` prints every
//! case's outcome.

#[path = "common/capped.rs"]
mod capped;

use capped::{capped, reader_budget, BYTES_PER_INPUT_BYTE};
use cloud_dictionary::denoise::estimate_noise;
use cloud_dictionary::geometry::{relax_tangentially, RelaxParams};
use cloud_dictionary::io::{parse_ply, parse_xyz};
use cloud_dictionary::learn::Initialization;
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::*;
use nalgebra::{DMatrix, DVector, Point2, Point3, Vector3};
use std::ops::ControlFlow;

/// What a case may allocate beyond what was live when it started, unless it says otherwise.
const DEFAULT_BUDGET: usize = 256 << 20;

/// Why a case failed.
#[derive(Debug)]
struct Failure(String);

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure(format!("setup failed: {e}"))
    }
}

impl From<String> for Failure {
    fn from(s: String) -> Self {
        Failure(s)
    }
}

type Outcome = std::result::Result<(), Failure>;

/// A case's body.
type Run = Box<dyn Fn() -> Outcome>;
/// An entry point run on a cloud, given the outcome it must have there.
type CloudRun = Box<dyn Fn(&PointCloud<f64>, &'static str) -> Outcome>;
/// Makes a solver.
type MakeSolver = Box<dyn Fn() -> Result<Box<dyn Pursuit<f64>>>>;
/// Makes a signal of a length.
type MakeSignal = Box<dyn Fn(usize) -> DVector<f64>>;
/// A dictionary and a grid to sample it at.
type Fixture = (BasisDictionary<f64, CosineBasis>, Vec<Point2<f64>>);

struct Case {
    name: String,
    budget: usize,
    run: Run,
}

struct Suite(Vec<Case>);

impl Suite {
    fn add(&mut self, name: impl Into<String>, run: impl Fn() -> Outcome + 'static) {
        self.0.push(Case { name: name.into(), budget: DEFAULT_BUDGET, run: Box::new(run) });
    }

    fn add_with_budget(
        &mut self,
        name: impl Into<String>,
        budget: usize,
        run: impl Fn() -> Outcome + 'static,
    ) {
        self.0.push(Case { name: name.into(), budget, run: Box::new(run) });
    }
}

/// The variant's name, what the cases compare.
fn kind(e: &Error) -> &'static str {
    match e {
        Error::InvalidParameter { .. } => "InvalidParameter",
        Error::TooLarge { .. } => "TooLarge",
        Error::DimensionMismatch { .. } => "DimensionMismatch",
        Error::NonFinite { .. } => "NonFinite",
        Error::OutOfRange { .. } => "OutOfRange",
        Error::Empty { .. } => "Empty",
        Error::DegenerateAtom { .. } => "DegenerateAtom",
        Error::TooFewSamples { .. } => "TooFewSamples",
        Error::BasisMismatch { .. } => "BasisMismatch",
        Error::Io { .. } => "Io",
        Error::Malformed { .. } => "Malformed",
        Error::MalformedBinary { .. } => "MalformedBinary",
        Error::LinearAlgebra { .. } => "LinearAlgebra",
        Error::Cancelled { .. } => "Cancelled",
        _ => "other",
    }
}

/// `Ok` if `result` is the error `expected`, or any `Ok` when `expected` is `"ok"`.
fn expect<T>(expected: &str, result: Result<T>) -> Outcome {
    let printed = std::env::var_os("HOSTILE_PRINT").is_some();
    let actual = match &result {
        Ok(_) => "ok",
        Err(e) => kind(e),
    };
    if printed {
        match &result {
            Ok(_) => eprintln!("    -> ok"),
            Err(e) => eprintln!("    -> {}: {e}", kind(e)),
        }
    }
    if actual == expected {
        Ok(())
    } else {
        Err(Failure(match result {
            Ok(_) => format!("expected {expected}, got Ok"),
            Err(e) => format!("expected {expected}, got {}: {e}", kind(&e)),
        }))
    }
}

/// Checks a condition on a successful result.
fn check(condition: bool, what: &str) -> Outcome {
    if condition {
        Ok(())
    } else {
        Err(Failure(format!("documented result violated: {what}")))
    }
}

// ---------------------------------------------------------------- clouds

/// The clouds every cloud entry point meets, with what `PointCloud::new` does with them.
fn clouds() -> Vec<(&'static str, Vec<Point3<f64>>, &'static str)> {
    let sphere = add_noise(&BumpySphere.sample(1500, 7), 0.01, 8);
    let with = |p: Point3<f64>| {
        let mut s = sphere.clone();
        s.insert(700, p);
        s
    };
    let mut out = vec![("empty", Vec::new(), "Empty")];
    let tiny: [&'static str; 8] =
        ["1 point", "2 points", "3 points", "4 points", "5 points", "6 points", "7 points", "8 points"];
    for (k, name) in tiny.into_iter().enumerate() {
        out.push((name, sphere[..=k].to_vec(), "ok"));
    }
    out.extend([
        ("all equal", vec![Point3::new(1.0, 2.0, 3.0); 300], "ok"),
        ("collinear", (0..300).map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.0)).collect(), "ok"),
        (
            "coplanar grid",
            (0..900).map(|i| Point3::new((i % 30) as f64, (i / 30) as f64, 0.0)).collect(),
            "ok",
        ),
        ("noisy sphere", sphere.clone(), "ok"),
        ("a NaN", with(Point3::new(f64::NAN, 0.0, 0.0)), "NonFinite"),
        ("an infinity", with(Point3::new(0.0, f64::INFINITY, 0.0)), "NonFinite"),
        ("a point at 1e300", with(Point3::new(0.0, 0.0, 1e300)), "OutOfRange"),
        ("a point at -1e149", with(Point3::new(-1e149, 0.0, 0.0)), "OutOfRange"),
        ("an outlier at 1e100", with(Point3::new(1e100, 0.0, 0.0)), "ok"),
        ("scaled by 1e-300", sphere.iter().map(|p| p * 1e-300).collect(), "ok"),
        ("scaled by 1e140", sphere.iter().map(|p| p * 1e140).collect(), "ok"),
        (
            "a third duplicates",
            {
                let mut s = sphere.clone();
                s.extend(sphere.iter().step_by(2).copied());
                s
            },
            "ok",
        ),
        (
            "two clusters interleaved by index",
            {
                let far = BumpySphere.sample(800, 9);
                (0..1600)
                    .map(|i| if i % 2 == 0 { far[i / 2] } else { far[i / 2] + Vector3::new(10.0, 0.0, 0.0) })
                    .collect()
            },
            "ok",
        ),
    ]);
    out
}

/// What each entry point gives on each constructible cloud (by cloud name), in the order of
/// [`cloud_entry_points`]. Small clouds cannot give a spacing (9 points are needed) or the
/// patches the estimates need; degenerate ones have no spread or no usable patch.
fn expected_for(cloud: &str) -> [&'static str; 13] {
    const NO_SPACING: [&str; 13] = [
        "Empty", "Empty", "Empty", "ok", "ok", "Empty", "Empty", "Empty", "Empty", "Empty", "Empty", "ok",
        "ok",
    ];
    match cloud {
        "1 point" | "2 points" | "3 points" | "4 points" | "5 points" | "6 points" | "7 points"
        | "8 points" | "all equal" => NO_SPACING,
        // A line has no surface: its patches are degenerate and skipped.
        "collinear" => {
            ["ok", "ok", "ok", "ok", "ok", "Empty", "Empty", "Empty", "Empty", "Empty", "Empty", "ok", "ok"]
        }
        // Squared distances below 1e-308 underflow: the spacing reads 0.
        "scaled by 1e-300" => NO_SPACING,
        _ => ["ok"; 13],
    }
}

/// A patch set, or [`Error::Empty`] if it has no patch.
fn non_empty(set: PatchSet<f64>) -> Result<PatchSet<f64>> {
    if set.patches.is_empty() {
        return Err(Error::Empty { what: "patches" });
    }
    Ok(set)
}

/// The entry points that take a cloud, each checking its documented result when it succeeds.
fn cloud_entry_points() -> Vec<(&'static str, CloudRun)> {
    let radius = |cloud: &PointCloud<f64>| cloud.radius_for_points(40).unwrap_or(1.0);
    fn n_ok(n: usize, out: &[Point3<f64>]) -> Outcome {
        check(out.len() == n, "one output point per input point")?;
        check(out.iter().all(|p| p.coords.iter().all(|c| c.is_finite())), "finite output")
    }
    vec![
        ("mean_spacing(8)", Box::new(|c: &PointCloud<f64>, expected| expect(expected, c.mean_spacing(8)))),
        ("spacing()", Box::new(|c, expected| expect(expected, c.spacing()))),
        ("radius_for_points(100)", Box::new(|c, expected| expect(expected, c.radius_for_points(100)))),
        (
            "nearest(10)",
            Box::new(|c, expected| {
                let found = c.nearest(&c.points()[0], 10);
                check(found.len() == c.n_points().min(10), "min(k, n) neighbours")?;
                expect(expected, Ok(()))
            }),
        ),
        (
            "within(1.0)",
            Box::new(|c, expected| {
                check(c.within(&c.points()[0], 1.0).contains(&0), "the centre is in its own ball")?;
                expect(expected, Ok(()))
            }),
        ),
        (
            "extract euclidean",
            Box::new(move |c, expected| {
                let set = PatchExtractor::new(PatchParams::with_radius(radius(c)))?
                    .extract(c, &CentreStrategy::Every);
                let result = set.and_then(non_empty);
                expect(expected, result)
            }),
        ),
        (
            "extract geodesic",
            Box::new(move |c, expected| {
                let params = PatchParams {
                    neighbourhood: Neighbourhood::Geodesic { neighbours: 6 },
                    ..PatchParams::with_radius(radius(c))
                };
                let set = PatchExtractor::new(params)?
                    .extract(c, &CentreStrategy::FarthestPointCover { rounds: 2, seed: 3 });
                let result = set.and_then(non_empty);
                expect(expected, result)
            }),
        ),
        (
            "estimate_noise",
            Box::new(move |c, expected| {
                let sigma = estimate_noise(c, 1);
                if let Ok(s) = sigma {
                    check(s.is_finite() && s >= 0.0, "a finite noise level")?;
                }
                expect(expected, sigma)
            }),
        ),
        (
            "denoise, plane projection",
            Box::new(move |c, expected| {
                let params =
                    DenoiseParams { dictionary: DictionaryChoice::PlaneProjection, ..Default::default() };
                let report = Denoiser::new(params)?.denoise(c);
                if let Ok(r) = &report {
                    n_ok(c.n_points(), &r.points)?;
                }
                expect(expected, report)
            }),
        ),
        (
            "denoise, learned",
            Box::new(move |c, expected| {
                let params =
                    DenoiseParams { training_patches: 300, learning_iterations: 2, ..Default::default() };
                let report = Denoiser::new(params)?.denoise(c);
                if let Ok(r) = &report {
                    n_ok(c.n_points(), &r.points)?;
                }
                expect(expected, report)
            }),
        ),
        (
            "select_radius",
            Box::new(|c, expected| {
                let r = Denoiser::default().select_radius(c, 0.0);
                if let Ok(r) = r {
                    check(r.is_finite() && r > 0.0, "a positive radius")?;
                }
                expect(expected, r)
            }),
        ),
        (
            "xyz and ply round trip",
            Box::new(|c, expected| {
                let dir =
                    std::env::temp_dir().join(format!("cloud-dictionary-hostile-{}", std::process::id()));
                std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
                for name in ["cloud.xyz", "cloud.ply"] {
                    io::write(dir.join(name), c.points())?;
                    let back = io::read(dir.join(name))?;
                    check(back.points == c.points(), "bit-exact round trip")?;
                }
                let _ = std::fs::remove_dir_all(&dir);
                expect(expected, Ok(()))
            }),
        ),
        (
            "relax_tangentially",
            Box::new(|c, expected| {
                let n = c.n_points();
                let moved = relax_tangentially(
                    c.points(),
                    &vec![Vector3::z(); n],
                    &vec![1.0; n],
                    0.1,
                    &RelaxParams::default(),
                );
                if let Ok(m) = &moved {
                    n_ok(n, m)?;
                }
                expect(expected, moved)
            }),
        ),
    ]
}

fn cloud_cases(suite: &mut Suite) {
    for (name, points, construction) in clouds() {
        let for_new = points.clone();
        suite.add(format!("PointCloud::new on {name}"), move || {
            expect(construction, PointCloud::new(for_new.clone()))
        });
        if construction != "ok" {
            // The writer refuses only non-finite points.
            let finite = points.iter().all(|p| p.coords.iter().all(|c| c.is_finite()));
            suite.add(format!("io::write on {name}"), move || {
                let path = std::env::temp_dir().join(format!("hostile-{}.xyz", std::process::id()));
                let result = io::write(&path, &points);
                let _ = std::fs::remove_file(&path);
                expect(if finite { "ok" } else { "NonFinite" }, result)
            });
            continue;
        }
        let cloud = std::rc::Rc::new(PointCloud::new(points).unwrap());
        for ((entry, run), expected) in cloud_entry_points().into_iter().zip(expected_for(name)) {
            let cloud = cloud.clone();
            suite.add(format!("{entry} on {name}"), move || run(&cloud, expected));
        }
    }
}

// ---------------------------------------------------------------- parameters

fn denoise_parameter_cases(suite: &mut Suite) {
    let d = DenoiseParams::default;
    let relax = |r: RelaxParams| DenoiseParams { tangential: Some(r), ..d() };
    let r = RelaxParams::default;
    let omp = |sparsity, stopping| PatchPursuit::Omp { sparsity, stopping };
    let cases: Vec<(&str, DenoiseParams, &str)> = vec![
        ("defaults", d(), "ok"),
        ("n_atoms 0", DenoiseParams { n_atoms: 0, ..d() }, "InvalidParameter"),
        (
            "n_atoms 4097",
            DenoiseParams {
                n_atoms: 4097,
                training_patches: 5000,
                pursuit: omp(4, StoppingRule::AtomPenalty(12.0)),
                ..d()
            },
            "TooLarge",
        ),
        ("n_atoms usize::MAX", DenoiseParams { n_atoms: usize::MAX, ..d() }, "TooLarge"),
        ("passes 0", DenoiseParams { passes: 0, ..d() }, "InvalidParameter"),
        ("passes 17", DenoiseParams { passes: 17, ..d() }, "TooLarge"),
        ("passes 2^40", DenoiseParams { passes: 1 << 40, ..d() }, "TooLarge"),
        ("learning_iterations 0", DenoiseParams { learning_iterations: 0, ..d() }, "InvalidParameter"),
        (
            "learning_iterations usize::MAX",
            DenoiseParams { learning_iterations: usize::MAX, ..d() },
            "TooLarge",
        ),
        ("training_patches below n_atoms", DenoiseParams { training_patches: 24, ..d() }, "InvalidParameter"),
        ("training_patches usize::MAX", DenoiseParams { training_patches: usize::MAX, ..d() }, "ok"),
        ("radius 0", DenoiseParams { radius: RadiusChoice::Fixed(0.0), ..d() }, "InvalidParameter"),
        ("radius -1", DenoiseParams { radius: RadiusChoice::Fixed(-1.0), ..d() }, "InvalidParameter"),
        ("radius NaN", DenoiseParams { radius: RadiusChoice::Fixed(f64::NAN), ..d() }, "InvalidParameter"),
        (
            "radius inf",
            DenoiseParams { radius: RadiusChoice::Fixed(f64::INFINITY), ..d() },
            "InvalidParameter",
        ),
        (
            "points per patch 2",
            DenoiseParams { radius: RadiusChoice::PointsPerPatch(2), ..d() },
            "InvalidParameter",
        ),
        (
            "refine points per patch 0",
            DenoiseParams { refine_radius: RadiusChoice::PointsPerPatch(0), ..d() },
            "InvalidParameter",
        ),
        (
            "refine radius NaN",
            DenoiseParams { refine_radius: RadiusChoice::Fixed(f64::NAN), ..d() },
            "InvalidParameter",
        ),
        ("noise -1", DenoiseParams { noise: NoiseChoice::Fixed(-1.0), ..d() }, "InvalidParameter"),
        ("noise NaN", DenoiseParams { noise: NoiseChoice::Fixed(f64::NAN), ..d() }, "InvalidParameter"),
        ("noise inf", DenoiseParams { noise: NoiseChoice::Fixed(f64::INFINITY), ..d() }, "InvalidParameter"),
        ("noise 1e300", DenoiseParams { noise: NoiseChoice::Fixed(1e300), ..d() }, "InvalidParameter"),
        ("noise 0", DenoiseParams { noise: NoiseChoice::Fixed(0.0), ..d() }, "ok"),
        (
            "sparsity 0",
            DenoiseParams { pursuit: omp(0, StoppingRule::AtomPenalty(12.0)), ..d() },
            "InvalidParameter",
        ),
        (
            "sparsity 1000",
            DenoiseParams { pursuit: omp(1000, StoppingRule::AtomPenalty(12.0)), ..d() },
            "InvalidParameter",
        ),
        (
            "sparsity usize::MAX",
            DenoiseParams { pursuit: omp(usize::MAX, StoppingRule::NoiseTarget(1.1)), ..d() },
            "InvalidParameter",
        ),
        (
            "atom penalty -1",
            DenoiseParams { pursuit: omp(4, StoppingRule::AtomPenalty(-1.0)), ..d() },
            "InvalidParameter",
        ),
        (
            "atom penalty NaN",
            DenoiseParams { pursuit: omp(4, StoppingRule::AtomPenalty(f64::NAN)), ..d() },
            "InvalidParameter",
        ),
        (
            "noise target inf",
            DenoiseParams { pursuit: omp(4, StoppingRule::NoiseTarget(f64::INFINITY)), ..d() },
            "InvalidParameter",
        ),
        (
            "lambda 0",
            DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: 0.0 }, ..d() },
            "InvalidParameter",
        ),
        (
            "lambda -1",
            DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: -1.0 }, ..d() },
            "InvalidParameter",
        ),
        (
            "lambda NaN",
            DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: f64::NAN }, ..d() },
            "InvalidParameter",
        ),
        ("fit weight exponent -1", DenoiseParams { fit_weight_exponent: -1.0, ..d() }, "InvalidParameter"),
        (
            "fit weight exponent NaN",
            DenoiseParams { fit_weight_exponent: f64::NAN, ..d() },
            "InvalidParameter",
        ),
        ("robust scale 0", DenoiseParams { robust_scale: Some(0.0), ..d() }, "InvalidParameter"),
        ("robust scale inf", DenoiseParams { robust_scale: Some(f64::INFINITY), ..d() }, "InvalidParameter"),
        ("robust scale NaN", DenoiseParams { robust_scale: Some(f64::NAN), ..d() }, "InvalidParameter"),
        (
            "relaxation iterations usize::MAX",
            relax(RelaxParams { iterations: usize::MAX, ..r() }),
            "TooLarge",
        ),
        ("relaxation iterations 101", relax(RelaxParams { iterations: 101, ..r() }), "TooLarge"),
        ("relaxation iterations 0", relax(RelaxParams { iterations: 0, ..r() }), "ok"),
        ("relaxation step -0.1", relax(RelaxParams { step: -0.1, ..r() }), "InvalidParameter"),
        ("relaxation step 1.5", relax(RelaxParams { step: 1.5, ..r() }), "InvalidParameter"),
        ("relaxation step NaN", relax(RelaxParams { step: f64::NAN, ..r() }), "InvalidParameter"),
        ("relaxation kernel width 0", relax(RelaxParams { kernel_width: 0.0, ..r() }), "InvalidParameter"),
        (
            "relaxation kernel width inf",
            relax(RelaxParams { kernel_width: f64::INFINITY, ..r() }),
            "InvalidParameter",
        ),
        ("relaxation guard -1", relax(RelaxParams { boundary_guard: -1.0, ..r() }), "InvalidParameter"),
        ("relaxation neighbours 0", relax(RelaxParams { neighbours: 0, ..r() }), "InvalidParameter"),
        (
            "relaxation neighbours usize::MAX",
            relax(RelaxParams { neighbours: usize::MAX, ..r() }),
            "TooLarge",
        ),
        (
            "geodesic neighbours 0",
            DenoiseParams { neighbourhood: Neighbourhood::Geodesic { neighbours: 0 }, ..d() },
            "InvalidParameter",
        ),
        (
            "geodesic neighbours 100000",
            DenoiseParams { neighbourhood: Neighbourhood::Geodesic { neighbours: 100_000 }, ..d() },
            "TooLarge",
        ),
        (
            "geodesic neighbours usize::MAX",
            DenoiseParams { neighbourhood: Neighbourhood::Geodesic { neighbours: usize::MAX }, ..d() },
            "TooLarge",
        ),
        (
            "cover rounds 0",
            DenoiseParams { centres: CentreStrategy::FarthestPointCover { rounds: 0, seed: 1 }, ..d() },
            "InvalidParameter",
        ),
        (
            "cover rounds usize::MAX",
            DenoiseParams {
                centres: CentreStrategy::FarthestPointCover { rounds: usize::MAX, seed: 1 },
                ..d()
            },
            "TooLarge",
        ),
        (
            "cosine order 0",
            DenoiseParams { basis: BasisDescriptor::Cosine { order: 0 }, ..d() },
            "InvalidParameter",
        ),
        (
            "cosine order 33",
            DenoiseParams { basis: BasisDescriptor::Cosine { order: 33 }, ..d() },
            "InvalidParameter",
        ),
        (
            "legendre order usize::MAX",
            DenoiseParams { basis: BasisDescriptor::Legendre { order: usize::MAX }, ..d() },
            "InvalidParameter",
        ),
        (
            "zernike 862 functions",
            DenoiseParams { basis: BasisDescriptor::Zernike { n_functions: 862 }, ..d() },
            "InvalidParameter",
        ),
        (
            "zernike 0 functions",
            DenoiseParams { basis: BasisDescriptor::Zernike { n_functions: 0 }, ..d() },
            "InvalidParameter",
        ),
    ];
    for (name, params, expected) in cases {
        suite.add(format!("Denoiser::new with {name}"), move || {
            expect(expected, Denoiser::new(params.clone()))
        });
    }
    // Values only a run can judge: centres against the cloud, cancellation.
    let cloud = std::rc::Rc::new(PointCloud::new(add_noise(&BumpySphere.sample(1200, 2), 0.01, 3)).unwrap());
    let quick = || DenoiseParams { training_patches: 200, learning_iterations: 2, ..Default::default() };
    let runs: Vec<(&str, DenoiseParams, &str)> = vec![
        (
            "random centres 0",
            DenoiseParams { centres: CentreStrategy::Random { count: 0, seed: 1 }, ..quick() },
            "InvalidParameter",
        ),
        (
            "random centres usize::MAX",
            DenoiseParams { centres: CentreStrategy::Random { count: usize::MAX, seed: 1 }, ..quick() },
            "InvalidParameter",
        ),
        (
            "given centre out of range",
            DenoiseParams { centres: CentreStrategy::Given(vec![0, 5, 1_000_000]), ..quick() },
            "DimensionMismatch",
        ),
        ("given centres empty", DenoiseParams { centres: CentreStrategy::Given(vec![]), ..quick() }, "Empty"),
        (
            "fixed radius 1e300",
            DenoiseParams {
                radius: RadiusChoice::Fixed(1e300),
                passes: 1,
                tangential: None,
                dictionary: DictionaryChoice::PlaneProjection,
                ..quick()
            },
            "ok",
        ),
        (
            "fixed radius 10 (the whole cloud)",
            DenoiseParams {
                radius: RadiusChoice::Fixed(10.0),
                passes: 1,
                tangential: None,
                dictionary: DictionaryChoice::PlaneProjection,
                ..quick()
            },
            "ok",
        ),
        (
            "fixed radius 1e-300",
            DenoiseParams { radius: RadiusChoice::Fixed(1e-300), ..quick() },
            "InvalidParameter",
        ),
        ("noise 1e100", DenoiseParams { noise: NoiseChoice::Fixed(1e100), ..quick() }, "ok"),
        ("lasso", DenoiseParams { pursuit: PatchPursuit::Lasso { lambda: 2.5 }, ..quick() }, "ok"),
        ("one pass, no relaxation", DenoiseParams { passes: 1, tangential: None, ..quick() }, "ok"),
        ("axiomatic dictionary", DenoiseParams { dictionary: DictionaryChoice::Axiomatic, ..quick() }, "ok"),
    ];
    for (name, params, expected) in runs {
        let cloud = cloud.clone();
        suite.add(format!("Denoiser::denoise with {name}"), move || {
            let report = Denoiser::new(params.clone())?.denoise(&cloud);
            if let Ok(r) = &report {
                check(r.points.len() == cloud.n_points(), "count kept")?;
                check(r.points.iter().all(|p| p.coords.iter().all(|c| c.is_finite())), "finite output")?;
            }
            expect(expected, report)
        });
    }
    for (what, sigma, expected) in [
        ("NaN", f64::NAN, "InvalidParameter"),
        ("-1", -1.0, "InvalidParameter"),
        ("1e200", 1e200, "InvalidParameter"),
        ("0", 0.0, "ok"),
    ] {
        let cloud = cloud.clone();
        suite.add(format!("Denoiser::learn_dictionary at sigma {what}"), move || {
            let set = PatchExtractor::new(PatchParams::with_radius(0.2))?
                .extract(&cloud, &CentreStrategy::Random { count: 300, seed: 1 })?;
            let denoiser = Denoiser::new(quick())?;
            let result = denoiser.learn_dictionary(&set.patches, sigma);
            check(
                result.as_ref().err().is_none_or(|e| e.to_string().contains("sigma")),
                "the error names sigma",
            )?;
            expect(expected, result)
        });
    }
    for (stage, at) in [("learning", 0), ("coding", 1), ("relaxation", 2)] {
        let cloud = cloud.clone();
        suite.add(format!("a progress callback cancels during {stage}"), move || {
            let mut stop = |p: Progress| {
                let here = match p {
                    Progress::Learning { .. } => 0,
                    Progress::Coding { .. } => 1,
                    _ => 2,
                };
                if here == at {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            };
            let result = Denoiser::new(quick())?.denoise_with_progress(&cloud, &mut stop);
            check(
                matches!(&result, Err(Error::Cancelled { stage: s }) if *s == stage),
                "cancelled in that stage",
            )?;
            expect("Cancelled", result)
        });
    }
}

fn constructor_cases(suite: &mut Suite) {
    let sizes: Vec<(&str, Run)> = vec![
        ("CosineBasis::new(0)", Box::new(|| expect("InvalidParameter", CosineBasis::new(0)))),
        (
            "CosineBasis::new(usize::MAX)",
            Box::new(|| expect("InvalidParameter", CosineBasis::new(usize::MAX))),
        ),
        ("LegendreBasis::new(33)", Box::new(|| expect("InvalidParameter", LegendreBasis::new(33)))),
        (
            "ZernikeBasis::new(usize::MAX)",
            Box::new(|| expect("InvalidParameter", ZernikeBasis::new(usize::MAX))),
        ),
        ("ZernikeBasis::new(861)", Box::new(|| expect("ok", ZernikeBasis::new(861)))),
        (
            "DiskQuadrature degree usize::MAX",
            Box::new(|| expect("TooLarge", DiskQuadrature::<f64>::exact_for_degree(usize::MAX))),
        ),
        (
            "DiskQuadrature degree 1025",
            Box::new(|| expect("TooLarge", DiskQuadrature::<f64>::exact_for_degree(1025))),
        ),
        ("DiskQuadrature degree 0", Box::new(|| expect("ok", DiskQuadrature::<f64>::exact_for_degree(0)))),
        (
            "Accumulator::new(usize::MAX)",
            Box::new(|| expect("TooLarge", Accumulator::<f64>::new(usize::MAX, Weighting::Uniform))),
        ),
        (
            "Accumulator::new(2^50)",
            Box::new(|| expect("TooLarge", Accumulator::<f64>::new(1 << 50, Weighting::Uniform))),
        ),
        ("Accumulator::new(0)", Box::new(|| expect("ok", Accumulator::<f64>::new(0, Weighting::Uniform)))),
        (
            "BasisDictionary::random usize::MAX atoms",
            Box::new(|| {
                expect("TooLarge", BasisDictionary::<f64, _>::random(CosineBasis::new(5)?, usize::MAX, 1))
            }),
        ),
        (
            "BasisDictionary::random 0 atoms",
            Box::new(|| {
                expect("InvalidParameter", BasisDictionary::<f64, _>::random(CosineBasis::new(5)?, 0, 1))
            }),
        ),
        (
            "BasisDictionary::identity 26 of 25",
            Box::new(|| {
                expect("InvalidParameter", BasisDictionary::<f64, _>::identity(CosineBasis::new(5)?, 26))
            }),
        ),
        (
            "BasisDictionary::new NaN coefficient",
            Box::new(|| {
                let mut a = DMatrix::identity(25, 3);
                a[(4, 1)] = f64::NAN;
                expect("NonFinite", BasisDictionary::new(CosineBasis::new(5)?, a))
            }),
        ),
        (
            "BasisDictionary::new wrong rows",
            Box::new(|| {
                expect(
                    "DimensionMismatch",
                    BasisDictionary::new(CosineBasis::new(5)?, DMatrix::<f64>::identity(24, 3)),
                )
            }),
        ),
        (
            "BasisDictionary::new no atoms",
            Box::new(|| {
                expect("Empty", BasisDictionary::new(CosineBasis::new(5)?, DMatrix::<f64>::zeros(25, 0)))
            }),
        ),
        (
            "BasisDictionary::normalize zero atom",
            Box::new(|| {
                let mut d = BasisDictionary::new(CosineBasis::new(5)?, DMatrix::<f64>::zeros(25, 2))?;
                expect("DegenerateAtom", d.normalize())
            }),
        ),
        (
            "Omp sparsity 0",
            Box::new(|| {
                expect("InvalidParameter", Omp::<f64>::new(OmpParams { sparsity: 0, ..Default::default() }))
            }),
        ),
        (
            "Omp tolerance NaN",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    Omp::new(OmpParams { residual_tolerance: f64::NAN, ..Default::default() }),
                )
            }),
        ),
        (
            "Omp penalty -1",
            Box::new(|| {
                expect("InvalidParameter", Omp::new(OmpParams { atom_penalty: -1.0, ..Default::default() }))
            }),
        ),
        (
            "Omp sparsity usize::MAX",
            Box::new(|| {
                expect("ok", Omp::<f64>::new(OmpParams { sparsity: usize::MAX, ..Default::default() }))
            }),
        ),
        (
            "Lasso lambda NaN",
            Box::new(|| {
                expect("InvalidParameter", Lasso::new(LassoParams { lambda: f64::NAN, ..Default::default() }))
            }),
        ),
        (
            "Lasso lambda -1",
            Box::new(|| {
                expect("InvalidParameter", Lasso::new(LassoParams { lambda: -1.0, ..Default::default() }))
            }),
        ),
        (
            "Lasso max_iterations 0",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    Lasso::<f64>::new(LassoParams { max_iterations: 0, ..Default::default() }),
                )
            }),
        ),
        (
            "Lasso max_iterations usize::MAX",
            Box::new(|| {
                expect(
                    "TooLarge",
                    Lasso::<f64>::new(LassoParams { max_iterations: usize::MAX, ..Default::default() }),
                )
            }),
        ),
        (
            "Lasso tolerance inf",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    Lasso::new(LassoParams { tolerance: f64::INFINITY, ..Default::default() }),
                )
            }),
        ),
        (
            "LearnerParams n_atoms 0",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    LearnerParams::<f64> { n_atoms: 0, ..Default::default() }.validate(),
                )
            }),
        ),
        (
            "LearnerParams n_atoms usize::MAX",
            Box::new(|| {
                expect(
                    "TooLarge",
                    LearnerParams::<f64> { n_atoms: usize::MAX, ..Default::default() }.validate(),
                )
            }),
        ),
        (
            "LearnerParams max_iterations usize::MAX",
            Box::new(|| {
                expect(
                    "TooLarge",
                    LearnerParams::<f64> { max_iterations: usize::MAX, ..Default::default() }.validate(),
                )
            }),
        ),
        (
            "LearnerParams tolerance NaN",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    LearnerParams::<f64> { tolerance: f64::NAN, ..Default::default() }.validate(),
                )
            }),
        ),
        (
            "LearnerParams regularization -1",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    LearnerParams::<f64> { regularization: -1.0, ..Default::default() }.validate(),
                )
            }),
        ),
        (
            "LearnerParams NaN start",
            Box::new(|| {
                let init = Initialization::Coefficients(DMatrix::from_element(25, 25, f64::NAN));
                expect("NonFinite", LearnerParams::<f64> { init, ..Default::default() }.validate())
            }),
        ),
        (
            "KSvd coherence 0",
            Box::new(|| {
                let params = KSvdParams { max_coherence: 0.0, ..Default::default() };
                expect("InvalidParameter", KSvd::new(params, Omp::new(OmpParams::default())?))
            }),
        ),
        (
            "KSvd atom_update_rounds 0",
            Box::new(|| {
                let params = KSvdParams::<f64> { atom_update_rounds: 0, ..Default::default() };
                expect("InvalidParameter", KSvd::new(params, Omp::new(OmpParams::default())?))
            }),
        ),
        (
            "OnlineLearner batch 0",
            Box::new(|| {
                let params = OnlineParams::<f64> { batch_size: 0, ..Default::default() };
                expect("InvalidParameter", OnlineLearner::new(params, Omp::new(OmpParams::default())?))
            }),
        ),
        (
            "OnlineLearner forgetting NaN",
            Box::new(|| {
                let params = OnlineParams { forgetting: f64::NAN, ..Default::default() };
                expect("InvalidParameter", OnlineLearner::new(params, Omp::new(OmpParams::default())?))
            }),
        ),
        (
            "PatchExtractor radius NaN",
            Box::new(|| {
                expect("InvalidParameter", PatchExtractor::new(PatchParams::<f64>::with_radius(f64::NAN)))
            }),
        ),
        (
            "PatchExtractor min_points 2",
            Box::new(|| {
                expect(
                    "InvalidParameter",
                    PatchExtractor::new(PatchParams {
                        min_points: 2,
                        ..PatchParams::<f64>::with_radius(1.0)
                    }),
                )
            }),
        ),
        (
            "PatchExtractor NaN viewpoint",
            Box::new(|| {
                let orientation = NormalOrientation::Toward(Point3::new(f64::NAN, 0.0, 0.0));
                expect(
                    "NonFinite",
                    PatchExtractor::new(PatchParams { orientation, ..PatchParams::with_radius(1.0) }),
                )
            }),
        ),
        ("RelaxParams default", Box::new(|| expect("ok", RelaxParams::default().validate()))),
    ];
    for (name, run) in sizes {
        suite.add(name, run);
    }
}

// ---------------------------------------------------------------- pursuit, dictionaries, learning

fn pursuit_cases(suite: &mut Suite) {
    let atoms = || -> Result<Fixture> {
        let mut d = BasisDictionary::identity(CosineBasis::new(5)?, 25)?;
        d.normalize()?;
        let grid =
            (0..40).map(|i| Point2::new(0.02 * i as f64 - 0.4, 0.3 * ((i * 7) % 5) as f64 - 0.6)).collect();
        Ok((d, grid))
    };
    let solvers: Vec<(&str, MakeSolver)> = vec![
        (
            "Omp",
            Box::new(|| {
                Ok(Box::new(Omp::new(OmpParams { sparsity: 4, ..Default::default() })?)
                    as Box<dyn Pursuit<f64>>)
            }),
        ),
        (
            "Lasso",
            Box::new(|| {
                Ok(Box::new(Lasso::new(LassoParams { lambda: 0.01, ..Default::default() })?)
                    as Box<dyn Pursuit<f64>>)
            }),
        ),
        (
            "Lasso (LARS)",
            Box::new(|| {
                let params = LassoParams {
                    lambda: 0.01,
                    algorithm: cloud_dictionary::LassoAlgorithm::Lars,
                    ..Default::default()
                };
                Ok(Box::new(Lasso::new(params)?) as Box<dyn Pursuit<f64>>)
            }),
        ),
    ];
    for (solver, make) in solvers {
        let make = std::rc::Rc::new(make);
        let signals: Vec<(&str, MakeSignal, &str)> = vec![
            ("a good signal", Box::new(|l| DVector::from_fn(l, |i, _| (i as f64 * 0.1).sin())), "ok"),
            ("a zero signal", Box::new(DVector::zeros), "ok"),
            (
                "a NaN signal",
                Box::new(|l| DVector::from_fn(l, |i, _| if i == 3 { f64::NAN } else { 0.1 })),
                "NonFinite",
            ),
            (
                "an infinite signal",
                Box::new(|l| DVector::from_fn(l, |i, _| if i == 0 { f64::NEG_INFINITY } else { 0.1 })),
                "NonFinite",
            ),
            ("a 1e300 signal", Box::new(|l| DVector::from_element(l, 1e300)), "InvalidParameter"),
            ("a 1e-300 signal", Box::new(|l| DVector::from_element(l, 1e-300)), "ok"),
            ("a signal one short", Box::new(|l| DVector::zeros(l - 1)), "DimensionMismatch"),
            ("an empty signal", Box::new(|_| DVector::zeros(0)), "DimensionMismatch"),
        ];
        for (what, signal, expected) in signals {
            let make = make.clone();
            suite.add(format!("{solver}::encode with {what}"), move || {
                let (d, grid) = atoms()?;
                let sampled = d.sample(&grid)?;
                let code = make()?.encode(&sampled, &signal(grid.len()));
                if let Ok(c) = &code {
                    check(c.values.iter().all(|v| v.is_finite()), "finite code")?;
                }
                expect(expected, code)
            });
        }
        let make2 = make.clone();
        suite.add(format!("{solver}::encode_batch with mismatched rows"), move || {
            let (d, grid) = atoms()?;
            expect(
                "DimensionMismatch",
                make2()?.encode_batch(&d.sample(&grid)?, &DMatrix::zeros(grid.len() + 1, 3)),
            )
        });
        let make3 = make.clone();
        suite.add(format!("{solver}::encode_batch with no signals"), move || {
            let (d, grid) = atoms()?;
            let codes = make3()?.encode_batch(&d.sample(&grid)?, &DMatrix::zeros(grid.len(), 0));
            if let Ok(c) = &codes {
                check(c.is_empty(), "no codes")?;
            }
            expect("ok", codes)
        });
        suite.add(format!("{solver}::encode with NaN atoms"), move || {
            let mut a = DMatrix::from_element(10, 3, 0.5);
            a[(2, 2)] = f64::NAN;
            expect("NonFinite", make()?.encode(&a, &DVector::zeros(10)))
        });
    }
    let dictionary = || BasisDictionary::identity(CosineBasis::new(5).unwrap(), 25).unwrap();
    suite.add("sample at a NaN grid point", move || {
        expect("NonFinite", dictionary().sample(&[Point2::new(f64::NAN, 0.0)]))
    });
    suite.add("sample at an infinite grid point", move || {
        expect("NonFinite", dictionary().sample(&[Point2::new(0.0, f64::INFINITY)]))
    });
    suite.add("sample at no points", move || expect("ok", dictionary().sample(&[])));
    suite.add("sample far outside the disk", move || {
        let atoms = dictionary().sample(&[Point2::new(1e6, -1e6)])?;
        check(atoms.iter().all(|x| x.is_finite()), "finite values")?;
        expect("ok", Ok(()))
    });
    suite.add("synthesize with a code naming a missing atom", move || {
        let code = SparseCode { support: vec![30], values: vec![1.0], residual_norm: 0.0 };
        expect("DimensionMismatch", dictionary().synthesize(&[Point2::new(0.1, 0.1)], &code))
    });
}

fn learner_cases(suite: &mut Suite) {
    let set = |signals: usize, l: usize, value: f64| -> Result<TrainingSet<f64>> {
        let mut set = TrainingSet::new();
        for s in 0..signals {
            let grid = (0..l)
                .map(|i| Point2::new(0.9 * ((i + s) as f64 * 0.7).sin(), 0.9 * (i as f64 * 1.3).cos() * 0.7))
                .collect();
            set.push(grid, DVector::from_fn(l, |i, _| value * ((i * (s + 1)) as f64 * 0.37).sin()))?;
        }
        Ok(set)
    };
    let ksvd = || {
        KSvd::new(
            KSvdParams {
                learning: LearnerParams { n_atoms: 8, max_iterations: 3, ..Default::default() },
                ..Default::default()
            },
            Omp::new(OmpParams { sparsity: 2, ..Default::default() }).unwrap(),
        )
        .unwrap()
    };
    suite.add("TrainingSet::push mismatched", || {
        let mut s = TrainingSet::<f64>::new();
        expect("DimensionMismatch", s.push(vec![Point2::origin(); 3], DVector::zeros(4)))
    });
    suite.add("TrainingSet::push NaN signal", || {
        let mut s = TrainingSet::<f64>::new();
        expect("NonFinite", s.push(vec![Point2::origin(); 3], DVector::from_element(3, f64::NAN)))
    });
    suite.add("TrainingSet::push NaN grid", || {
        let mut s = TrainingSet::<f64>::new();
        expect("NonFinite", s.push(vec![Point2::new(f64::NAN, 0.0); 3], DVector::zeros(3)))
    });
    suite.add("KSvd::fit on no signals", move || {
        expect("Empty", ksvd().fit(CosineBasis::new(3)?, &TrainingSet::new(), &mut ()))
    });
    suite.add("KSvd::fit on fewer signals than atoms", move || {
        expect("ok", ksvd().fit(CosineBasis::new(3)?, &set(3, 20, 1.0)?, &mut ()))
    });
    suite.add("KSvd::fit on one-sample signals", move || {
        expect("TooFewSamples", ksvd().fit(CosineBasis::new(3)?, &set(20, 1, 1.0)?, &mut ()))
    });
    suite.add("TrainingSet of 1e300 signals", move || expect("OutOfRange", set(20, 20, 1e300)));
    suite.add("KSvd::fit on 1e150 signals", move || {
        let fitted = ksvd().fit(CosineBasis::new(3)?, &set(20, 20, 1e150)?, &mut ());
        if let Ok(f) = &fitted {
            check(f.dictionary.coefficients().iter().all(|x| x.is_finite()), "a finite dictionary")?;
        }
        expect("ok", fitted)
    });
    suite.add("KSvd::fit on zero signals", move || {
        expect("ok", ksvd().fit(CosineBasis::new(3)?, &set(20, 20, 0.0)?, &mut ()))
    });
    suite.add("KSvd::fit with a Signals start beyond the signals", move || {
        let learner = KSvd::new(
            KSvdParams {
                learning: LearnerParams {
                    n_atoms: 8,
                    init: Initialization::Signals { seed: 1 },
                    ..Default::default()
                },
                ..Default::default()
            },
            Omp::new(OmpParams::default())?,
        )?;
        expect("InvalidParameter", learner.fit(CosineBasis::new(3)?, &set(5, 20, 1.0)?, &mut ()))
    });
    suite.add("KSvd::fit with a start of the wrong shape", move || {
        let learner = KSvd::new(
            KSvdParams {
                learning: LearnerParams {
                    n_atoms: 8,
                    init: Initialization::Coefficients(DMatrix::identity(10, 8)),
                    ..Default::default()
                },
                ..Default::default()
            },
            Omp::new(OmpParams::default())?,
        )?;
        expect("DimensionMismatch", learner.fit(CosineBasis::new(3)?, &set(20, 20, 1.0)?, &mut ()))
    });
    suite.add("OnlineLearner::fit on signals on different grids", move || {
        let learner = OnlineLearner::new(
            OnlineParams {
                learning: LearnerParams { n_atoms: 4, ..Default::default() },
                ..Default::default()
            },
            Omp::new(OmpParams::default())?,
        )?;
        expect("InvalidParameter", learner.fit(CosineBasis::new(3)?, &set(20, 20, 1.0)?, &mut ()))
    });
    suite.add("an observer stops learning after one sweep", move || {
        let mut sweeps = 0;
        let fitted =
            ksvd().fit(CosineBasis::new(3)?, &set(40, 20, 1.0)?, &mut |_: &learn::IterationReport<f64>| {
                sweeps += 1;
                ControlFlow::Break(())
            });
        check(sweeps == 1, "one sweep")?;
        expect("ok", fitted)
    });
}

// ---------------------------------------------------------------- files

fn parser_cases(suite: &mut Suite) {
    let header = |body: &str| format!("ply\nformat ascii 1.0\n{body}end_header\n");
    let ply: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty", vec![], "Malformed"),
        ("magic only", b"ply\n".to_vec(), "Malformed"),
        ("no end_header", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n".to_vec(), "Malformed"),
        ("unknown format", b"ply\nformat utf16 1.0\nend_header\n".to_vec(), "Malformed"),
        ("format version 2.0", b"ply\nformat ascii 2.0\nend_header\n".to_vec(), "Malformed"),
        ("no vertex element", header("element face 0\nproperty list uchar int vertex_indices\n").into_bytes(), "ok"),
        ("vertex without z", (header("element vertex 1\nproperty float x\nproperty float y\n") + "1 2\n").into_bytes(), "Malformed"),
        ("property before element", header("property float x\nelement vertex 0\n").into_bytes(), "Malformed"),
        ("unknown property type", header("element vertex 1\nproperty quad x\nproperty float y\nproperty float z\n").into_bytes(), "Malformed"),
        ("element count 10^12 without properties", header("element junk 1000000000000\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n").into_bytes(), "Malformed"),
        ("vertex count 10^12", header("element vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\n").into_bytes(), "Malformed"),
        ("vertex count 2^64", header("element vertex 18446744073709551616\nproperty float x\nproperty float y\nproperty float z\n").into_bytes(), "Malformed"),
        ("negative vertex count", header("element vertex -1\nproperty float x\nproperty float y\nproperty float z\n").into_bytes(), "Malformed"),
        ("fewer records than declared", (header("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n") + "0 0 0\n1 1 1\n").into_bytes(), "Malformed"),
        ("more records than declared", (header("element vertex 1\nproperty float x\nproperty float y\nproperty float z\n") + "0 0 0\n1 1 1\n").into_bytes(), "Malformed"),
        ("extra values in a record", (header("element vertex 2\nproperty float x\nproperty float y\nproperty float z\n") + "0 0 0 7\n1 1 1\n").into_bytes(), "Malformed"),
        ("NaN coordinate", (header("element vertex 1\nproperty float x\nproperty float y\nproperty float z\n") + "nan 0 0\n").into_bytes(), "Malformed"),
        ("1e400 coordinate", (header("element vertex 1\nproperty double x\nproperty double y\nproperty double z\n") + "1e400 0 0\n").into_bytes(), "Malformed"),
        ("uchar 256", (header("element vertex 1\nproperty uchar x\nproperty uchar y\nproperty uchar z\n") + "256 0 0\n").into_bytes(), "Malformed"),
        ("fractional int", (header("element vertex 1\nproperty int x\nproperty int y\nproperty int z\n") + "1.5 0 0\n").into_bytes(), "Malformed"),
        ("face index -1", (header("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n").into_bytes(), "Malformed"),
        ("face index out of range", (header("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n").into_bytes(), "Malformed"),
        ("face list count 255 short", (header("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n") + "0 0 0\n1 0 0\n0 1 0\n255 0 1 2\n").into_bytes(), "Malformed"),
        ("face with 2 corners", (header("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n") + "0 0 0\n1 0 0\n0 1 0\n2 0 1\n").into_bytes(), "ok"),
        ("good ascii with comments", (header("comment made by hand\nobj_info none\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n") + "0 0 0 1\n1 1 1 2\n").into_bytes(), "ok"),
        ("CRLF header", b"ply\r\nformat ascii 1.0\r\nelement vertex 1\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nend_header\r\n1 2 3\r\n".to_vec(), "ok"),
        ("NUL in header", b"ply\nformat ascii 1.0\0\nend_header\n".to_vec(), "Malformed"),
        ("invalid UTF-8 in a comment", b"ply\nformat ascii 1.0\ncomment \xff\xfe\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec(), "ok"),
        ("invalid UTF-8 in a keyword", b"ply\nformat ascii 1.0\nelem\xffent vertex 0\nend_header\n".to_vec(), "Malformed"),
    ];
    let binary = |count: &str, body: &[u8]| {
        let mut b = format!("ply\nformat binary_little_endian 1.0\nelement vertex {count}\nproperty float x\nproperty float y\nproperty float z\nend_header\n").into_bytes();
        b.extend_from_slice(body);
        b
    };
    let floats = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut all = ply;
    all.extend([
        ("binary good", binary("2", &floats(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0])), "ok"),
        ("binary truncated", binary("2", &floats(&[0.0, 1.0, 2.0, 3.0])), "MalformedBinary"),
        ("binary trailing bytes", binary("1", &floats(&[0.0, 1.0, 2.0, 3.0])), "MalformedBinary"),
        ("binary NaN", binary("1", &floats(&[0.0, f32::NAN, 2.0])), "MalformedBinary"),
        ("binary infinity", binary("1", &floats(&[f32::INFINITY, 0.0, 2.0])), "MalformedBinary"),
        ("binary count 10^15", binary("1000000000000000", &floats(&[0.0, 1.0, 2.0])), "Malformed"),
        ("binary list count 2^32-1", {
            let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n".to_vec();
            b.extend_from_slice(&u32::MAX.to_le_bytes());
            b
        }, "MalformedBinary"),
        ("binary big endian good", {
            let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
            for x in [1.0f64, -2.0, 0.5] {
                b.extend_from_slice(&x.to_be_bytes());
            }
            b
        }, "ok"),
    ]);
    for (name, bytes, expected) in all {
        let budget = reader_budget(bytes.len());
        suite.add_with_budget(format!("parse_ply: {name}"), budget, move || {
            expect(expected, parse_ply(&bytes))
        });
    }
    let xyz: Vec<(&str, &[u8], &str, usize)> = vec![
        ("empty", b"", "ok", 0),
        ("comments only", b"# nothing\n\n# here\n", "ok", 0),
        ("one good point", b"1 2 3\n", "ok", 1),
        ("no final newline", b"1 2 3", "ok", 1),
        ("extra columns", b"1 2 3 4 5 6\n", "ok", 1),
        ("tabs", b"1\t2\t3\n", "ok", 1),
        ("CRLF", b"1 2 3\r\n4 5 6\r\n", "ok", 2),
        ("CR only", b"1 2 3\r4 5 6\r", "ok", 2),
        ("two numbers", b"1 2\n", "Malformed", 0),
        ("commas", b"1,2,3\n", "ok", 1),
        ("semicolons", b"1;2;3\n", "Malformed", 0),
        ("NaN", b"1 nan 3\n", "Malformed", 0),
        ("inf", b"inf 2 3\n", "Malformed", 0),
        ("1e400", b"1e400 2 3\n", "Malformed", 0),
        ("1e300", b"1e300 2 3\n", "ok", 1),
        ("hex float", b"0x1p3 2 3\n", "Malformed", 0),
        ("invalid UTF-8", b"1 2 \xff\n", "Malformed", 0),
        ("NUL", b"1 2 3\0\n", "Malformed", 0),
        ("words", b"x y z\n", "Malformed", 0),
    ];
    for (name, bytes, expected, count) in xyz {
        let budget = reader_budget(bytes.len());
        suite.add_with_budget(format!("parse_xyz: {name}"), budget, move || {
            let read = parse_xyz(bytes);
            if let Ok(points) = &read {
                check(points.len() == count, "every point read")?;
            }
            expect(expected, read)
        });
    }
    let long_line = vec![b' '; 1 << 20];
    suite.add_with_budget("parse_xyz: a megabyte of spaces", BYTES_PER_INPUT_BYTE << 20, move || {
        expect("ok", parse_xyz(&long_line))
    });
    suite.add("io::read of a missing file names it", || {
        let result = io::read("no/such/cloud.ply");
        check(
            result.as_ref().is_err_and(|e| e.to_string().contains("no/such/cloud.ply")),
            "the path in the message",
        )?;
        expect("Io", result)
    });
    suite.add("io::read of an unknown extension", || expect("InvalidParameter", io::read("cloud.obj")));
    suite.add("io::write into a missing folder", || {
        expect("Io", io::write("no/such/folder/cloud.xyz", &[Point3::origin()]))
    });
    suite.add("io::read of a malformed file names it", || {
        let path = std::env::temp_dir().join(format!("hostile-bad-{}.xyz", std::process::id()));
        std::fs::write(&path, "1 2\n").map_err(|e| e.to_string())?;
        let result = io::read(&path);
        let _ = std::fs::remove_file(&path);
        check(
            result.as_ref().is_err_and(|e| e.to_string().contains("hostile-bad")),
            "the path in the message",
        )?;
        expect("Malformed", result)
    });
}

#[cfg(feature = "serde")]
fn json_cases(suite: &mut Suite) {
    let doc = |basis: &str, n_functions: &str, n_atoms: &str, coefficients: &str| {
        format!(
            r#"{{"format":"cloud-dictionary/1","basis":{basis},"n_functions":{n_functions},"n_atoms":{n_atoms},"coefficients":{coefficients}}}"#
        )
    };
    let cosine = r#"{"family":"cosine","order":2}"#;
    let cases: Vec<(&str, String, &str)> = vec![
        ("good", doc(cosine, "4", "1", "[1,0,0,0]"), "ok"),
        ("empty", String::new(), "Malformed"),
        ("not JSON", "{ not json".into(), "Malformed"),
        ("an array", "[1,2,3]".into(), "Malformed"),
        (
            "wrong format tag",
            doc(cosine, "4", "1", "[1,0,0,0]").replace("cloud-dictionary/1", "cloud-dictionary/9"),
            "Malformed",
        ),
        ("n_atoms 2^62+1", doc(cosine, "4", "4611686018427387905", "[1,0,0,0]"), "Malformed"),
        ("n_atoms 0", doc(cosine, "4", "0", "[]"), "Empty"),
        ("n_atoms negative", doc(cosine, "4", "-1", "[1,0,0,0]"), "Malformed"),
        ("n_atoms fractional", doc(cosine, "4", "1.5", "[1,0,0,0]"), "Malformed"),
        ("n_atoms 2^64", doc(cosine, "4", "18446744073709551616", "[1,0,0,0]"), "Malformed"),
        (
            "n_atoms above the limit",
            doc(r#"{"family":"cosine","order":1}"#, "1", "5000", &format!("[{}1]", "1,".repeat(4999))),
            "TooLarge",
        ),
        ("n_functions not the basis's", doc(cosine, "5", "1", "[1,0,0,0,0]"), "Malformed"),
        ("too few coefficients", doc(cosine, "4", "1", "[1,0,0]"), "Malformed"),
        ("too many coefficients", doc(cosine, "4", "1", "[1,0,0,0,0]"), "Malformed"),
        ("a coefficient 1e999", doc(cosine, "4", "1", "[1e999,0,0,0]"), "Malformed"),
        ("a string coefficient", doc(cosine, "4", "1", r#"[1,"0",0,0]"#), "Malformed"),
        ("a zero atom", doc(cosine, "4", "1", "[0,0,0,0]"), "ok"),
        ("order 0", doc(r#"{"family":"cosine","order":0}"#, "0", "1", "[]"), "InvalidParameter"),
        (
            "order 2^63 (sizes first)",
            doc(r#"{"family":"legendre","order":9223372036854775808}"#, "4", "1", "[1,0,0,0]"),
            "Malformed",
        ),
        (
            "order 33",
            doc(r#"{"family":"legendre","order":33}"#, "1089", "1", &format!("[{}1]", "0,".repeat(1088))),
            "InvalidParameter",
        ),
        ("unknown family", doc(r#"{"family":"wavelet","order":2}"#, "4", "1", "[1,0,0,0]"), "Malformed"),
        (
            "zernike 862",
            doc(r#"{"family":"zernike","n_functions":862}"#, "862", "1", &format!("[{}1]", "0,".repeat(861))),
            "InvalidParameter",
        ),
        ("deep nesting", format!("{}{}", "[".repeat(100_000), "]".repeat(100_000)), "Malformed"),
        (
            "missing field",
            r#"{"format":"cloud-dictionary/1","n_functions":4,"n_atoms":1,"coefficients":[1,0,0,0]}"#.into(),
            "Malformed",
        ),
    ];
    for (name, text, expected) in cases {
        let budget = reader_budget(text.len()) + (1 << 16);
        suite.add_with_budget(format!("from_json: {name}"), budget, move || {
            expect(expected, BasisDictionary::<f64, AnyBasis>::from_json(&text))
        });
    }
    suite.add("load of a file from another family", || {
        let path = std::env::temp_dir().join(format!("hostile-{}.json", std::process::id()));
        BasisDictionary::<f64, _>::identity(LegendreBasis::new(3)?, 2)?.save(&path)?;
        let result = BasisDictionary::<f64, CosineBasis>::load(&path);
        let _ = std::fs::remove_file(&path);
        expect("BasisMismatch", result)
    });
    suite.add("load of a missing file", || {
        expect("Io", BasisDictionary::<f64, AnyBasis>::load("no/such/dictionary.json"))
    });
}

#[test]
fn no_hostile_input_panics_aborts_or_exceeds_its_memory_budget() {
    let mut suite = Suite(Vec::new());
    cloud_cases(&mut suite);
    denoise_parameter_cases(&mut suite);
    constructor_cases(&mut suite);
    pursuit_cases(&mut suite);
    learner_cases(&mut suite);
    parser_cases(&mut suite);
    #[cfg(feature = "serde")]
    json_cases(&mut suite);
    let total = suite.0.len();
    assert!(total >= 250, "the suite has {total} cases, fewer than 250");
    let printed = std::env::var_os("HOSTILE_PRINT").is_some();
    let mut failures = Vec::new();
    std::panic::set_hook(Box::new(|_| {}));
    for case in &suite.0 {
        if printed {
            eprintln!("{}", case.name);
        }
        match capped(case.budget, || (case.run)()) {
            Ok(Ok(())) => {}
            Ok(Err(Failure(why))) => failures.push(format!("{}: {why}", case.name)),
            Err(panic) => {
                let message = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                failures.push(format!("{}: PANIC {message}", case.name))
            }
        }
    }
    let _ = std::panic::take_hook();
    assert!(failures.is_empty(), "{} of {total} cases failed:\n{}", failures.len(), failures.join("\n"));
    eprintln!("{total} hostile cases passed");
}
