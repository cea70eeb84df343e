//! One atom's update in continuous K-SVD, and the replacement of unused atoms.
//!
//! Everything runs on the cached normal-equation pieces of each signal
//! (`P_i = Φ_iᵀΦ_i`, `b_i = Φ_iᵀy_i`) and on `c_i = A z_i`, the basis coefficients of the
//! signal's current synthesis, so no `Φ(G_i)` is rebuilt.

use super::training::Cache;
use crate::code::SparseCode;
use crate::error::Result;
use crate::linalg::{dot, solve_spd};
use crate::support::parallel::{try_concat_blocks, SIGNAL_BLOCK};

use crate::scalar::{cst, Real};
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
    if users.is_empty() {
        return Ok(true);
    }
    let update = AtomUpdate::new(users, state.cache);
    let Pieces { c_minus, q, mut z, sums: (mut h, mut rhs) } = update.residual_pieces(a, state)?;
    let old = a.clone();
    let mut current = a.clone();
    let rounds = rounds.max(1);
    for round in 0..rounds {
        current = update.atom_step(&h, &rhs, &old, regularization)?;
        // The z-step gathers the next a-step's sums while P_g is in cache.
        let accumulate = round + 1 < rounds;
        let (next_z, sums) = update.code_step(&current, &q, accumulate)?;
        z = next_z;
        if let Some(sums) = sums {
            (h, rhs) = sums;
        }
    }
    let norm = w_norm(state.gram, &current);
    if !norm.is_finite()
        || norm <= cst::<T>(1e-12) * w_norm(state.gram, &old).max(T::default_epsilon() * T::default_epsilon())
    {
        return Ok(false);
    }
    current /= norm;
    let n = a.len();
    for (u, &(i, slot)) in update.users.iter().enumerate() {
        let zi = z[u] * norm;
        state.codes[i].values[slot] = zi;
        for k in 0..n {
            state.synthesis[i * n + k] = c_minus[u * n + k] + current[k] * zi;
        }
    }
    *a = current;
    Ok(true)
}

/// The users of one atom, grouped by grid (stable), so each run of users shares one `P_g`
/// and its products are one matrix product.
struct AtomUpdate<'a, T> {
    users: Vec<(usize, usize)>,
    /// `[start, end)` of each run in `users`.
    runs: Vec<(usize, usize)>,
    cache: &'a Cache<T>,
}

/// The normal equations of the a-step, `H = Σ z_i² P_i` and `rhs = Σ z_i q_i`.
type Sums<T> = (Vec<T>, Vec<T>);

/// The residual pieces of every user (`N` values each, in user order), their code values
/// and the first a-step's sums.
struct Pieces<T> {
    c_minus: Vec<T>,
    q: Vec<T>,
    z: Vec<T>,
    sums: Sums<T>,
}

impl<'a, T: Real> AtomUpdate<'a, T> {
    fn new(users: &Users, cache: &'a Cache<T>) -> Self {
        let mut users = users.clone();
        users.sort_by_key(|&(i, _)| cache.group[i]);
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut first = 0;
        for u in 1..=users.len() {
            if u == users.len() || cache.group[users[u].0] != cache.group[users[first].0] {
                runs.push((first, u));
                first = u;
            }
        }
        Self { users, runs, cache }
    }

    /// `P` of user `u`'s grid.
    fn p_of(&self, u: usize) -> &[T] {
        self.cache.p_of(self.users[u].0)
    }

    /// Per block of runs (in parallel, fixed blocks): the residual pieces without this atom,
    /// `c_minus_i = c_i − a z_i` and `q_i = b_i − P_i c_minus_i` (fixed during the update),
    /// the code values, and the first a-step's sums.
    fn residual_pieces(&self, a: &DVector<T>, state: &State<'_, T>) -> Result<Pieces<T>> {
        let n = a.len();
        let (synthesis, codes): (&[T], &[SparseCode<T>]) = (state.synthesis, state.codes);
        let blocks = try_concat_blocks(self.runs.len(), SIGNAL_BLOCK, |range| {
            let (lo, hi) = (self.runs[range.start].0, self.runs[range.end - 1].1);
            let mut part = Partial::new(n, hi - lo);
            for &(start, end) in &self.runs[range] {
                for (u, &(i, slot)) in self.users.iter().enumerate().take(end).skip(start) {
                    let zi = codes[i].values[slot];
                    part.z[u - lo] = zi;
                    for k in 0..n {
                        part.c_minus[(u - lo) * n + k] = synthesis[i * n + k] - a[k] * zi;
                    }
                }
                let cm = &part.c_minus[(start - lo) * n..(end - lo) * n];
                let q = &mut part.q[(start - lo) * n..(end - lo) * n];
                p_times_columns(self.p_of(start), cm, q, n);
                for (u, &(i, _)) in self.users.iter().enumerate().take(end).skip(start) {
                    for (qk, bk) in part.q[(u - lo) * n..(u - lo + 1) * n].iter_mut().zip(&self.cache.b[i]) {
                        *qk = *bk - *qk;
                    }
                }
                let (zs, qs) = (&part.z[start - lo..end - lo], &part.q[(start - lo) * n..(end - lo) * n]);
                add_terms(&mut part.h, &mut part.rhs, self.p_of(start), zs, qs);
            }
            Ok(vec![part])
        })?;
        let sums = Partial::sum(&blocks, n);
        let c_minus: Vec<T> = blocks.iter().flat_map(|b| b.c_minus.iter().copied()).collect();
        let q: Vec<T> = blocks.iter().flat_map(|b| b.q.iter().copied()).collect();
        let z: Vec<T> = blocks.iter().flat_map(|b| b.z.iter().copied()).collect();
        Ok(Pieces { c_minus, q, z, sums })
    }

    /// The a-step: `(H + μI) a = rhs + μ a_old`.
    fn atom_step(&self, h: &[T], rhs: &[T], old: &DVector<T>, regularization: T) -> Result<DVector<T>> {
        let n = old.len();
        let trace = (0..n).fold(T::zero(), |acc, k| acc + h[k * n + k]);
        let mu = regularization * trace / cst::<T>(n as f64) + T::default_epsilon() * T::default_epsilon();
        let mut system = DMatrix::from_column_slice(n, n, h);
        let mut right = DVector::from_column_slice(rhs);
        for k in 0..n {
            system[(k, k)] += mu;
            right[k] += mu * old[k];
        }
        solve_spd(system, &right)
    }

    /// The z-step, `z_i = aᵀq_i / aᵀP_g a`, and (if `accumulate`) the next a-step's sums.
    fn code_step(&self, atom: &DVector<T>, q: &[T], accumulate: bool) -> Result<(Vec<T>, Option<Sums<T>>)> {
        let n = atom.len();
        let atom = atom.as_slice();
        let blocks = try_concat_blocks(self.runs.len(), SIGNAL_BLOCK, |range| {
            let (lo, hi) = (self.runs[range.start].0, self.runs[range.end - 1].1);
            let mut part = Partial::new(if accumulate { n } else { 0 }, hi - lo);
            let mut pa = vec![T::zero(); n];
            for &(start, end) in &self.runs[range] {
                p_times(self.p_of(start), atom, &mut pa);
                let denominator = dot(atom, &pa);
                for u in start..end {
                    part.z[u - lo] = if denominator > T::zero() {
                        dot(atom, &q[u * n..(u + 1) * n]) / denominator
                    } else {
                        T::zero()
                    };
                }
                if accumulate {
                    let (zs, qs) = (&part.z[start - lo..end - lo], &q[start * n..end * n]);
                    add_terms(&mut part.h, &mut part.rhs, self.p_of(start), zs, qs);
                }
            }
            Ok(vec![part])
        })?;
        let z = blocks.iter().flat_map(|b| b.z.iter().copied()).collect();
        Ok((z, accumulate.then(|| Partial::sum(&blocks, n))))
    }
}

/// `q = P C` for the `n x k` column block `c` (one matrix product when `k > 1`).
fn p_times_columns<T: Real>(p: &[T], c: &[T], q: &mut [T], n: usize) {
    let k = c.len() / n.max(1);
    if k == 1 {
        p_times(p, c, q);
    } else {
        let c = DMatrixView::from_slice(c, n, k);
        DMatrixViewMut::from_slice(q, n, k).gemm(T::one(), &DMatrixView::from_slice(p, n, n), &c, T::zero());
    }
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
