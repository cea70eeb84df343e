//! Sparse codes `z`: what pursuit produces, dictionaries synthesize from and the learner
//! updates. Below both the dictionary and pursuit in the module graph.

use crate::error::{check_finite, Error, Result};
use crate::scalar::Real;
use nalgebra::DVector;

/// A sparse code: `values[k]` multiplies atom `support[k]`.
///
/// # Example
/// ```
/// use cloud_dictionary::SparseCode;
/// let code = SparseCode { support: vec![2, 0], values: vec![1.5, -1.0], residual_norm: 0.0 };
/// assert_eq!(code.to_dense(4).as_slice(), &[-1.0, 0.0, 1.5, 0.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SparseCode<T> {
    /// Indices of the atoms used, in the order the solver chose them (OMP) or ascending (LASSO).
    pub support: Vec<usize>,
    /// Coefficient of each atom in `support`.
    pub values: Vec<T>,
    /// `‖y − D z‖`, the Euclidean norm of the residual.
    pub residual_norm: T,
}

impl<T: Real> Default for SparseCode<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> SparseCode<T> {
    /// The empty code.
    pub fn new() -> Self {
        Self { support: Vec::new(), values: Vec::new(), residual_norm: T::zero() }
    }

    /// Number of atoms used, `‖z‖_0`.
    pub fn n_nonzero(&self) -> usize {
        self.support.len()
    }

    /// Whether no atom is used.
    pub fn is_empty(&self) -> bool {
        self.support.is_empty()
    }

    /// Empties the code, keeping its allocations.
    pub fn clear(&mut self) {
        self.support.clear();
        self.values.clear();
        self.residual_norm = T::zero();
    }

    /// The dense code vector `z` of length `n_atoms` (entries past `n_atoms` are dropped).
    pub fn to_dense(&self, n_atoms: usize) -> DVector<T> {
        let mut z = DVector::zeros(n_atoms);
        for (&m, &v) in self.support.iter().zip(&self.values) {
            if m < n_atoms {
                z[m] += v;
            }
        }
        z
    }

    /// Checks that the code fits a dictionary of `n_atoms` atoms.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `support` and `values` differ in length or an index
    /// is `>= n_atoms`; [`Error::NonFinite`] if a value is not finite.
    pub fn check_against(&self, n_atoms: usize) -> Result<()> {
        if self.support.len() != self.values.len() {
            return Err(Error::DimensionMismatch {
                what: "code values vs support",
                expected: self.support.len(),
                found: self.values.len(),
            });
        }
        if let Some(&m) = self.support.iter().find(|&&m| m >= n_atoms) {
            return Err(Error::DimensionMismatch {
                what: "code atom index vs atoms",
                expected: n_atoms,
                found: m,
            });
        }
        check_finite("code values", self.values.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_checks_catch_bad_indices_and_lengths() {
        let code = SparseCode { support: vec![0, 3], values: vec![1.0, 2.0], residual_norm: 0.0 };
        assert!(code.check_against(4).is_ok());
        assert!(code.check_against(3).is_err());
        let ragged = SparseCode { support: vec![0], values: vec![1.0, 2.0], residual_norm: 0.0 };
        assert!(ragged.check_against(4).is_err());
        let nan = SparseCode { support: vec![0], values: vec![f64::NAN], residual_norm: 0.0 };
        assert!(matches!(nan.check_against(4), Err(Error::NonFinite { .. })));
    }

    #[test]
    fn dense_codes_sum_repeated_atoms_and_drop_out_of_range_ones() {
        let code = SparseCode { support: vec![1, 1, 5], values: vec![1.0, 2.0, 9.0], residual_norm: 0.0 };
        assert_eq!(code.to_dense(3).as_slice(), &[0.0, 3.0, 0.0]);
        let mut cleared = code.clone();
        cleared.clear();
        assert!(cleared.is_empty() && cleared.n_nonzero() == 0);
    }
}
