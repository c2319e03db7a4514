//! Independent fits on every core. The identification's candidates (the
//! delays of the coarse grid, the lower order's delays) do not depend on
//! one another; each result lands at its candidate's index, so what comes
//! out does not depend on the number of cores or on which finished first.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

/// `f` of each item, in the items' order, computed on up to `threads`
/// threads. `done(k, n)` is called on the calling thread as results come
/// in (k of n so far), for a progress line. Without a second thread
/// (`threads` 1, or the system refuses one) the items are computed here,
/// in order.
pub fn map_in_order<T, R, F>(
    items: &[T],
    threads: usize,
    f: F,
    done: &mut dyn FnMut(usize, usize),
) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> R + Sync,
{
    let n = items.len();
    let workers = threads.min(n);
    if workers <= 1 {
        return sequential(items, &f, done);
    }
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<R>> = (0..n).map(|_| None).collect();
    let spawned = std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel::<(usize, R)>();
        let mut spawned = 0;
        for _ in 0..workers {
            let tx = tx.clone();
            let (next, f) = (&next, &f);
            let work = move || loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(k) else { return };
                if tx.send((k, f(item))).is_err() {
                    return;
                }
            };
            if std::thread::Builder::new().spawn_scoped(s, work).is_ok() {
                spawned += 1;
            }
        }
        drop(tx);
        if spawned > 0 {
            let mut count = 0;
            // Ends when every worker has dropped its sender.
            for (k, r) in rx {
                out[k] = Some(r);
                count += 1;
                done(count, n);
            }
        }
        spawned
    });
    if spawned == 0 {
        return sequential(items, &f, done);
    }
    // Every index was taken by a worker that sent its result (a worker
    // only stops when the items are exhausted, and one that panicked has
    // ended the scope above with its panic); should one still be missing,
    // it is computed here, so that the results never shift against the
    // items.
    out.into_iter()
        .zip(items)
        .map(|(r, item)| r.unwrap_or_else(|| f(item)))
        .collect()
}

fn sequential<T, R>(
    items: &[T],
    f: &dyn Fn(&T) -> R,
    done: &mut dyn FnMut(usize, usize),
) -> Vec<R> {
    let n = items.len();
    items
        .iter()
        .enumerate()
        .map(|(k, item)| {
            let r = f(item);
            done(k + 1, n);
            r
        })
        .collect()
}

/// The threads to use: the cores the system offers, 1 if it cannot say.
pub fn available_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_the_items_order_whatever_the_threads() {
        let items: Vec<u64> = (0..200).collect();
        // Uneven work, so the threads finish out of order.
        let f = |x: &u64| (0..(x % 7) * 1000).fold(*x, |a, b| a.wrapping_mul(31).wrapping_add(b));
        let one = map_in_order(&items, 1, f, &mut |_, _| {});
        for threads in [2, 3, 8, 500] {
            let mut calls = Vec::new();
            let many = map_in_order(&items, threads, f, &mut |k, n| calls.push((k, n)));
            assert_eq!(many, one, "{threads} threads");
            // Progress counts up to the whole, once per item.
            assert_eq!(calls.len(), 200);
            assert_eq!(calls.last(), Some(&(200, 200)));
            assert!(calls.windows(2).all(|w| w[1].0 == w[0].0 + 1));
        }
        assert_eq!(one[3], f(&3));
    }

    #[test]
    fn no_items_no_calls() {
        let mut calls = 0;
        let out: Vec<u8> = map_in_order(&[] as &[u8], 4, |x| *x, &mut |_, _| calls += 1);
        assert!(out.is_empty());
        assert_eq!(calls, 0);
    }
}
