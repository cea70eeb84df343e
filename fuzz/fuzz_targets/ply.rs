//! PLY reader: no panic, memory bounded per input byte, and what it reads survives a
//! write and a second read unchanged.
#![no_main]

use cloud_dictionary::io::{parse_ply, ply_bytes, PlyFormat};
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
    GLOBAL.reset_peak_memory();
    let read = parse_ply(data);
    let peak = GLOBAL.get_peak_memory();
    let budget = data.len().max(64);
    assert!(peak <= BYTES_PER_INPUT_BYTE * budget, "{peak} bytes for {} input bytes", data.len());
    report_worst(peak, budget);
    if let Ok(file) = read {
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let again = parse_ply(&ply_bytes(&file.points, format)).expect("a written file reads back");
            assert_eq!(again.points, file.points, "{format:?}");
        }
    }
});
