//! Pursuit on sampled continuous dictionaries: planted-code recovery, stopping rules and
//! a coordinate-descent reference for LASSO.

mod common;

use approx::assert_relative_eq;
use cloud_dictionary::rng::Rng;
use cloud_dictionary::{
    BasisDictionary, ContinuousDictionary, Error, GridSampler, Lasso, LassoAlgorithm, LassoParams, Omp,
    OmpParams, Pursuit, SparseCode, Workspace,
};
use nalgebra::{DMatrix, DVector};

/// Plants `trials` random 4-sparse codes on random grids of `l` points and returns how many
/// supports OMP recovered; whenever it does, the values must match to 1e-8.
fn recovery<B: cloud_dictionary::Basis<f64>>(
    dict: &BasisDictionary<f64, B>,
    l: usize,
    trials: usize,
) -> usize {
    let sparsity = 4;
    let omp = Omp::new(OmpParams { sparsity, ..Default::default() }).unwrap();
    let mut rng = Rng::new(11);
    let mut sampler = GridSampler::new();
    let mut work = Workspace::new();
    let mut code = SparseCode::new();
    let mut recovered = 0;
    for _ in 0..trials {
        let grid = common::disk_grid(&mut rng, l);
        let mut planted = common::planted_code(&mut rng, dict.n_atoms(), sparsity);
        let atoms = sampler.sample(dict, &grid).unwrap();
        let mut y = vec![0.0; grid.len()];
        for &(m, v) in &planted {
            for (yi, d) in y.iter_mut().zip(atoms.column(m).iter()) {
                *yi += v * d;
            }
        }
        omp.encode_into(atoms, &y, &mut work, &mut code).unwrap();
        let mut got: Vec<(usize, f64)> =
            code.support.iter().copied().zip(code.values.iter().copied()).collect();
        got.sort_by_key(|p| p.0);
        planted.sort_by_key(|p| p.0);
        if got.iter().map(|p| p.0).eq(planted.iter().map(|p| p.0)) {
            recovered += 1;
            for (g, w) in got.iter().zip(&planted) {
                assert_relative_eq!(g.1, w.1, epsilon = 1e-8);
            }
            assert!(code.residual_norm < 1e-6, "residual {}", code.residual_norm);
        }
    }
    recovered
}

/// With atoms orthonormal on the disk (`A = W^{-1/2}`), sampled atoms are nearly orthogonal
/// on 200 random points and OMP recovers every planted code exactly, for every family.
#[test]
fn omp_recovers_planted_codes_on_random_grids() {
    for name in common::FAMILIES {
        let dict = BasisDictionary::orthonormal(common::family(name)).unwrap();
        assert_eq!(recovery(&dict, 200, 300), 300, "{name}");
    }
}

/// The raw basis functions as atoms are more coherent (Legendre most), so greedy selection
/// misses some supports; these floors are a little under the rates measured with this seed
/// (cosine 97%, Legendre 82%, Zernike 99.9% of 1000 codes at l = 100).
#[test]
fn omp_recovery_rates_with_identity_dictionaries() {
    for (name, floor) in [("cosine", 0.95), ("legendre", 0.78), ("zernike", 0.99)] {
        let dict = BasisDictionary::identity(common::family(name), 25).unwrap();
        let rate = recovery(&dict, 100, 300) as f64 / 300.0;
        assert!(rate >= floor, "{name}: {rate}");
    }
}

#[test]
fn omp_stops_on_the_error_target() {
    let dict = BasisDictionary::identity(common::family("zernike"), 25).unwrap();
    let mut rng = Rng::new(3);
    let grid = common::disk_grid(&mut rng, 120);
    let atoms = dict.sample(&grid).unwrap();
    let planted = common::planted_code(&mut rng, 25, 6);
    let sigma = 0.01;
    let mut y = DVector::zeros(grid.len());
    for &(m, v) in &planted {
        y += atoms.column(m) * v;
    }
    for yi in y.iter_mut() {
        *yi += sigma * rng.normal();
    }
    let params = OmpParams { sparsity: 25, residual_tolerance: 1.1 * sigma * sigma, ..Default::default() };
    let code = Omp::new(params).unwrap().encode(&atoms, &y).unwrap();
    let target = 120.0 * params.residual_tolerance;
    assert!(code.residual_norm.powi(2) <= target);
    assert!(code.n_nonzero() < 25, "stopped early: {}", code.n_nonzero());
    // One atom fewer would not have met the target: the reported residual is the true one.
    let z = code.to_dense(25);
    assert_relative_eq!(code.residual_norm, (&y - &atoms * z).norm(), epsilon = 1e-9);
    let fewer =
        Omp::new(OmpParams { sparsity: code.n_nonzero() - 1, ..params }).unwrap().encode(&atoms, &y).unwrap();
    assert!(fewer.residual_norm.powi(2) > target);
}

#[test]
fn batch_omp_recovers_planted_codes_at_the_standard_size() {
    // n = 64, M = 256, L = 8: Gaussian atoms, normalised columns.
    let mut rng = Rng::new(5);
    let (n, m, l, count) = (64, 256, 8, 400);
    let mut atoms = DMatrix::from_fn(n, m, |_, _| rng.normal());
    for mut c in atoms.column_iter_mut() {
        let norm = c.norm();
        c /= norm;
    }
    let mut codes = Vec::new();
    let signals = DMatrix::from_fn(n, count, |_, _| 0.0);
    let mut signals = signals;
    for j in 0..count {
        let planted = common::planted_code(&mut rng, m, l);
        for &(a, v) in &planted {
            let col = atoms.column(a).into_owned() * v;
            signals.column_mut(j).axpy(1.0, &col, 1.0);
        }
        codes.push(planted);
    }
    let omp = Omp::new(OmpParams { sparsity: l, ..Default::default() }).unwrap();
    let got = omp.encode_batch(&atoms, &signals).unwrap();
    let recovered = got
        .iter()
        .zip(&codes)
        .filter(|(g, w)| {
            let mut a = g.support.clone();
            let mut b: Vec<usize> = w.iter().map(|p| p.0).collect();
            a.sort_unstable();
            b.sort_unstable();
            a == b
        })
        .count();
    // Random 64 x 256 dictionaries do not guarantee recovery at L = 8; most codes are found.
    assert!(recovered as f64 >= 0.9 * count as f64, "recovered {recovered} of {count}");
}

/// Cyclic coordinate descent to high accuracy: the LASSO reference.
fn coordinate_descent(atoms: &DMatrix<f64>, y: &DVector<f64>, lambda: f64) -> DVector<f64> {
    let m = atoms.ncols();
    let mut z = DVector::<f64>::zeros(m);
    let mut r = y.clone();
    for _ in 0..20_000 {
        let mut change: f64 = 0.0;
        for j in 0..m {
            let d = atoms.column(j);
            let norm2 = d.norm_squared();
            let rho: f64 = d.dot(&r) + norm2 * z[j];
            let new = rho.signum() * (rho.abs() - lambda).max(0.0) / norm2;
            let delta = new - z[j];
            if delta.abs() > 0.0 {
                r.axpy(-delta, &d, 1.0);
                z[j] = new;
                change = change.max(delta.abs());
            }
        }
        if change < 1e-15 {
            break;
        }
    }
    z
}

#[test]
fn ista_and_fista_match_coordinate_descent() {
    let mut rng = Rng::new(9);
    let dict = BasisDictionary::random(common::family("legendre"), 25, 4).unwrap();
    for trial in 0..10 {
        let grid = common::disk_grid(&mut rng, 80);
        let atoms = dict.sample(&grid).unwrap();
        let y = DVector::from_fn(80, |_, _| rng.normal());
        let lambda = 0.5 + trial as f64 * 0.2;
        let reference = coordinate_descent(&atoms, &y, lambda);
        for algorithm in [LassoAlgorithm::Ista, LassoAlgorithm::Fista] {
            let p = LassoParams { lambda, algorithm, max_iterations: 200_000, tolerance: 1e-13 };
            let code = Lasso::new(p).unwrap().encode(&atoms, &y).unwrap();
            let z = code.to_dense(25);
            let f = |z: &DVector<f64>| 0.5 * (&y - &atoms * z).norm_squared() + lambda * z.lp_norm(1);
            assert_relative_eq!(f(&z), f(&reference), max_relative = 1e-9);
            assert_relative_eq!(z, reference, epsilon = 1e-4);
        }
    }
}

#[test]
fn pursuit_errors_are_reported_not_panicked() {
    let dict = BasisDictionary::identity(common::family("cosine"), 25).unwrap();
    let grid = common::disk_grid(&mut Rng::new(1), 10);
    let atoms = dict.sample(&grid).unwrap();
    let lasso = Lasso::new(LassoParams::default()).unwrap();
    let omp = Omp::new(OmpParams::default()).unwrap();
    let solvers: [&dyn Pursuit<f64>; 2] = [&omp, &lasso];
    for solver in solvers {
        assert!(matches!(solver.encode(&atoms, &DVector::zeros(9)), Err(Error::DimensionMismatch { .. })));
        let mut y = DVector::zeros(10);
        y[3] = f64::NEG_INFINITY;
        assert!(matches!(solver.encode(&atoms, &y), Err(Error::NonFinite { what: "signal", index: 3 })));
        let mut bad = atoms.clone();
        bad[(0, 0)] = f64::NAN;
        assert!(matches!(solver.encode_batch(&bad, &DMatrix::zeros(10, 3)), Err(Error::NonFinite { .. })));
        // A single point and more atoms than samples: a valid (tiny) problem.
        let one = dict.sample(&grid[..1]).unwrap();
        let code = solver.encode(&one, &DVector::from_element(1, 0.3)).unwrap();
        assert!(code.residual_norm.is_finite());
    }
}

/// Coding from the grid ([`Pursuit::encode_at`]) equals coding the sampled atoms up to
/// rounding, for OMP and LASSO: in the basis for cosines with `l >= N`, by sampling for
/// smaller grids and for families without the hook; bad signals and grids get the sampled
/// path's errors.
#[test]
fn coding_from_the_grid_matches_coding_the_sampled_atoms() {
    use cloud_dictionary::{CosineBasis, ZernikeBasis};
    use nalgebra::Point2;
    let mut rng = Rng::new(11);
    let cosine = BasisDictionary::random(CosineBasis::new(5).unwrap(), 30, 4).unwrap();
    let zernike = BasisDictionary::random(ZernikeBasis::new(15).unwrap(), 20, 4).unwrap();
    let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() }).unwrap();
    let lasso = Lasso::new(LassoParams { lambda: 0.05, ..Default::default() }).unwrap();
    let pursuits: [&dyn Pursuit<f64>; 2] = [&omp, &lasso];
    let dictionaries: [&dyn ContinuousDictionary<f64>; 2] = [&cosine, &zernike];
    let mut work = Workspace::new();
    let (mut code, mut sampled) = (SparseCode::new(), SparseCode::new());
    for l in [10, 25, 60, 130] {
        let grid: Vec<Point2<f64>> =
            (0..l).map(|_| Point2::new(rng.uniform_in(-0.7, 0.7), rng.uniform_in(-0.7, 0.7))).collect();
        let signal: Vec<f64> =
            grid.iter().map(|u| u.x * u.y + 0.3 * u.x.powi(2) + 0.01 * rng.normal()).collect();
        for pursuit in pursuits {
            for dictionary in dictionaries {
                pursuit.encode_at(dictionary, &grid, &signal, &mut work, &mut code).unwrap();
                let atoms = dictionary.sample(&grid).unwrap();
                pursuit.encode_into(atoms.as_view(), &signal, &mut Workspace::new(), &mut sampled).unwrap();
                assert_eq!(code.support, sampled.support, "l = {l}");
                for (a, b) in code.values.iter().zip(&sampled.values) {
                    assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "l = {l}: {a} vs {b}");
                }
                assert!((code.residual_norm - sampled.residual_norm).abs() < 1e-9, "l = {l}");
            }
        }
    }
    let grid: Vec<Point2<f64>> = (0..40).map(|i| Point2::new(i as f64 / 50.0, 0.1)).collect();
    let mut signal = vec![0.5; 40];
    assert!(matches!(
        omp.encode_at(&cosine, &grid, &signal[..39], &mut work, &mut code),
        Err(Error::DimensionMismatch { .. })
    ));
    signal[3] = f64::NAN;
    assert!(matches!(
        omp.encode_at(&cosine, &grid, &signal, &mut work, &mut code),
        Err(Error::NonFinite { .. })
    ));
    let mut bad_grid = grid.clone();
    bad_grid[0].x = f64::INFINITY;
    assert!(matches!(
        omp.encode_at(&cosine, &bad_grid, &[0.5; 40], &mut work, &mut code),
        Err(Error::NonFinite { what: "grid", .. })
    ));
}
