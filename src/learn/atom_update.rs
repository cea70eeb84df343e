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
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut first = 0;
    for u in 1..=users.len() {
        if u == users.len() || state.cache.group[users[u].0] != state.cache.group[users[first].0] {
            runs.push((first, u));
            first = u;
        }
    }
    let cache = state.cache;
    let p_of = |u: usize| cache.p_of(users[u].0);

    // Pass 0, per block of runs (in parallel, fixed blocks): the residual pieces without this
    // atom, c_minus_i = c_i − a z_i and q_i = b_i − P_i c_minus_i (fixed during the update),
    // and the first a-step's normal equations.
    let synthesis: &[T] = state.synthesis;
    let codes: &[SparseCode<T>] = state.codes;
    let blocks = crate::pursuit::for_each_block(runs.len(), |range| {
        let (lo, hi) = (runs[range.start].0, runs[range.end - 1].1);
        let mut part = Partial::new(n, hi - lo);
        for &(start, end) in &runs[range] {
            for (u, &(i, slot)) in users.iter().enumerate().take(end).skip(start) {
                let zi = codes[i].values[slot];
                part.z[u - lo] = zi;
                for k in 0..n {
                    part.c_minus[(u - lo) * n + k] = synthesis[i * n + k] - a[k] * zi;
                }
            }
            let (cm, q) = (
                &part.c_minus[(start - lo) * n..(end - lo) * n],
                &mut part.q[(start - lo) * n..(end - lo) * n],
            );
            if end - start == 1 {
                p_times(p_of(start), cm, q);
            } else {
                let cm = DMatrixView::from_slice(cm, n, end - start);
                DMatrixViewMut::from_slice(q, n, end - start).gemm(
                    T::one(),
                    &DMatrixView::from_slice(p_of(start), n, n),
                    &cm,
                    T::zero(),
                );
            }
            for (u, &(i, _)) in users.iter().enumerate().take(end).skip(start) {
                for (qk, bk) in part.q[(u - lo) * n..(u - lo + 1) * n].iter_mut().zip(&cache.b[i]) {
                    *qk = *bk - *qk;
                }
            }
            let (zs, qs) = (&part.z[start - lo..end - lo], &part.q[(start - lo) * n..(end - lo) * n]);
            add_terms(&mut part.h, &mut part.rhs, p_of(start), zs, qs);
        }
        Ok(vec![part])
    })?;
    let (mut h, mut rhs) = Partial::sum(&blocks, n);
    let c_minus: Vec<T> = blocks.iter().flat_map(|b| b.c_minus.iter().copied()).collect();
    let q: Vec<T> = blocks.iter().flat_map(|b| b.q.iter().copied()).collect();
    let mut z: Vec<T> = blocks.iter().flat_map(|b| b.z.iter().copied()).collect();
    drop(blocks);

    let old = a.clone();
    let mut current = a.clone();
    let rounds = rounds.max(1);
    for round in 0..rounds {
        // a-step: (Σ_g (Σ_{i∈g} z_i²) P_g + μI) a = Σ z_i q_i + μ a_old.
        let trace = (0..n).fold(T::zero(), |acc, k| acc + h[k * n + k]);
        let mu = regularization * trace / cst::<T>(n as f64) + T::default_epsilon() * T::default_epsilon();
        let mut system = DMatrix::from_column_slice(n, n, &h);
        let mut right = DVector::from_column_slice(&rhs);
        for k in 0..n {
            system[(k, k)] += mu;
            right[k] += mu * old[k];
        }
        current = solve_spd(system, &right)?;
        // z-step, z_i = aᵀq_i / aᵀP_g a, with the next a-step's sums gathered in the same
        // pass while P_g is in cache.
        let accumulate = round + 1 < rounds;
        let atom = current.as_slice();
        let blocks = crate::pursuit::for_each_block(runs.len(), |range| {
            let (lo, hi) = (runs[range.start].0, runs[range.end - 1].1);
            let mut part = Partial::new(if accumulate { n } else { 0 }, hi - lo);
            let mut pa = vec![T::zero(); n];
            for &(start, end) in &runs[range] {
                p_times(p_of(start), atom, &mut pa);
                let denominator = dot(atom, &pa);
                for u in start..end {
                    part.z[u - lo] = if denominator > T::zero() {
                        dot(atom, &q[u * n..(u + 1) * n]) / denominator
                    } else {
                        T::zero()
                    };
                }
                if accumulate {
                    add_terms(
                        &mut part.h,
                        &mut part.rhs,
                        p_of(start),
                        &part.z[start - lo..end - lo],
                        &q[start * n..end * n],
                    );
                }
            }
            Ok(vec![part])
        })?;
        z = blocks.iter().flat_map(|b| b.z.iter().copied()).collect();
        if accumulate {
            (h, rhs) = Partial::sum(&blocks, n);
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

/// Adds the normal-equation terms of users sharing `p`, with code values `z` and residual
/// pieces `q` (`N` per user): `h += (Σ z²) P`, `rhs += Σ z q`.
fn add_terms<T: Real>(h: &mut [T], rhs: &mut [T], p: &[T], z: &[T], q: &[T]) {
    let n = rhs.len();
    let weight = z.iter().fold(T::zero(), |acc, &v| acc + v * v);
    crate::linalg::axpy(weight, p, h);
    for (u, &zu) in z.iter().enumerate() {
        crate::linalg::axpy(zu, &q[u * n..(u + 1) * n], rhs);
    }
}

/// One block's share of an atom update: its users' residual pieces and code values, and
/// its terms of the normal equations `H = Σ z_i² P_i`, `rhs = Σ z_i q_i`.
struct Partial<T> {
    c_minus: Vec<T>,
    q: Vec<T>,
    z: Vec<T>,
    h: Vec<T>,
    rhs: Vec<T>,
}

impl<T: Real> Partial<T> {
    /// Room for `users` users; normal-equation terms of size `n` (0: none).
    fn new(n: usize, users: usize) -> Self {
        let width = if n == 0 { 0 } else { users * n };
        Self {
            c_minus: vec![T::zero(); width],
            q: vec![T::zero(); width],
            z: vec![T::zero(); users],
            h: vec![T::zero(); n * n],
            rhs: vec![T::zero(); n],
        }
    }

    /// Adds normal-equation terms.
    fn add(&mut self, h: &[T], rhs: &[T]) {
        crate::linalg::axpy(T::one(), h, &mut self.h);
        crate::linalg::axpy(T::one(), rhs, &mut self.rhs);
    }

    /// `(Σ h, Σ rhs)` over blocks, in block order (deterministic for any thread count).
    fn sum(blocks: &[Self], n: usize) -> (Vec<T>, Vec<T>) {
        let mut total = Self::new(n, 0);
        for b in blocks {
            total.add(&b.h, &b.rhs);
        }
        (total.h, total.rhs)
    }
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
