//! LASSO by proximal gradient (ISTA and FISTA) or exactly (LARS, `lars.rs`).

use super::scratch::LassoScratch;
use super::{batch_gram, zeroed, NormalEquations, Pursuit, Scratch, Workspace};
use crate::code::SparseCode;
use crate::error::{Error, Result};
use crate::linalg::{dot, max_eigenvalue_symmetric};
use crate::scalar::{cst, Real};
use crate::support::parallel::{try_concat_blocks, SIGNAL_BLOCK};
use nalgebra::{DMatrix, DMatrixView};

/// Which method [`Lasso`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LassoAlgorithm {
    /// Iterative soft thresholding: monotone, `O(1/k)`.
    Ista,
    /// Beck–Teboulle's accelerated variant: `O(1/k²)`. The default.
    #[default]
    Fista,
    /// The exact solution by the homotopy (LARS with the LASSO modification): follows the
    /// solution path from `λ = max |Dᵀy|` down to `λ`, one breakpoint per atom that
    /// enters or leaves, each a Cholesky update, then checks the optimality conditions.
    /// On a degenerate problem (exactly dependent atoms with tied correlations) where the
    /// path misses them, FISTA finishes from its code with `max_iterations` and
    /// `tolerance`. [`Lasso::path`] returns the breakpoints.
    Lars,
}

/// Parameters of [`Lasso`].
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `lambda` | weight `λ` of `‖z‖₁` | 0.1 | `[0, ∞)` |
/// | `algorithm` | ISTA or FISTA | FISTA | |
/// | `max_iterations` | iteration cap | 1000 | `1..` |
/// | `tolerance` | stop once the duality gap is `≤ tolerance · objective` | 1e-6 | `[0, ∞)` |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LassoParams<T> {
    /// Weight `λ` of the `ℓ1` penalty.
    pub lambda: T,
    /// ISTA or FISTA.
    pub algorithm: LassoAlgorithm,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Relative duality-gap tolerance (0: run to the cap).
    pub tolerance: T,
}

impl<T: Real> Default for LassoParams<T> {
    fn default() -> Self {
        Self {
            lambda: cst(0.1),
            algorithm: LassoAlgorithm::Fista,
            max_iterations: 1000,
            tolerance: cst(1e-6),
        }
    }
}

/// LASSO, `argmin_z ½‖y − D z‖² + λ‖z‖₁`, by ISTA or FISTA.
///
/// Iterates in coefficient space on `G = DᵀD` and `b = Dᵀy` (so one step costs `M²`
/// whatever the number of samples): `z ← S_{λ/L}(x − (G x − b)/L)`, `S` the soft threshold,
/// `x` the current point (FISTA: the extrapolated one). The step `1/L` uses `L ≥ λ_max(G)`:
/// for a single signal a power iteration on `G` (its Rayleigh quotient times 1.05, capped
/// by `trace G`, which bounds `λ_max` from above), for a batch the exact eigenvalue once.
/// It stops when the duality gap `P(z) − P*(ν)`, with the dual point
/// `ν = min(1, λ/‖Dᵀr‖_∞) r`, falls below `tolerance · P(z)` (checked every iteration for
/// ISTA, every 10 for FISTA), or at `max_iterations`. An optional warm start
/// ([`encode_warm_into`](Lasso::encode_warm_into)) starts from a given code.
///
/// # Example
/// ```
/// use cloud_dictionary::{Lasso, LassoParams, Pursuit};
/// use nalgebra::{DMatrix, DVector};
/// // Orthonormal atoms: the solution is the soft-thresholded correlation.
/// let lasso = Lasso::new(LassoParams { lambda: 0.5f64, ..Default::default() })?;
/// let code = lasso.encode(&DMatrix::identity(3, 3), &DVector::from_vec(vec![2.0, -0.2, -1.0]))?;
/// assert_eq!(code.support, vec![0, 2]);
/// assert!((code.values[0] - 1.5).abs() < 1e-5 && (code.values[1] + 0.5).abs() < 1e-5);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
///
/// ## Reference
/// Beck, Teboulle, "A fast iterative shrinkage-thresholding algorithm for linear inverse
/// problems", SIAM J. Imaging Sciences, 2009.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lasso<T> {
    params: LassoParams<T>,
}

/// The homotopy's failure on a degenerate problem, for [`Lasso::path`].
const HOMOTOPY_FAILED: Error =
    Error::LinearAlgebra { what: "the LASSO homotopy (a degenerate problem: the path is not optimal)" };

/// How often FISTA evaluates the duality gap (it costs one extra `G z`).
const FISTA_GAP_EVERY: usize = 10;

impl<T: Real> Lasso<T> {
    /// The most iterations accepted.
    pub const MAX_ITERATIONS: usize = 1_000_000;

    /// A solver with validated parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `lambda` or `tolerance`,
    /// or `max_iterations == 0`; [`Error::TooLarge`] above [`Self::MAX_ITERATIONS`].
    pub fn new(params: LassoParams<T>) -> Result<Self> {
        if !params.lambda.is_finite() || params.lambda < T::zero() {
            return Err(Error::invalid("lambda", params.lambda, "must be finite and >= 0"));
        }
        if !params.tolerance.is_finite() || params.tolerance < T::zero() {
            return Err(Error::invalid("tolerance", params.tolerance, "must be finite and >= 0"));
        }
        crate::error::check_count("max_iterations", params.max_iterations, Self::MAX_ITERATIONS)?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &LassoParams<T> {
        &self.params
    }

    /// The exact solution path for one signal (whatever the algorithm chosen): the code
    /// at every breakpoint of the homotopy from `λ = max |Dᵀy|` down to the parameters'
    /// `λ`, as `(λ, code)` with `λ` descending, the last one the solution at `λ`.
    ///
    /// # Example
    /// ```
    /// use cloud_dictionary::{Lasso, LassoParams};
    /// use nalgebra::{DMatrix, DVector};
    /// let lasso = Lasso::new(LassoParams { lambda: 0.5f64, ..Default::default() })?;
    /// let path = lasso.path(DMatrix::identity(3, 3).as_view(), &[2.0, -0.2, -1.0])?;
    /// // Atom 0 enters at λ = 2, atom 2 at λ = 1; atom 1 never (|−0.2| < 0.5).
    /// let lambdas: Vec<f64> = path.iter().map(|(l, _)| *l).collect();
    /// assert_eq!(lambdas, vec![2.0, 1.0, 0.5]);
    /// assert!(path[0].1.is_empty());
    /// assert_eq!(path[2].1.support, vec![0, 2]);
    /// # Ok::<(), cloud_dictionary::Error>(())
    /// ```
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into).
    pub fn path(&self, atoms: DMatrixView<'_, T>, signal: &[T]) -> Result<Vec<(T, SparseCode<T>)>> {
        let mut work = Workspace::new();
        let problem = work.problem.for_atoms(atoms, signal)?;
        let (mut path, mut code) = (Vec::new(), SparseCode::new());
        if !super::lars::solve(
            &problem,
            self.params.lambda,
            &mut work.scratch.lars,
            &mut code,
            Some(&mut path),
        ) {
            return Err(HOMOTOPY_FAILED);
        }
        Ok(path)
    }

    /// Like [`encode_into`](Pursuit::encode_into), starting the iteration from `warm`
    /// instead of zero (for example the code of the previous learning sweep).
    ///
    /// # Errors
    /// As [`encode_into`](Pursuit::encode_into), and [`Error::DimensionMismatch`] or
    /// [`Error::NonFinite`] if `warm` does not fit `M` atoms.
    pub fn encode_warm_into(
        &self,
        atoms: DMatrixView<'_, T>,
        signal: &[T],
        warm: &SparseCode<T>,
        work: &mut Workspace<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        warm.check_against(atoms.ncols())?;
        let problem = work.problem.for_atoms(atoms, signal)?;
        self.solve(&problem, Some(warm), &mut work.scratch, code)
    }

    /// `G` from the problem (or one product), the step bound (the problem's, or a power
    /// iteration), then the iterations.
    fn solve(
        &self,
        problem: &NormalEquations<'_, T>,
        warm: Option<&SparseCode<T>>,
        scratch: &mut Scratch<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        let mut warm = warm;
        let exact;
        if self.params.algorithm == LassoAlgorithm::Lars {
            if super::lars::solve(problem, self.params.lambda, &mut scratch.lars, code, None) {
                return Ok(());
            }
            // A degenerate problem: FISTA finishes from the homotopy's code.
            exact = code.clone();
            warm = Some(&exact);
        }
        let LassoScratch { z, z_previous, x, gradient, power, gram } = &mut scratch.lasso;
        let gram = problem.gram_matrix(gram);
        let m = problem.n_atoms();
        let lipschitz = problem.spectral_bound().unwrap_or_else(|| power_lipschitz(gram, m, power));
        let iterates = Iterates {
            z: zeroed(z, m),
            z_previous: zeroed(z_previous, m),
            x: zeroed(x, m),
            gradient: zeroed(gradient, m),
        };
        let b = problem.correlations();
        self.iterate(Problem { gram, b, energy: problem.energy(), lipschitz }, warm, iterates, code);
        Ok(())
    }

    /// Proximal-gradient iterations on `(G, b, ‖y‖²)`.
    fn iterate(
        &self,
        problem: Problem<'_, T>,
        warm: Option<&SparseCode<T>>,
        Iterates { z, z_previous, x, gradient }: Iterates<'_, T>,
        code: &mut SparseCode<T>,
    ) {
        let Problem { gram, b, energy, lipschitz } = problem;
        let m = b.len();
        let lambda = self.params.lambda;
        if let Some(warm) = warm {
            for (&a, &v) in warm.support.iter().zip(&warm.values) {
                z[a] = v;
            }
        }
        x.copy_from_slice(z);
        code.clear();
        if lipschitz <= T::zero() {
            // D = 0: z = 0 is optimal.
            z.fill(T::zero());
            code.residual_norm = energy.sqrt();
            return;
        }
        let step = T::one() / lipschitz;
        let threshold = lambda * step;
        let fista = self.params.algorithm != LassoAlgorithm::Ista;
        let mut t = T::one();
        for iteration in 1..=self.params.max_iterations {
            gram_times(gram, x, gradient);
            z_previous.copy_from_slice(z);
            for i in 0..m {
                let v = x[i] - (gradient[i] - b[i]) * step;
                z[i] = soft_threshold(v, threshold);
            }
            let check = !fista || iteration % FISTA_GAP_EVERY == 0 || iteration == self.params.max_iterations;
            if fista {
                let t_next = (T::one() + (T::one() + cst::<T>(4.0) * t * t).sqrt()) * cst::<T>(0.5);
                let momentum = (t - T::one()) / t_next;
                for i in 0..m {
                    x[i] = z[i] + momentum * (z[i] - z_previous[i]);
                }
                t = t_next;
            } else {
                x.copy_from_slice(z);
            }
            if check {
                gram_times(gram, z, gradient);
                let (primal, gap) = duality_gap(b, energy, lambda, z, gradient);
                if gap <= self.params.tolerance * primal || primal <= T::zero() {
                    break;
                }
            }
        }
        gram_times(gram, z, gradient);
        let residual2 = (energy - cst::<T>(2.0) * dot(b, z) + dot(z, gradient)).max(T::zero());
        for (i, &v) in z.iter().enumerate() {
            if v != T::zero() {
                code.support.push(i);
                code.values.push(v);
            }
        }
        code.residual_norm = residual2.sqrt();
    }
}

/// One LASSO problem in coefficient space, with its step bound.
#[derive(Clone, Copy)]
struct Problem<'a, T> {
    gram: &'a [T],
    b: &'a [T],
    energy: T,
    lipschitz: T,
}

/// The iterates of one problem, `M` values each.
struct Iterates<'a, T> {
    z: &'a mut [T],
    z_previous: &'a mut [T],
    x: &'a mut [T],
    gradient: &'a mut [T],
}

/// `out = G v` for a column-major symmetric `G`.
#[inline]
fn gram_times<T: Real>(gram: &[T], v: &[T], out: &mut [T]) {
    let m = v.len();
    for (i, slot) in out.iter_mut().enumerate() {
        // G is symmetric: row i = column i, which is contiguous.
        *slot = dot(&gram[i * m..(i + 1) * m], v);
    }
}

#[inline]
fn soft_threshold<T: Real>(v: T, threshold: T) -> T {
    if v > threshold {
        v - threshold
    } else if v < -threshold {
        v + threshold
    } else {
        T::zero()
    }
}

/// `(P(z), P(z) − P*(ν))` from `b = Dᵀy`, `‖y‖²`, `z` and `G z`.
fn duality_gap<T: Real>(b: &[T], energy: T, lambda: T, z: &[T], gz: &[T]) -> (T, T) {
    let bz = dot(b, z);
    let residual2 = (energy - cst::<T>(2.0) * bz + dot(z, gz)).max(T::zero());
    let l1 = z.iter().fold(T::zero(), |a, &v| a + v.abs());
    let primal = cst::<T>(0.5) * residual2 + lambda * l1;
    // Dᵀr = b − G z; scale r into the dual feasible set ‖Dᵀν‖_∞ ≤ λ.
    let corr = b.iter().zip(gz).fold(T::zero(), |a, (&bi, &gi)| a.max((bi - gi).abs()));
    let s = if corr > lambda { lambda / corr } else { T::one() };
    let dual = s * (energy - bz) - cst::<T>(0.5) * s * s * residual2;
    (primal, (primal - dual).max(T::zero()))
}

/// Upper bound on `λ_max(G)` by power iteration (see [`Lasso`]).
fn power_lipschitz<T: Real>(gram: &[T], m: usize, (v, w): &mut (Vec<T>, Vec<T>)) -> T {
    let v = zeroed(v, m);
    let w = zeroed(w, m);
    let trace = (0..m).fold(T::zero(), |a, i| a + gram[i * m + i]);
    if trace <= T::zero() {
        return T::zero();
    }
    let start = T::one() / cst::<T>(m as f64).sqrt();
    v.fill(start);
    let mut estimate = T::zero();
    for _ in 0..100 {
        gram_times(gram, v, w);
        let next = dot(v, w);
        let norm = dot(w, w).sqrt();
        if norm <= T::zero() {
            break;
        }
        for (vi, &wi) in v.iter_mut().zip(w.iter()) {
            *vi = wi / norm;
        }
        let converged = (next - estimate).abs() <= cst::<T>(1e-6) * next;
        estimate = next;
        if converged {
            break;
        }
    }
    (estimate * cst::<T>(1.05)).min(trace)
}

impl<T: Real> Pursuit<T> for Lasso<T> {
    fn encode_normal(
        &self,
        problem: &NormalEquations<'_, T>,
        scratch: &mut Scratch<T>,
        code: &mut SparseCode<T>,
    ) -> Result<()> {
        self.solve(problem, None, scratch, code)
    }

    /// The step bound `1/L` comes from the problem when it has one.
    fn uses_spectral_bound(&self) -> bool {
        true
    }

    /// `G = DᵀD` and its exact largest eigenvalue once; then the iterations run on blocks
    /// of signals at a time, so every gradient is one matrix product
    /// (`Dᵀ(D X) − DᵀY` when `2n < M`, else `G X − DᵀY`). A signal whose duality gap has
    /// met the tolerance is frozen while the rest of its block goes on.
    fn encode_batch(&self, atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<Vec<SparseCode<T>>> {
        if self.params.algorithm == LassoAlgorithm::Lars {
            // Signal by signal on the shared Gram matrix: each follows its own path.
            return super::batch_by_signal(self, atoms, signals);
        }
        let (atoms_t, gram) = batch_gram(atoms, signals)?;
        let lipschitz = max_eigenvalue_symmetric(&gram)? * cst::<T>(1.000_001);
        let problem = BlockProblem {
            atoms,
            atoms_t: &atoms_t,
            gram: &gram,
            factored: 2 * atoms.nrows() < atoms.ncols(),
        };
        try_concat_blocks(signals.ncols(), SIGNAL_BLOCK, |range| {
            Ok(self.iterate_block(&problem, signals.columns(range.start, range.len()), lipschitz))
        })
    }
}

/// The fixed pieces of a batch LASSO problem.
struct BlockProblem<'a, T: Real> {
    atoms: &'a DMatrix<T>,
    atoms_t: &'a DMatrix<T>,
    gram: &'a DMatrix<T>,
    /// Whether `Dᵀ(D X)` is cheaper than `G X`.
    factored: bool,
}

impl<T: Real> BlockProblem<'_, T> {
    /// `out = DᵀD x` for every column of `x`.
    fn normal_times(&self, x: &DMatrix<T>, scratch: &mut DMatrix<T>, out: &mut DMatrix<T>) {
        if self.factored {
            scratch.gemm(T::one(), self.atoms, x, T::zero());
            out.gemm(T::one(), self.atoms_t, scratch, T::zero());
        } else {
            out.gemm(T::one(), self.gram, x, T::zero());
        }
    }
}

impl<T: Real> Lasso<T> {
    /// FISTA/ISTA on a block of signals at once (see [`Pursuit::encode_batch`]).
    fn iterate_block(
        &self,
        problem: &BlockProblem<'_, T>,
        signals: nalgebra::DMatrixView<'_, T>,
        lipschitz: T,
    ) -> Vec<SparseCode<T>> {
        let (m, count) = (problem.atoms.ncols(), signals.ncols());
        let correlations = problem.atoms_t * signals;
        let energies: Vec<T> = signals.column_iter().map(|c| c.norm_squared()).collect();
        let mut z = DMatrix::<T>::zeros(m, count);
        if lipschitz <= T::zero() {
            // D = 0: z = 0 is optimal.
            return energies
                .iter()
                .map(|e| SparseCode { residual_norm: e.sqrt(), ..SparseCode::new() })
                .collect();
        }
        let mut z_prev = z.clone();
        let mut x = z.clone();
        let mut normal = z.clone();
        let mut scratch =
            DMatrix::<T>::zeros(if problem.factored { problem.atoms.nrows() } else { 0 }, count);
        let mut done = vec![false; count];
        let (step, lambda) = (T::one() / lipschitz, self.params.lambda);
        let threshold = lambda * step;
        let fista = self.params.algorithm == LassoAlgorithm::Fista;
        let mut t = T::one();
        for iteration in 1..=self.params.max_iterations {
            problem.normal_times(&x, &mut scratch, &mut normal);
            z_prev.copy_from(&z);
            let momentum = if fista {
                let t_next = (T::one() + (T::one() + cst::<T>(4.0) * t * t).sqrt()) * cst::<T>(0.5);
                let momentum = (t - T::one()) / t_next;
                t = t_next;
                momentum
            } else {
                T::zero()
            };
            for col in (0..count).filter(|&c| !done[c]) {
                let b = correlations.column(col);
                for i in 0..m {
                    let v = x[(i, col)] - (normal[(i, col)] - b[i]) * step;
                    z[(i, col)] = soft_threshold(v, threshold);
                    x[(i, col)] = z[(i, col)] + momentum * (z[(i, col)] - z_prev[(i, col)]);
                }
            }
            let check = !fista || iteration % FISTA_GAP_EVERY == 0;
            if check {
                problem.normal_times(&z, &mut scratch, &mut normal);
                for col in 0..count {
                    if done[col] {
                        continue;
                    }
                    let (primal, gap) = duality_gap(
                        correlations.column(col).as_slice(),
                        energies[col],
                        lambda,
                        z.column(col).as_slice(),
                        normal.column(col).as_slice(),
                    );
                    done[col] = gap <= self.params.tolerance * primal || primal <= T::zero();
                }
                if done.iter().all(|&d| d) {
                    break;
                }
            }
        }
        problem.normal_times(&z, &mut scratch, &mut normal);
        block_codes(&z, &correlations, &energies, &normal)
    }
}

/// The codes of a block's solution `Z` (one column per signal), with residuals from
/// `DᵀY`, `‖y‖²` and `DᵀD Z`.
fn block_codes<T: Real>(
    z: &DMatrix<T>,
    correlations: &DMatrix<T>,
    energies: &[T],
    normal: &DMatrix<T>,
) -> Vec<SparseCode<T>> {
    let mut codes = vec![SparseCode::new(); z.ncols()];
    for (col, code) in codes.iter_mut().enumerate() {
        let (zc, b) = (z.column(col), correlations.column(col));
        let residual2 =
            (energies[col] - cst::<T>(2.0) * b.dot(&zc) + zc.dot(&normal.column(col))).max(T::zero());
        for (i, &v) in zc.iter().enumerate() {
            if v != T::zero() {
                code.support.push(i);
                code.values.push(v);
            }
        }
        code.residual_norm = residual2.sqrt();
    }
    codes
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::DVector;

    fn problem() -> (DMatrix<f64>, DVector<f64>) {
        let atoms = DMatrix::from_fn(12, 8, |i, j| ((3 * i + 5 * j) as f64 * 0.71).sin() + 0.1 * (i as f64));
        let y = DVector::from_fn(12, |i, _| (i as f64 * 0.9).cos());
        (atoms, y)
    }

    fn objective(atoms: &DMatrix<f64>, y: &DVector<f64>, lambda: f64, z: &DVector<f64>) -> f64 {
        0.5 * (y - atoms * z).norm_squared() + lambda * z.lp_norm(1)
    }

    #[test]
    fn rejects_invalid_parameters() {
        let bad = |p: LassoParams<f64>| Lasso::new(p).is_err();
        assert!(bad(LassoParams { lambda: -1.0, ..Default::default() }));
        assert!(bad(LassoParams { lambda: f64::INFINITY, ..Default::default() }));
        assert!(bad(LassoParams { tolerance: -1e-3, ..Default::default() }));
        assert!(bad(LassoParams { max_iterations: 0, ..Default::default() }));
    }

    #[test]
    fn ista_objective_never_increases() {
        let (atoms, y) = problem();
        let lambda = 0.3;
        let mut last = f64::INFINITY;
        for iterations in 1..60 {
            let p = LassoParams {
                lambda,
                algorithm: LassoAlgorithm::Ista,
                max_iterations: iterations,
                tolerance: 0.0,
            };
            let code = Lasso::new(p).unwrap().encode(&atoms, &y).unwrap();
            let f = objective(&atoms, &y, lambda, &code.to_dense(8));
            assert!(f <= last + 1e-12, "iteration {iterations}: {f} > {last}");
            last = f;
        }
    }

    #[test]
    fn solution_satisfies_the_kkt_conditions() {
        let (atoms, y) = problem();
        for algorithm in [LassoAlgorithm::Ista, LassoAlgorithm::Fista] {
            let lambda = 0.2;
            let p = LassoParams { lambda, algorithm, max_iterations: 100_000, tolerance: 1e-12 };
            let code = Lasso::new(p).unwrap().encode(&atoms, &y).unwrap();
            let z = code.to_dense(8);
            let corr = atoms.transpose() * (&y - &atoms * &z);
            for i in 0..8 {
                if z[i] == 0.0 {
                    assert!(corr[i].abs() <= lambda + 1e-5, "{algorithm:?} {i}: {}", corr[i]);
                } else {
                    assert_relative_eq!(corr[i], lambda * z[i].signum(), epsilon = 1e-5);
                }
            }
            assert_relative_eq!(code.residual_norm, (&y - &atoms * &z).norm(), epsilon = 1e-9);
        }
    }

    #[test]
    fn warm_start_from_the_solution_stops_at_once() {
        let (atoms, y) = problem();
        let lasso = Lasso::new(LassoParams {
            lambda: 0.2,
            tolerance: 1e-10,
            max_iterations: 100_000,
            ..Default::default()
        })
        .unwrap();
        let cold = lasso.encode(&atoms, &y).unwrap();
        let one_step = Lasso::new(LassoParams { max_iterations: 10, ..*lasso.params() }).unwrap();
        let mut warm = SparseCode::new();
        one_step
            .encode_warm_into(atoms.as_view(), y.as_slice(), &cold, &mut Workspace::new(), &mut warm)
            .unwrap();
        assert_relative_eq!(warm.to_dense(8), cold.to_dense(8), epsilon = 1e-6);
        let bad = SparseCode { support: vec![8], values: vec![1.0], residual_norm: 0.0 };
        assert!(one_step
            .encode_warm_into(atoms.as_view(), y.as_slice(), &bad, &mut Workspace::new(), &mut warm)
            .is_err());
    }

    #[test]
    fn batch_and_single_signal_agree() {
        let (atoms, _) = problem();
        let signals = DMatrix::from_fn(12, 40, |i, j| ((i * j) as f64 * 0.13).sin());
        let lasso = Lasso::new(LassoParams {
            lambda: 0.1,
            tolerance: 1e-12,
            max_iterations: 100_000,
            ..Default::default()
        })
        .unwrap();
        let batch = lasso.encode_batch(&atoms, &signals).unwrap();
        for (i, code) in batch.iter().enumerate() {
            let y = signals.column(i).into_owned();
            let single = lasso.encode(&atoms, &y).unwrap();
            // The problem is ill-conditioned, so compare objectives rather than codes.
            let (f_single, f_batch) = (
                objective(&atoms, &y, 0.1, &single.to_dense(8)),
                objective(&atoms, &y, 0.1, &code.to_dense(8)),
            );
            assert_relative_eq!(f_single, f_batch, epsilon = 1e-9, max_relative = 1e-9);
        }
    }
}
