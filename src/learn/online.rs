//! Online dictionary learning in coefficient space, for signals on one shared grid.

use super::driver::{CodingBuffers, Run, SignalCoder, SweepOutcome};
use super::observer::Observer;
use super::training::{Cache, SharedGram, TrainingSet};
use super::{Fitted, Learner, LearnerParams};
use crate::basis::Basis;
use crate::code::SparseCode;
use crate::error::{Error, Result};
use crate::linalg::solve_spd;
use crate::pursuit::Pursuit;
use crate::scalar::{cst, Real};
use crate::support::rng::Rng;
use nalgebra::{DMatrix, DVector};

/// Parameters of [`OnlineLearner`].
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `learning` | atoms, start, epochs (`max_iterations`), tolerance ([`LearnerParams`]) | its defaults | its ranges |
/// | `batch_size` | signals per mini-batch | 256 | `1..` |
/// | `forgetting` | exponent `ρ` of the forgetting factor (0: plain averaging of all batches) | 0 | `[0, ∞)` |
/// | `seed` | seed of the batch draws | 0 | |
///
/// Build it with struct update syntax from [`Default`], so code keeps compiling when
/// fields are added.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineParams<T> {
    /// The settings every learner shares (`max_iterations` counts epochs).
    pub learning: LearnerParams<T>,
    /// Signals per mini-batch.
    pub batch_size: usize,
    /// Exponent `ρ` of the forgetting factor `β_t = (1 − 1/t)^ρ`.
    pub forgetting: T,
    /// Seed of the batch draws.
    pub seed: u64,
}

impl<T: Real> Default for OnlineParams<T> {
    fn default() -> Self {
        Self { learning: LearnerParams::default(), batch_size: 256, forgetting: T::zero(), seed: 0 }
    }
}

/// Online learning (Mairal, Bach, Ponce, Sapiro 2009) in coefficient space, for signals
/// that all share one grid (image patches, range images on a fixed raster).
///
/// Mini-batches drawn with `seed` are coded, their statistics `C = Σ z zᵀ`,
/// `E = Σ P⁻¹b zᵀ` are accumulated with forgetting `β_t = (1 − 1/t)^ρ`, and every atom
/// takes one block-coordinate step `a_j ← a_j + (E_j − A C_j)/C_jj`, then is projected onto
/// the unit ball of the continuous norm; atoms are normalised at the end. One epoch codes
/// as many signals as the set holds.
///
/// ## Reference
/// Mairal, Bach, Ponce, Sapiro, "Online dictionary learning for sparse coding", ICML 2009.
#[derive(Debug, Clone)]
pub struct OnlineLearner<T: Real, P> {
    params: OnlineParams<T>,
    pursuit: P,
}

impl<T: Real, P: Pursuit<T>> OnlineLearner<T, P> {
    /// A learner with validated parameters, coding with `pursuit`.
    ///
    /// # Errors
    /// As [`LearnerParams::validate`]; [`Error::InvalidParameter`] for `batch_size == 0`
    /// or a negative or non-finite `forgetting`.
    pub fn new(params: OnlineParams<T>, pursuit: P) -> Result<Self> {
        params.learning.validate()?;
        if params.batch_size == 0 {
            return Err(Error::invalid("batch_size", params.batch_size, "must be at least 1"));
        }
        if !params.forgetting.is_finite() || params.forgetting < T::zero() {
            return Err(Error::invalid("forgetting", params.forgetting, "must be finite and >= 0"));
        }
        Ok(Self { params, pursuit })
    }

    /// The parameters.
    pub fn params(&self) -> &OnlineParams<T> {
        &self.params
    }

    /// The coder.
    pub fn pursuit(&self) -> &P {
        &self.pursuit
    }
}

impl<T: Real, P: Pursuit<T>> Learner<T> for OnlineLearner<T, P> {
    /// # Errors
    /// As [`Learner::fit`], and [`Error::InvalidParameter`] for signals that do not share
    /// one grid.
    fn fit<B: Basis<T>>(
        &self,
        basis: B,
        data: &TrainingSet<T>,
        observer: &mut dyn Observer<T>,
    ) -> Result<Fitted<T, B>> {
        let (run, mut dictionary) = Run::prepare(&self.params.learning, &self.pursuit, basis, data)?;
        if run.cache.p.len() != 1 {
            return Err(Error::invalid(
                "algorithm",
                "OnlineLearner",
                "online learning needs every training signal on one shared grid",
            ));
        }
        let mut state = Statistics::new(&run.cache, dictionary.coefficients().clone(), self.params.seed)?;
        let w = dictionary.gram();
        let history = run.drive(observer, |_| self.epoch(&run, &mut state, w))?;
        dictionary.set_coefficients(state.a)?;
        dictionary.normalize()?;
        run.finish(dictionary, history)
    }
}

/// What online learning carries from batch to batch.
struct Statistics<T: Real> {
    /// `A`.
    a: DMatrix<T>,
    /// `C = Σ z zᵀ` (`M x M`) and `E = Σ P⁻¹b zᵀ` (`N x M`).
    c: DMatrix<T>,
    e: DMatrix<T>,
    /// `P⁻¹ b_i` for every signal.
    pinv_b: DMatrix<T>,
    rng: Rng,
    /// Batches so far.
    t: usize,
}

impl<T: Real> Statistics<T> {
    fn new(cache: &Cache<T>, a: DMatrix<T>, seed: u64) -> Result<Self> {
        let (n, m) = a.shape();
        let n_signals = cache.len();
        // P⁻¹ b_i for every signal (P regularised by 1e-10 of its mean diagonal).
        let mut pr = DMatrix::from_column_slice(n, n, &cache.p[0]);
        let mu = (0..n).fold(T::zero(), |acc, k| acc + pr[(k, k)]) / cst::<T>(n as f64) * cst::<T>(1e-10);
        for k in 0..n {
            pr[(k, k)] += mu;
        }
        let mut pinv_b = DMatrix::zeros(n, n_signals);
        for i in 0..n_signals {
            pinv_b.set_column(i, &solve_spd(pr.clone(), &DVector::from_column_slice(&cache.b[i]))?);
        }
        Ok(Self { a, c: DMatrix::zeros(m, m), e: DMatrix::zeros(n, m), pinv_b, rng: Rng::new(seed), t: 0 })
    }
}

impl<T: Real, P: Pursuit<T>> OnlineLearner<T, P> {
    /// One epoch: as many mini-batches as make up the set.
    fn epoch(&self, run: &Run<'_, T>, s: &mut Statistics<T>, w: &DMatrix<T>) -> Result<SweepOutcome<T>> {
        let cache = &run.cache;
        let batch_size = self.params.batch_size;
        let mut outcome = SweepOutcome {
            total_error: T::zero(),
            n_samples: 0,
            nonzero: 0,
            coded: 0,
            replaced_atoms: Vec::new(),
            coefficients: DMatrix::zeros(0, 0),
        };
        let (mut buffers, mut code) = (CodingBuffers::new(), SparseCode::new());
        for _ in 0..cache.len().div_ceil(batch_size) {
            s.t += 1;
            let shared = SharedGram::new(&s.a, &cache.p[0], run.pursuit.uses_spectral_bound())?;
            let beta = match s.t {
                1 => T::zero(),
                t => (T::one() - T::one() / cst::<T>(t as f64)).powf(self.params.forgetting),
            };
            s.c *= beta;
            s.e *= beta;
            let coder = SignalCoder { pursuit: run.pursuit, cache, coefficients: &s.a };
            for _ in 0..batch_size {
                let i = s.rng.below(cache.len());
                coder.encode(i, Some(&shared), &mut buffers, &mut code)?;
                outcome.total_error += code.residual_norm * code.residual_norm;
                outcome.n_samples += cache.grid_samples[0];
                outcome.nonzero += code.n_nonzero();
                outcome.coded += 1;
                for (&k, &zk) in code.support.iter().zip(&code.values) {
                    for (&l, &zl) in code.support.iter().zip(&code.values) {
                        s.c[(k, l)] += zk * zl;
                    }
                    s.e.column_mut(k).axpy(zk, &s.pinv_b.column(i), T::one());
                }
            }
            update_atoms(s, w);
        }
        outcome.coefficients = s.a.clone();
        Ok(outcome)
    }
}

/// One block-coordinate step per atom, then projection onto the unit ball of the
/// continuous norm `√(aᵀ W a)`.
fn update_atoms<T: Real>(s: &mut Statistics<T>, w: &DMatrix<T>) {
    let tiny = T::default_epsilon() * T::default_epsilon();
    for j in 0..s.a.ncols() {
        let cjj = s.c[(j, j)];
        if cjj <= tiny {
            continue;
        }
        let mut u: DVector<T> = (s.e.column(j) - &s.a * s.c.column(j)) / cjj + s.a.column(j);
        let norm = u.dot(&(w * &u)).max(T::zero()).sqrt();
        if norm > T::one() {
            u /= norm;
        }
        s.a.set_column(j, &u);
    }
}
