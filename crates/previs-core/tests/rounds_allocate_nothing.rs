//! The rounds allocate no memory once their buffers have grown to what the model needs (the
//! issue's "no allocation inside a round"): counted by a global allocator that counts, on one
//! thread and on pools of two and three, with the SIMD builds and the portable one, for a block on
//! a floor (its list built once) and for a released fluid (its list rebuilt every few rounds), each
//! without friction and with it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use previs_core::{Model, ModelSpec, Vec3, World};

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

/// A cube of `n^3` bonded atoms (every pair closer than 2) resting on a held floor, with damping
/// and gravity: the benchmark's block-N, small.
fn block(n: usize, mu: f64) -> Model {
    let mut positions: Vec<Vec3> = vec![];
    for c in 0..n {
        for b in 0..n {
            for a in 0..n {
                positions.push([a as f64, b as f64, c as f64]);
            }
        }
    }
    let free = positions.len();
    let mut bonds = vec![];
    for i in 0..free {
        for k in i + 1..free {
            let d: f64 = (0..3).map(|x| (positions[k][x] - positions[i][x]).powi(2)).sum();
            if d < 4.0 {
                bonds.push([i as i64, k as i64]);
            }
        }
    }
    for b in 0..n + 4 {
        for a in 0..n + 4 {
            positions.push([a as f64 - 2.0, b as f64 - 2.0, -2.0]);
        }
    }
    let all = positions.len();
    Model::new(&ModelSpec {
        positions,
        tau: 0.02,
        bonds,
        groups: (0..all).map(|i| (i >= free) as i64).collect(),
        collide: vec![[0, 1]],
        damping: (0..all).map(|i| if i < free { 0.01 } else { 0.0 }).collect(),
        gravity: (0..all)
            .map(|i| if i < free { [0.0, 0.0, -0.001] } else { [0.0; 3] })
            .collect(),
        held: (0..all).map(|i| i >= free).collect(),
        friction: if mu > 0.0 { vec![(0, 1, mu)] } else { vec![] },
        ..Default::default()
    })
    .expect("a valid block")
}

/// `n^3` unbonded atoms at spacing 1.9 with scattered offsets and velocities, all colliding: the
/// benchmark's fluid-N, small; it expands into a gas whose list is rebuilt every few rounds.
fn fluid(n: usize, mu: f64) -> Model {
    let jitter = |i: usize, axis: usize| {
        (i as f64 * 0.618_033_988_749_895 + axis as f64 * 0.414_213_562_373_095).fract() - 0.5
    };
    let (mut positions, mut velocities) = (vec![], vec![]);
    for c in 0..n {
        for b in 0..n {
            for a in 0..n {
                let i = positions.len();
                let at = [a, b, c];
                positions.push([0, 1, 2].map(|x| 1.9 * at[x] as f64 + 0.1 * jitter(i, x)));
                velocities.push([0, 1, 2].map(|x| 0.6 * jitter(3 * i + 1, x + 3)));
            }
        }
    }
    Model::new(&ModelSpec {
        positions,
        velocities,
        tau: 0.05,
        collide: vec![[0, 0]],
        friction: if mu > 0.0 { vec![(0, 0, mu)] } else { vec![] },
        ..Default::default()
    })
    .expect("a valid fluid")
}

/// Allocations made by rounds `2 ..= rounds` of `world`, replayed from round 0 after a first run
/// of the same rounds: that run grows the buffers to what these rounds need (a fluid's lists and
/// its far atoms grow while it spreads), and the first round after `reset` finds again which atoms
/// move (as after any state set from outside).
fn replayed(world: &mut World, rounds: u64) -> usize {
    world.step(rounds).expect("sound");
    world.reset();
    world.step(1).expect("sound");
    let before = ALLOCATIONS.load(Relaxed);
    world.step(rounds - 1).expect("sound");
    ALLOCATIONS.load(Relaxed) - before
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
        let mut w = World::new(block(10, mu), Some(threads));
        w.set_simd(simd);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let n = replayed(&mut w, 100);
        assert_eq!(
            n, 0,
            "a block on a floor, {threads} thread(s), SIMD {simd}, friction {mu}: {n} allocations in 99 rounds"
        );
        worlds.push(w);
        let mut w = World::new(fluid(14, mu), Some(threads));
        w.set_simd(simd);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let n = replayed(&mut w, 100);
        let built = w.neighbours().rebuilds;
        assert!(
            built >= 2 * 10,
            "the fluid's list was built only {built} times in two runs"
        );
        assert_eq!(
            n, 0,
            "a fluid, {threads} thread(s), SIMD {simd}, friction {mu}: {n} allocations in 99 rounds (its list built {built} times in both runs)"
        );
        worlds.push(w);
    }
}
