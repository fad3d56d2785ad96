//! Work shared by a pool's threads by spans: each thread takes the same span of the blocks in
//! every round and in every list build, then helps with what is left of the others' spans.
//!
//! Thread `k` of `t` takes the units of its own span, `[k units / t, (k + 1) units / t)`, first,
//! in order, and then claims what is left of the other spans a piece at a time from an atomic
//! counter per span. Against a rayon split of the range this does two things:
//! - **balance**: once a rayon split has run out of splits, the halves stay with the threads
//!   that took them, so a thread whose half costs more (a block's bottom layer against its
//!   floor, atoms that collide more) or whose core runs slower (a virtual machine's cores can
//!   run one kernel at different speeds) finishes last while the other waits; here the other
//!   takes the last blocks of the busy span. A thread held up by the machine's load gets help
//!   the same way.
//! - **the same blocks in the round and in the list build**: the rounds and the builds use the
//!   same spans, so on a quiet machine the thread that reads a block's list built it (a split
//!   of the build's tasks of its own would tie nothing to the thread that reads them).
//!
//! On a quiet machine each thread computes the same blocks in every round (as a rayon split
//! does, nearly always), and the results never depend on which thread computes what: every
//! reduction merged this way is order-independent.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use rayon::prelude::*;

/// A slice whose disjoint ranges are handed to different threads, each range to one.
pub struct Disjoint<'a, T> {
    ptr: *mut T,
    len: usize,
    _slice: PhantomData<&'a mut [T]>,
}

// SAFETY: only disjoint ranges are handed out (the caller of `range` guarantees it), and `T` is
// sent to other threads through them.
unsafe impl<T: Send> Sync for Disjoint<'_, T> {}

impl<'a, T> Disjoint<'a, T> {
    pub fn new(slice: &'a mut [T]) -> Self {
        Disjoint {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            _slice: PhantomData,
        }
    }

    /// Elements `start..end.min(len)`.
    ///
    /// # Safety
    /// No two ranges alive at once may overlap.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn range(&self, start: usize, end: usize) -> &'a mut [T] {
        let end = end.min(self.len);
        assert!(start <= end, "range {start}..{end} of {}", self.len);
        // SAFETY: in bounds (above); disjoint by the caller's guarantee.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(start), end - start) }
    }
}

/// A counter on a cache line of its own.
#[repr(align(128))]
struct Next(AtomicUsize);

/// Pools of up to this many threads keep [`by_spans`]' counters on the stack (8 KiB).
const ON_STACK: usize = 64;

/// `f(start, end)` over `[0, units)` in pieces of at most `piece` units that never cross a span,
/// each unit exactly once, on the threads of `pool` (see the module's text); the pieces' results
/// merged by `merge` (which must not depend on the order) from `R::default()`.
pub fn by_spans<R, F, M>(pool: &rayon::ThreadPool, units: usize, piece: usize, f: F, merge: M) -> R
where
    R: Default + Send,
    F: Fn(usize, usize) -> R + Sync,
    M: Fn(R, R) -> R + Sync,
{
    let t = pool.current_num_threads().max(1);
    let piece = piece.max(1);
    let span = |k: usize| (k * units / t, (k + 1) * units / t);
    // The counters live on the caller's stack (it waits in `install` until every task is done),
    // so a round allocates nothing; only a pool of more than `ON_STACK` threads allocates them.
    let mut on_stack: [Next; ON_STACK] = std::array::from_fn(|_| Next(AtomicUsize::new(0)));
    let on_heap: Vec<Next>;
    let next: &[Next] = if t <= ON_STACK {
        for (k, n) in on_stack[..t].iter_mut().enumerate() {
            *n.0.get_mut() = span(k).0;
        }
        &on_stack[..t]
    } else {
        on_heap = (0..t).map(|k| Next(AtomicUsize::new(span(k).0))).collect();
        &on_heap
    };
    // One task a thread, however the pool spreads them: a task that finds its own thread's span
    // taken helps the others, and one that finds nothing left returns at once.
    let task = |_| {
        let own = rayon::current_thread_index().unwrap_or(0) % t;
        let mut out = R::default();
        for j in (0..t).map(|o| (own + o) % t) {
            let end = span(j).1;
            loop {
                let start = next[j].0.fetch_add(piece, Relaxed);
                if start >= end {
                    break;
                }
                out = merge(out, f(start, (start + piece).min(end)));
            }
        }
        out
    };
    pool.install(|| {
        (0..t)
            .into_par_iter()
            .with_max_len(1)
            .map(task)
            .reduce(R::default, &merge)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn every_unit_once_in_pieces_within_spans() {
        for threads in [1, 2, 3, 8] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for units in [0, 1, 2, 7, 21, 100] {
                for piece in [1, 3, 128] {
                    let mut seen = vec![0u32; units];
                    let cells = Disjoint::new(&mut seen);
                    let pieces = Mutex::new(vec![]);
                    let n = by_spans(
                        &pool,
                        units,
                        piece,
                        |s, e| {
                            // SAFETY: by_spans hands out disjoint pieces.
                            for x in unsafe { cells.range(s, e) } {
                                *x += 1;
                            }
                            pieces.lock().unwrap().push((s, e));
                            e - s
                        },
                        |a, b| a + b,
                    );
                    assert_eq!(n, units);
                    assert!(seen.iter().all(|&x| x == 1), "{threads} {units} {piece}");
                    let spans: Vec<_> = (0..threads)
                        .map(|k| (k * units / threads, (k + 1) * units / threads))
                        .collect();
                    for (s, e) in pieces.into_inner().unwrap() {
                        assert!(e - s <= piece && e > s);
                        assert!(spans.iter().any(|&(a, b)| a <= s && e <= b));
                    }
                }
            }
        }
    }

    #[test]
    fn a_held_up_thread_gets_help() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let done = Mutex::new(vec![]);
        by_spans(
            &pool,
            10,
            1,
            |s, _| {
                if s == 0 {
                    // Span 0's first unit: the thread that takes it is held up, and the other
                    // finishes its own span, then takes the rest of this one.
                    std::thread::sleep(std::time::Duration::from_millis(200));
                }
                done.lock().unwrap().push((s, rayon::current_thread_index()));
            },
            |_, _| (),
        );
        let done = done.into_inner().unwrap();
        assert_eq!(done.len(), 10);
        let slow = done.iter().find(|d| d.0 == 0).unwrap().1;
        let helped = done.iter().filter(|d| d.0 < 5 && d.1 != slow).count();
        assert!(helped >= 3, "{done:?}");
    }
}
