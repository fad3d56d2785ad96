//! The engine's bits, pinned: each benchmark workload (at its smallest size) and two random
//! models run for a few hundred rounds on one and two threads, in every build this CPU has
//! (portable, AVX2, AVX-512) and with the profiled passes, and a hash of the exact f64 bits of
//! every position and velocity must equal the one recorded from the engine. Every build and
//! thread count must give the same bits (the engine's promise), so one hash stands for each model.
//! A change of these constants is a change of the engine's results: it needs a reason.

use previs_core::workloads::{self, numpy_random::Generator};
use previs_core::{simd_build, Model, ModelSpec, Vec3, World};

/// FNV-1a over the bits of every coordinate of `pos`, then of `vel`.
fn hash(pos: &[Vec3], vel: &[Vec3]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in pos.iter().chain(vel).flatten() {
        for b in x.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// Numbers in [0, 1) from a linear congruential generator (Knuth's MMIX constants).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// 150 chains of 10 bonded atoms (random walks of step 1.2 from random starts) in three
/// components with mixed collision rules, random damping and velocities, gravity on one
/// component, every 50th atom held.
fn random_chains() -> ModelSpec {
    let mut r = uniform(7);
    let (mut positions, mut bonds, mut groups) = (vec![], vec![], vec![]);
    for chain in 0..150i64 {
        let mut p = [0, 1, 2].map(|_| 24.0 * r());
        for k in 0..10 {
            if k > 0 {
                p = p.map(|x| x + 1.2 * (r() - 0.5) * 2.0 / 3f64.sqrt());
                let i = positions.len() as i64;
                bonds.push([i - 1, i]);
            }
            positions.push(p);
            groups.push(chain % 3);
        }
    }
    let n = positions.len();
    ModelSpec {
        velocities: (0..n).map(|_| [0, 1, 2].map(|_| 0.2 * (r() - 0.5))).collect(),
        tau: 0.05,
        bonds,
        groups: groups.clone(),
        collide: vec![[0, 1], [1, 2], [2, 2]],
        self_collide: vec![(0, 3)],
        damping: (0..n).map(|_| 0.05 * r()).collect(),
        gravity: (0..n)
            .map(|i| {
                if groups[i] == 1 {
                    [0.0, 0.0, -0.002]
                } else {
                    [0.0; 3]
                }
            })
            .collect(),
        held: (0..n).map(|i| i % 50 == 0).collect(),
        positions,
        ..Default::default()
    }
}

/// 3000 unbonded atoms placed at random in a box of side 30 (overlaps included), hot, all
/// colliding: a gas whose list is rebuilt often.
fn random_gas() -> ModelSpec {
    let mut g = Generator::new(3);
    let positions = (0..3000)
        .map(|_| [0, 1, 2].map(|_| g.uniform(0.0, 30.0)))
        .collect();
    let velocities = (0..3000).map(|_| [0, 1, 2].map(|_| g.normal(0.0, 0.3))).collect();
    ModelSpec {
        positions,
        velocities,
        tau: 0.05,
        collide: vec![[0, 0]],
        ..Default::default()
    }
}

/// The hashes recorded from the engine: model, rounds, hash of the state after them.
const GOLDEN: [(&str, u64, u64); 9] = [
    ("paper-rods", 1200, 18033997118530118644),
    ("paper-balls", 600, 6523775118385474866),
    ("paper-ring", 600, 16958035308074918098),
    ("fluid-1000", 300, 8986957678860049799),
    ("block-1000", 300, 2062130343545642845),
    ("fluid-2744", 300, 13737396600974205713),
    ("block-2744", 200, 10143490938096436940),
    ("random-chains", 400, 16035617035067345747),
    ("random-gas", 300, 2364760021609325065),
];

fn spec(name: &str) -> ModelSpec {
    match name {
        "random-chains" => random_chains(),
        "random-gas" => random_gas(),
        "fluid-2744" => workloads::fluid(14).spec,
        "block-2744" => workloads::block(14).spec,
        _ => workloads::build(name).expect("a benchmark workload").spec,
    }
}

#[test]
fn every_build_and_thread_count_gives_the_recorded_bits() {
    let builds: Vec<(&str, bool, bool)> = [
        ("portable", false, false),
        ("avx2", true, false),
        ("avx512", true, true),
    ]
    .into_iter()
    .filter(|b| match b.0 {
        "avx2" => simd_build() != "portable",
        "avx512" => simd_build() == "avx512",
        _ => true,
    })
    .collect();
    eprintln!("builds run: {:?}", builds.iter().map(|b| b.0).collect::<Vec<_>>());
    let mut wrong = vec![];
    for (name, rounds, expected) in GOLDEN {
        let model = Model::new(&spec(name)).expect("a valid model");
        for &(build, simd, wide) in &builds {
            for (threads, profiled) in [(1, false), (2, false), (1, true)] {
                let mut w = World::new(model.clone(), Some(threads));
                w.set_simd(simd);
                w.set_wide(wide);
                w.set_profiling(profiled);
                w.step(rounds).expect("a sound run");
                let got = hash(w.positions(), w.velocities());
                if got != expected {
                    wrong.push(format!(
                        "{name} ({build}, {threads} thread(s), profiled {profiled}): {got}"
                    ));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "hashes differ from the recorded ones:\n{}",
        wrong.join("\n")
    );
}

/// The fluid's draws are numpy's: positions bit for bit, velocities to the last bits (values of
/// `workloads.py`'s `fluid(1000)` printed by numpy).
#[test]
fn the_fluid_draws_numpys_numbers() {
    let w = workloads::build("fluid-1000").expect("fluid-1000");
    let numpy = [
        (
            0,
            [0.027395604855596334, -0.006112156024794771, 0.03585979199113824],
            [0.10563855860308831, -0.07552194194170206, -0.2739533122289479],
        ),
        (
            999,
            [17.07100871238235, 17.147924323958676, 17.059807982709092],
            [0.05289355469578989, -0.06920861566283695, -0.02441227717526189],
        ),
    ];
    for (i, pos, vel) in numpy {
        assert_eq!(w.spec.positions[i], pos, "atom {i}'s position");
        for (x, (v, numpy)) in w.spec.velocities[i].into_iter().zip(vel).enumerate() {
            assert!(
                (v - numpy).abs() <= 4.0 * f64::EPSILON * numpy.abs(),
                "atom {i}'s velocity {x}: {v} against numpy's {numpy}"
            );
        }
    }
}
