//! The world's unit tests.

use super::*;
use crate::model::ModelSpec;

/// A jittered lattice of `n` atoms in two components that collide, bonded to lattice neighbours.
fn spec(n: usize) -> ModelSpec {
    let side = (n as f64).cbrt().ceil() as usize;
    let mut u = crate::testing::uniform(99);
    let mut r = || u() - 0.5;
    let positions: Vec<Vec3> = (0..n)
        .map(|i| {
            let (a, b, c) = (i % side, (i / side) % side, i / (side * side));
            [
                1.7 * a as f64 + 0.2 * r(),
                1.7 * b as f64 + 0.2 * r(),
                1.7 * c as f64 + 0.2 * r(),
            ]
        })
        .collect();
    let velocities = (0..n).map(|_| [0.1 * r(), 0.1 * r(), 0.1 * r()]).collect();
    let bonds = (0..n as i64 - 1)
        .filter(|i| i % 3 != 0)
        .map(|i| [i, i + 1])
        .collect();
    ModelSpec {
        positions,
        velocities,
        tau: 0.01,
        bonds,
        groups: (0..n as i64).map(|i| i % 2).collect(),
        collide: vec![[0, 1]],
        self_collide: vec![(1, 2)],
        damping: (0..n).map(|i| if i % 5 == 0 { 0.02 } else { 0.0 }).collect(),
        gravity: vec![[0.0, 0.0, -0.001]; n],
        held: (0..n).map(|i| i % 17 == 0).collect(),
        ..Default::default()
    }
}

#[test]
fn step_until_returns_soon_after_its_deadline_and_otherwise_does_every_round() {
    let jitter = |i: usize, a: usize| ((i * 7 + a * 13) % 101) as f64 * 0.003;
    for (side, threads) in [(6usize, None), (6, Some(1)), (12, Some(2)), (12, None)] {
        let positions = (0..side * side * side)
            .map(|i| [0, 1, 2].map(|a| 1.9 * ((i / side.pow(a as u32)) % side) as f64 + jitter(i, a)))
            .collect();
        let m = Model::new(&ModelSpec {
            positions,
            tau: 0.05,
            collide: vec![[0, 0]],
            ..Default::default()
        })
        .unwrap();
        let mut w = World::new(m, threads);
        let past = Some(Instant::now());
        let done = w.step_until(1000, past).unwrap();
        let most = if side * side * side < PARALLEL_MIN_ATOMS {
            DEADLINE_EVERY
        } else {
            1
        };
        assert!((1..=most).contains(&done), "{side} {threads:?}: {done} rounds");
        assert_eq!(w.round(), done);
        assert_eq!(w.step_until(30, None).unwrap(), 30);
        assert_eq!(w.round(), done + 30);
    }
}

#[test]
fn models_under_two_blocks_run_on_one_thread() {
    assert_eq!(default_threads(2 * CHUNK - 1), 1);
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(default_threads(2 * CHUNK), all);
}

#[test]
fn thread_count_determinism() {
    let m = Model::new(&spec(6000)).unwrap();
    let run = |threads| {
        let mut w = World::new(m.clone(), Some(threads));
        w.step(30).unwrap();
        (w.positions().to_vec(), w.velocities().to_vec())
    };
    let one = run(1);
    assert_eq!(run(2), one);
    assert_eq!(run(8), one);
}

#[test]
fn held_atoms_keep_their_velocity() {
    let m = Model::new(&spec(300)).unwrap();
    let mut w = World::new(m.clone(), None);
    w.add_impulse(0, [1.0, 2.0, 3.0]);
    w.step(100).unwrap();
    for i in (0..300).filter(|i| i % 17 == 0) {
        assert_eq!(w.velocities()[i], m.initial_velocities()[i]);
    }
}

#[test]
fn runaway_keeps_last_good_round() {
    let mut s = spec(50);
    s.tau = 5.0;
    let mut w = World::new(Model::new(&s).unwrap(), None);
    let err = w.step(100_000).unwrap_err();
    let RunError::Runaway { round, ref atoms, .. } = err;
    assert_eq!(w.round(), round - 1);
    assert!(!atoms.is_empty());
    assert!(w.positions().iter().flatten().all(|x| x.is_finite()));
}

#[test]
fn replaced_bonds_take_effect_and_are_checked() {
    let m = Model::new(&spec(40)).unwrap();
    let mut w = World::new(m, None);
    assert!(w.set_bonds(&[[3, 3]], None).is_err());
    w.set_bonds(&[[0, 39], [1, 2]], Some(&[1.0, 1.7])).unwrap();
    assert_eq!(w.model().n_bonds(), 2);
    assert_eq!(w.model().bonds()[0], [0, 39]);
    w.step(10).unwrap();
}
