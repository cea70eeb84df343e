//! The memory bound every fuzz target checks: a read may allocate at most 64 bytes per
//! input byte (per 64 bytes for tiny inputs), counted by a peak-allocation counter
//! (`peakmem-alloc`); each new worst ratio is printed.

use peakmem_alloc::{PeakMemAlloc, PeakMemAllocTrait, INSTRUMENTED_SYSTEM};
use std::alloc::System;
use std::sync::atomic::{AtomicUsize, Ordering};

#[global_allocator]
static GLOBAL: &PeakMemAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Bytes a read may allocate per input byte.
const BYTES_PER_INPUT_BYTE: usize = 64;

/// Runs `read` on an input of `len` bytes and panics (a libFuzzer crash) if it allocated
/// more than its budget at its peak.
pub fn within_budget<R>(len: usize, read: impl FnOnce() -> R) -> R {
    GLOBAL.reset_peak_memory();
    let out = read();
    let peak = GLOBAL.get_peak_memory();
    let budget = len.max(64);
    assert!(peak <= BYTES_PER_INPUT_BYTE * budget, "{peak} bytes for {len} input bytes");
    report_worst(peak, budget);
    out
}

/// Prints each new worst ratio of bytes allocated to the input's budget, `max(len, 64)`.
fn report_worst(peak: usize, budget: usize) {
    static WORST: AtomicUsize = AtomicUsize::new(0);
    let ratio = peak * 100 / budget;
    if ratio > WORST.fetch_max(ratio, Ordering::Relaxed) {
        eprintln!(
            "worst so far: {peak} bytes allocated for an input budget of {budget} bytes ({:.2} per byte)",
            ratio as f64 / 100.0
        );
    }
}
