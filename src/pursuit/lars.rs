//! The exact LASSO: LARS with the LASSO modification (the homotopy), in coefficient space.
//!
//! The LASSO solution `z(λ)` of `½‖y − D z‖² + λ‖z‖₁` is piecewise linear in `λ`. From
//! `λ = max |Dᵀy|`, where `z = 0`, the homotopy follows it down: on an active set `A`
//! with signs `s`, the correlations `c = Dᵀ(y − D z)` satisfy `c_A = λ s`, and `z_A` moves
//! along `d = G_AA⁻¹ s` (`G = DᵀD`) while every correlation moves along `a = G_{:A} d`.
//! The next breakpoint is the first of: an inactive correlation reaching `±λ` (the atom
//! enters), an active coefficient reaching zero (it leaves), or the target `λ`. The
//! Cholesky factor of `G_AA` is extended by one row when an atom enters and rebuilt when
//! one leaves (rarely). At the target the code satisfies the optimality conditions up to
//! rounding: `c_A = λ s`, `|c_j| ≤ λ` elsewhere.
//!
//! ## Reference
//! Efron, Hastie, Johnstone, Tibshirani, "Least angle regression", Annals of Statistics,
//! 2004; Osborne, Presnell, Turlach, "A new approach to variable selection in least
//! squares problems", IMA J. Numerical Analysis, 2000.

use super::normal::{GramColumns, NormalEquations};
use super::scratch::LarsScratch;
use crate::code::SparseCode;
use crate::linalg::{dot, largest, max_or_zero};
use crate::scalar::{cst, Real};
use crate::support::simd::vectorized;

/// Breakpoints at most, in units of the number of atoms (a guard against cycling on
/// degenerate problems; the homotopy rarely takes more than the final support's size).
const MOST_STEPS_PER_ATOM: usize = 8;

/// What ends a homotopy step.
enum Event {
    /// The target `λ` is reached.
    Target,
    /// An inactive atom's correlation reaches `±λ` (it enters at the next step).
    Enter,
    /// The active coefficient at this position reaches zero.
    Leave(usize),
}

/// Solves the LASSO at `lambda` exactly into `code`; with `path`, also records the code
/// at every breakpoint, `λ` descending: from `max |Dᵀy|` (the empty code, when above
/// `lambda`) to the target. `false` if the step cap ended the path before the target, or
/// if the code found does not meet the optimality conditions (degenerate problems).
pub(crate) fn solve<T: Real>(
    problem: &NormalEquations<'_, T>,
    lambda: T,
    scratch: &mut LarsScratch<T>,
    code: &mut SparseCode<T>,
    path: Option<&mut Vec<(T, SparseCode<T>)>>,
) -> bool {
    vectorized(
        #[inline(always)]
        || follow_path(problem, lambda, scratch, code, path),
    )
}

/// [`solve`], in the copy [`vectorized`] compiles.
#[inline(always)]
fn follow_path<T: Real>(
    problem: &NormalEquations<'_, T>,
    lambda: T,
    scratch: &mut LarsScratch<T>,
    code: &mut SparseCode<T>,
    mut path: Option<&mut Vec<(T, SparseCode<T>)>>,
) -> bool {
    let m = problem.n_atoms();
    let b = problem.correlations();
    let norms2 = problem.atom_norms2();
    let LarsScratch { z, c, a, d, active, signs, columns, cholesky, at_bound, blocked } = scratch;
    z.clear();
    z.resize(m, T::zero());
    c.clear();
    c.extend_from_slice(b);
    a.clear();
    a.resize(m, T::zero());
    active.clear();
    signs.clear();
    let mut columns = GramColumns { problem, storage: columns };
    cholesky.clear();
    // Atoms of (numerically) zero norm never enter.
    let negligible = max_or_zero(norms2) * cst::<T>(1e-14);
    let infinity = cst::<T>(f64::INFINITY);
    let blocked_by_norm = |norm2: T| if norm2 <= negligible { infinity } else { T::zero() };
    blocked.clear();
    blocked.extend(norms2.iter().map(|&v| blocked_by_norm(v)));
    let eps = cst::<T>(1e-12);

    // The start: λ = max |b_j|, where z = 0.
    let mut current =
        largest(
            c.iter()
                .zip(blocked.iter())
                .map(|(cj, &out)| if out == T::zero() { cj.abs() } else { T::zero() }),
        );
    if current > lambda {
        if let Some(path) = path.as_deref_mut() {
            let mut start = SparseCode::new();
            write_code(z, b, c, problem.energy(), active, &mut start);
            path.push((current, start));
        }
    }
    // The atom that just left, which sits at |c| = λ and must not re-enter at once.
    let mut left: Option<usize> = None;
    let mut converged = current <= lambda;
    let most_steps = MOST_STEPS_PER_ATOM * m + 16;
    // Which atoms may be at the bound: all of them at the start and after an atom left
    // (the exclusions are lifted then); otherwise those the last step's update found.
    at_bound.clear();
    at_bound.extend(0..m);
    for _ in 0..most_steps {
        if converged {
            break;
        }
        // Every inactive atom at the bound enters (ties enter together).
        let tie = current * cst::<T>(1e-10);
        for &j in at_bound.iter() {
            if blocked[j] != T::zero() || Some(j) == left || c[j].abs() < current - tie {
                continue;
            }
            // Active now, or dependent on the active atoms (it can never move the fit):
            // either way it may not enter again.
            enter(j, c[j], active, signs, &mut columns, cholesky);
            blocked[j] = infinity;
        }
        if active.is_empty() {
            converged = true;
            break;
        }
        // Direction d = G_AA⁻¹ s and the correlations' rate a = G_{:A} d.
        d.clear();
        d.extend_from_slice(signs);
        cholesky_solve(cholesky, d);
        gram_combination(&columns, active, d, a);
        // The first event along the segment: an inactive correlation `c_j` moving at
        // `a_j` reaches `±λ` after `(λ ∓ c_j) / (1 ∓ a_j)` (the steps of positive rate),
        // computed for every atom without branches and then reduced; steps of zero
        // length are events of the atom that just left only, which is skipped.
        let mut gamma = current - lambda;
        let mut event = Event::Target;
        let slack = eps * current;
        let step = |cj: T, aj: T| {
            let (up, down) = (T::one() - aj, T::one() + aj);
            let (to_upper, to_lower) = (current - cj, current + cj);
            let g_up = if up > eps && to_upper >= T::zero() { to_upper / up } else { infinity };
            let g_down = if down > eps && to_lower >= T::zero() { to_lower / down } else { infinity };
            (g_up, g_down)
        };
        if let Some(j) = left {
            blocked[j] = infinity;
        }
        let mut first = first_step(c, a, blocked, step);
        if let Some(j) = left {
            blocked[j] = T::zero();
            // The atom that just left counts only with a step longer than the slack.
            let (g_up, g_down) = step(c[j], a[j]);
            let fresh = |g: T| if g > slack { g } else { infinity };
            first = first.min(fresh(g_up).min(fresh(g_down)));
        }
        if first < gamma {
            gamma = first;
            event = Event::Enter;
        }
        for (k, &dk) in d.iter().enumerate() {
            if dk != T::zero() {
                let g = -z[active[k]] / dk;
                if g > slack && g < gamma {
                    gamma = g;
                    event = Event::Leave(k);
                }
            }
        }
        let gamma = gamma.max(T::zero());
        for (k, &dk) in d.iter().enumerate() {
            z[active[k]] += gamma * dk;
        }
        current -= gamma;
        let bound = current - current * cst::<T>(1e-10);
        move_correlations(c, a, gamma, bound, at_bound);
        left = None;
        match event {
            Event::Target => converged = true,
            // It enters with the ties at the top of the loop.
            Event::Enter => {}
            Event::Leave(k) => {
                let j = active[k];
                z[j] = T::zero();
                leave(k, active, signs, &mut columns, cholesky);
                left = Some(j);
                at_bound.clear();
                at_bound.extend(0..m);
                // Atoms the active set explained may not be explained by what is left:
                // only the active and the negligible stay blocked.
                for (out, &v) in blocked.iter_mut().zip(norms2) {
                    *out = blocked_by_norm(v);
                }
                for &i in active.iter() {
                    blocked[i] = infinity;
                }
            }
        }
        if let Some(path) = path.as_deref_mut() {
            if !converged {
                let mut point = SparseCode::new();
                write_code(z, b, c, problem.energy(), active, &mut point);
                path.push((current, point));
            }
        }
    }
    // A coefficient on the point of leaving can end a rounding error past zero, on the
    // wrong side of its correlation's sign: it is zero. A larger one on the wrong side
    // means the path went astray (checked below).
    let largest_value = largest(active.iter().map(|&j| z[j].abs()));
    let mut astray = false;
    for (k, &j) in active.iter().enumerate() {
        if z[j] * signs[k] < T::zero() {
            if z[j].abs() <= eps * largest_value {
                z[j] = T::zero();
            } else {
                astray = true;
            }
        }
    }
    write_code(z, b, c, problem.energy(), active, code);
    if let Some(path) = path {
        path.push((lambda, code.clone()));
    }
    // The optimality conditions, checked: on degenerate problems (exactly dependent atoms
    // with tied correlations) the path can choose an active set that is not optimal.
    let bound = lambda * (T::one() + cst::<T>(1e-8)) + eps * current.max(lambda);
    let optimal = (0..m).all(|j| {
        if z[j] == T::zero() {
            c[j].abs() <= bound
        } else {
            (c[j] - lambda * z[j].signum()).abs() <= bound - lambda
        }
    });
    converged && optimal && !astray
}

/// The shortest of the atoms' steps (`step(c_j, a_j)`: to the upper and to the lower
/// bound) plus `blocked_j`, in four independent lanes so that the reduction pipelines.
#[inline(always)]
fn first_step<T: Real>(c: &[T], a: &[T], blocked: &[T], step: impl Fn(T, T) -> (T, T)) -> T {
    let infinity = cst::<T>(f64::INFINITY);
    let shorter = |x: T, y: T| if y < x { y } else { x };
    let mut lanes = [infinity; 4];
    let split = c.len() - c.len() % 4;
    for ((c4, a4), b4) in
        c[..split].chunks_exact(4).zip(a[..split].chunks_exact(4)).zip(blocked[..split].chunks_exact(4))
    {
        for lane in 0..4 {
            let (up, down) = step(c4[lane], a4[lane]);
            lanes[lane] = shorter(lanes[lane], shorter(up, down) + b4[lane]);
        }
    }
    let mut first = shorter(shorter(lanes[0], lanes[1]), shorter(lanes[2], lanes[3]));
    for j in split..c.len() {
        let (up, down) = step(c[j], a[j]);
        first = shorter(first, shorter(up, down) + blocked[j]);
    }
    first
}

/// `c -= gamma a`, and `at_bound` the atoms with `|c_j| >= bound` afterwards; four atoms
/// at a time, with one test per four (few reach the bound).
#[inline(always)]
fn move_correlations<T: Real>(c: &mut [T], a: &[T], gamma: T, bound: T, at_bound: &mut Vec<usize>) {
    at_bound.clear();
    let split = c.len() - c.len() % 4;
    let (body, tail) = c.split_at_mut(split);
    for (block, (c4, a4)) in body.chunks_exact_mut(4).zip(a.chunks_exact(4)).enumerate() {
        let mut reached = false;
        for lane in 0..4 {
            c4[lane] -= gamma * a4[lane];
            reached |= c4[lane].abs() >= bound;
        }
        if reached {
            at_bound.extend((0..4).filter(|&lane| c4[lane].abs() >= bound).map(|lane| 4 * block + lane));
        }
    }
    for (j, (cj, &aj)) in tail.iter_mut().zip(&a[split..]).enumerate() {
        *cj -= gamma * aj;
        if cj.abs() >= bound {
            at_bound.push(split + j);
        }
    }
}

/// Adds atom `j` (correlation `cj`) to the active set: its Gram column and a new row of
/// the Cholesky factor. Nothing is added when `G_jj` minus what the active atoms explain
/// of it is negligible.
#[inline(always)]
fn enter<T: Real>(
    j: usize,
    cj: T,
    active: &mut Vec<usize>,
    signs: &mut Vec<T>,
    columns: &mut GramColumns<'_, '_, T>,
    cholesky: &mut Vec<T>,
) {
    // Its column goes in the next slot; a refused atom's is overwritten by the next one.
    columns.load(active.len(), j);
    let column = columns.column(active.len(), j);
    // Row k of L: L w = G_{A j} by forward substitution (in place, after the rows so
    // far), then the diagonal.
    let offset = cholesky.len();
    cholesky.extend(active.iter().map(|&i| column[i]));
    let gjj = column[j];
    let (factor, row) = cholesky.split_at_mut(offset);
    forward_substitute(factor, row);
    let rest = gjj - dot(row, row);
    // Also refuses a non-finite remainder.
    let independent = rest > cst::<T>(1e-10) * gjj;
    if !independent {
        cholesky.truncate(offset);
        return;
    }
    cholesky.push(rest.sqrt());
    active.push(j);
    signs.push(if cj >= T::zero() { T::one() } else { -T::one() });
}

/// `a = Σ_k d_k G_{:A_k}`: the Gram columns of the active atoms (slot `k` for `A_k`)
/// combined with `d`, four columns per sweep over `a`.
#[inline(always)]
fn gram_combination<T: Real>(columns: &GramColumns<'_, '_, T>, active: &[usize], d: &[T], a: &mut [T]) {
    a.iter_mut().for_each(|v| *v = T::zero());
    let mut k = 0;
    while k + 4 <= d.len() {
        let (d0, d1, d2, d3) = (d[k], d[k + 1], d[k + 2], d[k + 3]);
        let (g0, g1) = (columns.column(k, active[k]), columns.column(k + 1, active[k + 1]));
        let (g2, g3) = (columns.column(k + 2, active[k + 2]), columns.column(k + 3, active[k + 3]));
        for ((((aj, &x0), &x1), &x2), &x3) in a.iter_mut().zip(g0).zip(g1).zip(g2).zip(g3) {
            *aj += d0 * x0 + d1 * x1 + d2 * x2 + d3 * x3;
        }
        k += 4;
    }
    for (k, &dk) in d.iter().enumerate().skip(k) {
        for (aj, &g) in a.iter_mut().zip(columns.column(k, active[k])) {
            *aj += dk * g;
        }
    }
}

/// Removes the active atom at position `k` and refactors `G_AA` from the kept columns.
fn leave<T: Real>(
    k: usize,
    active: &mut Vec<usize>,
    signs: &mut Vec<T>,
    columns: &mut GramColumns<'_, '_, T>,
    cholesky: &mut Vec<T>,
) {
    columns.remove(k);
    active.remove(k);
    signs.remove(k);
    cholesky.clear();
    for r in 0..active.len() {
        let column = columns.column(r, active[r]);
        let mut row: Vec<T> = (0..=r).map(|i| column[active[i]]).collect();
        forward_substitute(cholesky, &mut row[..r]);
        // The kept atoms were independent with the removed one among them, so they stay so.
        let gjj = row[r];
        let rest = gjj - dot(&row[..r], &row[..r]);
        row[r] = rest.max(cst::<T>(1e-12) * gjj).sqrt();
        cholesky.extend_from_slice(&row);
    }
}

/// Solves `L x = v` in place for the first `v.len()` rows of `L`, packed by rows.
#[inline(always)]
fn forward_substitute<T: Real>(cholesky: &[T], v: &mut [T]) {
    for r in 0..v.len() {
        let offset = r * (r + 1) / 2;
        let sum = dot(&cholesky[offset..offset + r], &v[..r]);
        v[r] = (v[r] - sum) / cholesky[offset + r];
    }
}

/// Solves `L Lᵀ x = v` in place, `L` packed by rows.
#[inline(always)]
fn cholesky_solve<T: Real>(cholesky: &[T], v: &mut [T]) {
    let n = v.len();
    forward_substitute(cholesky, v);
    for r in (0..n).rev() {
        let mut sum = T::zero();
        for q in r + 1..n {
            sum += cholesky[q * (q + 1) / 2 + r] * v[q];
        }
        v[r] = (v[r] - sum) / cholesky[r * (r + 1) / 2 + r];
    }
}

/// The sparse code of `z`, with `‖y − D z‖² = ‖y‖² − bᵀz − zᵀc` (as `G z = b − c`; two
/// dot products over every atom, so the residual rounds as it always has). Only the
/// active atoms' coefficients can be nonzero.
fn write_code<T: Real>(z: &[T], b: &[T], c: &[T], energy: T, active: &[usize], code: &mut SparseCode<T>) {
    code.clear();
    code.support.extend(active.iter().copied().filter(|&j| z[j] != T::zero()));
    code.support.sort_unstable();
    code.values.extend(code.support.iter().map(|&j| z[j]));
    code.residual_norm = (energy - dot(b, z) - dot(z, c)).max(T::zero()).sqrt();
}

#[cfg(test)]
mod tests {
    use crate::pursuit::{Lasso, LassoAlgorithm, LassoParams, Pursuit};
    use crate::support::rng::Rng;
    use crate::SparseCode;
    use nalgebra::{DMatrix, DVector};

    fn lars(lambda: f64) -> Lasso<f64> {
        Lasso::new(LassoParams { lambda, algorithm: LassoAlgorithm::Lars, ..Default::default() }).unwrap()
    }

    fn random_problem(rng: &mut Rng, n: usize, m: usize) -> (DMatrix<f64>, DVector<f64>) {
        let d = DMatrix::from_fn(n, m, |_, _| rng.normal());
        let y = DVector::from_fn(n, |_, _| rng.normal());
        (d, y)
    }

    /// The optimality conditions checked by brute force: `c = Dᵀ(y − D z)` equals
    /// `λ sign(z_j)` on the support and is at most `λ` in size elsewhere.
    fn kkt_violation(d: &DMatrix<f64>, y: &DVector<f64>, code: &SparseCode<f64>, lambda: f64) -> f64 {
        let mut z = DVector::zeros(d.ncols());
        for (&j, &v) in code.support.iter().zip(&code.values) {
            z[j] = v;
        }
        let c = d.transpose() * (y - d * &z);
        (0..d.ncols())
            .map(|j| {
                if z[j] != 0.0 {
                    (c[j] - lambda * z[j].signum()).abs()
                } else {
                    (c[j].abs() - lambda).max(0.0)
                }
            })
            .fold(0.0, f64::max)
            / lambda
    }

    fn objective(d: &DMatrix<f64>, y: &DVector<f64>, code: &SparseCode<f64>, lambda: f64) -> f64 {
        let mut z = DVector::zeros(d.ncols());
        for (&j, &v) in code.support.iter().zip(&code.values) {
            z[j] = v;
        }
        0.5 * (y - d * &z).norm_squared() + lambda * z.iter().map(|v| v.abs()).sum::<f64>()
    }

    #[test]
    fn solutions_meet_the_optimality_conditions_and_match_fista() {
        let mut rng = Rng::new(11);
        for (n, m) in [(20, 10), (20, 40), (64, 256), (8, 8)] {
            for trial in 0..5 {
                let (d, y) = random_problem(&mut rng, n, m);
                let max_c = (d.transpose() * &y).amax();
                let lambda = max_c * [0.02, 0.1, 0.3, 0.7, 0.95][trial];
                let code = lars(lambda).encode(&d, &y).unwrap();
                let violation = kkt_violation(&d, &y, &code, lambda);
                assert!(violation < 1e-9, "{n}x{m}, λ {lambda}: KKT violation {violation}");
                // The residual the solver reports is the true one.
                let true_residual = {
                    let mut z = DVector::zeros(m);
                    for (&j, &v) in code.support.iter().zip(&code.values) {
                        z[j] = v;
                    }
                    (&y - &d * z).norm()
                };
                assert!((code.residual_norm - true_residual).abs() <= 1e-8 * (1.0 + true_residual));
                let fista = Lasso::new(LassoParams {
                    lambda,
                    max_iterations: 200_000,
                    tolerance: 1e-13,
                    ..Default::default()
                })
                .unwrap()
                .encode(&d, &y)
                .unwrap();
                let (a, b) = (objective(&d, &y, &code, lambda), objective(&d, &y, &fista, lambda));
                assert!(a <= b * (1.0 + 1e-9), "{n}x{m}: LARS {a} vs FISTA {b}");
            }
        }
    }

    #[test]
    fn orthonormal_atoms_give_the_soft_threshold_and_large_lambda_gives_zero() {
        let y = DVector::from_vec(vec![2.0, -0.2, -1.0, 0.7]);
        let code = lars(0.5).encode(&DMatrix::identity(4, 4), &y).unwrap();
        assert_eq!(code.support, vec![0, 2, 3]);
        for (v, want) in code.values.iter().zip([1.5, -0.5, 0.2]) {
            assert!((v - want).abs() < 1e-12, "{v} vs {want}");
        }
        let zero = lars(2.5).encode(&DMatrix::identity(4, 4), &y).unwrap();
        assert!(zero.is_empty());
        assert!((zero.residual_norm - y.norm()).abs() < 1e-12);
    }

    /// Atoms that reach the bound together enter together (a review found that tied atoms
    /// were skipped: with `D = I`, `y = (1, 1, 0.5)` one of the two stayed out).
    #[test]
    fn tied_atoms_enter_together() {
        let code =
            lars(0.2).encode(&DMatrix::identity(3, 3), &DVector::from_vec(vec![1.0, 1.0, 0.5])).unwrap();
        assert_eq!(code.support, vec![0, 1, 2]);
        for (v, want) in code.values.iter().zip([0.8, 0.8, 0.3]) {
            assert!((v - want).abs() < 1e-12, "{v} vs {want}");
        }
        // Dictionaries of -1, 0, 1 and whole signals: ties everywhere.
        let mut rng = Rng::new(17);
        for trial in 0..300 {
            let (n, m) = (6 + rng.below(10), 4 + rng.below(16));
            let d = DMatrix::from_fn(n, m, |_, _| rng.below(3) as f64 - 1.0);
            let y = DVector::from_fn(n, |_, _| rng.below(7) as f64 - 3.0);
            let max_c = (d.transpose() * &y).amax();
            if max_c == 0.0 {
                continue;
            }
            for fraction in [1e-3, 0.3] {
                let lambda = fraction * max_c;
                // Degenerate problems finish with FISTA from the homotopy's code.
                let params = LassoParams {
                    lambda,
                    algorithm: LassoAlgorithm::Lars,
                    max_iterations: 1_000_000,
                    tolerance: 1e-14,
                };
                let code = Lasso::new(params).unwrap().encode(&d, &y).unwrap();
                let violation = kkt_violation(&d, &y, &code, lambda);
                assert!(violation < 1e-5, "trial {trial}, λ {lambda}: violation {violation}");
            }
        }
    }

    /// The tolerances are relative: a signal of size 1e-13 is solved like one of size 1.
    #[test]
    fn tiny_signals_are_solved_like_large_ones() {
        let mut rng = Rng::new(23);
        let (d, y) = random_problem(&mut rng, 20, 10);
        let y = y * 1e-13;
        let lambda = 0.01 * (d.transpose() * &y).amax();
        let code = lars(lambda).encode(&d, &y).unwrap();
        assert!(kkt_violation(&d, &y, &code, lambda) < 1e-8);
        assert_eq!(code.support.len(), 10);
    }

    #[test]
    fn duplicate_and_zero_atoms_do_not_break_the_path() {
        let mut rng = Rng::new(5);
        let (mut d, y) = random_problem(&mut rng, 15, 12);
        let copy = d.column(3).into_owned();
        d.set_column(7, &copy);
        d.set_column(9, &(copy * -2.0));
        d.column_mut(11).fill(0.0);
        let lambda = 0.05 * (d.transpose() * &y).amax();
        let code = lars(lambda).encode(&d, &y).unwrap();
        assert!(kkt_violation(&d, &y, &code, lambda) < 1e-8);
        assert!(!code.support.contains(&11));
    }

    #[test]
    fn the_path_descends_to_lambda_with_optimal_codes_at_every_breakpoint() {
        let mut rng = Rng::new(8);
        let (d, y) = random_problem(&mut rng, 30, 20);
        let lambda = 0.01 * (d.transpose() * &y).amax();
        let path = lars(lambda).path(d.as_view(), y.as_slice()).unwrap();
        assert!(path.len() >= 5, "{} breakpoints", path.len());
        assert!(path.windows(2).all(|w| w[0].0 >= w[1].0), "λ descends");
        assert!((path.last().unwrap().0 - lambda).abs() < 1e-15);
        for (l, code) in &path {
            assert!(kkt_violation(&d, &y, code, *l) < 1e-8, "at λ {l}");
        }
        // Batches agree with single signals.
        let signals = DMatrix::from_fn(30, 7, |_, _| rng.normal());
        let batch = lars(lambda).encode_batch(&d, &signals).unwrap();
        for (k, code) in batch.iter().enumerate() {
            let one = lars(lambda).encode(&d, &signals.column(k).into_owned()).unwrap();
            assert_eq!(code.support, one.support);
            assert!(code.values.iter().zip(&one.values).all(|(a, b)| (a - b).abs() < 1e-10));
        }
    }

    /// The four-column sweeps combine the Gram columns like one column at a time, whether
    /// the columns are computed into slots or read in place from the full Gram matrix.
    #[test]
    fn gram_combinations_match_the_plain_sum() {
        use crate::pursuit::normal::{Gram, GramColumns, NormalEquations};
        let (l, m) = (5, 11);
        // Atoms of eighths: their Gram matrix is exact however it is summed.
        let atoms = DMatrix::from_fn(l, m, |i, j| (((i * m + j) * 37 % 23) as f64 - 11.0) * 0.125);
        let gram = atoms.transpose() * &atoms;
        let full = gram.as_slice();
        let (b, norms2) = (vec![0.0; m], gram.diagonal().as_slice().to_vec());
        let problems = [
            NormalEquations::new_unchecked(Gram::Atoms(atoms.as_view()), &b, &norms2, 1.0, l),
            NormalEquations::new_unchecked(Gram::Full(full), &b, &norms2, 1.0, l),
        ];
        for count in 0..10 {
            // Active atoms in a scrambled order, loaded slot by slot in that order.
            let active: Vec<usize> = (0..count).map(|k| (k * 7 + 3) % m).collect();
            let d: Vec<f64> = (0..count).map(|k| 1.0 - 0.3 * k as f64).collect();
            for problem in &problems {
                let mut storage = Vec::new();
                let mut columns = GramColumns { problem, storage: &mut storage };
                for (slot, &j) in active.iter().enumerate() {
                    columns.load(slot, j);
                }
                let mut a = vec![f64::NAN; m];
                super::gram_combination(&columns, &active, &d, &mut a);
                for (i, &ai) in a.iter().enumerate() {
                    let plain: f64 = (0..count).map(|k| d[k] * full[active[k] * m + i]).sum();
                    assert!((ai - plain).abs() < 1e-12, "{count} atoms, row {i}: {ai} vs {plain}");
                }
            }
        }
    }
}
