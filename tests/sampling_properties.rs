//! Property tests: sampling continuous atoms at arbitrary grids.

mod common;

use approx::relative_eq;
use cloud_dictionary::{
    Basis, BasisDictionary, ContinuousDictionary, CosineBasis, LegendreBasis, SparseCode, ZernikeBasis,
};
use nalgebra::{DMatrix, Point2};
use proptest::prelude::*;

/// Grids in the disk's bounding square, including exact boundary values of the disk and
/// of the square, and duplicated points.
fn grid() -> impl Strategy<Value = Vec<Point2<f64>>> {
    let coordinate = prop_oneof![
        4 => -1.0..=1.0f64,
        1 => Just(1.0),
        1 => Just(-1.0),
        1 => Just(0.0),
    ];
    let point = prop_oneof![
        3 => (coordinate.clone(), coordinate).prop_map(|(u, v)| Point2::new(u, v)),
        // On the unit circle.
        1 => (0.0..std::f64::consts::TAU).prop_map(|t| Point2::new(t.cos(), t.sin())),
    ];
    (prop::collection::vec(point, 1..48), any::<bool>()).prop_map(|(mut g, duplicate)| {
        if duplicate {
            g.push(g[0]);
        }
        g
    })
}

fn family() -> impl Strategy<Value = usize> {
    0..3usize
}

fn dictionary(which: usize, seed: u64) -> BasisDictionary<f64, Box<dyn Basis<f64>>> {
    let basis: Box<dyn Basis<f64>> = match which {
        0 => Box::new(CosineBasis::new(4).unwrap()),
        1 => Box::new(LegendreBasis::new(4).unwrap()),
        _ => Box::new(ZernikeBasis::new(16).unwrap()),
    };
    BasisDictionary::random(basis, 12, seed).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn sampling_is_pointwise_evaluation(g in grid(), which in family(), seed in 0..1000u64) {
        let dict = dictionary(which, seed);
        let d = dict.sample(&g).unwrap();
        prop_assert_eq!(d.shape(), (g.len(), 12));
        let mut phi = vec![0.0; dict.n_functions()];
        for (i, u) in g.iter().enumerate() {
            dict.basis().eval_into(*u, &mut phi).unwrap();
            for m in 0..12 {
                let expected: f64 = phi.iter().zip(dict.coefficients().column(m).iter()).map(|(p, a)| p * a).sum();
                prop_assert!(relative_eq!(d[(i, m)], expected, epsilon = 1e-12, max_relative = 1e-12));
            }
        }
        prop_assert!(d.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn permuting_the_grid_permutes_the_rows(g in grid(), which in family(), shift in 0..50usize) {
        let dict = dictionary(which, 1);
        let n = g.len();
        let order: Vec<usize> = (0..n).map(|i| (i * 7 + shift) % n).collect();
        let permuted: Vec<_> = order.iter().map(|&i| g[i]).collect();
        let d = dict.sample(&g).unwrap();
        let dp = dict.sample(&permuted).unwrap();
        for (row, &i) in order.iter().enumerate() {
            prop_assert!(relative_eq!(dp.row(row), d.row(i), epsilon = 1e-14));
        }
    }

    #[test]
    fn sampling_a_subset_selects_the_same_rows(g in grid(), which in family(), mask in prop::collection::vec(any::<bool>(), 49)) {
        let dict = dictionary(which, 2);
        let kept: Vec<usize> = (0..g.len()).filter(|&i| mask[i]).collect();
        let subset: Vec<_> = kept.iter().map(|&i| g[i]).collect();
        let d = dict.sample(&g).unwrap();
        let ds = dict.sample(&subset).unwrap();
        prop_assert_eq!(ds.nrows(), kept.len());
        for (row, &i) in kept.iter().enumerate() {
            prop_assert!(relative_eq!(ds.row(row), d.row(i), epsilon = 1e-14));
        }
    }

    #[test]
    fn synthesis_is_linear_and_matches_the_sampled_product(
        g in grid(),
        which in family(),
        a in prop::collection::vec(-3.0..3.0f64, 12),
        b in prop::collection::vec(-3.0..3.0f64, 12),
        alpha in -2.0..2.0f64,
    ) {
        let dict = dictionary(which, 3);
        let code = |z: &[f64]| SparseCode { support: (0..12).collect(), values: z.to_vec(), residual_norm: 0.0 };
        let combined: Vec<f64> = a.iter().zip(&b).map(|(x, y)| alpha * x + y).collect();
        let wa = dict.synthesize(&g, &code(&a)).unwrap();
        let wb = dict.synthesize(&g, &code(&b)).unwrap();
        let wc = dict.synthesize(&g, &code(&combined)).unwrap();
        prop_assert!(relative_eq!(wc, &wa * alpha + &wb, epsilon = 1e-10, max_relative = 1e-10));
        let d = dict.sample(&g).unwrap();
        let dense = &d * nalgebra::DVector::from_vec(a.clone());
        prop_assert!(relative_eq!(wa, dense, epsilon = 1e-10, max_relative = 1e-10));
        prop_assert!(wa.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn boxed_families_sample_like_concrete_ones() {
    let g = common::disk_grid(&mut cloud_dictionary::rng::Rng::new(5), 30);
    let concrete = CosineBasis::new(4).unwrap().sample(&g).unwrap();
    let boxed: Box<dyn Basis<f64>> = Box::new(CosineBasis::new(4).unwrap());
    let via_box: DMatrix<f64> = boxed.sample(&g).unwrap();
    assert_eq!(concrete, via_box);
}
