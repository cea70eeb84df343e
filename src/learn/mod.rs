//! Continuous K-SVD: learning the coefficient matrix `A` from patches of different sizes.
//!
//! Wraps pursuit: each sweep sparse-codes every training signal against the current
//! dictionary, then updates the atoms one after the other against the residuals without
//! them. Training signals are reduced once to their normal-equation pieces
//! (`P_g = Φ_gᵀΦ_g` per distinct grid, `b_i = Φ_gᵀy_i` and `‖y_i‖²` per signal), so
//! `Φ(G)` is built once per grid, and both coding and atom updates run in coefficient
//! space. Signals that share a grid (image patches) share `P_g`, and are coded through one
//! coefficient-space Gram matrix `AᵀP_gA` per sweep. Memory, for `f64`: `8 N²` bytes per
//! distinct grid plus `8 (2N + 2L + 2)` per signal (codes and syntheses included): 10,000
//! patches with their own grids take about 52 MB at `N = 25` and 330 MB at `N = 64`;
//! 20,000 image patches on one 8x8 grid about 21 MB at `N = 64`.

mod atom_update;
mod observer;
mod online;
mod training;

pub use observer::{IterationReport, Observer};
pub use training::TrainingSet;

use crate::basis::Basis;
use crate::dictionary::ContinuousDictionary;
use crate::error::{Error, Result};
use crate::pursuit::{for_each_block, Lasso, LassoParams, Omp, OmpParams, SharedGram, SparseCode, Workspace};
use crate::rng::Rng;
use crate::{cst, Real};
use atom_update::{residual_atom, update_atom, State, Users};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;
use training::Cache;

/// The sparse coder used while learning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LearnerPursuit<T> {
    /// OMP with sparsity `L` and/or a residual target (the paper's K-SVD setting).
    Omp(OmpParams<T>),
    /// LASSO by ISTA/FISTA.
    Lasso(LassoParams<T>),
}

/// How the atoms are updated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LearnerAlgorithm<T> {
    /// Continuous K-SVD: full sweeps over the data, atoms updated in sequence (the default;
    /// any grids).
    KSvd,
    /// Online learning (Mairal, Bach, Ponce, Sapiro 2009) in coefficient space, for signals
    /// that all share one grid (image patches, range images on a fixed raster): mini-batches
    /// drawn with `seed` are coded, their statistics `C = Σ z zᵀ`, `E = Σ P⁻¹b zᵀ` are
    /// accumulated with forgetting `β_t = (1 − 1/t)^forgetting`, and every atom takes one
    /// block-coordinate step `a_j ← a_j + (E_j − A C_j)/C_jj`, then is projected onto the
    /// unit ball of the continuous norm. `max_iterations` counts epochs (one epoch codes as
    /// many signals as the set holds).
    Online {
        /// Signals per mini-batch.
        batch_size: usize,
        /// Exponent `ρ` of the forgetting factor (0: plain averaging of all batches).
        forgetting: T,
        /// Seed of the batch draws.
        seed: u64,
    },
}

/// The starting dictionary.
#[derive(Debug, Clone, PartialEq)]
pub enum Initialization<T> {
    /// The first `M` basis functions (`M ≤ N`), as the reference code did.
    Identity,
    /// Standard normal coefficients drawn with `seed` (the paper's start).
    Random {
        /// Seed of the draw.
        seed: u64,
    },
    /// `M` training signals drawn with `seed`, each fitted in the basis (the classic
    /// K-SVD start from data).
    Signals {
        /// Seed of the draw.
        seed: u64,
    },
    /// A given `N x M` coefficient matrix.
    Coefficients(DMatrix<T>),
}

/// Parameters of [`Learner`].
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `n_atoms` | `M` | 25 | `1..` |
/// | `pursuit` | coder during learning | OMP, `L = 4` | valid solver parameters |
/// | `init` | starting dictionary | `Random { seed: 0 }` | |
/// | `max_iterations` | sweep cap | 20 | `1..` |
/// | `tolerance` | stop once the coding error changes by less than this fraction in a sweep | 1e-4 | `[0, ∞)` |
/// | `atom_update_rounds` | alternations of the `a_m` and `z_im` steps per atom | 2 | `1..` |
/// | `regularization` | relative weight `μ` of the proximal term in the atom normal equations | 1e-6 | `[0, ∞)` |
/// | `max_coherence` | an atom whose `|cos|` (continuous inner product) with an earlier atom exceeds this is replaced | 0.95 | `(0, 1]` |
/// | `algorithm` | K-SVD sweeps, or online mini-batches on a shared grid | K-SVD | batch size `1..`, forgetting `≥ 0` |
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerParams<T> {
    /// Number of atoms, `M`.
    pub n_atoms: usize,
    /// The coder.
    pub pursuit: LearnerPursuit<T>,
    /// The starting dictionary.
    pub init: Initialization<T>,
    /// Sweep cap.
    pub max_iterations: usize,
    /// Relative error change below which learning stops (0: run every sweep).
    pub tolerance: T,
    /// Alternations per atom update.
    pub atom_update_rounds: usize,
    /// Proximal regularisation of the atom update.
    pub regularization: T,
    /// Coherence above which a duplicate atom is replaced (1: never).
    pub max_coherence: T,
    /// K-SVD or online learning.
    pub algorithm: LearnerAlgorithm<T>,
}

impl<T: Real> Default for LearnerParams<T> {
    fn default() -> Self {
        Self {
            n_atoms: 25,
            pursuit: LearnerPursuit::Omp(OmpParams::default()),
            init: Initialization::Random { seed: 0 },
            max_iterations: 20,
            tolerance: cst(1e-4),
            atom_update_rounds: 2,
            regularization: cst(1e-6),
            max_coherence: cst(0.95),
            algorithm: LearnerAlgorithm::KSvd,
        }
    }
}

/// Why learning stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// `max_iterations` sweeps ran.
    MaxIterations,
    /// The error changed by less than `tolerance` (relative) in a sweep.
    Converged,
    /// The observer asked to stop.
    Observer,
}

/// A learned dictionary with the codes of the training signals and the learning history.
#[derive(Debug, Clone)]
pub struct Fitted<T: Real, B> {
    /// The learned dictionary (atoms of unit continuous norm).
    pub dictionary: ContinuousDictionary<T, B>,
    /// The training signals' codes against it.
    pub codes: Vec<SparseCode<T>>,
    /// `Σ_i ‖y_i − D(G_i) z_i‖²` of those codes.
    pub total_error: T,
    /// One report per sweep.
    pub reports: Vec<IterationReport<T>>,
    /// Why learning stopped.
    pub stop: StopReason,
}

/// The coder, validated once.
#[derive(Debug, Clone, Copy)]
enum Coder<T> {
    Omp(Omp<T>),
    Lasso(Lasso<T>),
}

impl<T: Real> Coder<T> {
    fn is_lasso(&self) -> bool {
        matches!(self, Coder::Lasso(_))
    }

    /// Codes signal `i`, through its grid's shared Gram matrix when there is one.
    #[allow(clippy::too_many_arguments)]
    fn encode(
        &self,
        a: &DMatrix<T>,
        cache: &Cache<T>,
        i: usize,
        shared: Option<&SharedGram<T>>,
        c0: &mut Vec<T>,
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) {
        let pieces = cache.pieces(i);
        match (self, shared) {
            (Coder::Omp(omp), None) => omp.encode_normal(a, &pieces, work, code),
            (Coder::Lasso(lasso), None) => lasso.encode_normal(a, &pieces, work, code),
            (coder, Some(shared)) => {
                c0.clear();
                c0.extend(a.column_iter().map(|col| crate::linalg::dot(col.as_slice(), pieces.b)));
                match coder {
                    Coder::Omp(omp) => {
                        omp.encode_shared(shared, c0, pieces.energy, pieces.n_samples, work, code)
                    }
                    Coder::Lasso(lasso) => lasso.encode_shared(shared, c0, pieces.energy, work, code),
                }
            }
        }
    }
}

/// Continuous K-SVD (see the [module docs](self)).
///
/// Each sweep: (1) sparse-code every signal (in parallel under `parallel`); (2) replace
/// every atom no signal uses by the normalised basis fit of the residual of the
/// worst-represented signal not used yet for a replacement; (3) update the atoms in
/// sequence, each against the residuals without it, restricted to the signals that use it,
/// by alternating least squares on `a_m` (regularised `N x N` normal equations) and the
/// `z_im`, keeping atoms at unit continuous norm; (4) replace every atom whose coherence
/// with an earlier atom exceeds `max_coherence` the same way as in (2). Same seed and input give the same result,
/// with or without `parallel`.
///
/// # Example
/// ```
/// use cloud_dictionary::learn::{Learner, LearnerParams, TrainingSet};
/// use cloud_dictionary::ZernikeBasis;
/// use nalgebra::{DVector, Point2};
/// let mut data = TrainingSet::new();
/// for i in 0..40 {
///     let grid: Vec<_> = (0..30).map(|k| {
///         let t = (k * 7 + i) as f64 * 0.37;
///         let r = ((k as f64 + 0.5) / 30.0).sqrt();
///         Point2::new(r * t.cos(), r * t.sin())
///     }).collect();
///     let values = DVector::from_iterator(30, grid.iter().map(|p| (i as f64 * 0.1) * p.x * p.y + p.x * p.x));
///     data.push(grid, values)?;
/// }
/// let params = LearnerParams { n_atoms: 6, max_iterations: 5, ..Default::default() };
/// let fitted = Learner::new(params)?.fit(ZernikeBasis::new(10)?, &data, &mut ())?;
/// assert_eq!(fitted.dictionary.n_atoms(), 6);
/// assert!(fitted.reports.len() <= 5);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
///
/// ## Reference
/// Aharon, Elad, Bruckstein, "K-SVD: An algorithm for designing overcomplete dictionaries
/// for sparse representation", IEEE TSP 2006; Litany, Remez, Bronstein, "Cloud Dictionary".
#[derive(Debug, Clone)]
pub struct Learner<T: Real> {
    params: LearnerParams<T>,
    coder: Coder<T>,
}

impl<T: Real> Learner<T> {
    /// A learner with validated parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `n_atoms == 0`, `max_iterations == 0`,
    /// `atom_update_rounds == 0`, a negative or non-finite `tolerance` or `regularization`,
    /// or invalid pursuit parameters; [`Error::NonFinite`] for a non-finite initial matrix.
    pub fn new(params: LearnerParams<T>) -> Result<Self> {
        let invalid = |name, reason| Err(Error::InvalidParameter { name, reason });
        if params.n_atoms == 0 {
            return invalid("n_atoms", "must be at least 1");
        }
        if params.max_iterations == 0 {
            return invalid("max_iterations", "must be at least 1");
        }
        if params.atom_update_rounds == 0 {
            return invalid("atom_update_rounds", "must be at least 1");
        }
        if !params.tolerance.is_finite() || params.tolerance < T::zero() {
            return invalid("tolerance", "must be finite and >= 0");
        }
        if !params.regularization.is_finite() || params.regularization < T::zero() {
            return invalid("regularization", "must be finite and >= 0");
        }
        if !params.max_coherence.is_finite()
            || params.max_coherence <= T::zero()
            || params.max_coherence > T::one()
        {
            return invalid("max_coherence", "must be in (0, 1]");
        }
        if let LearnerAlgorithm::Online { batch_size, forgetting, .. } = params.algorithm {
            if batch_size == 0 {
                return invalid("batch_size", "must be at least 1");
            }
            if !forgetting.is_finite() || forgetting < T::zero() {
                return invalid("forgetting", "must be finite and >= 0");
            }
        }
        if let Initialization::Coefficients(a) = &params.init {
            crate::error::check_finite("initial coefficients", a.iter())?;
        }
        let coder = match params.pursuit {
            LearnerPursuit::Omp(p) => Coder::Omp(Omp::new(p)?),
            LearnerPursuit::Lasso(p) => Coder::Lasso(Lasso::new(p)?),
        };
        Ok(Self { params, coder })
    }

    /// The parameters.
    pub fn params(&self) -> &LearnerParams<T> {
        &self.params
    }

    /// Fewest samples a training signal must have: `max(3, L)` with OMP, 3 with LASSO.
    pub fn min_samples(&self) -> usize {
        match self.params.pursuit {
            LearnerPursuit::Omp(p) => p.sparsity.max(3),
            LearnerPursuit::Lasso(_) => 3,
        }
    }

    /// Learns a dictionary over `basis` from `data`, reporting every sweep to `observer`.
    ///
    /// # Errors
    /// [`Error::Empty`] for no signals; [`Error::TooFewSamples`] for a signal with fewer than
    /// [`min_samples`](Self::min_samples); [`Error::InvalidParameter`] for an `Identity` start
    /// with `M > N` or a `Signals` start with more atoms than signals;
    /// [`Error::DimensionMismatch`] for an initial matrix that is not `N x M`;
    /// [`Error::DegenerateAtom`] for an initial atom of zero norm; [`Error::LinearAlgebra`]
    /// if an atom's normal equations cannot be solved; [`Error::InvalidParameter`] for the
    /// online algorithm on signals that do not share one grid.
    pub fn fit<B: Basis<T>>(
        &self,
        basis: B,
        data: &TrainingSet<T>,
        observer: &mut impl Observer<T>,
    ) -> Result<Fitted<T, B>> {
        let start = Instant::now();
        if data.is_empty() {
            return Err(Error::Empty { what: "training set" });
        }
        let required = self.min_samples();
        if let Some((signal, s)) = data.signals.iter().enumerate().find(|(_, s)| s.len() < required) {
            return Err(Error::TooFewSamples { signal, found: s.len(), required });
        }
        let cache = Cache::build(&basis, data)?;
        let mut dict = self.initial_dictionary(basis, data, &cache)?;
        if let LearnerAlgorithm::Online { batch_size, forgetting, seed } = self.params.algorithm {
            let (reports, stop) =
                self.fit_online(&mut dict, &cache, (batch_size, forgetting, seed), start, observer)?;
            let (codes, _, residuals) = self.code_all(dict.coefficients(), &cache)?;
            let total_error = residuals.iter().fold(T::zero(), |a, &r| a + r);
            return Ok(Fitted { dictionary: dict, codes, total_error, reports, stop });
        }
        let n_samples = data.n_samples();
        let mut reports = Vec::new();
        let mut stop = StopReason::MaxIterations;
        let mut previous: Option<T> = None;
        let mut used_for_replacement = vec![false; cache.len()];
        for iteration in 1..=self.params.max_iterations {
            let (mut codes, mut synthesis, residuals) = self.code_all(dict.coefficients(), &cache)?;
            let total_error = residuals.iter().fold(T::zero(), |a, &r| a + r);
            let mut a = dict.coefficients().clone();
            let gram = dict.gram().clone();
            // Atom usage, then replacement of unused atoms.
            let mut users: Vec<Users> = vec![Vec::new(); a.ncols()];
            for (i, code) in codes.iter().enumerate() {
                for (slot, &m) in code.support.iter().enumerate() {
                    users[m].push((i, slot));
                }
            }
            let mut worst: Vec<usize> = (0..cache.len()).collect();
            worst.sort_by(|&x, &y| {
                residuals[y].partial_cmp(&residuals[x]).unwrap_or(std::cmp::Ordering::Equal).then(x.cmp(&y))
            });
            // A signal serves at most once as a replacement over the whole run, so one
            // badly represented outlier cannot keep claiming atoms.
            let candidates: Vec<usize> = worst.into_iter().filter(|&i| !used_for_replacement[i]).collect();
            let mut candidates = candidates.into_iter();
            let mut replaced = Vec::new();
            let reg = self.params.regularization;
            for m in (0..a.ncols()).filter(|&m| users[m].is_empty()) {
                let mut pool = Replacements {
                    candidates: &mut candidates,
                    used: &mut used_for_replacement,
                    cache: &cache,
                };
                if pool.replace(m, &mut a, &synthesis, &gram, reg)? {
                    replaced.push(m);
                }
            }
            // Atom updates in sequence.
            let mut state =
                State { cache: &cache, codes: &mut codes, synthesis: &mut synthesis, gram: &gram };
            for (m, users_m) in users.iter().enumerate() {
                let mut atom: DVector<T> = a.column(m).into_owned();
                if update_atom(
                    &mut atom,
                    users_m,
                    &mut state,
                    self.params.atom_update_rounds,
                    self.params.regularization,
                )? {
                    a.set_column(m, &atom);
                }
            }
            // Duplicates: an atom too close to an earlier one is replaced (the codes that used
            // it are refreshed by the next sweep's coding).
            if self.params.max_coherence < T::one() {
                let wa = &gram * &a;
                for m in 1..a.ncols() {
                    let duplicate =
                        (0..m).any(|k| a.column(k).dot(&wa.column(m)).abs() > self.params.max_coherence);
                    let mut pool = Replacements {
                        candidates: &mut candidates,
                        used: &mut used_for_replacement,
                        cache: &cache,
                    };
                    if duplicate && pool.replace(m, &mut a, &synthesis, &gram, reg)? {
                        replaced.push(m);
                    }
                }
            }
            let report = IterationReport {
                iteration,
                total_error,
                rms_error: (total_error / cst::<T>(n_samples as f64)).sqrt(),
                mean_sparsity: codes.iter().map(|c| c.n_nonzero()).sum::<usize>() as f64 / codes.len() as f64,
                replaced_atoms: replaced,
                elapsed: start.elapsed(),
                coefficients: a.clone(),
            };
            dict.set_coefficients(a)?;
            let flow = observer.observe(&report);
            reports.push(report);
            if let Some(prev) = previous {
                if (prev - total_error).abs() <= self.params.tolerance * prev {
                    stop = StopReason::Converged;
                    break;
                }
            }
            if flow.is_break() {
                stop = StopReason::Observer;
                break;
            }
            previous = Some(total_error);
        }
        let (codes, _, residuals) = self.code_all(dict.coefficients(), &cache)?;
        let total_error = residuals.iter().fold(T::zero(), |a, &r| a + r);
        Ok(Fitted { dictionary: dict, codes, total_error, reports, stop })
    }

    /// The starting dictionary, normalised to unit continuous norm.
    fn initial_dictionary<B: Basis<T>>(
        &self,
        basis: B,
        data: &TrainingSet<T>,
        cache: &Cache<T>,
    ) -> Result<ContinuousDictionary<T, B>> {
        let m = self.params.n_atoms;
        let mut dict = match &self.params.init {
            Initialization::Identity => ContinuousDictionary::identity(basis, m)?,
            Initialization::Random { seed } => ContinuousDictionary::random(basis, m, *seed)?,
            Initialization::Coefficients(a) => {
                if a.ncols() != m {
                    return Err(Error::DimensionMismatch {
                        what: "initial atoms vs n_atoms",
                        expected: m,
                        found: a.ncols(),
                    });
                }
                ContinuousDictionary::new(basis, a.clone())?
            }
            Initialization::Signals { seed } => {
                if m > data.n_signals() {
                    return Err(Error::InvalidParameter {
                        name: "n_atoms",
                        reason: "exceeds the number of signals for a Signals start",
                    });
                }
                let n = basis.n_functions();
                let mut order: Vec<usize> = (0..data.n_signals()).collect();
                Rng::new(*seed).shuffle(&mut order);
                let probe = ContinuousDictionary::identity(basis, 1)?;
                let zero = vec![T::zero(); n];
                let mut a = DMatrix::zeros(n, m);
                let mut filled = 0;
                for &i in &order {
                    if filled == m {
                        break;
                    }
                    if let Some(atom) = residual_atom(
                        cache.p_of(i),
                        &cache.b[i],
                        &zero,
                        probe.gram(),
                        self.params.regularization,
                    )? {
                        a.set_column(filled, &atom);
                        filled += 1;
                    }
                }
                if filled < m {
                    return Err(Error::DegenerateAtom { atom: filled, norm: 0.0 });
                }
                let (basis, _) = probe.into_parts();
                ContinuousDictionary::new(basis, a)?
            }
        };
        dict.normalize()?;
        Ok(dict)
    }

    /// Codes every signal; returns the codes, the syntheses `c_i = A z_i` (flat, `N` per
    /// signal) and the squared residuals.
    #[allow(clippy::type_complexity)]
    fn code_all(&self, a: &DMatrix<T>, cache: &Cache<T>) -> Result<(Vec<SparseCode<T>>, Vec<T>, Vec<T>)> {
        let n = a.nrows();
        // Grids shared by several signals get their coefficient-space Gram matrix once.
        let shared: Vec<Option<SharedGram<T>>> =
            cache
                .p
                .iter()
                .zip(&cache.grid_signals)
                .map(|(p, &count)| {
                    if count > 1 {
                        SharedGram::new(a, p, self.coder.is_lasso()).map(Some)
                    } else {
                        Ok(None)
                    }
                })
                .collect::<Result<_>>()?;
        let coded = for_each_block(cache.len(), |range| {
            let mut work = Workspace::new();
            let mut c0 = Vec::new();
            Ok(range
                .map(|i| {
                    let mut code = SparseCode::new();
                    let s = shared[cache.group[i]].as_ref();
                    self.coder.encode(a, cache, i, s, &mut c0, &mut work, &mut code);
                    let mut c = vec![T::zero(); n];
                    for (&m, &z) in code.support.iter().zip(&code.values) {
                        crate::linalg::axpy(z, a.column(m).as_slice(), &mut c);
                    }
                    (code, c)
                })
                .collect())
        })?;
        let mut codes = Vec::with_capacity(cache.len());
        let mut synthesis = Vec::with_capacity(cache.len() * n);
        let mut residuals = Vec::with_capacity(cache.len());
        for (code, c) in coded {
            residuals.push(code.residual_norm * code.residual_norm);
            synthesis.extend_from_slice(&c);
            codes.push(code);
        }
        Ok((codes, synthesis, residuals))
    }
}

/// Signals whose residuals can replace atoms, worst-represented first.
struct Replacements<'a, T: Real, I> {
    candidates: &'a mut I,
    used: &'a mut [bool],
    cache: &'a Cache<T>,
}

impl<T: Real, I: Iterator<Item = usize>> Replacements<'_, T, I> {
    /// Sets atom `m` to the normalised basis fit of the next candidate's residual; `false`
    /// if no candidate has a residual left.
    fn replace(
        &mut self,
        m: usize,
        a: &mut DMatrix<T>,
        synthesis: &[T],
        gram: &DMatrix<T>,
        reg: T,
    ) -> Result<bool> {
        let n = a.nrows();
        for i in self.candidates.by_ref() {
            self.used[i] = true;
            let c = &synthesis[i * n..(i + 1) * n];
            if let Some(atom) = residual_atom(self.cache.p_of(i), &self.cache.b[i], c, gram, reg)? {
                a.set_column(m, &atom);
                return Ok(true);
            }
        }
        Ok(false)
    }
}
