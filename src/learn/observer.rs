//! Per-iteration reports of the learner and the observers that watch them.

use nalgebra::DMatrix;
use std::ops::ControlFlow;
use std::time::Duration;

/// What the learner reports after each sweep (sparse coding, then atom updates).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct IterationReport<T> {
    /// Sweep number, from 1.
    pub iteration: usize,
    /// `Σ_i ‖y_i − D(G_i) z_i‖²` after this sweep's sparse coding, before its atom update.
    pub total_error: T,
    /// Root mean squared residual per sample, `√(total_error / Σ_i l_i)`, in signal units.
    pub rms_error: T,
    /// Mean number of atoms per code.
    pub mean_sparsity: f64,
    /// Atoms that no signal used and were replaced in this sweep.
    pub replaced_atoms: Vec<usize>,
    /// Wall time since the start of `fit`.
    pub elapsed: Duration,
    /// The coefficient matrix `A` after this sweep's atom update (so an observer can score
    /// or keep intermediate dictionaries).
    pub coefficients: DMatrix<T>,
}

/// Watches a learning run; returning `Break` stops it after the current sweep.
///
/// Closures taking `&IterationReport<T>` are observers, and so is `()`.
///
/// # Example
/// ```
/// use cloud_dictionary::learn::{IterationReport, Observer};
/// use std::ops::ControlFlow;
/// let mut errors = Vec::new();
/// let mut observer = |r: &IterationReport<f64>| {
///     errors.push(r.total_error);
///     if r.iteration >= 3 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
/// };
/// # let _ = &mut observer;
/// ```
pub trait Observer<T> {
    /// Called once per sweep.
    fn observe(&mut self, report: &IterationReport<T>) -> ControlFlow<()>;
}

impl<T, F: FnMut(&IterationReport<T>) -> ControlFlow<()>> Observer<T> for F {
    fn observe(&mut self, report: &IterationReport<T>) -> ControlFlow<()> {
        self(report)
    }
}

impl<T> Observer<T> for () {
    fn observe(&mut self, _: &IterationReport<T>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}
