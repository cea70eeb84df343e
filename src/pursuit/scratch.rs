//! Named scratch buffers: what each solver reuses between calls.

use super::normal::ProblemBuffers;
use crate::basis::SampledNormalEquations;
use crate::dictionary::GridSampler;
use crate::scalar::Real;

/// Everything [`Pursuit::encode_into`](super::Pursuit::encode_into) and
/// [`Pursuit::encode_at`](super::Pursuit::encode_at) reuse between calls: the buffers of
/// the coding problem they build (from `D(G)` and `y`, or in the dictionary's basis), the
/// sampled atoms and the solver's [`Scratch`]. Opaque: create one per thread and pass it
/// to every call.
#[derive(Debug, Clone)]
pub struct Workspace<T> {
    pub(crate) problem: ProblemBuffers<T>,
    pub(crate) scratch: Scratch<T>,
    pub(crate) sampler: GridSampler<T>,
    /// The normal equations in the dictionary's basis.
    pub(crate) in_basis: SampledNormalEquations<T>,
}

impl<T: Real> Workspace<T> {
    /// Empty buffers; they grow to the largest problem seen.
    pub fn new() -> Self {
        Self {
            problem: ProblemBuffers::new(),
            scratch: Scratch::new(),
            sampler: GridSampler::new(),
            in_basis: SampledNormalEquations::new(),
        }
    }

    /// The solver scratch, for calling [`Pursuit::encode_normal`](super::Pursuit::encode_normal)
    /// directly.
    pub fn scratch(&mut self) -> &mut Scratch<T> {
        &mut self.scratch
    }
}

/// A solver's buffers, reused between [`Pursuit::encode_normal`](super::Pursuit::encode_normal)
/// calls. Opaque, with named buffers per solver of the crate and one free buffer
/// ([`buffer`](Self::buffer)) for solvers outside it.
#[derive(Debug, Clone)]
pub struct Scratch<T> {
    pub(crate) omp: OmpScratch<T>,
    pub(crate) lasso: LassoScratch<T>,
    pub(crate) lars: LarsScratch<T>,
    free: Vec<T>,
}

impl<T> Scratch<T> {
    /// Empty buffers; they grow to the largest problem seen.
    pub fn new() -> Self {
        Self {
            omp: OmpScratch::default(),
            lasso: LassoScratch::default(),
            lars: LarsScratch::default(),
            free: Vec::new(),
        }
    }

    /// A buffer of the caller's own (for solvers outside the crate).
    pub fn buffer(&mut self) -> &mut Vec<T> {
        &mut self.free
    }
}

/// [`Omp`](super::Omp)'s buffers.
#[derive(Debug, Clone)]
pub(crate) struct OmpScratch<T> {
    /// The Cholesky factor of `G_II`, row by row, `L x L`.
    pub(crate) cholesky: Vec<T>,
    /// `L⁻¹ c0_I`, one entry per chosen atom.
    pub(crate) forward: Vec<T>,
    /// The least-squares code on the support.
    pub(crate) z: Vec<T>,
    /// The new row of the Cholesky factor.
    pub(crate) row: Vec<T>,
    /// Selection weights `1/‖d_m‖²` (0: not selectable).
    pub(crate) weights: Vec<T>,
    /// Current correlations `Dᵀr`.
    pub(crate) correlations: Vec<T>,
    /// Gram columns of the chosen atoms, `M` each.
    pub(crate) columns: Vec<T>,
}

/// The exact LASSO's buffers ([`LassoAlgorithm::Lars`](super::LassoAlgorithm::Lars)).
#[derive(Debug, Clone)]
pub(crate) struct LarsScratch<T> {
    /// The code, all `M` coefficients.
    pub(crate) z: Vec<T>,
    /// Correlations `Dᵀ(y − D z)` and their rate along the current segment.
    pub(crate) c: Vec<T>,
    pub(crate) a: Vec<T>,
    /// The direction on the active set.
    pub(crate) d: Vec<T>,
    /// The active atoms and the signs of their correlations.
    pub(crate) active: Vec<usize>,
    pub(crate) signs: Vec<T>,
    /// Gram columns of the active atoms by slot, `M` each (unused when the problem holds
    /// `DᵀD` in full: its columns are read in place).
    pub(crate) columns: Vec<T>,
    /// The Cholesky factor of `G_AA`, packed by rows.
    pub(crate) cholesky: Vec<T>,
    /// The atoms whose correlation reached the bound in the last step.
    pub(crate) at_bound: Vec<usize>,
    /// `0` for the atoms that may enter, `∞` for those that may not (active, of zero
    /// norm, or dependent on the active ones): added to each atom's step, so the search
    /// for the next breakpoint has no branches.
    pub(crate) blocked: Vec<T>,
}

impl<T> Default for LarsScratch<T> {
    fn default() -> Self {
        Self {
            z: Vec::new(),
            c: Vec::new(),
            a: Vec::new(),
            d: Vec::new(),
            active: Vec::new(),
            signs: Vec::new(),
            columns: Vec::new(),
            cholesky: Vec::new(),
            at_bound: Vec::new(),
            blocked: Vec::new(),
        }
    }
}

/// [`Lasso`](super::Lasso)'s buffers.
#[derive(Debug, Clone)]
pub(crate) struct LassoScratch<T> {
    /// The current and previous iterates, the extrapolated point, the gradient.
    pub(crate) z: Vec<T>,
    pub(crate) z_previous: Vec<T>,
    pub(crate) x: Vec<T>,
    pub(crate) gradient: Vec<T>,
    /// The power iteration's vectors.
    pub(crate) power: (Vec<T>, Vec<T>),
    /// `DᵀD`, when the problem does not hold it in full.
    pub(crate) gram: Vec<T>,
}

// Derived `Default` would require `T: Default`.
impl<T: Real> Default for Workspace<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Default for Scratch<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Default for OmpScratch<T> {
    fn default() -> Self {
        Self {
            cholesky: Vec::new(),
            forward: Vec::new(),
            z: Vec::new(),
            row: Vec::new(),
            weights: Vec::new(),
            correlations: Vec::new(),
            columns: Vec::new(),
        }
    }
}

impl<T> Default for LassoScratch<T> {
    fn default() -> Self {
        Self {
            z: Vec::new(),
            z_previous: Vec::new(),
            x: Vec::new(),
            gradient: Vec::new(),
            power: (Vec::new(), Vec::new()),
            gram: Vec::new(),
        }
    }
}
