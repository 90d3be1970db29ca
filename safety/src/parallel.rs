//! Start-up work spread over the machine's cores.

use std::sync::atomic::{AtomicUsize, Ordering};

/// `f` of every item, in the items' order, on up to `std::thread::available_parallelism`
/// threads. Each thread takes the next item when it finishes one, so items of very different
/// cost (a link pair over one joint beside one over three) still keep every thread busy. The
/// result does not depend on the number of threads.
pub(crate) fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else {
                            return mine;
                        };
                        mine.push((i, f(item)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| match w.join() {
                Ok(v) => v,
                Err(panic) => std::panic::resume_unwind(panic),
            })
            .collect()
    });
    done.sort_unstable_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uneven work, so that the threads finish out of order.
    fn work(i: usize) -> u64 {
        (0..(i % 7) * 1000).fold(i as u64, |a, k| a.wrapping_mul(31).wrapping_add(k as u64))
    }

    #[test]
    fn every_item_is_mapped_once_in_order() {
        for n in [0usize, 1, 2, 3, 17, 1000] {
            let items: Vec<usize> = (0..n).collect();
            let calls = AtomicUsize::new(0);
            let out = par_map(&items, |&i| {
                calls.fetch_add(1, Ordering::Relaxed);
                work(i)
            });
            let expected: Vec<u64> = items.iter().map(|&i| work(i)).collect();
            assert_eq!(out, expected);
            assert_eq!(calls.load(Ordering::Relaxed), n);
        }
    }
}
