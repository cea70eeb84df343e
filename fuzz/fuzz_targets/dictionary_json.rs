//! Dictionary JSON: no panic, memory bounded per input byte, and a dictionary that loads
//! is usable (sampled at a point) and survives a save and a second load unchanged.
#![no_main]

use cloud_dictionary::basis::AnyBasis;
use cloud_dictionary::nalgebra::Point2;
use cloud_dictionary::{BasisDictionary, ContinuousDictionary};
use libfuzzer_sys::fuzz_target;
use peakmem_alloc::{PeakMemAlloc, PeakMemAllocTrait, INSTRUMENTED_SYSTEM};
use std::alloc::System;
use std::sync::atomic::{AtomicUsize, Ordering};

#[global_allocator]
static GLOBAL: &PeakMemAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Bytes the reader may allocate per input byte (and per 64 bytes for tiny inputs).
const BYTES_PER_INPUT_BYTE: usize = 64;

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

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    GLOBAL.reset_peak_memory();
    let read = BasisDictionary::<f64, AnyBasis>::from_json(text);
    let peak = GLOBAL.get_peak_memory();
    let budget = data.len().max(64);
    assert!(peak <= BYTES_PER_INPUT_BYTE * budget, "{peak} bytes for {} input bytes", data.len());
    report_worst(peak, budget);
    if let Ok(dictionary) = read {
        let atoms = dictionary.sample(&[Point2::new(0.25, -0.5)]).expect("a loaded dictionary samples");
        assert!(atoms.iter().all(|x| x.is_finite()));
        let again = BasisDictionary::<f64, AnyBasis>::from_json(&dictionary.to_json()).expect("reads back");
        assert_eq!(again.coefficients(), dictionary.coefficients());
    }
});
