//! Dictionary learning: fitting the coefficient matrix `A` to training signals of any size.
//!
//! Wraps pursuit: every sweep sparse-codes the training signals against the current
//! dictionary, then updates the atoms. Training signals are reduced once to their
//! normal-equation pieces (`P_g = Φ_gᵀΦ_g` per distinct grid, `b_i = Φ_gᵀy_i` and `‖y_i‖²`
//! per signal), so `Φ(G)` is built once per grid and both coding (through
//! [`Pursuit::encode_normal`](crate::Pursuit::encode_normal), so any solver serves) and
//! atom updates run in coefficient space. Signals that share a grid (image patches)
//! share `P_g` and are coded through one coefficient-space Gram matrix `AᵀP_gA` per sweep.
//!
//! Two algorithms implement [`Learner`]: [`KSvd`] (continuous K-SVD, any grids) and
//! [`OnlineLearner`] (mini-batches, one shared grid). They share one loop driver: the
//! checks, the starting dictionary, the stop rule, the reports and the observer.
//!
//! Memory, for `f64`: `8 N²` bytes per distinct grid plus `8 (2N + 2L + 2)` per signal
//! (codes and syntheses included): 10,000 patches with their own grids take about 52 MB at
//! `N = 25` and 330 MB at `N = 64`; 20,000 image patches on one 8x8 grid about 21 MB at
//! `N = 64`.

mod observer;
mod training;
mod atom_update;
mod driver;
mod ksvd;
mod online;

pub use ksvd::{KSvd, KSvdParams};
pub use observer::{IterationReport, Observer};
pub use online::{OnlineLearner, OnlineParams};
pub use training::TrainingSet;

use crate::basis::Basis;
use crate::code::SparseCode;
use crate::dictionary::BasisDictionary;
use crate::error::{check_count, check_finite, Error, Result};
use crate::geometry::Patch;
use crate::scalar::{cst, Real};
use nalgebra::DMatrix;

/// Learns a dictionary over a basis from training signals.
///
/// Implementors provide [`fit`](Self::fit); [`fit_patches`](Self::fit_patches) learns
/// from extracted patches (checked) on top.
///
/// # Example
/// ```
/// use cloud_dictionary::learn::{KSvd, KSvdParams, Learner, LearnerParams, TrainingSet};
/// use cloud_dictionary::{ContinuousDictionary, Omp, OmpParams, ZernikeBasis};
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
/// let learning = LearnerParams { n_atoms: 6, max_iterations: 5, ..Default::default() };
/// let learner = KSvd::new(KSvdParams { learning, ..Default::default() }, Omp::new(OmpParams::default())?)?;
/// let fitted = learner.fit(ZernikeBasis::new(10)?, &data, &mut ())?;
/// assert_eq!(fitted.dictionary.n_atoms(), 6);
/// assert!(fitted.reports.len() <= 5);
/// # Ok::<(), cloud_dictionary::Error>(())
/// ```
pub trait Learner<T: Real> {
    /// Learns a dictionary over `basis` from `data`, reporting every sweep to `observer`
    /// (`&mut ()` for none, or a closure `&mut |r: &IterationReport<T>| …`).
    ///
    /// # Errors
    /// The algorithm's; for the crate's: [`Error::Empty`] for no signals;
    /// [`Error::TooFewSamples`] for a signal with fewer than `max(3, L)` samples;
    /// [`Error::InvalidParameter`] for an `Identity` start with `M > N` or a `Signals` start
    /// with more atoms than signals; [`Error::DimensionMismatch`] for an initial matrix that
    /// is not `N x M`; [`Error::DegenerateAtom`] for an initial atom of zero norm;
    /// [`Error::LinearAlgebra`] if an atom's normal equations cannot be solved.
    fn fit<B: Basis<T>>(
        &self,
        basis: B,
        data: &TrainingSet<T>,
        observer: &mut dyn Observer<T>,
    ) -> Result<Fitted<T, B>>;

    /// [`fit`](Self::fit) on the grids and signals of extracted patches.
    ///
    /// # Errors
    /// As [`TrainingSet::from_patches`] and [`fit`](Self::fit).
    fn fit_patches<B: Basis<T>>(
        &self,
        basis: B,
        patches: &[Patch<T>],
        observer: &mut dyn Observer<T>,
    ) -> Result<Fitted<T, B>> {
        self.fit(basis, &TrainingSet::from_patches(patches)?, observer)
    }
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

/// The settings every learning algorithm shares (the loop driver reads them).
///
/// | field | meaning | default | range |
/// |---|---|---|---|
/// | `n_atoms` | `M` | 25 | `1..` |
/// | `init` | starting dictionary | `Random { seed: 0 }` | finite coefficients |
/// | `max_iterations` | sweep (or epoch) cap | 20 | `1..` |
/// | `tolerance` | stop once the coding error changes by less than this fraction in a sweep | 1e-4 | `[0, ∞)` |
/// | `regularization` | relative weight `μ` of the proximal term in the least-squares fits of atoms and residuals | 1e-6 | `[0, ∞)` |
///
/// Build it with struct update syntax from [`Default`]
/// (`LearnerParams { n_atoms: 64, ..Default::default() }`), so code keeps compiling when
/// fields are added.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerParams<T> {
    /// Number of atoms, `M`.
    pub n_atoms: usize,
    /// The starting dictionary.
    pub init: Initialization<T>,
    /// Sweep cap.
    pub max_iterations: usize,
    /// Relative error change below which learning stops (0: run every sweep).
    pub tolerance: T,
    /// Proximal regularisation of the least-squares fits.
    pub regularization: T,
}

impl<T: Real> Default for LearnerParams<T> {
    fn default() -> Self {
        Self {
            n_atoms: 25,
            init: Initialization::Random { seed: 0 },
            max_iterations: 20,
            tolerance: cst(1e-4),
            regularization: cst(1e-6),
        }
    }
}

impl<T: Real> LearnerParams<T> {
    /// The most sweeps accepted.
    pub const MAX_ITERATIONS: usize = 10_000;

    /// Checks every field against its range.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `n_atoms == 0`, `max_iterations == 0`, or a negative
    /// or non-finite `tolerance` or `regularization`; [`Error::TooLarge`] for more than
    /// [`Self::MAX_ITERATIONS`] sweeps or
    /// [`BasisDictionary::MAX_ATOMS`](crate::dictionary::BasisDictionary::MAX_ATOMS) atoms;
    /// [`Error::NonFinite`] for a non-finite initial matrix.
    pub fn validate(&self) -> Result<()> {
        check_count("n_atoms", self.n_atoms, crate::dictionary::BasisDictionary::<T, ()>::MAX_ATOMS)?;
        check_count("max_iterations", self.max_iterations, Self::MAX_ITERATIONS)?;
        if !self.tolerance.is_finite() || self.tolerance < T::zero() {
            return Err(Error::invalid("tolerance", self.tolerance, "must be finite and >= 0"));
        }
        if !self.regularization.is_finite() || self.regularization < T::zero() {
            return Err(Error::invalid("regularization", self.regularization, "must be finite and >= 0"));
        }
        if let Initialization::Coefficients(a) = &self.init {
            check_finite("initial coefficients", a.iter())?;
        }
        Ok(())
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
    pub dictionary: BasisDictionary<T, B>,
    /// The training signals' codes against it.
    pub codes: Vec<SparseCode<T>>,
    /// `Σ_i ‖y_i − D(G_i) z_i‖²` of those codes.
    pub total_error: T,
    /// One report per sweep.
    pub reports: Vec<IterationReport<T>>,
    /// Why learning stopped.
    pub stop: StopReason,
}
