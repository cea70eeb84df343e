//! The learner (continuous K-SVD and online): planted-dictionary recovery, error
//! decrease, agreement with discrete K-SVD on a fixed grid, determinism and bad input.

mod common;

use cloud_dictionary::learn::{
    Initialization, IterationReport, KSvd, KSvdParams, Learner, LearnerParams, OnlineLearner, OnlineParams,
    StopReason, TrainingSet,
};
use cloud_dictionary::pursuit::NormalEquations;
use cloud_dictionary::rng::Rng;
use cloud_dictionary::{
    Basis, BasisDictionary, ContinuousDictionary, CosineBasis, Error, Lasso, LassoParams, Omp, OmpParams,
    Pursuit, Result, Scratch, SparseCode, ZernikeBasis,
};
use nalgebra::{DMatrix, DVector, Point2};
use std::ops::ControlFlow;

/// OMP with sparsity `l`.
fn omp(l: usize) -> Omp<f64> {
    Omp::new(OmpParams { sparsity: l, ..Default::default() }).unwrap()
}

/// K-SVD with these settings, coding by OMP with sparsity `l`.
fn ksvd(learning: LearnerParams<f64>, l: usize) -> KSvd<f64, Omp<f64>> {
    KSvd::new(KSvdParams { learning, ..Default::default() }, omp(l)).unwrap()
}

/// Signals from a known dictionary: random `sparsity`-sparse codes on random grids of
/// `l_min..=l_max` points in the disk, plus Gaussian noise of std `sigma`.
fn planted_data<B: Basis<f64>>(
    truth: &BasisDictionary<f64, B>,
    count: usize,
    sparsity: usize,
    (l_min, l_max): (usize, usize),
    sigma: f64,
    seed: u64,
) -> TrainingSet<f64> {
    let mut rng = Rng::new(seed);
    let mut data = TrainingSet::new();
    for _ in 0..count {
        let l = l_min + rng.below(l_max - l_min + 1);
        let grid = common::disk_grid(&mut rng, l);
        let atoms = truth.sample(&grid).unwrap();
        let mut y = DVector::zeros(l);
        for (m, v) in common::planted_code(&mut rng, truth.n_atoms(), sparsity) {
            y += atoms.column(m) * v;
        }
        for yi in y.iter_mut() {
            *yi += sigma * rng.normal();
        }
        data.push(grid, y).unwrap();
    }
    data
}

/// Fraction of true atoms matched by a learned atom with |cosine| above `threshold` in the
/// continuous inner product.
fn recovered<B: Basis<f64>>(
    truth: &BasisDictionary<f64, B>,
    learned: &BasisDictionary<f64, B>,
    threshold: f64,
) -> f64 {
    let w = truth.gram();
    let (at, al) = (truth.coefficients(), learned.coefficients());
    let cross = at.transpose() * w * al;
    let nt = truth.atom_norms();
    let nl = learned.atom_norms();
    let hits = (0..at.ncols())
        .filter(|&i| (0..al.ncols()).any(|j| (cross[(i, j)] / (nt[i] * nl[j])).abs() > threshold))
        .count();
    hits as f64 / at.ncols() as f64
}

#[test]
fn learning_recovers_a_planted_dictionary_from_irregular_grids() {
    // 30 atoms over 25 Zernike polynomials, 3-sparse codes, 2,000 signals of 40..80 points,
    // noise σ = 0.01 (signals have norm ≈ 1.5): the classic K-SVD experiment on irregular grids.
    let basis = ZernikeBasis::new(25).unwrap();
    let truth = BasisDictionary::random(basis.clone(), 30, 101).unwrap();
    let data = planted_data(&truth, 2000, 3, (40, 80), 0.01, 7);
    let learning = LearnerParams {
        n_atoms: 30,
        init: Initialization::Random { seed: 5 },
        max_iterations: 40,
        tolerance: 0.0,
        ..Default::default()
    };
    let fitted = ksvd(learning, 3).fit(basis, &data, &mut ()).unwrap();
    let rate = recovered(&truth, &fitted.dictionary, 0.99);
    assert!(rate >= 0.9, "recovered {:.0}% of the atoms", 100.0 * rate);
    assert_eq!(fitted.stop, StopReason::MaxIterations);
    assert_eq!(fitted.reports.len(), 40);
}

/// Noisy patches of a smooth surface, as the patch module would give them.
fn surface_patches(count: usize, seed: u64) -> TrainingSet<f64> {
    let mut rng = Rng::new(seed);
    let mut data = TrainingSet::new();
    for _ in 0..count {
        let (a, b, c, f) = (
            rng.uniform_in(-0.3, 0.3),
            rng.uniform_in(-0.3, 0.3),
            rng.uniform_in(-0.2, 0.2),
            rng.uniform_in(1.0, 4.0),
        );
        let phase = rng.uniform_in(0.0, 6.0);
        let l = 60 + rng.below(60);
        let grid = common::disk_grid(&mut rng, l);
        let y = DVector::from_iterator(
            l,
            grid.iter().map(|p| {
                a * p.x * p.x
                    + b * p.y * p.y
                    + c * p.x * p.y
                    + 0.05 * (f * p.x + phase).sin()
                    + 0.01 * rng.normal()
            }),
        );
        data.push(grid, y).unwrap();
    }
    data
}

#[test]
fn representation_error_does_not_increase_across_sweeps() {
    let data = surface_patches(1500, 3);
    let learning = LearnerParams { max_iterations: 15, tolerance: 0.0, ..Default::default() };
    let mut errors = Vec::new();
    let mut observer = |r: &IterationReport<f64>| {
        errors.push(r.total_error);
        ControlFlow::Continue(())
    };
    let fitted = ksvd(learning, 4).fit(CosineBasis::new(5).unwrap(), &data, &mut observer).unwrap();
    // OMP is greedy and duplicate atoms get replaced, so a sweep may lose a little; the
    // documented tolerance is 1% of the previous error.
    for w in errors.windows(2) {
        assert!(w[1] <= w[0] * 1.01, "{errors:?}");
    }
    assert!(errors.last().unwrap() < &(0.8 * errors[0]), "{errors:?}");
    assert!(fitted.total_error <= errors.last().unwrap() * 1.01);
}

/// Plain discrete K-SVD on one fixed grid, with the same structure (OMP coding, atom
/// updates in sequence by alternating least squares, unit atoms, duplicates and unused
/// atoms never met here): the reference for the continuous learner's special case.
fn discrete_ksvd(
    d0: &DMatrix<f64>,
    y: &DMatrix<f64>,
    sparsity: usize,
    iterations: usize,
    rounds: usize,
) -> Vec<f64> {
    let omp = cloud_dictionary::Omp::new(OmpParams { sparsity, ..Default::default() }).unwrap();
    let mut d = d0.clone();
    let mut errors = Vec::new();
    for _ in 0..iterations {
        let codes: Vec<_> =
            (0..y.ncols()).map(|i| omp.encode(&d, &y.column(i).into_owned()).unwrap()).collect();
        let mut z = DMatrix::zeros(d.ncols(), y.ncols());
        for (i, c) in codes.iter().enumerate() {
            for (&m, &v) in c.support.iter().zip(&c.values) {
                z[(m, i)] = v;
            }
        }
        errors.push((y - &d * &z).norm_squared());
        for m in 0..d.ncols() {
            let users: Vec<usize> = (0..y.ncols()).filter(|&i| z[(m, i)] != 0.0).collect();
            if users.is_empty() {
                continue;
            }
            // Residuals without atom m.
            let mut e = DMatrix::zeros(y.nrows(), users.len());
            for (u, &i) in users.iter().enumerate() {
                let col = y.column(i) - &d * z.column(i) + d.column(m) * z[(m, i)];
                e.set_column(u, &col);
            }
            let mut zm: Vec<f64> = users.iter().map(|&i| z[(m, i)]).collect();
            let mut atom = d.column(m).into_owned();
            for _ in 0..rounds {
                let z2: f64 = zm.iter().map(|v| v * v).sum();
                atom = &e * DVector::from_vec(zm.clone()) / z2;
                let a2 = atom.norm_squared();
                zm = (0..users.len()).map(|u| atom.dot(&e.column(u)) / a2).collect();
            }
            let norm = atom.norm();
            d.set_column(m, &(atom / norm));
            for (u, &i) in users.iter().enumerate() {
                z[(m, i)] = zm[u] * norm;
            }
        }
    }
    errors
}

#[test]
fn on_a_fixed_grid_the_learner_is_discrete_ksvd() {
    // 8x8 pixel centres and the K = 8 cosines: Φ is the (invertible) 2-D DCT, so atoms
    // d_m = Φ a_m range over all of R^64 and continuous K-SVD must retrace discrete K-SVD.
    let pixels: Vec<Point2<f64>> = (0..64)
        .map(|i| Point2::new((2 * (i % 8) + 1) as f64 / 8.0 - 1.0, (2 * (i / 8) + 1) as f64 / 8.0 - 1.0))
        .collect();
    let basis = CosineBasis::new(8).unwrap();
    let truth = BasisDictionary::random(basis.clone(), 40, 9).unwrap();
    let d_truth = truth.sample(&pixels).unwrap();
    let mut rng = Rng::new(4);
    let count = 400;
    let mut y = DMatrix::zeros(64, count);
    let mut data = TrainingSet::new();
    for i in 0..count {
        let mut col = DVector::from_fn(64, |_, _| 0.01 * rng.normal());
        for (m, v) in common::planted_code(&mut rng, 40, 4) {
            col += d_truth.column(m) * v;
        }
        y.set_column(i, &col);
        data.push(pixels.clone(), col).unwrap();
    }
    let start = BasisDictionary::random(basis.clone(), 40, 77).unwrap();
    let (iterations, rounds) = (6, 2);
    let learning = LearnerParams {
        n_atoms: 40,
        init: Initialization::Coefficients(start.coefficients().clone()),
        max_iterations: iterations,
        tolerance: 0.0,
        regularization: 0.0,
    };
    let params = KSvdParams { learning, atom_update_rounds: rounds, max_coherence: 1.0 };
    let mut continuous = Vec::new();
    let fitted = KSvd::new(params, omp(4))
        .unwrap()
        .fit(basis, &data, &mut |r: &IterationReport<f64>| {
            assert!(r.replaced_atoms.is_empty());
            continuous.push(r.total_error);
            ControlFlow::Continue(())
        })
        .unwrap();
    let discrete = discrete_ksvd(&start.sample(&pixels).unwrap(), &y, 4, iterations, rounds);
    for (c, d) in continuous.iter().zip(&discrete) {
        assert!((c - d).abs() <= 1e-6 * d, "continuous {continuous:?}\ndiscrete {discrete:?}");
    }
    assert!(fitted.total_error < continuous[0]);
}

#[test]
fn learning_is_deterministic_and_independent_of_the_thread_count() {
    let data = surface_patches(600, 8);
    let learning =
        LearnerParams { max_iterations: 4, init: Initialization::Signals { seed: 3 }, ..Default::default() };
    let learner = ksvd(learning, 4);
    let a = learner.fit(ZernikeBasis::new(21).unwrap(), &data, &mut ()).unwrap();
    let b = learner.fit(ZernikeBasis::new(21).unwrap(), &data, &mut ()).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let c = pool.install(|| learner.fit(ZernikeBasis::new(21).unwrap(), &data, &mut ()).unwrap());
    assert_eq!(a.dictionary.coefficients(), b.dictionary.coefficients());
    assert_eq!(a.dictionary.coefficients(), c.dictionary.coefficients());
    assert_eq!(a.codes, c.codes);
}

#[test]
fn the_observer_can_stop_learning_and_lasso_coding_works() {
    let data = surface_patches(300, 2);
    let learning = LearnerParams { max_iterations: 10, ..Default::default() };
    let lasso = Lasso::new(LassoParams { lambda: 0.01, ..Default::default() }).unwrap();
    let fitted = KSvd::new(KSvdParams { learning, ..Default::default() }, lasso)
        .unwrap()
        .fit(CosineBasis::new(5).unwrap(), &data, &mut |r: &IterationReport<f64>| {
            if r.iteration == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .unwrap();
    assert_eq!(fitted.stop, StopReason::Observer);
    assert_eq!(fitted.reports.len(), 2);
    for norm in fitted.dictionary.atom_norms().iter() {
        assert!((norm - 1.0).abs() < 1e-9);
    }
    // The codes returned fit the returned dictionary.
    let (grid, y) = data.get(0).unwrap();
    let atoms = fitted.dictionary.sample(grid).unwrap();
    let code = &fitted.codes[0];
    let residual = (y - &atoms * code.to_dense(25)).norm();
    assert!((residual - code.residual_norm).abs() < 1e-8);
    let direct = lasso.encode(&atoms, y).unwrap();
    assert!((direct.residual_norm - code.residual_norm).abs() < 1e-5);
}

#[test]
fn bad_input_gives_clear_errors() {
    let basis = CosineBasis::new(3).unwrap();
    let learner = ksvd(LearnerParams { n_atoms: 5, ..Default::default() }, 4);
    assert!(matches!(learner.fit(basis.clone(), &TrainingSet::new(), &mut ()), Err(Error::Empty { .. })));
    let mut tiny = TrainingSet::new();
    tiny.push(vec![Point2::new(0.0, 0.0), Point2::new(0.5, 0.0)], DVector::from_vec(vec![1.0, 2.0])).unwrap();
    assert!(matches!(
        learner.fit(basis.clone(), &tiny, &mut ()),
        Err(Error::TooFewSamples { signal: 0, found: 2, required: 4 })
    ));
    let mut data = TrainingSet::new();
    assert!(matches!(
        data.push(vec![Point2::new(f64::NAN, 0.0)], DVector::from_vec(vec![1.0])),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        data.push(vec![Point2::new(0.0, 0.0)], DVector::from_vec(vec![f64::INFINITY])),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(data.push(vec![], DVector::zeros(0)), Err(Error::Empty { .. })));
    let bad = |learning: LearnerParams<f64>| {
        KSvd::new(KSvdParams { learning, ..Default::default() }, omp(4)).is_err()
    };
    assert!(bad(LearnerParams { n_atoms: 0, ..Default::default() }));
    assert!(bad(LearnerParams { max_iterations: 0, ..Default::default() }));
    assert!(bad(LearnerParams { tolerance: f64::NAN, ..Default::default() }));
    assert!(bad(LearnerParams { regularization: -1.0, ..Default::default() }));
    assert!(KSvd::new(KSvdParams { max_coherence: 0.0, ..Default::default() }, omp(4)).is_err());
    assert!(KSvd::new(KSvdParams { atom_update_rounds: 0, ..Default::default() }, omp(4)).is_err());
    assert!(Omp::<f64>::new(OmpParams { sparsity: 0, ..Default::default() }).is_err());
    assert!(bad(LearnerParams {
        init: Initialization::Coefficients(DMatrix::from_element(9, 25, f64::NAN)),
        ..Default::default()
    }));
    // Identity start with more atoms than functions; wrong initial shape.
    let data = surface_patches(50, 1);
    let identity =
        ksvd(LearnerParams { n_atoms: 10, init: Initialization::Identity, ..Default::default() }, 4);
    assert!(matches!(identity.fit(basis.clone(), &data, &mut ()), Err(Error::InvalidParameter { .. })));
    let shaped = ksvd(
        LearnerParams {
            n_atoms: 5,
            init: Initialization::Coefficients(DMatrix::zeros(9, 4)),
            ..Default::default()
        },
        4,
    );
    assert!(matches!(shaped.fit(basis.clone(), &data, &mut ()), Err(Error::DimensionMismatch { .. })));
    let zero = ksvd(
        LearnerParams {
            n_atoms: 2,
            init: Initialization::Coefficients(DMatrix::zeros(9, 2)),
            ..Default::default()
        },
        4,
    );
    assert!(matches!(zero.fit(basis, &data, &mut ()), Err(Error::DegenerateAtom { .. })));
}

fn pixel_grid() -> Vec<Point2<f64>> {
    (0..64)
        .map(|i| Point2::new((2 * (i % 8) + 1) as f64 / 8.0 - 1.0, (2 * (i / 8) + 1) as f64 / 8.0 - 1.0))
        .collect()
}

#[test]
fn online_learning_recovers_a_planted_dictionary_on_a_shared_grid() {
    let basis = CosineBasis::new(8).unwrap();
    let truth = BasisDictionary::random(basis.clone(), 40, 21).unwrap();
    let pixels = pixel_grid();
    let atoms = truth.sample(&pixels).unwrap();
    let mut rng = Rng::new(22);
    let mut data = TrainingSet::new();
    for _ in 0..4000 {
        let mut y = DVector::from_fn(64, |_, _| 0.01 * rng.normal());
        for (m, v) in common::planted_code(&mut rng, 40, 4) {
            y += atoms.column(m) * v;
        }
        data.push(pixels.clone(), y).unwrap();
    }
    let learning = LearnerParams {
        n_atoms: 40,
        init: Initialization::Signals { seed: 1 },
        max_iterations: 15,
        tolerance: 0.0,
        ..Default::default()
    };
    let params = OnlineParams { learning, batch_size: 64, forgetting: 8.0, seed: 2 };
    let learner = OnlineLearner::new(params, omp(4)).unwrap();
    let fitted = learner.fit(basis.clone(), &data, &mut ()).unwrap();
    let rate = recovered(&truth, &fitted.dictionary, 0.99);
    assert!(rate >= 0.9, "recovered {:.0}% of the atoms", 100.0 * rate);
    for norm in fitted.dictionary.atom_norms().iter() {
        assert!((norm - 1.0).abs() < 1e-9);
    }
    // Seeded: the same run gives the same dictionary.
    let again = learner.fit(basis, &data, &mut ()).unwrap();
    assert_eq!(again.dictionary.coefficients(), fitted.dictionary.coefficients());
}

#[test]
fn online_learning_needs_a_shared_grid() {
    let data = surface_patches(100, 1);
    let params = OnlineParams { batch_size: 16, forgetting: 1.0, ..Default::default() };
    let err = OnlineLearner::new(params, omp(4))
        .unwrap()
        .fit(CosineBasis::new(5).unwrap(), &data, &mut ())
        .unwrap_err();
    assert!(matches!(err, Error::InvalidParameter { name: "algorithm", .. }));
    assert!(OnlineLearner::new(OnlineParams { batch_size: 0, ..Default::default() }, omp(4)).is_err());
    assert!(OnlineLearner::new(OnlineParams { forgetting: -1.0, ..Default::default() }, omp(4)).is_err());
}

/// A solver of the user's (OMP behind a wrapper that counts its calls) serves the learner
/// through the coefficient-space hook, with the same result as OMP itself.
#[test]
fn a_users_pursuit_serves_learning() {
    struct Counting(Omp<f64>, std::sync::atomic::AtomicUsize);
    impl Pursuit<f64> for Counting {
        fn encode_normal(
            &self,
            problem: &NormalEquations<'_, f64>,
            scratch: &mut Scratch<f64>,
            code: &mut SparseCode<f64>,
        ) -> Result<()> {
            self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.0.encode_normal(problem, scratch, code)
        }
        fn min_samples(&self) -> usize {
            self.0.min_samples()
        }
    }
    let data = surface_patches(200, 4);
    let learning = LearnerParams { max_iterations: 3, tolerance: 0.0, ..Default::default() };
    let wrapped = Counting(omp(4), std::sync::atomic::AtomicUsize::new(0));
    let mine = KSvd::new(KSvdParams { learning: learning.clone(), ..Default::default() }, wrapped).unwrap();
    let a = mine.fit(CosineBasis::new(5).unwrap(), &data, &mut ()).unwrap();
    // Three sweeps and the final coding, each coding every signal once.
    assert_eq!(mine.pursuit().1.load(std::sync::atomic::Ordering::Relaxed), 4 * 200);
    let b = ksvd(learning, 4).fit(CosineBasis::new(5).unwrap(), &data, &mut ()).unwrap();
    assert_eq!(a.dictionary.coefficients(), b.dictionary.coefficients());
    assert_eq!(a.codes, b.codes);
}
