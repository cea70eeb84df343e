//! Deterministic blocked parallel maps: the one place that knows the `parallel` feature.
//!
//! Work is cut into blocks whose boundaries depend only on the input size and a fixed
//! block size, never on the number of threads; blocks run in parallel (rayon) under the
//! `parallel` feature and in order without it, and results are gathered in block order.
//! So every sum formed per block and then combined in order is the same on any number of
//! threads.

use crate::error::Result;
use std::ops::Range;

/// Signals per block when coding or learning (a block is one task).
pub(crate) const SIGNAL_BLOCK: usize = 256;

/// Patches per block when extracting, coding or averaging patches.
pub(crate) const PATCH_BLOCK: usize = 4096;

/// The consecutive blocks of `0..n`, `block` long (the last may be shorter).
pub(crate) fn blocks(n: usize, block: usize) -> Vec<Range<usize>> {
    debug_assert!(block > 0);
    (0..n).step_by(block.max(1)).map(|start| start..(start + block).min(n)).collect()
}

/// `job` on every block of `0..n` (in parallel under `parallel`), results in block order.
pub(crate) fn map_blocks<R: Send>(
    n: usize,
    block: usize,
    job: impl Fn(Range<usize>) -> R + Sync + Send,
) -> Vec<R> {
    map(&blocks(n, block), |range| job(range.clone()))
}

/// `job` on every block of `0..n` (in parallel under `parallel`), each result handed to
/// `consume` in block order as soon as the blocks before it are done. Blocks run in waves
/// of twice the threads, so at most one wave's results are held at a time; the wave size
/// changes only the memory, never what `consume` sees. The first error stops the fold.
pub(crate) fn fold_blocks<R: Send>(
    n: usize,
    block: usize,
    job: impl Fn(Range<usize>) -> R + Sync + Send,
    mut consume: impl FnMut(R) -> Result<()>,
) -> Result<()> {
    #[cfg(feature = "parallel")]
    let wave = 2 * rayon::current_num_threads().max(1);
    #[cfg(not(feature = "parallel"))]
    let wave = 1;
    for ranges in blocks(n, block).chunks(wave) {
        for result in map(ranges, |range| job(range.clone())) {
            consume(result)?;
        }
    }
    Ok(())
}

/// `job` on every block of `0..n`, each block's items concatenated in order; the first
/// error (in block order) wins.
pub(crate) fn try_concat_blocks<R: Send>(
    n: usize,
    block: usize,
    job: impl Fn(Range<usize>) -> Result<Vec<R>> + Sync + Send,
) -> Result<Vec<R>> {
    try_concat_blocks_with(n, block, || (), |_, range| job(range))
}

/// [`try_concat_blocks`] with a per-task scratch made by `init` ([`map_with`]): blocks
/// reuse one task's buffers instead of allocating their own. The scratch must not carry
/// information from one block to the next.
pub(crate) fn try_concat_blocks_with<S, R: Send>(
    n: usize,
    block: usize,
    init: impl Fn() -> S + Sync + Send,
    job: impl Fn(&mut S, Range<usize>) -> Result<Vec<R>> + Sync + Send,
) -> Result<Vec<R>> {
    let mut out = Vec::with_capacity(n);
    for part in map_with(&blocks(n, block), init, |scratch, range| job(scratch, range.clone())) {
        out.extend(part?);
    }
    Ok(out)
}

/// `job` on every item (in parallel under `parallel`), results in item order.
pub(crate) fn map<I: Sync, R: Send>(items: &[I], job: impl Fn(&I) -> R + Sync + Send) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter().map(job).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        items.iter().map(job).collect()
    }
}

/// `job` on every index of `0..n` (in parallel under `parallel`), results in index order.
pub(crate) fn map_indices<R: Send>(n: usize, job: impl Fn(usize) -> R + Sync + Send) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..n).into_par_iter().map(job).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        (0..n).map(job).collect()
    }
}

/// `job` on every item, mutably (in parallel under `parallel`), results in item order.
pub(crate) fn map_mut<I: Send, R: Send>(items: &mut [I], job: impl Fn(&mut I) -> R + Sync + Send) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter_mut().map(job).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        items.iter_mut().map(job).collect()
    }
}

/// `job` on every item with a per-task scratch made by `init` (rayon's `map_init`; one
/// scratch in all without `parallel`), results in item order. The scratch must not carry
/// information from one item to the next, or results would depend on scheduling.
pub(crate) fn map_with<I: Sync, S, R: Send>(
    items: &[I],
    init: impl Fn() -> S + Sync + Send,
    job: impl Fn(&mut S, &I) -> R + Sync + Send,
) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter().map_init(init, job).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        let mut scratch = init();
        items.iter().map(|item| job(&mut scratch, item)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_cover_the_range_in_order() {
        assert_eq!(blocks(10, 4), vec![0..4, 4..8, 8..10]);
        assert!(blocks(0, 4).is_empty());
        let out = try_concat_blocks(1000, 256, |r| Ok(r.collect())).unwrap();
        assert_eq!(out, (0..1000).collect::<Vec<usize>>());
        let with = try_concat_blocks_with(1000, 256, Vec::new, |buffer: &mut Vec<usize>, r| {
            buffer.clear();
            buffer.extend(r);
            Ok(buffer.clone())
        });
        assert_eq!(with.unwrap(), out);
    }

    #[test]
    fn folded_blocks_arrive_in_order_and_stop_at_an_error() {
        let mut seen = Vec::new();
        fold_blocks(
            1000,
            64,
            |r| r.start,
            |s| {
                seen.push(s);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(seen, (0..1000).step_by(64).collect::<Vec<_>>());
        let mut count = 0;
        let stopped = fold_blocks(
            1000,
            64,
            |r| r.start,
            |s| {
                count += 1;
                if s >= 128 {
                    Err(crate::Error::Empty { what: "block" })
                } else {
                    Ok(())
                }
            },
        );
        assert!(stopped.is_err() && count == 3);
    }

    #[test]
    fn the_first_failing_block_is_reported() {
        let out: Result<Vec<usize>> = try_concat_blocks(100, 10, |r| {
            if r.start >= 30 {
                Err(crate::Error::Empty { what: "block" })
            } else {
                Ok(r.collect())
            }
        });
        assert!(out.is_err());
    }

    #[test]
    fn maps_keep_item_order() {
        let items: Vec<usize> = (0..500).collect();
        assert_eq!(map(&items, |&i| 2 * i), items.iter().map(|i| 2 * i).collect::<Vec<_>>());
        let with = map_with(&items, Vec::<usize>::new, |scratch, &i| {
            scratch.clear();
            scratch.push(i);
            scratch[0] + 1
        });
        assert_eq!(with, (1..501).collect::<Vec<_>>());
        let mut halves = items.clone();
        assert_eq!(map_mut(&mut halves, |i| std::mem::replace(i, *i / 2)), items);
        assert!(halves.iter().enumerate().all(|(k, &h)| h == k / 2));
    }
}
