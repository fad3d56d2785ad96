//! The changing state of a model and the round that advances it:
//!
//! ```text
//! j(n)   = gravity + caller's impulse - m v + sum bonds f_b + sum allowed collisions f_c
//! v(n+1) = v(n) + j(n)                  (held atoms: v(n+1) = v(n))
//! c(n+1) = c(n) + tau v(n+1)
//! ```
//!
//! One parallel pass per round: each atom gathers its own impulse from the state of round `n`
//! (its bonds in CSR order, then its grid neighbours in cell order) and writes its state of round
//! `n + 1` into the back buffers. No atom writes another's data, so the result is bit-identical
//! for any number of threads. The buffers are swapped only if the new state is sound, so a run that
//! runs away leaves the last good round in place.

use rayon::prelude::*;

use crate::error::RunError;
use crate::forces::{bond_factor, collision_factor, dot, sub, Vec3};
use crate::grid::Grid;
use crate::model::Model;

/// Past this coordinate (in atom radii) a state counts as runaway: f64 then resolves positions
/// only to about 1e-4 radii, and no model of unit balls means it.
pub const RUNAWAY_COORDINATE: f64 = 1e12;

/// Atoms per parallel task: large enough to amortise scheduling, small enough to balance.
const CHUNK: usize = 1024;

/// How many atoms to name in a runaway error.
const NAMED: usize = 8;

/// The state of a model and its round counter.
#[derive(Debug)]
pub struct World {
    model: Model,
    /// `(n_atoms, 3)`: state of round `round`.
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    /// `(n_atoms, 3)`: back buffers, the state being computed.
    pos_next: Vec<Vec3>,
    vel_next: Vec<Vec3>,
    /// `(n_atoms, 3)`: the caller's impulses for the next round, then cleared.
    extra: Vec<Vec3>,
    has_extra: bool,
    round: u64,
    grid: Grid,
    pool: rayon::ThreadPool,
    threads: usize,
}

/// The thread count chosen when none is given: small models run on one thread, since on a busy
/// machine a parallel region per round can wait a whole time slice for a second core.
pub fn default_threads(n_atoms: usize) -> usize {
    if n_atoms < 5000 {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

impl World {
    /// A world at round 0 of `model`, running on `threads` threads (`None`: [`default_threads`]).
    pub fn new(model: Model, threads: Option<usize>) -> World {
        let n = model.n_atoms();
        let threads = threads.unwrap_or_else(|| default_threads(n)).max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        World {
            pos: model.initial_pos.clone(),
            vel: model.initial_vel.clone(),
            pos_next: vec![[0.0; 3]; n],
            vel_next: vec![[0.0; 3]; n],
            extra: vec![[0.0; 3]; n],
            has_extra: false,
            round: 0,
            grid: Grid::default(),
            pool,
            threads,
            model,
        }
    }

    /// The model this world runs.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Threads used by [`World::step`].
    pub fn threads(&self) -> usize {
        self.threads
    }
    /// Rounds computed since round 0.
    pub fn round(&self) -> u64 {
        self.round
    }
    /// `(n_atoms, 3)`: positions at the current round.
    pub fn positions(&self) -> &[Vec3] {
        &self.pos
    }
    /// `(n_atoms, 3)`: velocities at the current round.
    pub fn velocities(&self) -> &[Vec3] {
        &self.vel
    }
    /// Replace the positions (a driver, a reset); the round counter is kept.
    pub fn set_positions(&mut self, pos: &[Vec3]) {
        self.pos.copy_from_slice(pos);
    }
    /// Replace the velocities; the round counter is kept.
    pub fn set_velocities(&mut self, vel: &[Vec3]) {
        self.vel.copy_from_slice(vel);
    }
    /// Set the round counter (restoring a saved state).
    pub fn set_round(&mut self, round: u64) {
        self.round = round;
    }
    /// Back to round 0 of the model; pending impulses are dropped.
    pub fn reset(&mut self) {
        self.pos.copy_from_slice(&self.model.initial_pos);
        self.vel.copy_from_slice(&self.model.initial_vel);
        self.clear_impulses();
        self.round = 0;
    }

    /// Replace the bonds (desired distances default to the current distances); see
    /// [`Model::with_bonds`].
    pub fn set_bonds(
        &mut self,
        bonds: &[[i64; 2]],
        desired: Option<&[f64]>,
    ) -> Result<(), crate::ModelError> {
        self.model = self.model.with_bonds(bonds, desired, &self.pos)?;
        Ok(())
    }

    /// Add `j` to the impulse on `atom` in the next round only (a case-specific external force).
    pub fn add_impulse(&mut self, atom: usize, j: Vec3) {
        let e = &mut self.extra[atom];
        e[0] += j[0];
        e[1] += j[1];
        e[2] += j[2];
        self.has_extra = true;
    }

    fn clear_impulses(&mut self) {
        if self.has_extra {
            self.extra.iter_mut().for_each(|e| *e = [0.0; 3]);
            self.has_extra = false;
        }
    }

    /// Compute `rounds` rounds. On a runaway the state stays at the last good round.
    pub fn step(&mut self, rounds: u64) -> Result<(), RunError> {
        for _ in 0..rounds {
            self.one_round()?;
        }
        Ok(())
    }

    fn one_round(&mut self) -> Result<(), RunError> {
        let m = &self.model;
        self.grid.build(&self.pos, &m.collides);
        let (pos, vel, extra, grid) = (&self.pos, &self.vel, &self.extra, &self.grid);
        let has_extra = self.has_extra;
        let bad = self.pool.install(|| {
            self.pos_next
                .par_chunks_mut(CHUNK)
                .zip(self.vel_next.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, (pn, vn))| {
                    let mut bad = false;
                    for o in 0..pn.len() {
                        let i = c * CHUNK + o;
                        let v = if m.held[i] {
                            vel[i]
                        } else {
                            let j = impulse(m, grid, pos, vel, if has_extra { Some(extra) } else { None }, i);
                            [vel[i][0] + j[0], vel[i][1] + j[1], vel[i][2] + j[2]]
                        };
                        let p = [
                            pos[i][0] + m.tau * v[0],
                            pos[i][1] + m.tau * v[1],
                            pos[i][2] + m.tau * v[2],
                        ];
                        bad |= !sound(p, v);
                        vn[o] = v;
                        pn[o] = p;
                    }
                    bad
                })
                .reduce(|| false, |a, b| a | b)
        });
        if bad {
            let culprits: Vec<usize> = (0..m.n_atoms())
                .filter(|&i| !sound(self.pos_next[i], self.vel_next[i]))
                .collect();
            let nonfinite = culprits.iter().any(|&i| {
                self.pos_next[i]
                    .iter()
                    .chain(&self.vel_next[i])
                    .any(|x| !x.is_finite())
            });
            return Err(RunError::Runaway {
                round: self.round + 1,
                n_bad: culprits.len(),
                atoms: culprits.into_iter().take(NAMED).collect(),
                reason: if nonfinite {
                    "position or velocity became NaN or infinite"
                } else {
                    "position or velocity grew past 1e12"
                },
            });
        }
        std::mem::swap(&mut self.pos, &mut self.pos_next);
        std::mem::swap(&mut self.vel, &mut self.vel_next);
        self.clear_impulses();
        self.round += 1;
        Ok(())
    }
}

#[inline(always)]
fn sound(p: Vec3, v: Vec3) -> bool {
    // `<` is false for NaN, so this is also the finiteness test.
    p.iter().chain(&v).all(|x| x.abs() < RUNAWAY_COORDINATE)
}

/// The impulse `j(n)` on atom `i`: gravity, the caller's impulse, damping, bonds, collisions.
#[inline(always)]
fn impulse(m: &Model, grid: &Grid, pos: &[Vec3], vel: &[Vec3], extra: Option<&[Vec3]>, i: usize) -> Vec3 {
    let ci = pos[i];
    let mut j = m.gravity[i];
    if let Some(e) = extra {
        j = [j[0] + e[i][0], j[1] + e[i][1], j[2] + e[i][2]];
    }
    let damp = m.damping[i];
    if damp != 0.0 {
        j = [
            j[0] - damp * vel[i][0],
            j[1] - damp * vel[i][1],
            j[2] - damp * vel[i][2],
        ];
    }
    for b in m.bond_start[i] as usize..m.bond_start[i + 1] as usize {
        let d = sub(pos[m.bond_partner[b] as usize], ci);
        let f = bond_factor(dot(d, d), m.bond_r2[b]);
        j = [j[0] + f * d[0], j[1] + f * d[1], j[2] + f * d[2]];
    }
    if m.collides[i] {
        grid.for_each_near(ci, |k| {
            if k != i && m.may_collide(i, k) {
                let d = sub(pos[k], ci);
                let s2 = dot(d, d);
                if s2 < crate::forces::CONTACT2 {
                    let f = collision_factor(s2);
                    j = [j[0] + f * d[0], j[1] + f * d[1], j[2] + f * d[2]];
                }
            }
        });
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelSpec;

    /// A jittered lattice of `n` atoms in two components that collide, bonded to lattice neighbours.
    fn spec(n: usize) -> ModelSpec {
        let side = (n as f64).cbrt().ceil() as usize;
        let mut s = 99u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
}
