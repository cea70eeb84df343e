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

    #[test]
    fn vectorized_loops_give_the_baseline_results() {
        let a: Vec<f64> = (0..1001).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..1001).map(|i| (i as f64 * 0.11).cos() / 3.0).collect();
        let sum = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + x * y);
        let (plain, wide) = (sum(&a, &b), vectorized(|| sum(&a, &b)));
        assert_eq!(plain.to_bits(), wide.to_bits());
    }
}
