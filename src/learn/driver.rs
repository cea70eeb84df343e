//! The loop every learning algorithm shares: checks and cached pieces, the starting
//! dictionary, coding in coefficient space, the stop rule, reports and the observer.

use super::atom_update::residual_atom;
use super::observer::{IterationReport, Observer};
use super::training::{Cache, SharedGram, TrainingSet};
use super::{Fitted, Initialization, LearnerParams, StopReason};
use crate::basis::Basis;
use crate::code::SparseCode;
use crate::dictionary::BasisDictionary;
use crate::error::{Error, Result};
use crate::pursuit::{Gram, NormalEquations, Pursuit, Workspace};
use crate::scalar::{cst, Real};
use crate::support::parallel::{try_concat_blocks, SIGNAL_BLOCK};
use crate::support::rng::Rng;
use nalgebra::DMatrix;
use std::time::Instant;

/// What one sweep did: the driver turns it into an [`IterationReport`].
pub(crate) struct SweepOutcome<T> {
    /// `Σ ‖y_i − D(G_i) z_i‖²` over the signals coded in the sweep.
    pub(crate) total_error: T,
    /// Samples of those signals.
    pub(crate) n_samples: usize,
    /// Atoms over all their codes, and how many codes.
    pub(crate) nonzero: usize,
    pub(crate) coded: usize,
    /// Atoms replaced in the sweep.
    pub(crate) replaced_atoms: Vec<usize>,
    /// `A` after the sweep.
    pub(crate) coefficients: DMatrix<T>,
}

/// The codes of every training signal, the syntheses `c_i = A z_i` (flat, `N` per signal)
/// and the squared residuals.
pub(crate) struct Coded<T> {
    pub(crate) codes: Vec<SparseCode<T>>,
    pub(crate) synthesis: Vec<T>,
    pub(crate) residuals: Vec<T>,
}

impl<T: Real> Coded<T> {
    /// `Σ_i ‖y_i − D(G_i) z_i‖²`.
    pub(crate) fn total_error(&self) -> T {
        self.residuals.iter().fold(T::zero(), |a, &r| a + r)
    }
}

/// One learning run's fixed inputs.
pub(crate) struct Run<'a, T: Real> {
    pub(crate) params: &'a LearnerParams<T>,
    pub(crate) pursuit: &'a dyn Pursuit<T>,
    pub(crate) cache: Cache<T>,
    start: Instant,
}

impl<'a, T: Real> Run<'a, T> {
    /// Checks the data, caches its normal-equation pieces and builds the starting
    /// dictionary (unit continuous norms).
    pub(crate) fn prepare<B: Basis<T>>(
        params: &'a LearnerParams<T>,
        pursuit: &'a dyn Pursuit<T>,
        basis: B,
        data: &TrainingSet<T>,
    ) -> Result<(Self, BasisDictionary<T, B>)> {
        let start = Instant::now();
        if data.is_empty() {
            return Err(Error::Empty { what: "training set" });
        }
        let required = pursuit.min_samples().max(3);
        if let Some((signal, s)) = data.signals.iter().enumerate().find(|(_, s)| s.len() < required) {
            return Err(Error::TooFewSamples { signal, found: s.len(), required });
        }
        let cache = Cache::build(&basis, data)?;
        let run = Self { params, pursuit, cache, start };
        let dictionary = run.initial_dictionary(basis)?;
        Ok((run, dictionary))
    }

    /// Runs `sweep` for iterations `1, 2, …` until the cap, convergence (relative change of
    /// the total error below `tolerance`) or the observer's `Break`; returns the reports.
    pub(crate) fn drive(
        &self,
        observer: &mut dyn Observer<T>,
        mut sweep: impl FnMut(usize) -> Result<SweepOutcome<T>>,
    ) -> Result<(Vec<IterationReport<T>>, StopReason)> {
        let mut reports = Vec::new();
        let mut previous: Option<T> = None;
        for iteration in 1..=self.params.max_iterations {
            let outcome = sweep(iteration)?;
            let total_error = outcome.total_error;
            let report = IterationReport {
                iteration,
                total_error,
                rms_error: (total_error / cst::<T>(outcome.n_samples.max(1) as f64)).sqrt(),
                mean_sparsity: outcome.nonzero as f64 / outcome.coded.max(1) as f64,
                replaced_atoms: outcome.replaced_atoms,
                elapsed: self.start.elapsed(),
                coefficients: outcome.coefficients,
            };
            let flow = observer.observe(&report);
            reports.push(report);
            if previous.is_some_and(|prev| (prev - total_error).abs() <= self.params.tolerance * prev) {
                return Ok((reports, StopReason::Converged));
            }
            if flow.is_break() {
                return Ok((reports, StopReason::Observer));
            }
            previous = Some(total_error);
        }
        Ok((reports, StopReason::MaxIterations))
    }

    /// The result: `dictionary` with the final codes of every signal.
    pub(crate) fn finish<B>(
        &self,
        dictionary: BasisDictionary<T, B>,
        (reports, stop): (Vec<IterationReport<T>>, StopReason),
    ) -> Result<Fitted<T, B>>
    where
        B: Basis<T>,
    {
        let coded = self.code_all(dictionary.coefficients())?;
        let total_error = coded.total_error();
        Ok(Fitted { dictionary, codes: coded.codes, total_error, reports, stop })
    }

    /// Codes every signal against `D = Φ A` (in parallel blocks).
    pub(crate) fn code_all(&self, a: &DMatrix<T>) -> Result<Coded<T>> {
        let n = a.nrows();
        // Grids shared by several signals get their coefficient-space Gram matrix once.
        let shared: Vec<Option<SharedGram<T>>> = self
            .cache
            .p
            .iter()
            .zip(&self.cache.grid_signals)
            .map(|(p, &count)| {
                (count > 1).then(|| SharedGram::new(a, p, self.pursuit.uses_spectral_bound())).transpose()
            })
            .collect::<Result<_>>()?;
        let coder = SignalCoder { pursuit: self.pursuit, cache: &self.cache, coefficients: a };
        let coded = try_concat_blocks(self.cache.len(), SIGNAL_BLOCK, |range| {
            let mut buffers = CodingBuffers::new();
            range
                .map(|i| {
                    let mut code = SparseCode::new();
                    coder.encode(i, shared[self.cache.group[i]].as_ref(), &mut buffers, &mut code)?;
                    let mut c = vec![T::zero(); n];
                    for (&m, &z) in code.support.iter().zip(&code.values) {
                        crate::linalg::axpy(z, a.column(m).as_slice(), &mut c);
                    }
                    Ok((code, c))
                })
                .collect()
        })?;
        let mut out = Coded {
            codes: Vec::with_capacity(self.cache.len()),
            synthesis: Vec::with_capacity(self.cache.len() * n),
            residuals: Vec::with_capacity(self.cache.len()),
        };
        for (code, c) in coded {
            out.residuals.push(code.residual_norm * code.residual_norm);
            out.synthesis.extend_from_slice(&c);
            out.codes.push(code);
        }
        Ok(out)
    }

    /// The starting dictionary, normalised to unit continuous norm.
    fn initial_dictionary<B: Basis<T>>(&self, basis: B) -> Result<BasisDictionary<T, B>> {
        let m = self.params.n_atoms;
        let mut dict = match &self.params.init {
            Initialization::Identity => BasisDictionary::identity(basis, m)?,
            Initialization::Random { seed } => BasisDictionary::random(basis, m, *seed)?,
            Initialization::Coefficients(a) => {
                if a.ncols() != m {
                    let (expected, found) = (m, a.ncols());
                    return Err(Error::DimensionMismatch {
                        what: "initial atoms vs n_atoms",
                        expected,
                        found,
                    });
                }
                BasisDictionary::new(basis, a.clone())?
            }
            Initialization::Signals { seed } => self.signals_start(basis, *seed)?,
        };
        dict.normalize()?;
        Ok(dict)
    }

    /// `M` signals drawn with `seed`, each fitted in the basis.
    fn signals_start<B: Basis<T>>(&self, basis: B, seed: u64) -> Result<BasisDictionary<T, B>> {
        let (m, n_signals) = (self.params.n_atoms, self.cache.len());
        if m > n_signals {
            return Err(Error::invalid("n_atoms", m, "exceeds the number of signals for a Signals start"));
        }
        let n = basis.n_functions();
        let mut order: Vec<usize> = (0..n_signals).collect();
        Rng::new(seed).shuffle(&mut order);
        let probe = BasisDictionary::identity(basis, 1)?;
        let zero = vec![T::zero(); n];
        let mut a = DMatrix::zeros(n, m);
        let mut filled = 0;
        for &i in &order {
            if filled == m {
                break;
            }
            let fit = residual_atom(
                self.cache.p_of(i),
                &self.cache.b[i],
                &zero,
                probe.gram(),
                self.params.regularization,
            )?;
            if let Some(atom) = fit {
                a.set_column(filled, &atom);
                filled += 1;
            }
        }
        if filled < m {
            return Err(Error::DegenerateAtom { atom: filled, norm: 0.0 });
        }
        let (basis, _) = probe.into_parts();
        BasisDictionary::new(basis, a)
    }
}

/// Codes training signals from their cached pieces against `D = Φ A`.
pub(crate) struct SignalCoder<'a, T: Real> {
    pub(crate) pursuit: &'a dyn Pursuit<T>,
    pub(crate) cache: &'a Cache<T>,
    pub(crate) coefficients: &'a DMatrix<T>,
}

/// A coding task's reusable buffers.
pub(crate) struct CodingBuffers<T> {
    work: Workspace<T>,
    correlations: Vec<T>,
}

impl<T: Real> CodingBuffers<T> {
    pub(crate) fn new() -> Self {
        Self { work: Workspace::new(), correlations: Vec::new() }
    }
}

impl<T: Real> SignalCoder<'_, T> {
    /// Codes signal `i`, through its grid's shared Gram matrix when there is one.
    pub(crate) fn encode(
        &self,
        i: usize,
        shared: Option<&SharedGram<T>>,
        buffers: &mut CodingBuffers<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        let (cache, a) = (self.cache, self.coefficients);
        let g = cache.group[i];
        let (b, energy, n_samples) = (&cache.b[i], cache.energy[i], cache.grid_samples[g]);
        let Some(shared) = shared else {
            let problem = buffers.work.problem.in_basis(a, &cache.p[g], b, energy, n_samples);
            return self.pursuit.encode_normal(&problem, &mut buffers.work.scratch, code);
        };
        let c0 = &mut buffers.correlations;
        c0.clear();
        c0.extend(a.column_iter().map(|col| crate::linalg::dot(col.as_slice(), b)));
        let mut problem = NormalEquations::new_unchecked(
            Gram::Full(shared.gram.as_slice()),
            c0,
            &shared.norms2,
            energy,
            n_samples,
        );
        if let Some(bound) = shared.spectral_bound {
            problem = problem.with_spectral_bound(bound)?;
        }
        self.pursuit.encode_normal(&problem, &mut buffers.work.scratch, code)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::CosineBasis;
    use crate::dictionary::ContinuousDictionary;
    use crate::pursuit::{Omp, OmpParams};
    use nalgebra::{DVector, Point2};
    use std::ops::ControlFlow;

    fn data() -> TrainingSet<f64> {
        let mut data = TrainingSet::new();
        for i in 0..20 {
            let grid: Vec<_> =
                (0..12).map(|k| Point2::new(0.07 * k as f64 - 0.4, 0.03 * (i + k) as f64 - 0.3)).collect();
            let y = DVector::from_iterator(12, grid.iter().map(|p| p.x * p.y + 0.1 * i as f64));
            data.push(grid, y).unwrap();
        }
        data
    }

    /// A sweep that reports the given errors one after the other.
    fn scripted(errors: &[f64]) -> impl FnMut(usize) -> Result<SweepOutcome<f64>> + '_ {
        move |iteration| {
            Ok(SweepOutcome {
                total_error: errors[iteration - 1],
                n_samples: 4,
                nonzero: 6,
                coded: 3,
                replaced_atoms: Vec::new(),
                coefficients: DMatrix::zeros(1, 1),
            })
        }
    }

    #[test]
    fn the_driver_stops_on_the_cap_convergence_or_the_observer() {
        let omp = Omp::new(OmpParams::default()).unwrap();
        let params = LearnerParams { n_atoms: 3, max_iterations: 4, tolerance: 0.01, ..Default::default() };
        let (run, _) = Run::prepare(&params, &omp, CosineBasis::new(3).unwrap(), &data()).unwrap();
        let (reports, stop) = run.drive(&mut (), scripted(&[4.0, 2.0, 1.0, 0.5])).unwrap();
        assert_eq!((reports.len(), stop), (4, StopReason::MaxIterations));
        assert!((reports[1].rms_error - (2.0f64 / 4.0).sqrt()).abs() < 1e-15);
        assert!((reports[1].mean_sparsity - 2.0).abs() < 1e-15);
        let (reports, stop) = run.drive(&mut (), scripted(&[4.0, 2.0, 1.995, 1.0])).unwrap();
        assert_eq!((reports.len(), stop), (3, StopReason::Converged));
        let mut stop_at_two = |r: &IterationReport<f64>| {
            if r.iteration == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let (reports, stop) = run.drive(&mut stop_at_two, scripted(&[4.0, 2.0, 1.0, 0.5])).unwrap();
        assert_eq!((reports.len(), stop), (2, StopReason::Observer));
    }

    #[test]
    fn preparation_checks_the_data_and_the_start() {
        let omp = Omp::new(OmpParams { sparsity: 13, ..Default::default() }).unwrap();
        let params = LearnerParams { n_atoms: 3, ..Default::default() };
        let basis = || CosineBasis::new(3).unwrap();
        let too_few = Run::prepare(&params, &omp, basis(), &data());
        assert!(matches!(too_few, Err(Error::TooFewSamples { required: 13, found: 12, .. })));
        let omp = Omp::new(OmpParams::default()).unwrap();
        assert!(matches!(
            Run::prepare(&params, &omp, basis(), &TrainingSet::new()),
            Err(Error::Empty { .. })
        ));
        let many =
            LearnerParams { n_atoms: 21, init: Initialization::Signals { seed: 0 }, ..Default::default() };
        assert!(matches!(Run::prepare(&many, &omp, basis(), &data()), Err(Error::InvalidParameter { .. })));
        let signals = LearnerParams { init: Initialization::Signals { seed: 0 }, ..params };
        let (run, start) = Run::prepare(&signals, &omp, basis(), &data()).unwrap();
        assert_eq!(start.n_atoms(), 3);
        let coded = run.code_all(start.coefficients()).unwrap();
        assert_eq!((coded.codes.len(), coded.synthesis.len()), (20, 20 * 9));
    }
}
