//! The workloads of the benchmark (`bench/run.py`, defined in docs/benchmarks.md) as [`ModelSpec`]s,
//! built exactly as the benchmark builds them: the same atoms in the same order, the same bonds
//! in the same order with the same desired distances, the same collision rules. The Rust tests and
//! examples run these rather than hand-made look-alikes.
//!
//! The fluid's draws come from numpy's generator ([`numpy_random`]): its offsets are the
//! benchmark's bit for bit, its velocities to within the last bits (see there).

pub mod numpy_random;

use crate::forces::Vec3;
use crate::model::ModelSpec;

/// One workload: its name, its model and the rounds the benchmark times.
#[derive(Debug, Clone)]
pub struct Workload {
    pub name: String,
    pub spec: ModelSpec,
    pub rounds: u64,
}

/// The benchmark's sizes: atoms `N` of the scale workloads and the cube's side `n`, `N = n^3`.
pub const SIZES: [(usize, usize); 4] = [(1000, 10), (10648, 22), (97336, 46), (1_000_000, 100)];

/// The paper's scenes.
pub const PAPER: [&str; 3] = ["paper-rods", "paper-balls", "paper-ring"];

/// The workload of this name (`paper-rods`, `fluid-1000`, `block-97336`...), with its rounds.
pub fn build(name: &str) -> Option<Workload> {
    let scale = |kind: &str| {
        let n: usize = name.strip_prefix(kind)?.parse().ok()?;
        SIZES.iter().find(|s| s.0 == n).map(|s| s.1)
    };
    Some(match name {
        "paper-rods" => paper_rods(),
        "paper-balls" => paper_balls(),
        "paper-ring" => paper_ring(),
        _ => match (scale("fluid-"), scale("block-")) {
            (Some(n), _) => fluid(n),
            (_, Some(n)) => block(n),
            _ => return None,
        },
    })
}

/// The desired distance of each bond: its length at round 0, as numpy's `norm` sums it.
fn lengths(pos: &[Vec3], bonds: &[[i64; 2]]) -> Vec<f64> {
    bonds
        .iter()
        .map(|&[i, k]| {
            let d = [0, 1, 2].map(|x| pos[k as usize][x] - pos[i as usize][x]);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .collect()
}

/// A cube of side `n` with the given spacing, atom `(a, b, c)` at index `(c n + b) n + a`.
fn lattice(n: usize, spacing: f64) -> Vec<Vec3> {
    let mut pos = Vec::with_capacity(n * n * n);
    for c in 0..n {
        for b in 0..n {
            for a in 0..n {
                pos.push([a, b, c].map(|x| spacing * x as f64));
            }
        }
    }
    pos
}

/// `fluid-N` for the cube's side `n`: unbonded atoms on a lattice of spacing 1.9 with uniform
/// offsets in [-0.05, 0.05]^3 and normal velocities (standard deviation 0.1), numpy's generator
/// seeded with 42 drawing first every offset, then every velocity; every pair may collide.
pub fn fluid(n: usize) -> Workload {
    let mut g = numpy_random::Generator::new(42);
    let mut positions = lattice(n, 1.9);
    for p in positions.iter_mut() {
        for x in p.iter_mut() {
            *x += g.uniform(-0.05, 0.05);
        }
    }
    let velocities = (0..positions.len())
        .map(|_| [(); 3].map(|_| g.normal(0.0, 0.1)))
        .collect();
    let all = positions.len();
    Workload {
        name: format!("fluid-{all}"),
        spec: ModelSpec {
            positions,
            velocities,
            tau: 0.05,
            desired: Some(vec![]),
            groups: vec![0; all],
            n_groups: 1,
            collide: vec![[0, 0]],
            damping: vec![0.0; all],
            gravity: vec![[0.0; 3]; all],
            held: vec![false; all],
            ..Default::default()
        },
        rounds: 100,
    }
}

/// `block-N` for the cube's side `n`: a lattice of spacing 1 at rest, each atom bonded to its 26
/// lattice neighbours (the 13 forward offsets, each as a sweep over the cube), with damping 0.01
/// and gravity (0, 0, -0.001), on a held floor of (n + 4)^2 atoms at z = -2; the block collides
/// with the floor only.
pub fn block(n: usize) -> Workload {
    let inside = n * n * n;
    let mut positions = lattice(n, 1.0);
    let m = n + 4;
    for q in 0..m {
        for p in 0..m {
            positions.push([p as f64 - 2.0, q as f64 - 2.0, -2.0]);
        }
    }
    let all = positions.len();
    let mut bonds = vec![];
    let span = |d: i64| (0.max(-d) as usize, n - 0.max(d) as usize);
    for dz in -1i64..=1 {
        for dy in -1i64..=1 {
            for dx in -1i64..=1 {
                if (dz, dy, dx) <= (0, 0, 0) {
                    continue;
                }
                let step = dx + dy * n as i64 + dz * (n * n) as i64;
                let ([a0, a1], [b0, b1], [c0, c1]) = (
                    [span(dx).0, span(dx).1],
                    [span(dy).0, span(dy).1],
                    [span(dz).0, span(dz).1],
                );
                for c in c0..c1 {
                    for b in b0..b1 {
                        for a in a0..a1 {
                            let i = ((c * n + b) * n + a) as i64;
                            bonds.push([i.min(i + step), i.max(i + step)]);
                        }
                    }
                }
            }
        }
    }
    let desired = lengths(&positions, &bonds);
    let free = |i: usize| i < inside;
    Workload {
        name: format!("block-{inside}"),
        spec: ModelSpec {
            positions,
            velocities: vec![[0.0; 3]; all],
            tau: 0.02,
            bonds,
            desired: Some(desired),
            groups: (0..all).map(|i| !free(i) as i64).collect(),
            n_groups: 2,
            collide: vec![[0, 1]],
            damping: (0..all).map(|i| if free(i) { 0.01 } else { 0.0 }).collect(),
            gravity: (0..all)
                .map(|i| if free(i) { [0.0, 0.0, -0.001] } else { [0.0; 3] })
                .collect(),
            held: (0..all).map(|i| !free(i)).collect(),
            ..Default::default()
        },
        rounds: 100,
    }
}

/// `n` atoms from `start` in steps of `step`.
fn string(n: usize, start: Vec3, step: Vec3) -> impl Iterator<Item = Vec3> {
    (0..n).map(move |i| [0, 1, 2].map(|x| start[x] + i as f64 * step[x]))
}

/// The paper's colliding rods: two rods of 70 atoms, every pair within a rod bonded, moving
/// towards each other at 0.5; atoms of one rod collide when their indices differ by 8 or more.
pub fn paper_rods() -> Workload {
    let n = 70;
    let mut positions: Vec<Vec3> = string(n, [-3.0, -8.625 + 1.5, -8.625], [0.0, 0.25, 0.25]).collect();
    positions.extend(string(n, [3.0, -8.625, 8.625 - 0.5], [0.0, 0.25, -0.25]));
    let velocities = (0..2 * n)
        .map(|i| [if i < n { 0.5 } else { -0.5 }, 0.0, 0.0])
        .collect();
    let mut bonds = vec![];
    for rod in [0, n as i64] {
        for i in 0..n as i64 {
            for k in i + 1..n as i64 {
                bonds.push([rod + i, rod + k]);
            }
        }
    }
    let desired = lengths(&positions, &bonds);
    workload_of_two(
        "paper-rods",
        positions,
        velocities,
        0.01,
        bonds,
        desired,
        n,
        vec![[0, 1]],
        vec![(0, 8), (1, 8)],
    )
}

/// The paper's balls on an elastic surface: a sheet of 25 x 25 atoms bonded to those closer than
/// 2, and two balls falling on it; the balls collide with the sheet and with each other.
pub fn paper_balls() -> Workload {
    let mut positions = vec![];
    for y in 0..25 {
        for x in 0..25 {
            positions.push([x as f64 - 12.0, y as f64 - 12.0, 0.0]);
        }
    }
    let mut bonds = vec![];
    for i in 0..625 {
        for k in i + 1..625 {
            let d = lengths(&positions, &[[i, k]])[0];
            if d > 0.0 && d < 2.0 {
                bonds.push([i, k]);
            }
        }
    }
    let desired = lengths(&positions, &bonds);
    positions.extend([[3.0, 2.0, 4.0], [-4.0, -3.0, 7.0]]);
    let mut w = workload_of_two(
        "paper-balls",
        positions,
        vec![[0.0; 3]; 627],
        0.05,
        bonds,
        desired,
        625,
        vec![[0, 1], [1, 1]],
        vec![],
    );
    w.spec.gravity = (0..627)
        .map(|i| if i < 625 { [0.0; 3] } else { [0.0, 0.0, -0.002] })
        .collect();
    w
}

/// The paper's inelastic ring: a ring of 20 atoms, each bonded to the nine after it, falling
/// onto a held surface of 17 x 17 atoms, which it collides with.
pub fn paper_ring() -> Workload {
    let mut positions: Vec<Vec3> = (0..20)
        .map(|i| {
            let th = i as f64 * std::f64::consts::PI / 10.0;
            [4.0 * th.cos() - 4.3, 6.0 + 4.0 * th.sin(), 0.0 * th]
        })
        .collect();
    for y in 0..17 {
        for x in 0..17 {
            positions.push([2.6 * (x - 8) as f64, 0.1 * (x - 8) as f64, 2.0 * (y - 8) as f64]);
        }
    }
    let mut bonds = std::collections::BTreeSet::new();
    for i in 0..20i64 {
        for dj in 1..10 {
            let k = (i + dj) % 20;
            bonds.insert([i.min(k), i.max(k)]);
        }
    }
    let bonds: Vec<[i64; 2]> = bonds.into_iter().collect();
    let desired = lengths(&positions, &bonds);
    let mut w = workload_of_two(
        "paper-ring",
        positions,
        vec![[0.0; 3]; 309],
        0.05,
        bonds,
        desired,
        20,
        vec![[0, 1]],
        vec![],
    );
    w.spec.gravity = (0..309)
        .map(|i| if i < 20 { [0.0, -0.005, 0.0] } else { [0.0; 3] })
        .collect();
    w.spec.held = (0..309).map(|i| i >= 20).collect();
    w
}

/// A paper scene of two components, atoms `[..first]` and the rest, run for 4000 rounds.
#[allow(clippy::too_many_arguments)]
fn workload_of_two(
    name: &str,
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    tau: f64,
    bonds: Vec<[i64; 2]>,
    desired: Vec<f64>,
    first: usize,
    collide: Vec<[i64; 2]>,
    self_collide: Vec<(i64, i64)>,
) -> Workload {
    let n = positions.len();
    Workload {
        name: name.to_string(),
        spec: ModelSpec {
            positions,
            velocities,
            tau,
            bonds,
            desired: Some(desired),
            groups: (0..n).map(|i| (i >= first) as i64).collect(),
            n_groups: 2,
            collide,
            self_collide,
            damping: vec![0.0; n],
            gravity: vec![[0.0; 3]; n],
            held: vec![false; n],
            friction: vec![],
        },
        rounds: 4000,
    }
}
