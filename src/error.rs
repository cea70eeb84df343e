//! The crate's single error type: every public fallible function returns [`Result`].

use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Everything that can go wrong in this crate.
///
/// Every variant names one thing: one parameter (with the value given), one input, one file.
/// Floating-point payloads are stored as `f64` whatever the scalar type.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its documented range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as spelled in the API.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// What the documented range is.
        reason: &'static str,
    },
    /// A size asked for (by a parameter or a file) is beyond what the crate will allocate.
    #[error("{what} = {requested} is too large: at most {limit}")]
    TooLarge {
        /// Which size.
        what: &'static str,
        /// The size asked for.
        requested: u128,
        /// The largest size accepted here.
        limit: u128,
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
    /// An input holds a finite value so large that the computation would overflow.
    #[error("{what} holds {value:e} at index {index}: magnitudes must be at most {limit:e}")]
    OutOfRange {
        /// Which input.
        what: &'static str,
        /// Index of the first offending value (flat).
        index: usize,
        /// The value.
        value: f64,
        /// The largest magnitude accepted.
        limit: f64,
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
    #[error("cannot {action} `{}`: {source}", path.display())]
    Io {
        /// What was being done: `read`, `write`, `create` or `rename`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: Arc<std::io::Error>,
    },
    /// A text file (dictionary JSON, PLY header or ASCII body, XYZ) is not valid.
    #[error("malformed {}{}: {reason}", file_name(path), text_position(*line, *column))]
    Malformed {
        /// The file, when the input came from one.
        path: Option<PathBuf>,
        /// Line of the problem (1-based; 0 when not tied to a line).
        line: usize,
        /// Column of the problem (1-based; 0 when not tied to a column).
        column: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A binary file is not valid (truncated, or a value out of range).
    #[error("malformed binary {} at byte {offset}: {reason}", file_name(path))]
    MalformedBinary {
        /// The file, when the input came from one.
        path: Option<PathBuf>,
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
    /// The caller's progress callback or observer asked the run to stop.
    #[error("cancelled by the caller during {stage}")]
    Cancelled {
        /// The stage that was running.
        stage: &'static str,
    },
}

impl Error {
    /// [`Error::InvalidParameter`] for parameter `name` given `value`.
    pub fn invalid(name: &'static str, value: impl Display, reason: &'static str) -> Self {
        Error::InvalidParameter { name, value: value.to_string(), reason }
    }

    /// [`Error::Io`] for `action` on `path`.
    pub fn io(action: &'static str, path: &Path, source: std::io::Error) -> Self {
        Error::Io { action, path: path.to_path_buf(), source: Arc::new(source) }
    }

    /// [`Error::Malformed`] at a text position, not yet tied to a file.
    pub fn malformed(line: usize, column: usize, reason: &'static str) -> Self {
        Error::Malformed { path: None, line, column, reason }
    }

    /// [`Error::MalformedBinary`] at a byte offset, not yet tied to a file.
    pub fn malformed_binary(offset: usize, reason: &'static str) -> Self {
        Error::MalformedBinary { path: None, offset, reason }
    }

    /// The same error, naming `file` if it is about a file's content; other errors unchanged.
    pub fn in_file(mut self, file: &Path) -> Self {
        if let Error::Malformed { path, .. } | Error::MalformedBinary { path, .. } = &mut self {
            *path = Some(file.to_path_buf());
        }
        self
    }

    /// The same error, naming the parameter `name` if it is about a parameter's value or
    /// size (a check made on a part of it); other errors unchanged.
    pub(crate) fn for_parameter(mut self, name: &'static str) -> Self {
        if let Error::InvalidParameter { name: n, .. } | Error::TooLarge { what: n, .. } = &mut self {
            *n = name;
        }
        self
    }
}

fn file_name(path: &Option<PathBuf>) -> String {
    match path {
        Some(path) => format!("file `{}`", path.display()),
        None => "input".to_owned(),
    }
}

fn text_position(line: usize, column: usize) -> String {
    match (line, column) {
        (0, _) => String::new(),
        (line, 0) => format!(" at line {line}"),
        (line, column) => format!(" at line {line}, column {column}"),
    }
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

/// Returns [`Error::TooLarge`] unless `value <= limit`.
pub(crate) fn check_at_most(what: &'static str, value: usize, limit: usize) -> Result<()> {
    if value > limit {
        return Err(Error::TooLarge { what, requested: value as u128, limit: limit as u128 });
    }
    Ok(())
}

/// Returns [`Error::InvalidParameter`] for a count of 0 and [`Error::TooLarge`] above
/// `limit`: the check of every count that must be in `1..=limit`.
pub(crate) fn check_count(name: &'static str, value: usize, limit: usize) -> Result<()> {
    if value == 0 {
        return Err(Error::invalid(name, value, "must be at least 1"));
    }
    check_at_most(name, value, limit)
}

/// A vector of `len` copies of `value`, or [`Error::TooLarge`] if that many cannot be
/// allocated (more than `isize::MAX` bytes, or refused by the allocator), never an abort.
pub(crate) fn try_filled<V: Clone>(what: &'static str, len: usize, value: V) -> Result<Vec<V>> {
    let limit = isize::MAX as usize / std::mem::size_of::<V>().max(1);
    let mut out = Vec::new();
    if len > limit || out.try_reserve_exact(len).is_err() {
        return Err(Error::TooLarge { what, requested: len as u128, limit: limit as u128 });
    }
    out.resize(len, value);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 12, item 9: messages name one thing, with its value, its file and the OS's
    /// words; no `column 0`.
    #[test]
    fn messages_carry_their_context() {
        let e = Error::invalid("passes", 0, "must be at least 1");
        assert_eq!(e.to_string(), "invalid parameter `passes` = 0: must be at least 1");
        let missing = std::io::Error::from(std::io::ErrorKind::NotFound);
        let e = Error::io("read", Path::new("scans/a.ply"), missing);
        assert!(e.to_string().starts_with("cannot read `scans/a.ply`: "), "{e}");
        assert!(std::error::Error::source(&e).is_some());
        let e = Error::malformed(3, 0, "fewer than three numbers").in_file(Path::new("a.xyz"));
        assert_eq!(e.to_string(), "malformed file `a.xyz` at line 3: fewer than three numbers");
        assert_eq!(Error::malformed(0, 0, "bad tag").to_string(), "malformed input: bad tag");
        assert_eq!(Error::malformed(2, 5, "x").to_string(), "malformed input at line 2, column 5: x");
        let e = Error::malformed_binary(12, "truncated").in_file(Path::new("b.ply"));
        assert_eq!(e.to_string(), "malformed binary file `b.ply` at byte 12: truncated");
        let e = Error::TooLarge { what: "passes", requested: 1 << 40, limit: 16 };
        assert_eq!(e.to_string(), "passes = 1099511627776 is too large: at most 16");
    }

    #[test]
    fn absurd_lengths_are_refused_before_allocating() {
        assert!(matches!(try_filled("n", usize::MAX, 0u64), Err(Error::TooLarge { what: "n", .. })));
        assert!(matches!(try_filled("n", 1 << 60, 0u8), Err(Error::TooLarge { .. })));
        assert_eq!(try_filled("n", 3, 7u8).unwrap(), vec![7, 7, 7]);
        assert!(check_at_most("k", 5, 4).is_err() && check_at_most("k", 4, 4).is_ok());
        assert!(matches!(check_count("k", 0, 4), Err(Error::InvalidParameter { name: "k", .. })));
        assert!(matches!(check_count("k", 5, 4), Err(Error::TooLarge { what: "k", .. })));
        assert!(check_count("k", 1, 4).is_ok());
    }
}
