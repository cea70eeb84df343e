//! Coding problems in coefficient space: a signal known through its normal equations.
//!
//! Every solver works from `DᵀD`, `Dᵀy` and `‖y‖²`, never from `D(G)` and `y` themselves,
//! so the same solver codes a patch (from its sampled atoms) and a training signal the
//! learner knows only through `Φᵀy` and `ΦᵀΦ` (with `D = Φ A`: `Dᵀy = Aᵀ Φᵀy`,
//! `DᵀD = Aᵀ (ΦᵀΦ) A`).

use crate::error::{check_finite, Error, Result};
use crate::linalg::{dot, dot4, norm2_and_dot};
use crate::scalar::{to_f64, Real};
use crate::support::simd::vectorized;
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};

/// Where the Gram matrix `DᵀD` of a coding problem comes from (`M x M`, symmetric).
#[derive(Debug, Clone, Copy)]
pub enum Gram<'a, T: Real> {
    /// `DᵀD` in full, column-major (`M²` values), for example computed once for a batch.
    Full(&'a [T]),
    /// The sampled atoms `D` (`l x M`): columns `Dᵀd_j` are computed on demand (`l·M` each).
    Atoms(DMatrixView<'a, T>),
    /// `D = Φ A` known through `A` (`N x M`) and `P A = ΦᵀΦ A` (`N x M`, column-major):
    /// columns `Dᵀd_j = Aᵀ (P A)_j` are computed on demand (`N·M` each).
    Factored {
        /// `A`.
        coefficients: &'a DMatrix<T>,
        /// `P A`, column-major.
        pa: &'a [T],
    },
}

impl<T: Real> Gram<'_, T> {
    /// Writes column `j` of `DᵀD` into `out` (`M` values; `j < M`).
    #[inline(always)]
    pub(crate) fn column_into(&self, j: usize, out: &mut [T]) {
        match self {
            Gram::Full(g) => {
                let m = out.len();
                out.copy_from_slice(&g[j * m..(j + 1) * m]);
            }
            Gram::Atoms(d) => dots_with_columns(d, d.column(j).as_slice(), out),
            Gram::Factored { coefficients, pa } => {
                let n = coefficients.nrows();
                dots_with_columns(&coefficients.as_view(), &pa[j * n..(j + 1) * n], out)
            }
        }
    }

    /// The whole of `DᵀD` for `m` atoms, column-major: borrowed for [`Gram::Full`],
    /// computed into `buffer` otherwise (one matrix product).
    fn full<'s>(&'s self, m: usize, buffer: &'s mut Vec<T>) -> &'s [T] {
        let mut product = |left: DMatrixView<'_, T>, right: DMatrixView<'_, T>| {
            buffer.clear();
            buffer.resize(m * m, T::zero());
            DMatrixViewMut::from_slice(buffer, m, m).gemm_tr(T::one(), &left, &right, T::zero());
        };
        match self {
            Gram::Full(g) => return g,
            Gram::Atoms(d) => product(*d, *d),
            Gram::Factored { coefficients, pa } => {
                product(coefficients.as_view(), DMatrixView::from_slice(pa, coefficients.nrows(), m))
            }
        }
        buffer
    }
}

/// One signal's coding problem in coefficient space: `min_z ‖y − D z‖²` (plus a solver's
/// penalty) known through `DᵀD` ([`Gram`]), `Dᵀy`, the squared sampled atom norms
/// `‖d_m‖²` (the diagonal of `DᵀD`), `‖y‖²` and the number of samples `l`.
///
/// # Example
/// ```
/// use cloud_dictionary::pursuit::{Gram, NormalEquations};
/// use cloud_dictionary::{Omp, OmpParams, Pursuit, Scratch, SparseCode};
/// // D = I (2 x 2), y = (3, 0.5): DᵀD = I, Dᵀy = y.
/// let gram = [1.0, 0.0, 0.0, 1.0];
/// let problem = NormalEquations::new(Gram::Full(&gram), &[3.0, 0.5], &[1.0, 1.0], 9.25f64, 2)?;
/// let mut code = SparseCode::new();
/// let omp = Omp::new(OmpParams { sparsity: 1, ..Default::default() })?;
/// omp.encode_normal(&problem, &mut Scratch::new(), &mut code)?;
/// assert_eq!(code.support, vec![0]);
/// assert!((code.residual_norm - 0.5).abs() < 1e-12);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct NormalEquations<'a, T: Real> {
    gram: Gram<'a, T>,
    correlations: &'a [T],
    norms2: &'a [T],
    energy: T,
    n_samples: usize,
    spectral_bound: Option<T>,
}

impl<'a, T: Real> NormalEquations<'a, T> {
    /// A checked problem from its pieces: `correlations = Dᵀy` and `norms2 = diag(DᵀD)`
    /// (`M` values each), `energy = ‖y‖²`, `n_samples = l`.
    ///
    /// # Errors
    /// [`Error::Empty`] for `M = 0` or `l = 0`; [`Error::DimensionMismatch`] if the pieces
    /// disagree on `M` (a full Gram matrix must have `M²` values, a factored one `N·M`);
    /// [`Error::NonFinite`] for a non-finite correlation, norm or energy.
    pub fn new(
        gram: Gram<'a, T>,
        correlations: &'a [T],
        norms2: &'a [T],
        energy: T,
        n_samples: usize,
    ) -> Result<Self> {
        let m = correlations.len();
        if m == 0 {
            return Err(Error::Empty { what: "atoms" });
        }
        if n_samples == 0 {
            return Err(Error::Empty { what: "signal" });
        }
        let gram_size = match &gram {
            Gram::Full(g) => ("gram matrix entries", m * m, g.len()),
            Gram::Atoms(d) => ("sampled atoms vs correlations", m, d.ncols()),
            Gram::Factored { coefficients, pa } if pa.len() != coefficients.len() => {
                ("P A entries", coefficients.len(), pa.len())
            }
            Gram::Factored { coefficients, .. } => {
                ("coefficient columns vs correlations", m, coefficients.ncols())
            }
        };
        for (what, expected, found) in [gram_size, ("atom norms vs correlations", m, norms2.len())] {
            if found != expected {
                return Err(Error::DimensionMismatch { what, expected, found });
            }
        }
        check_finite("correlations", correlations.iter())?;
        check_finite("atom norms", norms2.iter())?;
        check_finite("signal energy", [energy].iter())?;
        Ok(Self::new_unchecked(gram, correlations, norms2, energy, n_samples))
    }

    /// A problem whose pieces the crate built itself (consistent by construction).
    pub(crate) fn new_unchecked(
        gram: Gram<'a, T>,
        correlations: &'a [T],
        norms2: &'a [T],
        energy: T,
        n_samples: usize,
    ) -> Self {
        Self { gram, correlations, norms2, energy, n_samples, spectral_bound: None }
    }

    /// The same problem with a known upper bound on `λ_max(DᵀD)` (proximal solvers use it
    /// as their step bound instead of estimating one).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a bound that is not finite and `>= 0`.
    pub fn with_spectral_bound(mut self, bound: T) -> Result<Self> {
        if !(bound.is_finite() && bound >= T::zero()) {
            return Err(Error::invalid("spectral_bound", bound, "must be finite and >= 0"));
        }
        self.spectral_bound = Some(bound);
        Ok(self)
    }

    /// `DᵀD`.
    pub fn gram(&self) -> &Gram<'a, T> {
        &self.gram
    }

    /// `Dᵀy`.
    pub fn correlations(&self) -> &'a [T] {
        self.correlations
    }

    /// `‖d_m‖²`, the diagonal of `DᵀD`.
    pub fn atom_norms2(&self) -> &'a [T] {
        self.norms2
    }

    /// `‖y‖²`.
    pub fn energy(&self) -> T {
        self.energy
    }

    /// Number of samples `l`.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// Number of atoms, `M`.
    pub fn n_atoms(&self) -> usize {
        self.correlations.len()
    }

    /// Column `j` of `DᵀD` into `out` (`M` values).
    ///
    /// # Panics
    /// If `j >= M` or `out.len() != M`.
    pub fn gram_column_into(&self, j: usize, out: &mut [T]) {
        assert!(j < self.n_atoms() && out.len() == self.n_atoms(), "Gram column out of range");
        self.gram.column_into(j, out)
    }

    /// The whole of `DᵀD`, column-major (`M²` values): borrowed when the problem holds it,
    /// computed into `buffer` otherwise (one matrix product).
    pub fn gram_matrix<'s>(&'s self, buffer: &'s mut Vec<T>) -> &'s [T] {
        self.gram.full(self.n_atoms(), buffer)
    }

    /// The known bound on `λ_max(DᵀD)`, if any.
    pub fn spectral_bound(&self) -> Option<T> {
        self.spectral_bound
    }
}

/// The buffers behind the problems the crate builds: `Dᵀy`, `‖d_m‖²` and `P A`.
#[derive(Debug, Clone)]
pub(crate) struct ProblemBuffers<T> {
    correlations: Vec<T>,
    norms2: Vec<T>,
    pa: Vec<T>,
}

impl<T> ProblemBuffers<T> {
    /// Empty buffers.
    pub(crate) fn new() -> Self {
        Self { correlations: Vec::new(), norms2: Vec::new(), pa: Vec::new() }
    }
}

impl<T: Real> ProblemBuffers<T> {
    /// The problem of coding `signal` against sampled atoms, after the shape and
    /// finiteness checks of [`Pursuit::encode_into`](crate::Pursuit::encode_into).
    pub(crate) fn for_atoms<'a>(
        &'a mut self,
        atoms: DMatrixView<'a, T>,
        signal: &[T],
    ) -> Result<NormalEquations<'a, T>> {
        let energy = check_signal(&atoms, signal)?;
        let m = atoms.ncols();
        let correlations = zeroed(&mut self.correlations, m);
        let norms2 = zeroed(&mut self.norms2, m);
        vectorized(
            #[inline(always)]
            || {
                for (k, column) in atoms.column_iter().enumerate() {
                    (norms2[k], correlations[k]) = norm2_and_dot(column.as_slice(), signal);
                }
            },
        );
        check_atom_norms(&atoms, self.norms2.iter().copied())?;
        Ok(NormalEquations::new_unchecked(
            Gram::Atoms(atoms),
            &self.correlations,
            &self.norms2,
            energy,
            signal.len(),
        ))
    }

    /// The problem of a signal known through `p = ΦᵀΦ` (`N x N`), `b = Φᵀy`, `‖y‖²` and
    /// `l`, against `D = Φ A`: `P A` by one product, then `Dᵀy = Aᵀb` and `‖d_m‖² = a_mᵀ(P A)_m`.
    pub(crate) fn in_basis<'a>(
        &'a mut self,
        coefficients: &'a DMatrix<T>,
        p: &[T],
        b: &[T],
        energy: T,
        n_samples: usize,
    ) -> NormalEquations<'a, T> {
        let (n, m) = coefficients.shape();
        let pa = zeroed(&mut self.pa, n * m);
        let correlations = zeroed(&mut self.correlations, m);
        let norms2 = zeroed(&mut self.norms2, m);
        let p = DMatrixView::from_slice(p, n, n);
        DMatrixViewMut::from_slice(pa, n, m).gemm(T::one(), &p, coefficients, T::zero());
        let pa = &*pa;
        vectorized(
            #[inline(always)]
            || {
                for (j, a) in coefficients.column_iter().enumerate() {
                    let a = a.as_slice();
                    correlations[j] = dot(a, b);
                    norms2[j] = dot(a, &pa[j * n..(j + 1) * n]);
                }
            },
        );
        let gram = Gram::Factored { coefficients, pa: &self.pa };
        NormalEquations::new_unchecked(gram, &self.correlations, &self.norms2, energy, n_samples)
    }
}

/// Gram columns `Dᵀd_j` of a pursuit's chosen atoms, by slot (slot `k` for the `k`-th
/// chosen): read in place from a full `DᵀD`, or computed on demand into `storage`.
pub(crate) struct GramColumns<'p, 's, T: Real> {
    pub(crate) problem: &'p NormalEquations<'p, T>,
    pub(crate) storage: &'s mut Vec<T>,
}

impl<T: Real> GramColumns<'_, '_, T> {
    /// Makes the Gram column of atom `j` available as `slot`.
    #[inline(always)]
    pub(crate) fn load(&mut self, slot: usize, j: usize) {
        let m = self.problem.n_atoms();
        if let Gram::Full(_) = self.problem.gram() {
            return;
        }
        if self.storage.len() < (slot + 1) * m {
            self.storage.resize((slot + 1) * m, T::zero());
        }
        self.problem.gram().column_into(j, &mut self.storage[slot * m..(slot + 1) * m]);
    }

    /// The Gram column last loaded into `slot` (for atom `j`).
    #[inline(always)]
    pub(crate) fn column(&self, slot: usize, j: usize) -> &[T] {
        let m = self.problem.n_atoms();
        match self.problem.gram() {
            Gram::Full(g) => &g[j * m..(j + 1) * m],
            _ => &self.storage[slot * m..(slot + 1) * m],
        }
    }

    /// Forgets `slot` (a loaded one): the slots after it move down by one.
    pub(crate) fn remove(&mut self, slot: usize) {
        let m = self.problem.n_atoms();
        if !matches!(self.problem.gram(), Gram::Full(_)) {
            self.storage.drain(slot * m..(slot + 1) * m);
        }
    }
}

/// `out_k = matrix_kᵀ v` for every column `k` of `matrix` ([`dot`]'s results, four
/// columns at a time).
#[inline(always)]
fn dots_with_columns<T: Real>(matrix: &DMatrixView<'_, T>, v: &[T], out: &mut [T]) {
    let mut k = 0;
    while k + 4 <= out.len() {
        let (c0, c1, c2, c3) =
            (matrix.column(k), matrix.column(k + 1), matrix.column(k + 2), matrix.column(k + 3));
        let four = dot4([c0.as_slice(), c1.as_slice(), c2.as_slice(), c3.as_slice()], v);
        out[k..k + 4].copy_from_slice(&four);
        k += 4;
    }
    for (k, value) in out.iter_mut().enumerate().skip(k) {
        *value = dot(matrix.column(k).as_slice(), v);
    }
}

/// Sets `buffer` to `len` zeros, reusing its allocation.
pub(crate) fn zeroed<T: Real>(buffer: &mut Vec<T>, len: usize) -> &mut [T] {
    buffer.clear();
    buffer.resize(len, T::zero());
    buffer
}

/// Shape checks of a single signal against sampled atoms; returns `‖y‖²`.
pub(crate) fn check_signal<T: Real>(atoms: &DMatrixView<'_, T>, signal: &[T]) -> Result<T> {
    signal_energy(atoms.nrows(), atoms.ncols(), signal)
}

/// The checks of a single signal against `rows x cols` sampled atoms (shapes, finite
/// values, an energy that does not overflow); returns `‖y‖²`.
pub(crate) fn signal_energy<T: Real>(rows: usize, cols: usize, signal: &[T]) -> Result<T> {
    check_shapes(rows, cols, signal.len())?;
    let energy = dot(signal, signal);
    if !energy.is_finite() {
        check_finite("signal", signal.iter())?;
        let largest = signal.iter().fold(T::zero(), |m, x| m.max(x.abs()));
        return Err(Error::invalid(
            "signal",
            format_args!("max |y| {:e}", to_f64(largest)),
            "the energy overflows",
        ));
    }
    Ok(energy)
}

/// The fixed pieces of coding a batch against one matrix: the checks, then `Dᵀ` and
/// `G = DᵀD` (whose diagonal must be finite).
pub(crate) fn batch_gram<T: Real>(
    atoms: &DMatrix<T>,
    signals: &DMatrix<T>,
) -> Result<(DMatrix<T>, DMatrix<T>)> {
    check_batch(atoms, signals)?;
    let atoms_t = atoms.transpose();
    let gram = &atoms_t * atoms;
    check_atom_norms(&atoms.as_view(), gram.diagonal().iter().copied())?;
    Ok((atoms_t, gram))
}

/// Shape and finiteness checks of a batch of signals (columns) against sampled atoms.
fn check_batch<T: Real>(atoms: &DMatrix<T>, signals: &DMatrix<T>) -> Result<()> {
    check_shapes(atoms.nrows(), atoms.ncols(), signals.nrows())?;
    check_finite("atoms", atoms.iter())?;
    check_finite("signals", signals.iter())
}

/// `l` samples per signal and at least one atom; the signal length must be `l`.
fn check_shapes(rows: usize, cols: usize, signal_len: usize) -> Result<()> {
    if signal_len != rows {
        return Err(Error::DimensionMismatch {
            what: "signal length vs atom rows",
            expected: rows,
            found: signal_len,
        });
    }
    if cols == 0 {
        return Err(Error::Empty { what: "atoms" });
    }
    if rows == 0 {
        return Err(Error::Empty { what: "signal" });
    }
    Ok(())
}

/// After computing the sampled squared atom norms: turns a non-finite one into an error.
pub(crate) fn check_atom_norms<T: Real>(
    atoms: &DMatrixView<'_, T>,
    norms2: impl IntoIterator<Item = T>,
) -> Result<()> {
    if norms2.into_iter().all(|x| x.is_finite()) {
        return Ok(());
    }
    check_finite("atoms", atoms.iter())?;
    let largest = atoms.iter().fold(T::zero(), |m, x| m.max(x.abs()));
    Err(Error::invalid("atoms", format_args!("max |d| {:e}", to_f64(largest)), "an atom's norm overflows"))
}

#[cfg(test)]
mod tests {
    use super::*;

    use nalgebra::DMatrix;

    fn atoms() -> DMatrix<f64> {
        DMatrix::from_fn(7, 4, |i, j| ((i * 3 + j * 5) as f64 * 0.41).sin() + 0.2)
    }

    #[test]
    fn the_three_gram_sources_agree() {
        let d = atoms();
        let full = d.transpose() * &d;
        // D = Φ A with Φ = D and A = I, so P A = DᵀD.
        let a = DMatrix::<f64>::identity(4, 4);
        let pa = &full * &a;
        let c = vec![0.0; 4];
        let norms2: Vec<f64> = full.diagonal().iter().copied().collect();
        let problems = [
            NormalEquations::new(Gram::Full(full.as_slice()), &c, &norms2, 1.0, 7).unwrap(),
            NormalEquations::new(Gram::Atoms(d.as_view()), &c, &norms2, 1.0, 7).unwrap(),
            NormalEquations::new(Gram::Factored { coefficients: &a, pa: pa.as_slice() }, &c, &norms2, 1.0, 7)
                .unwrap(),
        ];
        for problem in &problems {
            let mut buffer = Vec::new();
            let g = problem.gram_matrix(&mut buffer);
            for (x, y) in g.iter().zip(full.iter()) {
                assert!((x - y).abs() < 1e-12);
            }
            let mut column = vec![0.0; 4];
            problem.gram_column_into(2, &mut column);
            for (x, y) in column.iter().zip(full.column(2).iter()) {
                assert!((x - y).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn inconsistent_pieces_are_errors() {
        let d = atoms();
        let (c, n2) = (vec![0.0; 4], vec![1.0; 4]);
        let g = [0.0; 16];
        assert!(matches!(
            NormalEquations::new(Gram::Full(&g[..15]), &c, &n2, 1.0, 7),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            NormalEquations::new(Gram::Atoms(d.columns(0, 3)), &c, &n2, 1.0, 7),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            NormalEquations::new(Gram::Full(&g), &c, &n2[..3], 1.0, 7),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            NormalEquations::new(Gram::Full(&g), &c, &n2, f64::NAN, 7),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(NormalEquations::new(Gram::Full(&g), &c, &n2, 1.0, 0), Err(Error::Empty { .. })));
        assert!(matches!(NormalEquations::new(Gram::Full(&[]), &[], &[], 1.0, 7), Err(Error::Empty { .. })));
        let a = DMatrix::<f64>::identity(4, 4);
        let factored = Gram::Factored { coefficients: &a, pa: &g[..8] };
        assert!(matches!(
            NormalEquations::new(factored, &c, &n2, 1.0, 7),
            Err(Error::DimensionMismatch { .. })
        ));
        let ok = NormalEquations::new(Gram::Full(&g), &c, &n2, 1.0, 7).unwrap();
        assert!(ok.with_spectral_bound(-1.0).is_err());
        assert!(ok
            .with_spectral_bound(2.0)
            .unwrap()
            .spectral_bound()
            .is_some_and(|b| (b - 2.0).abs() < 1e-15));
    }
}
