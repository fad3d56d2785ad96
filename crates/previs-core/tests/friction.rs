//! Friction (`previs_core::friction`) gives the same bits in every build of the round (portable,
//! AVX2, AVX-512), on 1, 2 and 8 threads, with and without profiling and for any skin; a zero
//! coefficient is the paper's model bit for bit; bad coefficients are refused.

use previs_core::{Model, ModelError, ModelSpec, Vec3, World};

/// A jittered lattice of 1,500 overlapping atoms at spacing 1.6 in two components (each
/// colliding with itself, with a gap, and with the other), a tenth held, bonds along rows, gravity.
fn spec(friction: Vec<(i64, i64, f64)>) -> ModelSpec {
    let n = 1500usize;
    let side = 12usize;
    let jitter = |i: usize, a: usize| ((i * 7919 + a * 104_729) % 1000) as f64 / 1000.0 - 0.5;
    let positions: Vec<Vec3> = (0..n)
        .map(|i| [0, 1, 2].map(|a| 1.6 * ((i / side.pow(a as u32)) % side) as f64 + 0.4 * jitter(i, a)))
        .collect();
    let velocities = (0..n).map(|i| [3, 4, 5].map(|a| 0.05 * jitter(i, a))).collect();
    ModelSpec {
        positions,
        velocities,
        tau: 0.02,
        bonds: (0..n as i64 - 1)
            .filter(|i| i % 4 != 3)
            .map(|i| [i, i + 1])
            .collect(),
        groups: (0..n as i64).map(|i| (i / 7) % 2).collect(),
        collide: vec![[0, 1]],
        self_collide: vec![(0, 2), (1, 3)],
        gravity: vec![[0.0, 0.0, -0.001]; n],
        held: (0..n).map(|i| i % 10 == 0).collect(),
        friction,
        ..Default::default()
    }
}

fn run(
    m: &Model,
    threads: usize,
    simd: bool,
    wide: bool,
    profiling: bool,
    skin: f64,
) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut w = World::new(m.clone(), Some(threads));
    w.set_simd(simd);
    w.set_wide(wide);
    w.set_profiling(profiling);
    w.set_skin(skin);
    w.step(40).unwrap();
    (w.positions().to_vec(), w.velocities().to_vec())
}

#[test]
fn friction_gives_the_same_bits_in_every_build_thread_count_and_skin() {
    let m = Model::new(&spec(vec![(0, 1, 0.4), (0, 0, 1.5), (1, 1, 0.05)])).unwrap();
    assert!(m.has_friction());
    let want = run(&m, 1, false, false, false, 1.0);
    let plain = run(&Model::new(&spec(vec![])).unwrap(), 1, false, false, false, 1.0);
    assert_ne!(want.1, plain.1, "friction acted");
    for (simd, wide) in [(true, true), (true, false), (false, false)] {
        for threads in [1, 2, 8] {
            let got = run(
                &m,
                threads,
                simd,
                wide,
                threads == 2,
                if threads == 8 { 0.3 } else { 1.0 },
            );
            assert!(got == want, "simd {simd} wide {wide} threads {threads}");
        }
    }
}

/// Friction on some pairs only, or lists longer than the round's 64 contact marks (a skin of 4),
/// takes the listed contacts' path: the same bits as the marks' path, in every build.
#[test]
fn listed_contacts_give_the_marks_bits() {
    for rules in [vec![(0, 1, 0.4), (0, 0, 1.5), (1, 1, 0.05)], vec![(0, 1, 0.4)]] {
        let m = Model::new(&spec(rules.clone())).unwrap();
        let want = run(&m, 1, false, false, false, 1.0);
        for (simd, wide) in [(true, true), (true, false), (false, false)] {
            for (threads, skin) in [(1, 4.0), (2, 4.0), (8, 0.5)] {
                let got = run(&m, threads, simd, wide, false, skin);
                assert!(
                    got == want,
                    "{rules:?} simd {simd} wide {wide} threads {threads} skin {skin}"
                );
            }
        }
    }
}

#[test]
fn zero_friction_is_the_papers_model_bit_for_bit() {
    let zero = Model::new(&spec(vec![(0, 1, 0.0), (1, 1, 0.0)])).unwrap();
    assert!(!zero.has_friction());
    let none = Model::new(&spec(vec![])).unwrap();
    assert!(run(&zero, 2, true, true, false, 1.0) == run(&none, 2, true, true, false, 1.0));
}

#[test]
fn bad_friction_is_refused_naming_the_rule() {
    let two = |friction| ModelSpec {
        positions: vec![[0.0; 3], [3.0, 0.0, 0.0]],
        tau: 0.1,
        groups: vec![0, 1],
        collide: vec![[0, 1]],
        friction,
        ..Default::default()
    };
    for mu in [-0.5, f64::NAN, f64::INFINITY] {
        let e = Model::new(&two(vec![(1, 0, mu)])).unwrap_err();
        assert!(
            matches!(
                e,
                ModelError::Friction {
                    row: 0,
                    a: 1,
                    b: 0,
                    ..
                }
            ),
            "{e}"
        );
    }
    let e = Model::new(&two(vec![(0, 1, 0.5), (1, 1, 0.5)])).unwrap_err();
    assert_eq!(e, ModelError::FrictionWithoutCollision { row: 1, a: 1, b: 1 });
    let e = Model::new(&two(vec![(0, 1, 0.5), (1, 0, 0.2)])).unwrap_err();
    assert_eq!(e, ModelError::FrictionTwice { row: 1, a: 1, b: 0 });
    let m = Model::new(&two(vec![(1, 0, 0.7)])).unwrap();
    assert_eq!(
        (m.friction(0, 1), m.friction(1, 0), m.friction(0, 0)),
        (0.7, 0.7, 0.0)
    );
}
