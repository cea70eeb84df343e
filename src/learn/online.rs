//! Online dictionary learning on a shared grid (see [`super::LearnerAlgorithm::Online`]).

use super::observer::{IterationReport, Observer};
use super::training::Cache;
use super::{Learner, StopReason};
use crate::basis::Basis;
use crate::dictionary::ContinuousDictionary;
use crate::error::{Error, Result};
use crate::linalg::solve_spd;
use crate::pursuit::{SharedGram, SparseCode, Workspace};
use crate::rng::Rng;
use crate::{cst, Real};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

impl<T: Real> Learner<T> {
    /// Runs [`super::LearnerAlgorithm::Online`] from `dict`, updating it in place; returns the
    /// per-epoch reports and why it stopped.
    pub(crate) fn fit_online<B: Basis<T>>(
        &self,
        dict: &mut ContinuousDictionary<T, B>,
        cache: &Cache<T>,
        (batch_size, forgetting, seed): (usize, T, u64),
        start: Instant,
        observer: &mut impl Observer<T>,
    ) -> Result<(Vec<IterationReport<T>>, StopReason)> {
        if cache.p.len() != 1 {
            return Err(Error::InvalidParameter {
                name: "algorithm",
                reason: "online learning needs every training signal on one shared grid",
            });
        }
        let (n, m) = dict.coefficients().shape();
        let p = &cache.p[0];
        let n_signals = cache.len();
        // P⁻¹ b_i for every signal (P regularised by 1e-10 of its mean diagonal).
        let mut pr = DMatrix::from_column_slice(n, n, p);
        let mu = (0..n).fold(T::zero(), |acc, k| acc + pr[(k, k)]) / cst::<T>(n as f64) * cst::<T>(1e-10);
        for k in 0..n {
            pr[(k, k)] += mu;
        }
        let b_all = DMatrix::from_fn(n, n_signals, |k, i| cache.b[i][k]);
        let mut pinv_b = DMatrix::zeros(n, n_signals);
        for (i, column) in b_all.column_iter().enumerate() {
            pinv_b.set_column(i, &solve_spd(pr.clone(), &column.into_owned())?);
        }
        let w = dict.gram().clone();
        let mut a = dict.coefficients().clone();
        let mut c = DMatrix::<T>::zeros(m, m);
        let mut e = DMatrix::<T>::zeros(n, m);
        let mut rng = Rng::new(seed);
        let steps_per_epoch = n_signals.div_ceil(batch_size);
        let (mut work, mut code, mut c0) = (Workspace::new(), SparseCode::new(), Vec::new());
        let mut reports = Vec::new();
        let mut previous: Option<T> = None;
        let mut t = 0usize;
        let tiny = T::default_epsilon() * T::default_epsilon();
        for epoch in 1..=self.params.max_iterations {
            let (mut epoch_error, mut epoch_samples, mut nonzero, mut coded) =
                (T::zero(), 0usize, 0usize, 0usize);
            for _ in 0..steps_per_epoch {
                t += 1;
                let shared = SharedGram::new(&a, p, self.coder.is_lasso())?;
                let beta = if t == 1 {
                    T::zero()
                } else {
                    (T::one() - T::one() / cst::<T>(t as f64)).powf(forgetting)
                };
                c *= beta;
                e *= beta;
                for _ in 0..batch_size {
                    let i = rng.below(n_signals);
                    self.coder.encode(&a, cache, i, Some(&shared), &mut c0, &mut work, &mut code);
                    epoch_error += code.residual_norm * code.residual_norm;
                    epoch_samples += cache.grid_samples[0];
                    nonzero += code.n_nonzero();
                    coded += 1;
                    for (&k, &zk) in code.support.iter().zip(&code.values) {
                        for (&l, &zl) in code.support.iter().zip(&code.values) {
                            c[(k, l)] += zk * zl;
                        }
                        e.column_mut(k).axpy(zk, &pinv_b.column(i), T::one());
                    }
                }
                // One block-coordinate step per atom, then projection onto the unit ball.
                for j in 0..m {
                    let cjj = c[(j, j)];
                    if cjj <= tiny {
                        continue;
                    }
                    let mut u: DVector<T> = (e.column(j) - &a * c.column(j)) / cjj + a.column(j);
                    let norm = u.dot(&(&w * &u)).max(T::zero()).sqrt();
                    if norm > T::one() {
                        u /= norm;
                    }
                    a.set_column(j, &u);
                }
            }
            let report = IterationReport {
                iteration: epoch,
                total_error: epoch_error,
                rms_error: (epoch_error / cst::<T>(epoch_samples.max(1) as f64)).sqrt(),
                mean_sparsity: nonzero as f64 / coded.max(1) as f64,
                replaced_atoms: Vec::new(),
                elapsed: start.elapsed(),
                coefficients: a.clone(),
            };
            let flow = observer.observe(&report);
            reports.push(report);
            if let Some(prev) = previous {
                if (prev - epoch_error).abs() <= self.params.tolerance * prev {
                    dict.set_coefficients(a)?;
                    dict.normalize()?;
                    return Ok((reports, StopReason::Converged));
                }
            }
            if flow.is_break() {
                dict.set_coefficients(a)?;
                dict.normalize()?;
                return Ok((reports, StopReason::Observer));
            }
            previous = Some(epoch_error);
        }
        dict.set_coefficients(a)?;
        dict.normalize()?;
        Ok((reports, StopReason::MaxIterations))
    }
}
