//! The crate's single error type: every public fallible function returns [`Result`].

/// Everything that can go wrong in this crate.
///
/// Floating-point payloads are stored as `f64` whatever the scalar type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its documented range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter's name, as spelled in the API.
        name: &'static str,
        /// What the documented range is.
        reason: &'static str,
    },
    /// Two inputs that must agree in size do not.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Which quantity disagrees.
        what: &'static str,
        /// The size that was required.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// An input holds a NaN or an infinity.
    #[error("{what} holds a non-finite value at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the first offending value (flat, column-major for matrices).
        index: usize,
    },
    /// An input that must not be empty is empty.
    #[error("{what} is empty")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// An atom has zero (or numerically zero) continuous norm, so it cannot be normalised.
    #[error("atom {atom} has zero norm ({norm:e})")]
    DegenerateAtom {
        /// Index of the atom.
        atom: usize,
        /// Its norm.
        norm: f64,
    },
    /// A training signal has fewer samples than the learner needs.
    #[error("training signal {signal} has {found} samples, at least {required} needed")]
    TooFewSamples {
        /// Index of the signal.
        signal: usize,
        /// Samples it has.
        found: usize,
        /// Samples required.
        required: usize,
    },
    /// A saved dictionary was made over another basis family than the one asked for.
    #[error("the file's basis is `{found}`, but a `{expected}` basis was asked for")]
    BasisMismatch {
        /// The family asked for.
        expected: &'static str,
        /// The family in the file.
        found: &'static str,
    },
    /// A file could not be read or written.
    #[error("i/o error ({kind:?})")]
    Io {
        /// The operating system's error kind.
        kind: std::io::ErrorKind,
    },
    /// A text file (dictionary JSON, PLY header or ASCII body, XYZ) is not valid.
    #[error("malformed file at line {line}, column {column}: {reason}")]
    Malformed {
        /// Line of the problem (1-based; 0 when not tied to a position).
        line: usize,
        /// Column of the problem (1-based; 0 when not tied to a position).
        column: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A binary file is not valid (truncated, or a value out of range).
    #[error("malformed binary file at byte {offset}: {reason}")]
    MalformedBinary {
        /// Byte offset of the problem.
        offset: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A dense factorization or eigen-solver failed.
    #[error("linear algebra failure in {what}")]
    LinearAlgebra {
        /// Which computation.
        what: &'static str,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Returns [`Error::NonFinite`] naming the first non-finite entry of `values`.
pub(crate) fn check_finite<'a, T: crate::scalar::Real>(
    what: &'static str,
    values: impl IntoIterator<Item = &'a T>,
) -> Result<()> {
    match values.into_iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}
