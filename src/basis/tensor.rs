//! Shared machinery of the tensor-product families (cosines, Legendre): a `K x K` set of
//! products `f_k(u) g_j(v)` listed in graded order.

use crate::error::{Error, Result};
use crate::Real;

/// Largest `K` a tensor family accepts (so `N <= 1024`); 1-D tables live on the stack.
pub(crate) const MAX_ORDER: usize = 32;

/// The `K x K` index pairs `(k, j)` in graded order: by total order `k + j`, then by `j`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct GradedPairs {
    order: usize,
    pairs: Vec<(usize, usize)>,
}

impl GradedPairs {
    /// Validates `order` (`1..=MAX_ORDER`) and lists the pairs.
    pub(crate) fn new(order: usize) -> Result<Self> {
        if order == 0 || order > MAX_ORDER {
            return Err(Error::InvalidParameter {
                name: "order",
                reason: "must be in 1..=32",
            });
        }
        let mut pairs: Vec<(usize, usize)> = (0..order)
            .flat_map(|k| (0..order).map(move |j| (k, j)))
            .collect();
        pairs.sort_by_key(|&(k, j)| (k + j, j));
        Ok(Self { order, pairs })
    }

    pub(crate) fn order(&self) -> usize {
        self.order
    }

    pub(crate) fn len(&self) -> usize {
        self.pairs.len()
    }

    pub(crate) fn get(&self, index: usize) -> Option<(usize, usize)> {
        self.pairs.get(index).copied()
    }

    /// Writes `fu[k] * fv[j]` for every listed pair, at `out[index * stride]`.
    #[inline]
    pub(crate) fn write_products<T: Real>(&self, fu: &[T], fv: &[T], out: &mut [T], stride: usize) {
        for (index, &(k, j)) in self.pairs.iter().enumerate() {
            out[index * stride] = fu[k] * fv[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graded_order_starts_with_low_frequencies() {
        let p = GradedPairs::new(3).unwrap();
        let first: Vec<_> = (0..4).map(|i| p.get(i).unwrap()).collect();
        assert_eq!(first, vec![(0, 0), (1, 0), (0, 1), (2, 0)]);
        assert_eq!(p.len(), 9);
        assert!(GradedPairs::new(0).is_err());
        assert!(GradedPairs::new(33).is_err());
    }
}
