//! Saving and loading dictionaries (feature `serde`).
//!
//! The format is JSON, one object:
//!
//! ```json
//! {
//!   "format": "cloud-dictionary/1",
//!   "basis": { "family": "cosine", "order": 5 },
//!   "n_functions": 25,
//!   "n_atoms": 25,
//!   "coefficients": [0.0, 0.1, ...]
//! }
//! ```
//!
//! `basis` is a [`BasisDescriptor`] (`cosine`/`legendre` with `order`, `zernike` with
//! `n_functions`); `coefficients` is `A` column by column (atom by atom), `n_functions ×
//! n_atoms` numbers written as `f64`. Loading checks the format tag, the family (against
//! the basis type asked for), the family's parameters and the sizes.

use crate::basis::{Basis, BasisDescriptor, KnownBasis};
use crate::dictionary::{BasisDictionary, ContinuousDictionary};
use crate::error::{Error, Result};
use crate::scalar::{cst, to_f64, Real};
use nalgebra::DMatrix;
use std::path::Path;

/// The format tag of files written by this version.
pub const FORMAT: &str = "cloud-dictionary/1";

#[derive(serde::Serialize, serde::Deserialize)]
struct File {
    format: String,
    basis: BasisDescriptor,
    n_functions: usize,
    n_atoms: usize,
    coefficients: Vec<f64>,
}

impl<T: Real, B: Basis<T> + KnownBasis> BasisDictionary<T, B> {
    /// The dictionary as a JSON document (see the [module docs](crate::persist)).
    ///
    /// # Example
    /// ```
    /// use cloud_dictionary::{BasisDictionary, CosineBasis, LegendreBasis, Error};
    /// let dict = BasisDictionary::<f64, _>::random(CosineBasis::new(4)?, 6, 1)?;
    /// let json = dict.to_json();
    /// let back = BasisDictionary::<f64, CosineBasis>::from_json(&json)?;
    /// assert_eq!(back.coefficients(), dict.coefficients());
    /// let wrong = BasisDictionary::<f64, LegendreBasis>::from_json(&json);
    /// assert!(matches!(wrong, Err(Error::BasisMismatch { .. })));
    /// # Ok::<(), cloud_dictionary::Error>(())
    /// ```
    pub fn to_json(&self) -> String {
        let file = File {
            format: FORMAT.to_string(),
            basis: self.basis().descriptor(),
            n_functions: self.n_functions(),
            n_atoms: self.n_atoms(),
            coefficients: self.coefficients().iter().map(|&x| to_f64(x)).collect(),
        };
        serde_json::to_string_pretty(&file).unwrap_or_default()
    }

    /// Reads a dictionary written by [`to_json`](Self::to_json).
    ///
    /// # Errors
    /// [`Error::Malformed`] for invalid JSON (with its line and column), a wrong format tag,
    /// or sizes that do not match; [`Error::BasisMismatch`] if the file's family is not
    /// `B`'s; the basis constructor's and [`BasisDictionary::new`]'s errors.
    pub fn from_json(json: &str) -> Result<Self> {
        let file: File = serde_json::from_str(json)
            .map_err(|e| Error::malformed(e.line(), e.column(), "not a dictionary document"))?;
        let malformed = |reason| Error::malformed(0, 0, reason);
        if file.format != FORMAT {
            return Err(malformed("unknown format tag (expected cloud-dictionary/1)"));
        }
        // The sizes are checked before the basis is built: its tables must be paid for by
        // the file's own coefficients, and a file's sizes must not wrap around before they
        // reach nalgebra.
        if file.basis.n_functions() != Some(file.n_functions) {
            return Err(malformed("n_functions does not match the basis"));
        }
        if file.n_functions.checked_mul(file.n_atoms) != Some(file.coefficients.len()) {
            return Err(malformed("coefficients are not n_functions x n_atoms numbers"));
        }
        let basis = B::from_descriptor(&file.basis)?;
        let a = DMatrix::from_iterator(
            file.n_functions,
            file.n_atoms,
            file.coefficients.iter().map(|&x| cst::<T>(x)),
        );
        Self::new(basis, a)
    }

    /// Writes [`to_json`](Self::to_json) to `path`.
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        super::write_atomically(path.as_ref(), self.to_json().as_bytes())
    }

    /// Reads a dictionary saved by [`save`](Self::save).
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be read; as [`from_json`](Self::from_json).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("read", path, e))?;
        Self::from_json(&text).map_err(|e| e.in_file(path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CosineBasis, ZernikeBasis};

    #[test]
    fn round_trip_through_a_file() {
        let dict = BasisDictionary::<f64, _>::random(ZernikeBasis::new(15).unwrap(), 9, 4).unwrap();
        let path = std::env::temp_dir().join(format!("cloud-dictionary-test-{}.json", std::process::id()));
        dict.save(&path).unwrap();
        let back = BasisDictionary::<f64, ZernikeBasis>::load(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(back.coefficients(), dict.coefficients());
        assert_eq!(back.basis(), dict.basis());
    }

    #[test]
    fn malformed_files_are_reported() {
        let dict = BasisDictionary::<f64, _>::identity(CosineBasis::new(2).unwrap(), 3).unwrap();
        let json = dict.to_json();
        let load = |s: &str| BasisDictionary::<f64, CosineBasis>::from_json(s);
        assert!(matches!(load("{ not json"), Err(Error::Malformed { line: 1, .. })));
        assert!(matches!(load(&json.replace("cloud-dictionary/1", "other/9")), Err(Error::Malformed { .. })));
        assert!(matches!(
            load(&json.replace("\"n_atoms\": 3", "\"n_atoms\": 4")),
            Err(Error::Malformed { .. })
        ));
        assert!(matches!(load(&json.replace("\"order\": 2", "\"order\": 3")), Err(Error::Malformed { .. })));
        assert!(matches!(load(&json.replace("\"order\": 2", "\"order\": 0")), Err(Error::Malformed { .. })));
        let order_0 = r#"{"format":"cloud-dictionary/1","basis":{"family":"cosine","order":0},"n_functions":0,"n_atoms":1,"coefficients":[]}"#;
        assert!(matches!(load(order_0), Err(Error::InvalidParameter { name: "order", .. })));
        assert!(matches!(
            BasisDictionary::<f64, ZernikeBasis>::from_json(&json),
            Err(Error::BasisMismatch { expected: "zernike", found: "cosine" })
        ));
        assert!(matches!(
            BasisDictionary::<f64, CosineBasis>::load("/nonexistent/dictionary.json"),
            Err(Error::Io { .. })
        ));
    }

    /// Issue 12, item 1: `n_functions * n_atoms` wrapped around in a release build, and the
    /// dictionary was built over a buffer too small for its shape.
    #[test]
    fn sizes_that_overflow_are_rejected_before_they_reach_nalgebra() {
        let json = r#"{"format":"cloud-dictionary/1","basis":{"family":"cosine","order":2},"n_functions":4,"n_atoms":4611686018427387905,"coefficients":[1.0,0.0,0.0,0.0]}"#;
        let loaded = BasisDictionary::<f64, CosineBasis>::from_json(json);
        assert!(matches!(loaded, Err(Error::Malformed { .. })), "{loaded:?}");
        let none = r#"{"format":"cloud-dictionary/1","basis":{"family":"cosine","order":2},"n_functions":4,"n_atoms":0,"coefficients":[]}"#;
        assert!(matches!(BasisDictionary::<f64, CosineBasis>::from_json(none), Err(Error::Empty { .. })));
    }

    /// Found by fuzzing (`fuzz/corpus/dictionary_json/regression-order-31.json`): a 129-byte
    /// file naming a cosine basis of order 31 built its 961-function tables (31 KB) before
    /// its 4 declared functions were found not to match. The sizes are now compared first.
    #[test]
    fn a_basis_is_built_only_for_a_file_whose_sizes_match() {
        let json = r#"{"format":"cloud-dictionary/1","basis":{"family":"cosine","order":31},"n_functions":4,"n_atoms":2,"coefficients":[0.77777777770]}"#;
        let loaded = BasisDictionary::<f64, CosineBasis>::from_json(json);
        assert!(matches!(
            loaded,
            Err(Error::Malformed { reason: "n_functions does not match the basis", .. })
        ));
    }
}
