//! The fast round against a brute-force one written here from docs/model.md: O(n^2) collision search,
//! the same sums in the same order. The engine's results must be bit-identical to it for every
//! skin, thread count, SIMD choice and with profiling on, and its neighbour lists must hold exactly
//! the pairs a brute-force search finds.

use previs_core::{Model, ModelSpec, Neighbours, Vec3, World};

fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A busy model: a loose cloud in two components (one with a gap rule), bonds within each, a
/// held floor component at rest, damping, gravity, velocities that make the list rebuild often.
/// `FREE` is not a multiple of 4, so one row of four atoms (see the AVX2 round) mixes free and held
/// atoms, and the last row is not full.
fn busy_spec() -> ModelSpec {
    const FREE: usize = 302;
    let mut r = rng(7);
    let mut pos = vec![];
    let mut vel = vec![];
    let mut groups = vec![];
    for i in 0..FREE {
        pos.push([r() * 14.0, r() * 14.0, r() * 6.0 + 1.0]);
        vel.push([r() * 0.6 - 0.3, r() * 0.6 - 0.3, r() * 0.6 - 0.3]);
        groups.push(if i < FREE / 2 { 0 } else { 1 });
    }
    for y in 0..8 {
        for x in 0..8 {
            pos.push([2.0 * x as f64, 2.0 * y as f64, -1.0]);
            vel.push([0.0; 3]);
            groups.push(2);
        }
    }
    let n = pos.len();
    let mut bonds = vec![];
    for i in 0..FREE {
        for k in i + 1..FREE {
            let same = (i < FREE / 2) == (k < FREE / 2);
            let d: f64 = (0..3).map(|a| (pos[k][a] - pos[i][a]).powi(2)).sum();
            if same && d < 2.5 * 2.5 && r() < 0.5 {
                bonds.push([i as i64, k as i64]);
            }
        }
    }
    let held = (0..n).map(|i| i >= FREE).collect();
    let damping = (0..n).map(|i| if i % 3 == 0 { 0.02 } else { 0.0 }).collect();
    let gravity = (0..n)
        .map(|i| if i < FREE { [0.0, 0.0, -0.003] } else { [0.0; 3] })
        .collect();
    ModelSpec {
        positions: pos,
        velocities: vel,
        tau: 0.05,
        bonds,
        groups,
        collide: vec![[0, 0], [0, 1], [0, 2], [1, 2]],
        self_collide: vec![(1, 3)],
        damping,
        gravity,
        held,
        ..Default::default()
    }
}

fn busy_model() -> Model {
    Model::new(&busy_spec()).unwrap()
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `|d|^2` with the fused multiply-adds the engine documents: `dz dz + (dy dy + dx dx)`, each
/// addition fused with its product.
fn len2(d: Vec3) -> f64 {
    d[2].mul_add(d[2], d[1].mul_add(d[1], d[0] * d[0]))
}

/// One round by brute force, in the engine's documented summation order, each term `f d` added
/// by a fused multiply-add.
fn brute_round(m: &Model, pos: &[Vec3], vel: &[Vec3]) -> (Vec<Vec3>, Vec<Vec3>) {
    let n = pos.len();
    let mut partners: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
    for (&[i, k], &r) in m.bonds().iter().zip(m.desired()) {
        partners[i as usize].push((k as usize, r * r));
        partners[k as usize].push((i as usize, r * r));
    }
    let (mut pn, mut vn) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    for i in 0..n {
        let v = if m.held()[i] {
            vel[i]
        } else {
            let g = m.gravity()[i];
            let damp = m.damping()[i];
            let mut j = g;
            if damp != 0.0 {
                j = [
                    j[0] - damp * vel[i][0],
                    j[1] - damp * vel[i][1],
                    j[2] - damp * vel[i][2],
                ];
            }
            let mut p = partners[i].clone();
            p.sort_by_key(|e| e.0);
            let (mut ax, mut ay, mut az) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
            let full = p.len() / 4 * 4;
            for (b, &(k, r2)) in p.iter().enumerate() {
                let l = if b < full { b % 4 } else { b - full };
                let d = sub(pos[k], pos[i]);
                let f = 1.0 - r2 / len2(d);
                ax[l] = f.mul_add(d[0], ax[l]);
                ay[l] = f.mul_add(d[1], ay[l]);
                az[l] = f.mul_add(d[2], az[l]);
            }
            let s = |a: [f64; 4]| (a[0] + a[1]) + (a[2] + a[3]);
            j = [j[0] + s(ax), j[1] + s(ay), j[2] + s(az)];
            let mut c = [0.0; 3];
            for k in 0..n {
                if k != i && m.may_collide(i, k) {
                    let d = sub(pos[k], pos[i]);
                    let s2 = len2(d);
                    if s2 < 4.0 {
                        let f = 1.0 - 4.0 / s2;
                        c = [
                            f.mul_add(d[0], c[0]),
                            f.mul_add(d[1], c[1]),
                            f.mul_add(d[2], c[2]),
                        ];
                    }
                }
            }
            j = [j[0] + c[0], j[1] + c[1], j[2] + c[2]];
            [vel[i][0] + j[0], vel[i][1] + j[1], vel[i][2] + j[2]]
        };
        vn[i] = v;
        pn[i] = [
            pos[i][0] + m.tau() * v[0],
            pos[i][1] + m.tau() * v[1],
            pos[i][2] + m.tau() * v[2],
        ];
    }
    (pn, vn)
}

fn brute_run(m: &Model, rounds: usize) -> Vec<Vec3> {
    let (mut p, mut v) = (m.initial_positions().to_vec(), m.initial_velocities().to_vec());
    for _ in 0..rounds {
        (p, v) = brute_round(m, &p, &v);
    }
    p
}

/// Equal as numbers (a sum may end in -0.0 on one side and +0.0 on the other).
fn assert_same(a: &[Vec3], b: &[Vec3], what: &str) {
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(x == y, "{what}: atom {i} differs: {x:?} vs {y:?}");
    }
}

const ROUNDS: usize = 60;

/// The positions after `ROUNDS` rounds of `m` on `threads` threads, in the build `simd` /
/// `wide`, profiled or not.
fn positions_after(m: &Model, threads: usize, simd: bool, wide: bool, profiling: bool) -> Vec<Vec3> {
    let mut w = World::new(m.clone(), Some(threads));
    w.set_simd(simd);
    w.set_wide(wide);
    w.set_profiling(profiling);
    w.step(ROUNDS as u64).unwrap();
    w.positions().to_vec()
}

#[test]
fn rounds_equal_brute_force_bit_for_bit_for_any_skin_threads_simd_profiling() {
    let m = busy_model();
    let want = brute_run(&m, ROUNDS);
    let moved = want
        .iter()
        .zip(m.initial_positions())
        .map(|(a, b)| sub(*a, *b).iter().map(|x| x * x).sum::<f64>())
        .fold(0.0, f64::max);
    assert!(
        moved > 1.0,
        "the test model should move (max displacement^2 {moved})"
    );
    // Bond rows read by slot pattern (forced: this model's rows repeat none) give the same bits.
    let by_pattern = m.with_slot_patterns(true);
    assert!(by_pattern.has_slot_patterns());
    for threads in [1, 2] {
        for (simd, wide) in [(true, true), (true, false)] {
            for profiling in [false, true] {
                let got = positions_after(&by_pattern, threads, simd, wide, profiling);
                let what = format!("patterns, threads {threads} simd {simd} wide {wide}");
                assert_same(&got, &want, &what);
            }
        }
    }
    for skin in [0.0, 0.05, 0.4, 1.5] {
        for threads in [1, 2, 8] {
            for (simd, wide) in [(true, true), (true, false), (false, false)] {
                for profiling in [false, true] {
                    let mut w = World::new(m.clone(), Some(threads));
                    w.set_skin(skin);
                    w.set_simd(simd);
                    w.set_wide(wide);
                    w.set_profiling(profiling);
                    w.step(ROUNDS as u64).unwrap();
                    let what = format!(
                        "skin {skin} threads {threads} simd {simd} wide {wide} profiling {profiling}"
                    );
                    assert_same(w.positions(), &want, &what);
                    if skin == 0.05 && profiling {
                        assert!(
                            w.profile().rebuilds > 2,
                            "{what}: rebuilt {}",
                            w.profile().rebuilds
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn rounds_that_leave_the_pool_aside_give_the_same_bits() {
    // A gas of three blocks' worth of atoms, some bound in pairs; rounds alternate between the
    // calling thread alone and the pool (what a world whose thread count was not given does when
    // its measurements say so), rebuilding the lists in both.
    let mut r = rng(11);
    let n = 1400;
    let pos: Vec<Vec3> = (0..n).map(|_| [r() * 26.0, r() * 26.0, r() * 10.0]).collect();
    let vel: Vec<Vec3> = (0..n).map(|_| [r() - 0.5, r() - 0.5, r() - 0.5]).collect();
    let bonds = (0..n as i64 / 2 - 1)
        .step_by(7)
        .map(|i| [2 * i, 2 * i + 1])
        .collect();
    let m = Model::new(&ModelSpec {
        positions: pos,
        velocities: vel,
        tau: 0.05,
        bonds,
        collide: vec![[0, 0]],
        ..Default::default()
    })
    .unwrap();
    let want = positions_after(&m, 1, true, true, false);
    for (threads, skin) in [(2, 0.1), (2, 1.0), (8, 0.3)] {
        let mut w = World::new(m.clone(), Some(threads));
        w.set_skin(skin);
        w.set_pool_alternating();
        w.step(ROUNDS as u64).unwrap();
        assert_eq!(w.serial_rounds(), ROUNDS as u64 / 2);
        assert!(
            w.neighbours().rebuilds > 2,
            "skin {skin}: rebuilt {}",
            w.neighbours().rebuilds
        );
        assert_same(
            w.positions(),
            &want,
            &format!("threads {threads} skin {skin}, alternating"),
        );
    }
}

/// The lists' AVX2 build may only run where the CPU has it.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[test]
fn neighbour_lists_hold_exactly_the_brute_force_pairs() {
    let m = busy_model();
    let mut w = World::new(m.clone(), Some(1));
    w.step(20).unwrap();
    let (pos, vel) = (w.positions().to_vec(), w.velocities().to_vec());
    for skin in [0.0, 0.3, 1.0] {
        for (threads, simd, wide) in [
            (None, true, true),
            (Some(2), true, true),
            (None, true, false),
            (None, false, false),
        ] {
            let pool = threads.map(|t| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap());
            let mut nb = Neighbours::new(&m, skin);
            nb.set_wide(wide);
            let simd = simd && has_avx2();
            nb.rebuild(&m, &pos, &vel, pool.as_ref(), simd);
            let rc2 = (2.0 + skin) * (2.0 + skin);
            for i in 0..m.n_atoms() {
                let want: Vec<u32> = if m.held()[i] {
                    vec![]
                } else {
                    (0..m.n_atoms())
                        .filter(|&k| {
                            let d = sub(pos[k], pos[i]);
                            k != i && m.may_collide(i, k) && d.iter().map(|x| x * x).sum::<f64>() < rc2
                        })
                        .map(|k| k as u32)
                        .collect()
                };
                assert_eq!(nb.partners(i), &want[..], "atom {i}, skin {skin}");
            }
        }
    }
}

#[test]
fn setting_the_state_rebuilds_the_lists_and_frozen_grids() {
    // A held, resting floor (a frozen grid) and one falling atom; then the floor is moved up
    // under the atom from outside: the collision must be found at once.
    let mut pos: Vec<Vec3> = (0..25)
        .map(|i| [(i % 5) as f64 * 2.0, (i / 5) as f64 * 2.0, 0.0])
        .collect();
    pos.push([4.0, 4.0, 6.0]);
    let n = pos.len();
    let spec = ModelSpec {
        positions: pos.clone(),
        tau: 0.05,
        groups: (0..n).map(|i| if i < 25 { 0 } else { 1 }).collect(),
        collide: vec![[0, 1]],
        held: (0..n).map(|i| i < 25).collect(),
        ..Default::default()
    };
    let m = Model::new(&spec).unwrap();
    let mut w = World::new(m.clone(), Some(1));
    w.step(3).unwrap();
    let mut lifted = w.positions().to_vec();
    for p in lifted.iter_mut().take(25) {
        p[2] = 4.5;
    }
    w.set_positions(&lifted);
    w.step(1).unwrap();
    // The atom at z = 6 is now 1.5 above a floor atom: it must have been pushed up.
    assert!(
        w.velocities()[25][2] > 0.0,
        "no collision found after set_positions"
    );
}

#[test]
fn caller_impulses_give_the_same_bits_in_every_build() {
    // The brute force above takes no caller impulses; the portable round, which agrees with it,
    // is the reference here for the AVX2 rows of four (and for one atom alone).
    let m = busy_model();
    let run = |simd: bool| {
        let mut w = World::new(m.clone(), Some(1));
        w.set_simd(simd);
        let mut r = rng(11);
        for _ in 0..40 {
            for _ in 0..50 {
                let atom = (r() * m.n_atoms() as f64) as usize;
                w.add_impulse(atom, [r() * 0.02 - 0.01, r() * 0.02 - 0.01, r() * 0.02 - 0.01]);
            }
            w.step(1).unwrap();
        }
        (w.positions().to_vec(), w.velocities().to_vec())
    };
    let (p0, v0) = run(false);
    let (p1, v1) = run(true);
    assert_same(&p1, &p0, "positions, AVX2 against portable");
    assert_same(&v1, &v0, "velocities, AVX2 against portable");
}

#[test]
fn the_displacement_bound_rebuilds_when_exact_displacements_would() {
    // Rounds measure only the largest step while the sum of steps keeps the list safe; kicks
    // (steps many times the last) make the bound run out between two rounds. The rebuilds and
    // the results must be those of rounds that measure the displacements exactly every time,
    // and the results those of a list rebuilt every round (skin 0).
    let mut r = rng(3);
    let mut positions = vec![];
    let mut velocities = vec![];
    for c in 0..8 {
        for b in 0..8 {
            for a in 0..8 {
                positions.push([2.1 * a as f64, 2.1 * b as f64, 2.1 * c as f64 + 0.1 * r()]);
                velocities.push([r() * 0.4 - 0.2, r() * 0.4 - 0.2, r() * 0.4 - 0.2]);
            }
        }
    }
    let m = Model::new(&ModelSpec {
        positions,
        velocities,
        tau: 0.05,
        collide: vec![[0, 0]],
        ..Default::default()
    })
    .unwrap();
    let run = |skin: f64, exact: bool, threads: usize| {
        let mut w = World::new(m.clone(), Some(threads));
        w.set_skin(skin);
        w.set_exact_displacements(exact);
        let mut r = rng(5);
        for round in 0..ROUNDS {
            if round % 9 == 4 {
                for _ in 0..3 {
                    let atom = (r() * 512.0) as usize;
                    w.add_impulse(atom, [r() * 6.0 - 3.0, r() * 6.0 - 3.0, r() * 6.0 - 3.0]);
                }
            }
            w.step(1).unwrap();
        }
        (w.positions().to_vec(), w.neighbours().rebuilds)
    };
    let (every_round, n0) = run(0.0, false, 1);
    assert_eq!(n0, ROUNDS as u64);
    for threads in [1, 2] {
        for skin in [0.4, 1.0, 2.5] {
            let (p, n) = run(skin, false, threads);
            let (q, nq) = run(skin, true, threads);
            assert_eq!(
                n, nq,
                "skin {skin}: rebuilds with the bound and with exact displacements"
            );
            assert!(n < ROUNDS as u64 - 20, "skin {skin}: {n} rebuilds");
            assert_same(&p, &q, &format!("skin {skin}, bound against exact"));
            assert_same(&p, &every_round, &format!("skin {skin} against skin 0"));
        }
    }
}

#[test]
fn far_fast_atoms_rebuild_less_and_still_meet_every_contact() {
    // The busy model and five atoms far from it: one thrown at it from high above (it arrives
    // within the rounds and hits), one of the gap-rule component thrown at it from the side, one
    // flying away, and a pair far off that closes in on itself. Far atoms' displacements do not
    // count in the two largest: far fewer rebuilds, and still every contact in time (the results
    // are the brute force's, bit for bit).
    let mut spec = busy_spec();
    let far: [(Vec3, Vec3, i64); 5] = [
        ([7.0, 7.0, 48.0], [0.0, 0.0, -20.0], 0),
        ([-36.0, 6.0, 4.0], [16.0, 0.0, 0.0], 1),
        ([20.0, -30.0, 3.0], [0.0, -18.0, 0.0], 0),
        ([200.0, 0.0, 0.0], [-5.0, 0.0, 0.0], 0),
        ([188.0, 0.0, 0.0], [5.0, 0.0, 0.0], 0),
    ];
    for (p, v, g) in far {
        spec.positions.push(p);
        spec.velocities.push(v);
        spec.groups.push(g);
        spec.held.push(false);
        spec.damping.push(0.0);
        spec.gravity.push([0.0, 0.0, -0.003]);
    }
    let m = Model::new(&spec).unwrap();
    const LONGER: usize = 90;
    let want = brute_run(&m, LONGER);
    let n = m.n_atoms();
    let hit = |p: &[Vec3]| {
        // The thrown atoms met the cloud: they no longer fly on undisturbed.
        let free = |i: usize, t: f64| {
            let (p0, v0) = (spec.positions[i], spec.velocities[i]);
            [0, 1, 2].map(|a| p0[a] + v0[a] * t)
        };
        let t = LONGER as f64 * 0.05;
        let off = |i: usize| sub(p[i], free(i, t)).iter().map(|x| x.abs()).fold(0.0, f64::max);
        (off(n - 5), off(n - 4), off(n - 3))
    };
    let (down, side, away) = hit(&want);
    assert!(
        down > 5.0 && side > 5.0,
        "the thrown atoms should have hit: {down} {side}"
    );
    assert!(away < 1.0, "the atom flying away should fly on: {away}");
    for threads in [1, 2] {
        for skin in [0.3, 1.0, 2.0] {
            for exact in [false, true] {
                let run = |far_on: bool| {
                    let mut w = World::new(m.clone(), Some(threads));
                    w.set_skin(skin);
                    w.set_exact_displacements(exact);
                    w.set_far_atoms(far_on);
                    let mut seen = 0;
                    for _ in 0..LONGER {
                        w.step(1).unwrap();
                        seen = seen.max(w.neighbours().far_atoms().count());
                    }
                    (w.positions().to_vec(), w.neighbours().rebuilds, seen)
                };
                let what = format!("threads {threads} skin {skin} exact {exact}");
                let (p, _, seen) = run(true);
                let (q, _, none) = run(false);
                assert_same(&p, &want, &format!("{what}, far atoms"));
                assert_same(&q, &want, &format!("{what}, without"));
                assert!(seen >= 3 && none == 0, "{what}: far atoms {seen} / {none}");
            }
        }
    }
}

#[test]
fn a_calm_model_with_atoms_flying_off_rebuilds_rarely() {
    // A resting lattice on a held floor, and what the paper's balls do past their rounds: an atom
    // falling ever faster below the floor, another flying away. Their displacements, far from
    // everything, do not make the lattice's lists rebuild.
    let mut r = rng(13);
    let mut spec = ModelSpec {
        tau: 0.05,
        collide: vec![[0, 0], [0, 1]],
        ..Default::default()
    };
    let mut add = |p: Vec3, v: Vec3, group: i64, held: bool, gravity: Vec3| {
        spec.positions.push(p);
        spec.velocities.push(v);
        spec.groups.push(group);
        spec.held.push(held);
        spec.gravity.push(gravity);
    };
    for c in 0..3 {
        for b in 0..6 {
            for a in 0..6 {
                let p = [2.05 * a as f64, 2.05 * b as f64, 2.05 * c as f64 + 2.0];
                let v = [r() * 0.1 - 0.05, r() * 0.1 - 0.05, r() * 0.1 - 0.05];
                add(p, v, 0, false, [0.0; 3]);
            }
        }
    }
    for b in 0..7 {
        for a in 0..7 {
            add(
                [2.0 * a as f64 - 1.0, 2.0 * b as f64 - 1.0, 0.0],
                [0.0; 3],
                1,
                true,
                [0.0; 3],
            );
        }
    }
    for (p, v) in [
        ([5.0, 5.0, -30.0], [0.0, 0.0, -4.0]),
        ([40.0, 5.0, 4.0], [12.0, 3.0, 0.0]),
    ] {
        add(p, v, 0, false, [0.0, 0.0, -0.2]);
    }
    let m = Model::new(&spec).unwrap();
    let want = brute_run(&m, ROUNDS);
    for skin in [0.3, 1.0] {
        let run = |far_on: bool| {
            let mut w = World::new(m.clone(), Some(1));
            w.set_skin(skin);
            w.set_far_atoms(far_on);
            w.step(ROUNDS as u64).unwrap();
            assert_same(w.positions(), &want, &format!("skin {skin}, far atoms {far_on}"));
            (
                w.neighbours().rebuilds,
                w.neighbours().far_atoms().collect::<Vec<_>>(),
            )
        };
        let ((n_far, far), (n_all, _)) = (run(true), run(false));
        let n = m.n_atoms();
        assert_eq!(far, [n - 2, n - 1], "skin {skin}");
        assert!(
            n_all >= 40 && n_far <= 4,
            "skin {skin}: {n_far} rebuilds with far atoms, {n_all} without"
        );
    }
}

#[test]
fn a_dense_cluster_equals_brute_force_in_every_build() {
    // 1,200 atoms overlapping in a ball of radius 2.5, one component: lists of hundreds to
    // over a thousand partners, found a cell at a time where the CPU has AVX-512 (whose scan
    // once lost candidates in runs of 256 and more). Three rounds: the atoms fly apart fast.
    let mut r = rng(23);
    let mut positions = vec![];
    while positions.len() < 1200 {
        let p = [0, 1, 2].map(|_| 5.0 * r() - 2.5);
        if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] < 2.5 * 2.5 {
            positions.push(p);
        }
    }
    let m = Model::new(&ModelSpec {
        positions,
        tau: 0.002,
        collide: vec![[0, 0]],
        ..Default::default()
    })
    .unwrap();
    let want = brute_run(&m, 3);
    for (simd, wide) in [(true, true), (true, false), (false, false)] {
        for threads in [1, 2] {
            let mut w = World::new(m.clone(), Some(threads));
            w.set_simd(simd);
            w.set_wide(wide);
            w.step(3).unwrap();
            assert_same(
                w.positions(),
                &want,
                &format!("simd {simd} wide {wide} threads {threads}"),
            );
        }
    }
}

#[test]
fn a_model_without_bonds_equals_brute_force_in_every_build() {
    // The fluid's case: every row of four has no bond slots.
    let m = Model::new(&ModelSpec {
        bonds: vec![],
        ..busy_spec()
    })
    .unwrap();
    let want = brute_run(&m, ROUNDS);
    for (simd, wide) in [(true, true), (true, false), (false, false)] {
        for threads in [1, 2] {
            let got = positions_after(&m, threads, simd, wide, false);
            assert_same(&got, &want, &format!("simd {simd} wide {wide} threads {threads}"));
        }
    }
}

#[test]
fn a_lattice_block_on_a_floor_equals_brute_force_in_every_build() {
    // docs/benchmarks.md's block, small and a little sheared: every row of four atoms has bonds of
    // equal count inside and unequal at the faces; damping, gravity, a held floor it collides with.
    let n = 5;
    let mut pos = vec![];
    let mut groups = vec![];
    for c in 0..n {
        for b in 0..n {
            for a in 0..n {
                pos.push([a as f64, b as f64, c as f64 + 0.05 * (a as f64)]);
                groups.push(0);
            }
        }
    }
    let nb = pos.len();
    for b in 0..n + 4 {
        for a in 0..n + 4 {
            pos.push([a as f64 - 2.0, b as f64 - 2.0, -1.9]);
            groups.push(1);
        }
    }
    let mut bonds = vec![];
    let mut desired = vec![];
    for i in 0..nb {
        for k in i + 1..nb {
            let (p, q) = (pos[i], pos[k]);
            let lattice = [
                (q[0] - p[0]).round(),
                (q[1] - p[1]).round(),
                (q[2] - p[2]).round(),
            ];
            let d2: f64 = lattice.iter().map(|x| x * x).sum();
            if d2 > 0.0 && d2 < 4.0 {
                bonds.push([i as i64, k as i64]);
                desired.push(d2.sqrt());
            }
        }
    }
    let m = Model::new(&ModelSpec {
        positions: pos.clone(),
        tau: 0.02,
        bonds,
        desired: Some(desired),
        groups,
        collide: vec![[0, 1]],
        damping: (0..pos.len()).map(|i| if i < nb { 0.01 } else { 0.0 }).collect(),
        gravity: (0..pos.len())
            .map(|i| if i < nb { [0.0, 0.0, -0.01] } else { [0.0; 3] })
            .collect(),
        held: (0..pos.len()).map(|i| i >= nb).collect(),
        ..Default::default()
    })
    .unwrap();
    let want = brute_run(&m, ROUNDS);
    // The block's rows of four repeat a few slot patterns: the round reads them by pattern too.
    assert!(m.with_slot_patterns(true).has_slot_patterns());
    for patterns in [false, true] {
        let m = m.with_slot_patterns(patterns);
        for (simd, wide) in [(true, true), (true, false), (false, false)] {
            let got = positions_after(&m, 1, simd, wide, false);
            assert_same(
                &got,
                &want,
                &format!("simd {simd} wide {wide} patterns {patterns}"),
            );
        }
    }
}

#[test]
fn profiled_work_counts_are_the_same_in_every_build() {
    // The profiled passes take rows of four in the SIMD builds and atoms alone in the portable
    // one; the terms they count must not depend on that. (The SIMD list builds scan
    // single-precision copies, with a margin: their lists may hold a few more pairs, just beyond
    // the cutoff, and so a few more list terms; the same ones, eight or sixteen at a time.)
    let m = busy_model();
    let counts = |simd: bool, wide: bool| {
        let mut w = World::new(m.clone(), Some(2));
        w.set_simd(simd);
        w.set_wide(wide);
        w.set_profiling(true);
        w.step(ROUNDS as u64).unwrap();
        let p = w.profile();
        assert!(p.bond_terms > 0 && p.list_terms > 0 && p.contact_terms > 0);
        (p.bond_terms, p.list_terms, p.contact_terms, p.rebuilds)
    };
    let want = counts(false, false);
    let avx2 = counts(true, false);
    let (b, l, c, r) = avx2;
    assert_eq!((b, c, r), (want.0, want.2, want.3), "AVX2");
    assert!(
        l >= want.1 && l <= want.1 + want.1 / 1000,
        "AVX2 list terms {l} vs {}",
        want.1
    );
    assert_eq!(counts(true, true), avx2, "AVX-512 against AVX2");
}
