//! The changing state of a model and the round that advances it:
//!
//! ```text
//! j(n)   = gravity + caller's impulse - m v + sum bonds f_b + sum allowed collisions f_c
//! v(n+1) = v(n) + j(n)                  (held atoms: v(n+1) = v(n))
//! c(n+1) = c(n) + tau v(n+1)
//! ```
//!
//! One pass per round over fixed blocks of atoms ([`CHUNK`]), in parallel when the world has more
//! than one thread: each atom gathers its own impulse from the state of round `n` and writes its
//! state of round `n + 1` into the back buffers. No atom writes another's data, and every sum runs
//! in an order fixed by the model (bonds by partner index in four interleaved partial sums
//! combined in a fixed order, then the collision partners in contact by index, one running sum), so the result is
//! bit-identical for any number of threads. The SIMD builds take four consecutive atoms at once,
//! one per vector lane, with exactly the same operations in the same order (see
//! `row_step_avx2`). Collision partners come from the Verlet list of
//! [`crate::neighbours`], rebuilt (a second parallel region) only in the rounds that need it; the
//! pass that integrates also measures how far atoms have moved since its build. The buffers are
//! swapped only if the new state is sound, so a run that runs away leaves the last good round in
//! place.
//!
//! With profiling on ([`World::set_profiling`]) the round runs as four timed passes instead
//! (neighbour search, bonds, collisions, integration) through a per-atom impulse buffer, in the
//! same builds and rows of four; the same sums in the same order, so the same results, at the cost
//! of the extra passes.

use std::sync::Arc;
use std::time::Instant;

use crate::cpu::Build;
use crate::error::RunError;
use crate::forces::Vec3;
use crate::friction::Friction;
use crate::model::Model;
use crate::neighbours::{FarSince, Neighbours, CHUNK, DEFAULT_SKIN};
use crate::spans::Disjoint;
use crate::threads::PoolChoice;

#[cfg(target_arch = "x86_64")]
mod avx2;
mod blocks;
mod friction;
mod fused;
mod profile;
#[cfg(target_arch = "x86_64")]
mod rows;
mod scalar;
#[cfg(test)]
mod tests;

pub use blocks::RUNAWAY_COORDINATE;
use blocks::{displacements, moving_runs, run_blocks, sound, Displacement, RoundIn};
use fused::{fused_block, fused_block_marking};
use profile::profiled_round;
pub use profile::Profile;

/// How many atoms to name in a runaway error.
const NAMED: usize = 8;

/// Below this many atoms (two blocks of [`CHUNK`]: a second thread needs a second full block to
/// do) a world runs on one thread by default.
pub const PARALLEL_MIN_ATOMS: usize = 2 * CHUNK;

/// [`World::step_until`] reads the clock after every this many rounds of a model below
/// [`PARALLEL_MIN_ATOMS`] that runs without the thread choice (after every round otherwise).
pub const DEADLINE_EVERY: u64 = 8;

/// Has `deadline` (if any) passed?
fn passed(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// The state of a model and its round counter.
#[derive(Debug)]
pub struct World {
    /// Shared with whoever built the world (the bindings keep one copy of a large model, not two).
    model: Arc<Model>,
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
    neigh: Neighbours,
    /// How far the colliding atoms may have moved since the list's build.
    disp: Displacement,
    always_exact: bool,
    pool: Option<Arc<rayon::ThreadPool>>,
    threads: usize,
    /// With a pool and no thread count given: whether each round uses the pool, by measurement.
    choice: PoolChoice,
    /// The round now running leaves the pool aside (`choice`).
    serial_now: bool,
    /// The SIMD builds allowed ([`World::set_simd`]), and of them the AVX-512 one
    /// ([`World::set_wide`]); `build`, the one that runs: the widest allowed that the CPU has.
    simd: bool,
    wide: bool,
    build: Build,
    profiling: bool,
    profile: Profile,
    /// `(n_atoms, 3)` while profiling: the impulse between the passes.
    jbuf: Vec<Vec3>,
    /// Per block, the runs `(lo, hi)` of offsets of the atoms a round computes: all but the held
    /// atoms at rest, whose state both buffers already hold. `None` after the state was set from
    /// outside, until one round has written every atom.
    moving: Option<Vec<Vec<(u32, u32)>>>,
    /// The friction passes' buffers and the round's contact marks for them (grown in the first
    /// round with friction).
    friction: Friction,
    marks: Vec<u64>,
    counts: Vec<u8>,
}

/// The thread count chosen when none is given: models of under two blocks run on one thread (the
/// paper's scenes among them: a parallel region cannot split them, and on a busy machine it can
/// wait a whole time slice for a second core).
pub fn default_threads(n_atoms: usize) -> usize {
    if n_atoms < PARALLEL_MIN_ATOMS {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

impl World {
    /// A world at round 0 of `model`, running on `threads` threads. `None`: [`default_threads`],
    /// and where that is more than one, each round runs on the pool or on the calling thread
    /// alone, whichever its measured rounds say is faster now (`crate::threads`; the same bits
    /// either way).
    pub fn new(model: Model, threads: Option<usize>) -> World {
        World::with_shared(Arc::new(model), threads)
    }

    /// As [`World::new`], sharing `model` rather than taking it.
    pub fn with_shared(model: Arc<Model>, threads: Option<usize>) -> World {
        let n = model.n_atoms();
        let chosen = threads.is_none();
        let threads = threads.unwrap_or_else(|| default_threads(n)).max(1);
        let pool = (threads > 1).then(|| {
            Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool"),
            )
        });
        World {
            pos: model.initial_pos.clone(),
            vel: model.initial_vel.clone(),
            pos_next: vec![[0.0; 3]; n],
            vel_next: vec![[0.0; 3]; n],
            extra: vec![[0.0; 3]; n],
            has_extra: false,
            round: 0,
            neigh: Neighbours::new(&model, DEFAULT_SKIN),
            disp: Displacement::default(),
            always_exact: false,
            choice: PoolChoice::new(chosen && pool.is_some()),
            serial_now: false,
            pool,
            threads,
            simd: true,
            wide: true,
            build: Build::detected(),
            profiling: false,
            profile: Profile::default(),
            jbuf: vec![],
            moving: None,
            friction: Friction::default(),
            marks: vec![],
            counts: vec![],
            model,
        }
    }

    /// The model this world runs.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Threads of the pool [`World::step`] uses (see [`World::new`] for when it leaves it aside).
    pub fn threads(&self) -> usize {
        self.threads
    }
    /// For tests: with a pool, the rounds take turns between the calling thread alone and the
    /// pool, whatever their times.
    #[doc(hidden)]
    pub fn set_pool_alternating(&mut self) {
        if self.pool.is_some() {
            self.choice = PoolChoice::alternating();
        }
    }
    /// Rounds run on the calling thread alone because it measured faster than the pool (and the
    /// probes that measured it), since the world was built.
    pub fn serial_rounds(&self) -> u64 {
        self.choice.serial_rounds()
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
        self.neigh.invalidate();
        self.moving = None;
    }
    /// Replace the velocities; the round counter is kept.
    pub fn set_velocities(&mut self, vel: &[Vec3]) {
        self.vel.copy_from_slice(vel);
        self.neigh.invalidate();
        self.moving = None;
    }
    /// Set the round counter (restoring a saved state).
    pub fn set_round(&mut self, round: u64) {
        self.round = round;
    }
    /// Back to round 0 of the model; pending impulses are dropped.
    pub fn reset(&mut self) {
        self.pos.copy_from_slice(&self.model.initial_pos);
        self.vel.copy_from_slice(&self.model.initial_vel);
        self.neigh.invalidate();
        self.moving = None;
        self.clear_impulses();
        self.round = 0;
    }

    /// The Verlet skin (atom radii): the collision list holds the pairs closer than `2 + skin` and
    /// is rebuilt once the two largest displacements since the build add up to `skin` (far atoms
    /// aside: see [`Neighbours`]). Results do not depend on it beyond rounding.
    pub fn skin(&self) -> f64 {
        self.neigh.skin()
    }
    /// Change the skin (tuning); see [`World::skin`].
    pub fn set_skin(&mut self, skin: f64) {
        self.neigh.set_skin(skin);
    }
    /// Use the AVX2 build of the round where the CPU has it (the default), or the portable one.
    /// Both give bit-identical results (the same operations, fused multiply-adds included).
    pub fn set_simd(&mut self, on: bool) {
        self.simd = on;
        self.build = Build::allowed(self.simd, self.wide);
    }
    /// Use the AVX-512 builds of the list and the round where the CPU has them (the default), or
    /// stop at AVX2 (tests): the same lists and the same operations, so the same results.
    #[doc(hidden)]
    pub fn set_wide(&mut self, on: bool) {
        self.neigh.set_wide(on);
        self.wide = on;
        self.build = Build::allowed(self.simd, self.wide);
    }
    /// Measure the displacements since the list's build exactly in every round (tests; see
    /// [`Displacement`]): the same rebuilds, the same results.
    #[doc(hidden)]
    pub fn set_exact_displacements(&mut self, on: bool) {
        self.always_exact = on;
    }
    /// Keep far atoms' displacements out of the two largest (the default; see [`Neighbours`]), or
    /// count every colliding atom's (tests): the same results, more rebuilds without.
    #[doc(hidden)]
    pub fn set_far_atoms(&mut self, on: bool) {
        self.neigh.set_far(on);
    }
    /// The collision neighbour list (for tests and diagnostics).
    pub fn neighbours(&self) -> &Neighbours {
        &self.neigh
    }

    /// Time the phases of the following rounds (see the module docs); clears the counters.
    pub fn set_profiling(&mut self, on: bool) {
        self.profiling = on;
        self.profile = Profile::default();
        self.jbuf = if on {
            vec![[0.0; 3]; self.model.n_atoms()]
        } else {
            vec![]
        };
    }
    /// The counters since profiling was switched on.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// Replace the bonds (desired distances default to the current distances); see
    /// [`Model::with_bonds`].
    pub fn set_bonds(
        &mut self,
        bonds: &[[i64; 2]],
        desired: Option<&[f64]>,
    ) -> Result<(), crate::ModelError> {
        self.model = Arc::new(self.model.with_bonds(bonds, desired, &self.pos)?);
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
    ///
    /// With a thread pool, the rounds on it run inside one entry into it: the pool's other
    /// threads stay awake between the rounds' parallel regions, instead of going to sleep after
    /// each and being woken for the next. Where the world chooses its mode round by round (no
    /// thread count given), the rounds it runs on one thread do not enter the pool at all, and
    /// the cost of entering it (waking its threads, when a caller steps one round at a time)
    /// counts against the pool's rounds.
    pub fn step(&mut self, rounds: u64) -> Result<(), RunError> {
        self.step_until(rounds, None).map(|_| ())
    }

    /// As [`World::step`], but once `deadline` has passed it returns early, with the number of
    /// rounds computed (at least one, if `rounds > 0`). The clock is read after each round (the
    /// world's thread choice times every round anyway), but only after every
    /// [`DEADLINE_EVERY`]-th of a small model without the choice. For callers that must answer
    /// in time, whatever the rounds cost: the Python binding steps in slices of about 50 ms and
    /// checks for Ctrl-C between them.
    pub fn step_until(&mut self, rounds: u64, deadline: Option<Instant>) -> Result<u64, RunError> {
        let pool = match self.pool.clone() {
            None => return self.plain_rounds(rounds, deadline),
            Some(pool) if !self.choice.is_on() => {
                return pool.install(|| self.plain_rounds(rounds, deadline))
            }
            Some(pool) => pool,
        };
        let (mut left, mut stop) = (rounds, false);
        while left > 0 && !stop {
            if self.choice.next_serial() {
                left -= 1;
                self.chosen_round(true)?;
                stop = passed(deadline);
                continue;
            }
            // This round and the next ones the choice gives the pool, inside one entry.
            let entered = Instant::now();
            let (mut inside, mut timed) = (0.0, false);
            let done = pool.install(|| -> Result<(), RunError> {
                let mut serial = false;
                loop {
                    left -= 1;
                    let (secs, rebuilt) = self.chosen_round(serial)?;
                    inside += secs;
                    timed |= !serial && !rebuilt;
                    stop = passed(deadline);
                    if left == 0 || serial || stop {
                        return Ok(());
                    }
                    serial = self.choice.next_serial();
                }
            });
            // Rounds that rebuilt are not timed, nor the entries for them alone.
            if timed {
                self.choice.entered_pool(entered.elapsed().as_secs_f64() - inside);
            }
            done?;
        }
        Ok(rounds - left)
    }

    fn plain_rounds(&mut self, rounds: u64, deadline: Option<Instant>) -> Result<u64, RunError> {
        // A small model's round can take a microsecond, a clock reading some 20 ns.
        let every = if self.pos.len() < PARALLEL_MIN_ATOMS {
            DEADLINE_EVERY
        } else {
            1
        };
        for k in 1..=rounds {
            self.one_round()?;
            if k % every == 0 && passed(deadline) {
                return Ok(k);
            }
        }
        Ok(rounds)
    }

    /// One round in the mode the choice just gave (`serial`: the calling thread alone), timed
    /// and recorded; its seconds, and whether it rebuilt the lists.
    fn chosen_round(&mut self, serial: bool) -> Result<(f64, bool), RunError> {
        self.serial_now = serial;
        let (t, built) = (Instant::now(), self.neigh.rebuilds);
        let done = self.one_round();
        self.serial_now = false;
        done?;
        let (secs, rebuilt) = (t.elapsed().as_secs_f64(), self.neigh.rebuilds != built);
        self.choice.record(secs, rebuilt);
        Ok((secs, rebuilt))
    }

    fn one_round(&mut self) -> Result<(), RunError> {
        let t0 = self.profiling.then(Instant::now);
        // The pool, unless this round runs on the calling thread alone.
        let pool = self.pool.clone().filter(|_| !self.serial_now);
        // Is the list still good for the positions now, and must this round measure the
        // displacements since its build exactly?
        let mut exact = false;
        if self.neigh.any() {
            let d = &mut self.disp;
            let stale = if !self.neigh.valid() {
                true
            } else if d.exact {
                self.neigh.stale(d.max2, d.second2)
                    || self.neigh.far_stale(&self.pos, d.max2.sqrt(), &mut d.far)
            } else if !self.neigh.stale_within(d.bound)
                && !self.neigh.far_stale(&self.pos, d.bound, &mut d.far)
            {
                false
            } else {
                // The bound says nothing more: measure (rare, see `Displacement`).
                let out = displacements(
                    &self.pos,
                    &self.neigh.ref_pos,
                    &self.neigh.tracked,
                    pool.as_deref(),
                );
                (d.exact, d.max2, d.second2) = (true, out.max_disp2, out.second_disp2);
                self.neigh.stale(d.max2, d.second2)
                    || self.neigh.far_stale(&self.pos, d.max2.sqrt(), &mut d.far)
            };
            if stale {
                self.neigh.set_far_speed(0.5 * d.step / self.model.tau);
                self.neigh.rebuild(
                    &self.model,
                    &self.pos,
                    &self.vel,
                    pool.as_deref(),
                    self.build >= Build::Avx2,
                );
                (d.exact, d.bound) = (false, 0.0);
                d.far = self.neigh.far_at_build();
                if self.profiling {
                    self.profile.rebuilds += 1;
                }
            }
            // Measure from the round whose bound, two more such steps on, might not do.
            exact = self.always_exact || d.exact || self.neigh.stale_within(d.bound + 2.0 * d.step);
        }
        if let Some(t0) = t0 {
            self.profile.search_s += t0.elapsed().as_secs_f64();
        }
        // With friction, the round marks the contacts and `friction::add_friction` follows it.
        let rubbing = self.model.any_friction && self.neigh.any();
        let n = self.pos.len();
        if rubbing && self.marks.len() != n {
            // A held atom's count stays 1: `z_i + 1` is the law's sum against it.
            self.marks = vec![0; n];
            self.counts = self.model.held.iter().map(|&h| h as u8).collect();
        }
        let marks = rubbing.then(|| Disjoint::new(&mut self.marks));
        let counts = rubbing.then(|| Disjoint::new(&mut self.counts));
        let inp = RoundIn {
            m: &self.model,
            pos: &self.pos,
            vel: &self.vel,
            extra: self.has_extra.then_some(&self.extra[..]),
            blocks: if self.neigh.any() { &self.neigh.blocks } else { &[] },
            tracked: &self.neigh.tracked,
            disp_from: match (self.neigh.any(), exact) {
                (false, _) => &[],
                (true, true) => &self.neigh.ref_pos,
                (true, false) => &self.pos,
            },
            moving: self.moving.as_deref(),
            marks: marks.as_ref(),
            counts: counts.as_ref(),
        };
        let mut out = if self.profiling {
            profiled_round(
                &inp,
                self.build,
                pool.as_deref(),
                &mut self.jbuf,
                &mut self.pos_next,
                &mut self.vel_next,
                &mut self.profile,
            )
        } else {
            let build = self.build;
            run_blocks(
                pool.as_deref(),
                &mut self.pos_next,
                &mut self.vel_next,
                |c, pn, vn| match rubbing {
                    false => fused_block(build, &inp, c, pn, vn),
                    true => fused_block_marking(build, &inp, c, pn, vn),
                },
            )
        };
        if rubbing {
            let t = self.profiling.then(Instant::now);
            let (pn, vn) = (&mut self.pos_next, &mut self.vel_next);
            let more = friction::add_friction(&mut self.friction, &inp, pool.as_deref(), self.build, pn, vn);
            out = blocks::merge(out, more);
            if let Some(t) = t {
                self.profile.friction_s += t.elapsed().as_secs_f64();
            }
        }
        if out.bad {
            return Err(self.runaway());
        }
        // Far atoms that did not reach the running top two moved no more than the largest.
        let far = out.far_disp2.max(out.max_disp2).sqrt();
        if exact {
            (self.disp.exact, self.disp.max2, self.disp.second2) = (true, out.max_disp2, out.second_disp2);
            // A bound since the build: as if nothing were known since.
            self.disp.far = FarSince {
                moved: far,
                ..self.neigh.far_at_build()
            };
        } else {
            self.disp.step = out.max_disp2.sqrt();
            self.disp.bound += self.disp.step;
            self.disp.far.moved += far;
        }
        if self.moving.is_none() {
            self.moving = Some(moving_runs(&self.model, &self.vel_next));
        }
        std::mem::swap(&mut self.pos, &mut self.pos_next);
        std::mem::swap(&mut self.vel, &mut self.vel_next);
        self.clear_impulses();
        self.round += 1;
        Ok(())
    }

    fn runaway(&self) -> RunError {
        let culprits: Vec<usize> = (0..self.model.n_atoms())
            .filter(|&i| !sound(self.pos_next[i], self.vel_next[i]))
            .collect();
        let nonfinite = culprits.iter().any(|&i| {
            self.pos_next[i]
                .iter()
                .chain(&self.vel_next[i])
                .any(|x| !x.is_finite())
        });
        RunError::Runaway {
            round: self.round + 1,
            n_bad: culprits.len(),
            atoms: culprits.into_iter().take(NAMED).collect(),
            reason: if nonfinite {
                "position or velocity became NaN or infinite"
            } else {
                "position or velocity grew past 1e12"
            },
        }
    }
}
