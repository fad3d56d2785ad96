//! The rounds allocate no memory once their buffers have grown to what the model needs: counted
//! by a global allocator that counts, on one thread and on pools of two and three, with the SIMD
//! builds and the portable one, for the benchmark's block on a floor (its list built once) and
//! its fluid (its list rebuilt as it spreads), both from `previs_core::workloads`, each without
//! friction and with it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use previs_core::workloads;
use previs_core::{Model, World};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed to the system allocator unchanged; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A workload's model (`previs_core::workloads`, as the benchmark builds it), with friction `mu`
/// on every pair of components that may collide when `mu > 0`.
fn model(mut w: workloads::Workload, mu: f64) -> Model {
    if mu > 0.0 {
        w.spec.friction = w.spec.collide.iter().map(|&[a, b]| (a, b, mu)).collect();
    }
    Model::new(&w.spec).expect("a valid workload")
}

/// Allocations made by rounds `2 ..= rounds` of `world`, replayed from round 0 after a first run
/// of the same rounds, and the list builds among those rounds: the first run grows the buffers to
/// what these rounds need (a fluid's lists and its far atoms grow while it spreads), and the first
/// round after `reset` finds again which atoms move (as after any state set from outside).
fn replayed(world: &mut World, rounds: u64) -> (usize, u64) {
    world.step(rounds).expect("sound");
    world.reset();
    world.step(1).expect("sound");
    let (before, built) = (ALLOCATIONS.load(Relaxed), world.neighbours().rebuilds);
    world.step(rounds - 1).expect("sound");
    (
        ALLOCATIONS.load(Relaxed) - before,
        world.neighbours().rebuilds - built,
    )
}

/// One test for both models: the counter is the whole process's, and the test harness allocates
/// as it reports a finished test, so no other test of this file may end while one counts. For
/// the same reason every world lives to the end (the threads of a dropped world's pool allocate
/// as they exit), and each has a moment for its pool's threads to set themselves up (which
/// allocates too) before its rounds.
#[test]
fn replayed_rounds_allocate_nothing() {
    let mut worlds = vec![];
    let cases = [(1, true), (2, true), (3, true), (2, false)];
    for (threads, simd, mu) in cases.into_iter().flat_map(|(t, s)| [(t, s, 0.0), (t, s, 0.5)]) {
        let mut w = World::new(model(workloads::block(10), mu), Some(threads));
        w.set_simd(simd);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let (n, _) = replayed(&mut w, 100);
        assert_eq!(
            n, 0,
            "a block on a floor, {threads} thread(s), SIMD {simd}, friction {mu}: {n} allocations in 99 rounds"
        );
        worlds.push(w);
        let mut w = World::new(model(workloads::fluid(14), mu), Some(threads));
        w.set_simd(simd);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let (n, built) = replayed(&mut w, 300);
        assert!(
            built >= 2,
            "the fluid's list was built only {built} times in the counted rounds"
        );
        assert_eq!(
            n, 0,
            "a fluid, {threads} thread(s), SIMD {simd}, friction {mu}: {n} allocations in 299 rounds (its list built {built} times in them)"
        );
        worlds.push(w);
    }
}
