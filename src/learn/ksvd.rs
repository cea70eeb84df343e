//! Continuous K-SVD: full sweeps, atoms updated in sequence against the residuals
//! without them.

use super::atom_update::{residual_atom, update_atom, State, Users};
use super::driver::{Coded, Run, SweepOutcome};
use super::observer::Observer;
use super::training::{Cache, TrainingSet};
use super::{Fitted, Learner, LearnerParams};
use crate::basis::Basis;
use crate::code::SparseCode;
use crate::dictionary::BasisDictionary;
use crate::error::{Error, Result};
use crate::pursuit::Pursuit;
use crate::scalar::{cst, Real};
use nalgebra::{DMatrix, DVector};

/// Parameters of [`KSvd`].
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `learning` | atoms, start, sweeps, tolerance, regularisation ([`LearnerParams`]) | its defaults | its ranges |
/// | `atom_update_rounds` | alternations of the `a_m` and `z_im` steps per atom | 2 | `1..` |
/// | `max_coherence` | an atom whose `|cos|` (continuous inner product) with an earlier atom exceeds this is replaced | 0.95 | `(0, 1]` |
///
/// Build it with struct update syntax from [`Default`], so code keeps compiling when
/// fields are added.
#[derive(Debug, Clone, PartialEq)]
pub struct KSvdParams<T> {
    /// The settings every learner shares.
    pub learning: LearnerParams<T>,
    /// Alternations per atom update.
    pub atom_update_rounds: usize,
    /// Coherence above which a duplicate atom is replaced (1: never).
    pub max_coherence: T,
}

impl<T: Real> Default for KSvdParams<T> {
    fn default() -> Self {
        Self { learning: LearnerParams::default(), atom_update_rounds: 2, max_coherence: cst(0.95) }
    }
}

/// Continuous K-SVD with any [`Pursuit`] as its coder.
///
/// Each sweep: (1) sparse-code every signal (in parallel under `parallel`); (2) replace
/// every atom no signal uses by the normalised basis fit of the residual of the
/// worst-represented signal not used yet for a replacement; (3) update the atoms in
/// sequence, each against the residuals without it, restricted to the signals that use it,
/// by alternating least squares on `a_m` (regularised `N x N` normal equations) and the
/// `z_im`, keeping atoms at unit continuous norm; (4) replace every atom whose coherence
/// with an earlier atom exceeds `max_coherence` the same way as in (2). Same seed and
/// input give the same result, with or without `parallel`. See [`Learner`] for an example.
///
/// ## Reference
/// Aharon, Elad, Bruckstein, "K-SVD: An algorithm for designing overcomplete dictionaries
/// for sparse representation", IEEE TSP 2006; Litany, Remez, Bronstein, "Cloud Dictionary".
#[derive(Debug, Clone)]
pub struct KSvd<T: Real, P> {
    params: KSvdParams<T>,
    pursuit: P,
}

impl<T: Real, P: Pursuit<T>> KSvd<T, P> {
    /// A learner with validated parameters, coding with `pursuit`.
    ///
    /// # Errors
    /// As [`LearnerParams::validate`]; [`Error::InvalidParameter`] for
    /// `atom_update_rounds == 0` or `max_coherence` outside `(0, 1]`.
    pub fn new(params: KSvdParams<T>, pursuit: P) -> Result<Self> {
        params.learning.validate()?;
        if params.atom_update_rounds == 0 {
            return Err(Error::invalid(
                "atom_update_rounds",
                params.atom_update_rounds,
                "must be at least 1",
            ));
        }
        let c = params.max_coherence;
        if !c.is_finite() || c <= T::zero() || c > T::one() {
            return Err(Error::invalid("max_coherence", c, "must be in (0, 1]"));
        }
        Ok(Self { params, pursuit })
    }

    /// The parameters.
    pub fn params(&self) -> &KSvdParams<T> {
        &self.params
    }

    /// The coder.
    pub fn pursuit(&self) -> &P {
        &self.pursuit
    }

    /// One sweep from `dictionary`: coding, replacements, atom updates, duplicates.
    fn sweep<B: Basis<T>>(
        &self,
        run: &Run<'_, T>,
        dictionary: &BasisDictionary<T, B>,
        used: &mut [bool],
    ) -> Result<SweepOutcome<T>> {
        let coded = run.code_all(dictionary.coefficients())?;
        let total_error = coded.total_error();
        let Coded { mut codes, mut synthesis, residuals } = coded;
        let mut a = dictionary.coefficients().clone();
        let gram = dictionary.gram();
        let users = atom_users(&codes, a.ncols());
        // A signal serves at most once as a replacement over the whole run, so one badly
        // represented outlier cannot keep claiming atoms.
        let mut candidates =
            worst_first(&residuals).into_iter().filter(|&i| !used[i]).collect::<Vec<_>>().into_iter();
        let mut pool = Replacements {
            candidates: &mut candidates,
            used,
            cache: &run.cache,
            regularization: run.params.regularization,
        };
        let mut replaced = Vec::new();
        for m in (0..a.ncols()).filter(|&m| users[m].is_empty()) {
            if pool.replace(m, &mut a, &synthesis, gram)? {
                replaced.push(m);
            }
        }
        let mut state = State { cache: &run.cache, codes: &mut codes, synthesis: &mut synthesis, gram };
        for (m, users_m) in users.iter().enumerate() {
            let mut atom: DVector<T> = a.column(m).into_owned();
            if update_atom(
                &mut atom,
                users_m,
                &mut state,
                self.params.atom_update_rounds,
                run.params.regularization,
            )? {
                a.set_column(m, &atom);
            }
        }
        // Duplicates: an atom too close to an earlier one is replaced (the codes that used
        // it are refreshed by the next sweep's coding).
        if self.params.max_coherence < T::one() {
            let wa = gram * &a;
            for m in 1..a.ncols() {
                let duplicate =
                    (0..m).any(|k| a.column(k).dot(&wa.column(m)).abs() > self.params.max_coherence);
                if duplicate && pool.replace(m, &mut a, &synthesis, gram)? {
                    replaced.push(m);
                }
            }
        }
        Ok(SweepOutcome {
            total_error,
            n_samples: run.cache.n_samples(),
            nonzero: codes.iter().map(|c| c.n_nonzero()).sum(),
            coded: codes.len(),
            replaced_atoms: replaced,
            coefficients: a,
        })
    }
}

impl<T: Real, P: Pursuit<T>> Learner<T> for KSvd<T, P> {
    fn fit<B: Basis<T>>(
        &self,
        basis: B,
        data: &TrainingSet<T>,
        observer: &mut dyn Observer<T>,
    ) -> Result<Fitted<T, B>> {
        let (run, mut dictionary) = Run::prepare(&self.params.learning, &self.pursuit, basis, data)?;
        let mut used = vec![false; run.cache.len()];
        let history = run.drive(observer, |_| {
            let outcome = self.sweep(&run, &dictionary, &mut used)?;
            dictionary.set_coefficients(outcome.coefficients.clone())?;
            Ok(outcome)
        })?;
        run.finish(dictionary, history)
    }
}

/// Where each of `n_atoms` atoms is used: `(signal, position in its code)`.
fn atom_users<T>(codes: &[SparseCode<T>], n_atoms: usize) -> Vec<Users> {
    let mut users: Vec<Users> = vec![Vec::new(); n_atoms];
    for (i, code) in codes.iter().enumerate() {
        for (slot, &m) in code.support.iter().enumerate() {
            users[m].push((i, slot));
        }
    }
    users
}

/// Signal indices by decreasing squared residual (ties by index).
fn worst_first<T: Real>(residuals: &[T]) -> Vec<usize> {
    let mut worst: Vec<usize> = (0..residuals.len()).collect();
    worst.sort_by(|&x, &y| {
        residuals[y].partial_cmp(&residuals[x]).unwrap_or(std::cmp::Ordering::Equal).then(x.cmp(&y))
    });
    worst
}

/// Signals whose residuals can replace atoms, worst-represented first.
struct Replacements<'a, T: Real, I> {
    candidates: &'a mut I,
    used: &'a mut [bool],
    cache: &'a Cache<T>,
    regularization: T,
}

impl<T: Real, I: Iterator<Item = usize>> Replacements<'_, T, I> {
    /// Sets atom `m` to the normalised basis fit of the next candidate's residual; `false`
    /// if no candidate has a residual left.
    fn replace(&mut self, m: usize, a: &mut DMatrix<T>, synthesis: &[T], gram: &DMatrix<T>) -> Result<bool> {
        let n = a.nrows();
        for i in self.candidates.by_ref() {
            self.used[i] = true;
            let c = &synthesis[i * n..(i + 1) * n];
            if let Some(atom) =
                residual_atom(self.cache.p_of(i), &self.cache.b[i], c, gram, self.regularization)?
            {
                a.set_column(m, &atom);
                return Ok(true);
            }
        }
        Ok(false)
    }
}
