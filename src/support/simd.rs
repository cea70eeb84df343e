//! Hot loops compiled for the processor's wider vector instructions, chosen at run time.
//!
//! The crate's own loops are written so that the compiler vectorises them; by default it
//! may only use the instructions every x86-64 processor has (SSE2, two `f64` per
//! instruction). [`vectorized`] runs a closure in a copy compiled with AVX2 as well (four
//! per instruction) when the processor has it, through `pulp`'s runtime dispatch (which
//! holds the one `unsafe` call this needs). Floating-point results are the same on either
//! path: the operations and their order do not change, only how many run at once (Rust
//! never fuses a multiply and an add on its own).

/// `f` as an operation `pulp` can dispatch, inlined into the copy it compiles.
struct Inlined<F>(F);

impl<R, F: FnOnce() -> R> pulp::WithSimd for Inlined<F> {
    type Output = R;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> R {
        (self.0)()
    }
}

/// Runs `f` compiled for the widest vector instructions this processor supports (AVX2
/// and FMA on x86-64 when present; the baseline elsewhere). The functions `f` calls are
/// compiled that way only where they are inlined into it.
#[inline(always)]
pub(crate) fn vectorized<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(Inlined(f))
}

#[cfg(test)]
mod tests {
    use super::vectorized;
    use crate::linalg::{argmax_weighted_square, axpy, dot, dot4, norm2_and_dot};

    /// The crate's vectorisable kernels (four-lane sums, which the wide copy packs into
    /// one AVX2 register and the baseline into two SSE2 ones; multiplies followed by
    /// adds) give the same bits in both copies.
    #[test]
    fn vectorized_loops_give_the_baseline_results() {
        let column = |k: usize, n: usize| -> Vec<f64> {
            (0..n).map(|i| ((i * (2 * k + 3)) as f64 * 0.37).sin() * 10f64.powi(k as i32 % 5 - 2)).collect()
        };
        for n in [1, 7, 130, 1001] {
            let (a0, a1, a2, a3, b) = (column(0, n), column(1, n), column(2, n), column(3, n), column(4, n));
            let run = || {
                let mut y = b.clone();
                axpy(-0.3, &a0, &mut y);
                (
                    dot(&a0, &b),
                    dot4([&a0, &a1, &a2, &a3], &b),
                    norm2_and_dot(&a1, &b),
                    argmax_weighted_square(&a2, &a3, 0.0),
                    y,
                )
            };
            let (plain, wide) = (run(), vectorized(run));
            assert_eq!(plain.0.to_bits(), wide.0.to_bits(), "dot, n = {n}");
            assert!(plain.1.iter().zip(&wide.1).all(|(x, y)| x.to_bits() == y.to_bits()), "dot4, n = {n}");
            assert_eq!(
                (plain.2 .0.to_bits(), plain.2 .1.to_bits()),
                (wide.2 .0.to_bits(), wide.2 .1.to_bits())
            );
            assert_eq!(plain.3, wide.3, "argmax, n = {n}");
            assert!(plain.4.iter().zip(&wide.4).all(|(x, y)| x.to_bits() == y.to_bits()), "axpy, n = {n}");
        }
    }
}
