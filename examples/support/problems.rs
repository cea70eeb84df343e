//! The kernel benchmarks' problems, generated from seeds so that every program (and the
//! side-by-side run against SPAMS) codes the same ones: the paper's regime (many small
//! problems, each with its own sampled `D(G)`) and the standard batch size (one fixed `D`).

#![allow(dead_code)]

#[path = "../../tests/common/planted.rs"]
mod planted;

use cloud_dictionary::rng::Rng;
use cloud_dictionary::synthetic::disk_points;
use cloud_dictionary::{BasisDictionary, CosineBasis, GridSampler, SparseCode};
use nalgebra::{DMatrix, Point2};
pub use planted::planted_code;

/// The paper's regime: `l` uniform in 60..200 points on the unit disk, a random cosine
/// dictionary with `N = M = 25`, planted 4-sparse codes.
pub struct PaperProblems {
    pub dictionary: BasisDictionary<f64, CosineBasis>,
    pub grids: Vec<Vec<Point2<f64>>>,
    /// Each problem's `D(G)`.
    pub atoms: Vec<DMatrix<f64>>,
    pub signals: Vec<Vec<f64>>,
    pub truths: Vec<Vec<(usize, f64)>>,
}

impl PaperProblems {
    /// `count` problems (the benchmarks use 20,000).
    pub fn new(count: usize) -> Self {
        let dictionary = BasisDictionary::random(CosineBasis::new(5).unwrap(), 25, 1).unwrap();
        let mut rng = Rng::new(2);
        let grids: Vec<Vec<Point2<f64>>> = (0..count)
            .map(|_| {
                let l = 60 + rng.below(141);
                disk_points(&mut rng, l)
            })
            .collect();
        let truths: Vec<Vec<(usize, f64)>> = (0..count).map(|_| planted_code(&mut rng, 25, 4)).collect();
        let mut sampler = GridSampler::new();
        let atoms: Vec<DMatrix<f64>> =
            grids.iter().map(|g| sampler.sample(&dictionary, g).unwrap().clone_owned()).collect();
        let signals = atoms.iter().zip(&truths).map(|(d, t)| synthesize(d, t)).collect();
        Self { dictionary, grids, atoms, signals, truths }
    }

    /// Mean number of samples per problem.
    pub fn mean_samples(&self) -> f64 {
        self.grids.iter().map(Vec::len).sum::<usize>() as f64 / self.grids.len().max(1) as f64
    }
}

/// The standard size: a Gaussian `64 x 256` dictionary with unit columns and `count`
/// signals with planted 8-sparse codes (noiseless).
pub struct StandardProblems {
    pub atoms: DMatrix<f64>,
    pub signals: DMatrix<f64>,
    pub truths: Vec<Vec<(usize, f64)>>,
}

impl StandardProblems {
    /// Signal length, atoms and planted sparsity.
    pub const SHAPE: (usize, usize, usize) = (64, 256, 8);

    /// `count` signals (the benchmarks use 100,000).
    pub fn new(count: usize) -> Self {
        let (n, m, sparsity) = Self::SHAPE;
        let mut rng = Rng::new(3);
        let mut atoms = DMatrix::from_fn(n, m, |_, _| rng.normal());
        for mut c in atoms.column_iter_mut() {
            let norm = c.norm();
            c /= norm;
        }
        let truths: Vec<Vec<(usize, f64)>> =
            (0..count).map(|_| planted_code(&mut rng, m, sparsity)).collect();
        let mut signals = DMatrix::zeros(n, count);
        for (j, t) in truths.iter().enumerate() {
            signals.set_column(j, &nalgebra::DVector::from_vec(synthesize(&atoms, t)));
        }
        Self { atoms, signals, truths }
    }
}

/// `D z` for a planted code `z`.
fn synthesize(atoms: &DMatrix<f64>, code: &[(usize, f64)]) -> Vec<f64> {
    let mut y = vec![0.0; atoms.nrows()];
    for &(m, v) in code {
        for (yi, x) in y.iter_mut().zip(atoms.column(m).iter()) {
            *yi += v * x;
        }
    }
    y
}

/// Whether `code` has exactly the planted atoms.
pub fn same_support(code: &SparseCode<f64>, truth: &[(usize, f64)]) -> bool {
    let mut a = code.support.clone();
    let mut b: Vec<usize> = truth.iter().map(|p| p.0).collect();
    a.sort_unstable();
    b.sort_unstable();
    a == b
}

/// `0.5 ‖y − D z‖² + λ ‖z‖₁`.
pub fn lasso_objective(atoms: &DMatrix<f64>, signal: &[f64], code: &SparseCode<f64>, lambda: f64) -> f64 {
    let mut r = signal.to_vec();
    for (&a, &v) in code.support.iter().zip(&code.values) {
        for (ri, x) in r.iter_mut().zip(atoms.column(a).iter()) {
            *ri -= v * x;
        }
    }
    0.5 * r.iter().map(|x| x * x).sum::<f64>() + lambda * code.values.iter().map(|v| v.abs()).sum::<f64>()
}
