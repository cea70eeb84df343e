//! The allocation cap of the tests that hold the crate to a memory budget per input
//! (`tests/hostile.rs`, `tests/parser_mutations.rs`): a counting, limiting global
//! allocator (`cap`). The cap is process-wide, so a test binary that uses it runs its
//! capped work from one test.

use cap::Cap;
use std::alloc::System;
use std::panic::{catch_unwind, AssertUnwindSafe};

#[global_allocator]
static ALLOCATOR: Cap<System> = Cap::new(System, usize::MAX);

/// A reader may allocate this many bytes per input byte (and per 64 bytes for tiny
/// inputs), the bound the fuzz targets check too.
pub const BYTES_PER_INPUT_BYTE: usize = 64;

/// What a reader may allocate for an input of `len` bytes.
pub fn reader_budget(len: usize) -> usize {
    BYTES_PER_INPUT_BYTE * len.max(64)
}

/// Runs `job` under `catch_unwind` with at most `budget` bytes allocatable beyond what is
/// live when it starts; an allocation beyond that fails (a `try_reserve` becomes the
/// crate's error, any other allocation aborts the process).
pub fn capped<R>(budget: usize, job: impl FnOnce() -> R) -> std::thread::Result<R> {
    ALLOCATOR.set_limit(ALLOCATOR.allocated().saturating_add(budget)).unwrap();
    let outcome = catch_unwind(AssertUnwindSafe(job));
    lift();
    outcome
}

/// Lifts the cap inside a capped job (for work of its own that must not count).
pub fn lift() {
    ALLOCATOR.set_limit(usize::MAX).unwrap();
}
