//! One atom's update in continuous K-SVD, and the replacement of unused atoms.
//!
//! Everything runs on the cached normal-equation pieces of each signal
//! (`P_i = Φ_iᵀΦ_i`, `b_i = Φ_iᵀy_i`) and on `c_i = A z_i`, the basis coefficients of the
//! signal's current synthesis, so no `Φ(G_i)` is rebuilt.

use super::training::Cache;
use crate::error::Result;
use crate::linalg::{dot, solve_spd};
use crate::pursuit::SparseCode;
use crate::{cst, Real};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector};

/// `out = P v` for a column-major symmetric `N x N` matrix `p`.
#[inline]
pub(crate) fn p_times<T: Real>(p: &[T], v: &[T], out: &mut [T]) {
    let n = v.len();
    for (i, slot) in out.iter_mut().enumerate() {
        *slot = dot(&p[i * n..(i + 1) * n], v);
    }
}

/// `vᵀ W v`.
fn w_norm<T: Real>(w: &DMatrix<T>, v: &DVector<T>) -> T {
    v.dot(&(w * v)).max(T::zero()).sqrt()
}

/// Where atom `m` is used: `(signal, position in its code)`.
pub(crate) type Users = Vec<(usize, usize)>;

/// The learner state an atom update touches.
pub(crate) struct State<'a, T: Real> {
    pub(crate) cache: &'a Cache<T>,
    pub(crate) codes: &'a mut [SparseCode<T>],
    /// `c_i = A z_i`, `N` values per signal.
    pub(crate) synthesis: &'a mut [T],
    pub(crate) gram: &'a DMatrix<T>,
}

/// Updates atom `a` (`N` coefficients) and its code entries against the residuals without
/// it, restricted to `users`, by `rounds` alternations of
/// `(Σ z_i² P_i + μI) a = Σ z_i q_i + μ a_old` and `z_i = aᵀq_i / aᵀP_i a`, where
/// `q_i = Φ_iᵀ e_i = b_i − P_i (c_i − a_old z_i)` and `μ = regularization · trace(Σ z_i² P_i) / N`
/// (a proximal pull toward the old atom: directions no patch observes stay as they were,
/// and an ill-conditioned system stays bounded). The atom ends with unit continuous norm
/// (codes scaled to match). Returns `false`, leaving everything unchanged, if the atom
/// collapses to zero norm.
pub(crate) fn update_atom<T: Real>(
    a: &mut DVector<T>,
    users: &Users,
    state: &mut State<'_, T>,
    rounds: usize,
    regularization: T,
) -> Result<bool> {
    let n = a.len();
    if users.is_empty() {
        return Ok(true);
    }
    // Users grouped by grid (stable), so each run shares one P_g and its products are one
    // matrix product.
    let mut users = users.clone();
    users.sort_by_key(|&(i, _)| state.cache.group[i]);
    let runs: Vec<(usize, usize)> = {
        let mut runs = Vec::new();
        let mut start = 0;
        for u in 1..=users.len() {
            if u == users.len() || state.cache.group[users[u].0] != state.cache.group[users[start].0] {
                runs.push((start, u));
                start = u;
            }
        }
        runs
    };
    let p_of_run =
        |&(start, _): &(usize, usize)| DMatrixView::from_slice(state.cache.p_of(users[start].0), n, n);
    // Residual pieces without this atom, fixed during its update: q_i = b_i − P_i c_minus_i.
    let mut c_minus = vec![T::zero(); users.len() * n];
    let mut q = vec![T::zero(); users.len() * n];
    let mut z: Vec<T> = Vec::with_capacity(users.len());
    for (u, &(i, slot)) in users.iter().enumerate() {
        let zi = state.codes[i].values[slot];
        z.push(zi);
        for k in 0..n {
            c_minus[u * n + k] = state.synthesis[i * n + k] - a[k] * zi;
        }
    }
    for run in &runs {
        let (start, end) = *run;
        let cm = DMatrixView::from_slice(&c_minus[start * n..end * n], n, end - start);
        let mut qv = DMatrixViewMut::from_slice(&mut q[start * n..end * n], n, end - start);
        qv.gemm(-T::one(), &p_of_run(run), &cm, T::zero());
        for (u, &(i, _)) in users[start..end].iter().enumerate() {
            for (qk, bk) in q[(start + u) * n..(start + u + 1) * n].iter_mut().zip(&state.cache.b[i]) {
                *qk += *bk;
            }
        }
    }
    let old = a.clone();
    let mut current = a.clone();
    let mut pa = vec![T::zero(); n];
    for _ in 0..rounds.max(1) {
        // a-step: (Σ_g (Σ_{i∈g} z_i²) P_g + μI) a = Σ z_i q_i + μ a_old.
        let mut h = DMatrix::<T>::zeros(n, n);
        let mut rhs = DVector::<T>::zeros(n);
        for run in &runs {
            let (start, end) = *run;
            let weight = z[start..end].iter().fold(T::zero(), |acc, &v| acc + v * v);
            h += p_of_run(run) * weight;
            for u in start..end {
                for (r, qv) in rhs.iter_mut().zip(&q[u * n..(u + 1) * n]) {
                    *r += z[u] * *qv;
                }
            }
        }
        let trace = (0..n).fold(T::zero(), |acc, k| acc + h[(k, k)]);
        let mu = regularization * trace / cst::<T>(n as f64) + T::default_epsilon() * T::default_epsilon();
        for k in 0..n {
            h[(k, k)] += mu;
            rhs[k] += mu * old[k];
        }
        current = solve_spd(h, &rhs)?;
        // z-step: z_i = aᵀ q_i / aᵀ P_g a.
        for run in &runs {
            let (start, end) = *run;
            p_times(state.cache.p_of(users[start].0), current.as_slice(), &mut pa);
            let denominator = dot(current.as_slice(), &pa);
            for u in start..end {
                z[u] = if denominator > T::zero() {
                    dot(current.as_slice(), &q[u * n..(u + 1) * n]) / denominator
                } else {
                    T::zero()
                };
            }
        }
    }
    let norm = w_norm(state.gram, &current);
    if !norm.is_finite()
        || norm <= cst::<T>(1e-12) * w_norm(state.gram, &old).max(T::default_epsilon() * T::default_epsilon())
    {
        return Ok(false);
    }
    current /= norm;
    for (u, &(i, slot)) in users.iter().enumerate() {
        let zi = z[u] * norm;
        state.codes[i].values[slot] = zi;
        for k in 0..n {
            state.synthesis[i * n + k] = c_minus[u * n + k] + current[k] * zi;
        }
    }
    *a = current;
    Ok(true)
}

/// The basis coefficients of the least-squares fit of signal `i`'s residual,
/// `(P_i + μI) a = b_i − P_i c_i`, normalised to unit continuous norm; `None` if the
/// residual is numerically zero.
pub(crate) fn residual_atom<T: Real>(
    p: &[T],
    b: &[T],
    synthesis: &[T],
    gram: &DMatrix<T>,
    regularization: T,
) -> Result<Option<DVector<T>>> {
    let n = synthesis.len();
    let mut pc = vec![T::zero(); n];
    p_times(p, synthesis, &mut pc);
    let rhs = DVector::from_iterator(n, b.iter().zip(&pc).map(|(&b, &p)| b - p));
    let mut h = DMatrix::from_column_slice(n, n, p);
    let trace = (0..n).fold(T::zero(), |acc, k| acc + h[(k, k)]);
    let mu = regularization.max(cst(1e-8)) * trace / cst::<T>(n as f64)
        + (T::default_epsilon() * T::default_epsilon());
    for k in 0..n {
        h[(k, k)] += mu;
    }
    let a = solve_spd(h, &rhs)?;
    let norm = w_norm(gram, &a);
    Ok((norm.is_finite() && norm > cst::<T>(1e-12)).then(|| a / norm))
}
