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

use rayon::prelude::*;

use crate::error::RunError;
use crate::forces::{add_term, length2, sub, Vec3, CONTACT2};
use crate::friction::Friction;
use crate::model::Model;
use crate::neighbours::{wide_available, BlockList, FarSince, Neighbours, CHUNK, DEFAULT_SKIN};
use crate::spans::{by_spans, Disjoint};
use crate::threads::PoolChoice;

/// Past this coordinate (in atom radii) a state counts as runaway: f64 then resolves positions
/// only to about 1e-4 radii, and no model of unit balls means it.
pub const RUNAWAY_COORDINATE: f64 = 1e12;

/// How many atoms to name in a runaway error.
const NAMED: usize = 8;

/// Below this many atoms (two blocks of [`CHUNK`]: a second thread needs a second full block to
/// do) a world runs on one thread by default (measured: docs/performance.md).
pub const PARALLEL_MIN_ATOMS: usize = 2 * CHUNK;

/// [`World::step_until`] reads the clock after every this many rounds of a model below
/// [`PARALLEL_MIN_ATOMS`] that runs without the thread choice (after every round otherwise).
pub const DEADLINE_EVERY: u64 = 8;

/// Has `deadline` (if any) passed?
fn passed(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// Time and work per phase, summed over the profiled rounds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Profile {
    /// Rounds profiled.
    pub rounds: u64,
    /// Seconds in neighbour-list rebuilds (grids and lists).
    pub search_s: f64,
    /// Seconds for the base impulse (gravity, caller's, damping) and the bond sums.
    pub bonds_s: f64,
    /// Seconds for the collision sums over the listed pairs.
    pub collisions_s: f64,
    /// Seconds for `v += j; c += tau v`, the soundness and displacement checks.
    pub integration_s: f64,
    /// Neighbour-list rebuilds.
    pub rebuilds: u64,
    /// Bond terms evaluated (each bond from each unheld end).
    pub bond_terms: u64,
    /// Listed collision pairs evaluated (from each unheld end).
    pub list_terms: u64,
    /// Of those, pairs closer than 2 (an impulse acted).
    pub contact_terms: u64,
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
    simd: bool,
    /// With `simd`: compile the round for AVX-512 VL too (32 vector registers), where the CPU has
    /// it.
    wide: bool,
    profiling: bool,
    profile: Profile,
    /// `(n_atoms, 3)` while profiling: the impulse between the passes.
    jbuf: Vec<Vec3>,
    /// Per block, the runs `(lo, hi)` of offsets of the atoms a round computes: all but the held
    /// atoms at rest, whose state both buffers already hold. `None` after the state was set from
    /// outside, until one round has written every atom.
    moving: Option<Vec<Vec<(u32, u32)>>>,
    /// The friction passes' buffers (grown in the first round with friction).
    friction: Friction,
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

/// The build of the round and the list search that worlds run on this CPU (unless told
/// otherwise): `"avx512"` (AVX2 with AVX-512 F/VL, POPCNT and BMI2), `"avx2"` or `"portable"`.
/// Timings from different builds are not comparable (docs/performance.md, twelfth pass).
pub fn simd_build() -> &'static str {
    match (simd_available(), wide_available()) {
        (true, true) => "avx512",
        (true, false) => "avx2",
        _ => "portable",
    }
}

pub(crate) fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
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
            simd: simd_available(),
            wide: wide_available(),
            profiling: false,
            profile: Profile::default(),
            jbuf: vec![],
            moving: None,
            friction: Friction::default(),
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
        self.simd = on && simd_available();
    }
    /// Use the AVX-512 builds of the list and the round where the CPU has them (the default), or
    /// stop at AVX2 (tests): the same lists and the same operations, so the same results.
    #[doc(hidden)]
    pub fn set_wide(&mut self, on: bool) {
        self.neigh.set_wide(on);
        self.wide = on && wide_available();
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
    /// each and being woken for the next (measured on a 2-core virtual machine: block-10648 on
    /// two threads 0.20 -> 0.16 ms a round; docs/performance.md, fourth pass). Where the world
    /// chooses its mode round by round (no thread count given), the rounds it runs on one thread
    /// do not enter the pool at all, and the cost of entering it (waking its threads: about
    /// 70 us on a 2-core virtual machine, when a caller steps one round at a time) counts
    /// against the pool's rounds.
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
                self.neigh
                    .rebuild(&self.model, &self.pos, &self.vel, pool.as_deref(), self.simd);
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
        // With friction, the caller's impulse plus friction (crate::friction) takes its place.
        let mut extra = self.has_extra.then_some(&self.extra[..]);
        if self.model.any_friction && self.neigh.any() {
            let (m, blocks, build) = (&self.model, &self.neigh.blocks, (self.simd, self.wide));
            let f = &mut self.friction;
            extra = Some(f.impulses(m, &self.pos, &self.vel, extra, blocks, pool.as_deref(), build));
        }
        let inp = RoundIn {
            m: &self.model,
            pos: &self.pos,
            vel: &self.vel,
            extra,
            blocks: if self.neigh.any() { &self.neigh.blocks } else { &[] },
            tracked: &self.neigh.tracked,
            disp_from: match (self.neigh.any(), exact) {
                (false, _) => &[],
                (true, true) => &self.neigh.ref_pos,
                (true, false) => &self.pos,
            },
            moving: self.moving.as_deref(),
        };
        let out = if self.profiling {
            profiled_round(
                &inp,
                self.simd,
                self.wide,
                pool.as_deref(),
                &mut self.jbuf,
                &mut self.pos_next,
                &mut self.vel_next,
                &mut self.profile,
            )
        } else {
            let (simd, wide) = (self.simd, self.wide);
            run_blocks(
                pool.as_deref(),
                &mut self.pos_next,
                &mut self.vel_next,
                |c, pn, vn| fused_block(simd, wide, &inp, c, pn, vn),
            )
        };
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

/// What a round reads.
struct RoundIn<'a> {
    m: &'a Model,
    pos: &'a [Vec3],
    vel: &'a [Vec3],
    extra: Option<&'a [Vec3]>,
    /// The collision lists by block; empty when no collision can act.
    blocks: &'a [BlockList],
    /// `(n_atoms,)`, empty when no collision can act: the atoms whose displacements count in the
    /// two largest ([`Neighbours`]' `tracked`: colliding atoms that are not far).
    tracked: &'a [bool],
    /// The positions that colliding atoms' displacements are measured from: the list's reference
    /// positions (the displacements since its build), or `pos` (this round's steps); empty when
    /// no collision can act.
    disp_from: &'a [Vec3],
    /// Per block, the runs of atoms to compute, if held atoms at rest may be skipped (both
    /// buffers already hold their state: a held atom keeps its velocity, so at rest it stays).
    moving: Option<&'a [Vec<(u32, u32)>]>,
}

/// Per block of [`CHUNK`] atoms, the runs of offsets of the atoms that are not held at rest.
fn moving_runs(m: &Model, vel: &[Vec3]) -> Vec<Vec<(u32, u32)>> {
    (0..vel.len().div_ceil(CHUNK))
        .map(|c| {
            let (base, end) = (c * CHUNK, (c * CHUNK + CHUNK).min(vel.len()));
            let mut runs: Vec<(u32, u32)> = vec![];
            for i in base..end {
                if m.held[i] && vel[i] == [0.0; 3] {
                    continue;
                }
                let o = (i - base) as u32;
                match runs.last_mut() {
                    Some(r) if r.1 == o => r.1 = o + 1,
                    _ => runs.push((o, o + 1)),
                }
            }
            runs
        })
        .collect()
}

/// The runs of block `c` a round computes: [`RoundIn::moving`]'s, or the whole block.
#[inline(always)]
fn runs_of<'a>(inp: &RoundIn<'a>, c: usize, len: usize, whole: &'a mut [(u32, u32); 1]) -> &'a [(u32, u32)] {
    match inp.moving {
        Some(mv) => &mv[c],
        None => {
            whole[0] = (0, len as u32);
            &whole[..]
        }
    }
}

/// How far the tracked atoms (those that may collide, less the far ones, which
/// `Neighbours::far_stale` checks on their own) may have moved since the collision list's build.
/// Measuring it exactly reads the list's reference positions (24 MB a round at a million atoms, a
/// fifth of a memory-bound round's traffic). So a round measures only the largest step a tracked
/// atom takes (from the positions it has read anyway), and their sum since the build bounds
/// every displacement: the two largest add up to at most twice the sum. While twice the sum is
/// below the skin, the list stands. From the round whose sum, two more such steps on, might not be,
/// the rounds measure the displacements exactly again, so that the rebuild comes when it would
/// have; a bound that runs out between two rounds anyway (a sudden push) is followed by one
/// exact pass before the next round. Either way the list is rebuilt only where it could miss a
/// contact, and the results never depend on when (see `Neighbours`).
#[derive(Debug, Clone, Copy, Default)]
struct Displacement {
    /// Are `max2` and `second2` the exact squared displacements since the build (of two different
    /// atoms), or is only `bound` known?
    exact: bool,
    max2: f64,
    second2: f64,
    /// The sum, over the rounds since the build, of the largest step of a colliding atom.
    bound: f64,
    /// The largest step of a colliding atom in the last round that measured steps.
    step: f64,
    /// The far atoms (see `Neighbours`) since they were last measured (or the build).
    far: FarSince,
}

/// The two largest squared displacements of the `tracked` atoms from `from` to `pos` (as a round
/// measures them), on `pool` if given.
fn displacements(
    pos: &[Vec3],
    from: &[Vec3],
    tracked: &[bool],
    pool: Option<&rayon::ThreadPool>,
) -> BlockOut {
    let block = |c: usize| {
        let mut out = BlockOut::default();
        for i in c * CHUNK..(c * CHUNK + CHUNK).min(pos.len()) {
            if tracked[i] {
                top_two(&mut out, norm2(sub(pos[i], from[i])));
            }
        }
        out
    };
    let blocks = pos.len().div_ceil(CHUNK);
    match pool {
        None => (0..blocks).map(block).fold(BlockOut::default(), merge),
        Some(p) => p.install(|| {
            (0..blocks)
                .into_par_iter()
                .map(block)
                .reduce(BlockOut::default, merge)
        }),
    }
}

/// Add the squared displacement `d2` of an atom to the running top two of `out`.
#[inline(always)]
fn top_two(out: &mut BlockOut, d2: f64) {
    // The running top two change rarely: a branch the CPU predicts, not a chain of NaN-aware
    // min/max through every atom. (A NaN is caught by `sound`.)
    if d2 > out.second_disp2 {
        if d2 > out.max_disp2 {
            out.second_disp2 = out.max_disp2;
            out.max_disp2 = d2;
        } else {
            out.second_disp2 = d2;
        }
    }
}

/// `|d|^2`, in the order every build uses.
#[inline(always)]
fn norm2(d: Vec3) -> f64 {
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// What a block of a round reports: order-independent reductions only.
#[derive(Debug, Clone, Copy, Default)]
struct BlockOut {
    bad: bool,
    /// The two largest squared displacements, of two different atoms.
    max_disp2: f64,
    second_disp2: f64,
    /// A bound on the squared displacements of the far atoms (colliding, not tracked): the
    /// largest of those that exceeded the running second largest (the others did not).
    far_disp2: f64,
    list_terms: u64,
    contact_terms: u64,
    bond_terms: u64,
}

fn merge(a: BlockOut, b: BlockOut) -> BlockOut {
    BlockOut {
        bad: a.bad | b.bad,
        max_disp2: a.max_disp2.max(b.max_disp2),
        far_disp2: a.far_disp2.max(b.far_disp2),
        second_disp2: a
            .max_disp2
            .min(b.max_disp2)
            .max(a.second_disp2.max(b.second_disp2)),
        list_terms: a.list_terms + b.list_terms,
        contact_terms: a.contact_terms + b.contact_terms,
        bond_terms: a.bond_terms + b.bond_terms,
    }
}

/// Run `f(block, a_block, b_block)` over the blocks of `a` and `b`, in parallel on `pool` if given
/// (each thread first on its own span of the blocks: [`by_spans`]).
fn run_blocks<F>(pool: Option<&rayon::ThreadPool>, a: &mut [Vec3], b: &mut [Vec3], f: F) -> BlockOut
where
    F: Fn(usize, &mut [Vec3], &mut [Vec3]) -> BlockOut + Sync,
{
    assert_eq!(a.len(), b.len());
    match pool {
        None => a
            .chunks_mut(CHUNK)
            .zip(b.chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (x, y))| f(c, x, y))
            .fold(BlockOut::default(), merge),
        Some(p) => {
            let (blocks, a, b) = (a.len().div_ceil(CHUNK), Disjoint::new(a), Disjoint::new(b));
            let block = |c: usize| {
                let r = (c * CHUNK, c * CHUNK + CHUNK);
                // SAFETY: `by_spans` hands out each block once.
                unsafe { f(c, a.range(r.0, r.1), b.range(r.0, r.1)) }
            };
            by_spans(p, blocks, 1, |c, _| block(c), merge)
        }
    }
}

/// As [`run_blocks`] over one array.
fn run_blocks1<F>(pool: Option<&rayon::ThreadPool>, a: &mut [Vec3], f: F) -> BlockOut
where
    F: Fn(usize, &mut [Vec3]) -> BlockOut + Sync,
{
    match pool {
        None => a
            .chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, x)| f(c, x))
            .fold(BlockOut::default(), merge),
        Some(p) => {
            let (blocks, a) = (a.len().div_ceil(CHUNK), Disjoint::new(a));
            // SAFETY: `by_spans` hands out each block once.
            let block = |c: usize| unsafe { f(c, a.range(c * CHUNK, c * CHUNK + CHUNK)) };
            by_spans(p, blocks, 1, |c, _| block(c), merge)
        }
    }
}

#[inline(always)]
fn sound(p: Vec3, v: Vec3) -> bool {
    // `<` is false for NaN, so this is also the finiteness test; `&`, not `&&`: no branches.
    let ok = |x: f64| x.abs() < RUNAWAY_COORDINATE;
    ok(p[0]) & ok(p[1]) & ok(p[2]) & ok(v[0]) & ok(v[1]) & ok(v[2])
}

#[inline(always)]
fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// The impulse on atom `i` that needs no partner: gravity, the caller's impulse, damping `-m v`.
#[inline(always)]
fn base_impulse(inp: &RoundIn<'_>, i: usize) -> Vec3 {
    let m = inp.m;
    // Without gravity anywhere every entry is +0.0, so the constant is the same bits.
    let mut j = if m.any_gravity { m.gravity[i] } else { [0.0; 3] };
    if let Some(e) = inp.extra {
        j = add(j, e[i]);
    }
    if m.any_damping {
        let damp = m.damping[i];
        if damp != 0.0 {
            let v = inp.vel[i];
            j = [j[0] - damp * v[0], j[1] - damp * v[1], j[2] - damp * v[2]];
        }
    }
    j
}

/// Four partial sums `acc[l] += f d` of one pair term, combined as `(a0 + a1) + (a2 + a3)`.
#[derive(Clone, Copy)]
struct Lanes {
    x: [f64; 4],
    y: [f64; 4],
    z: [f64; 4],
}

impl Lanes {
    #[inline(always)]
    fn new() -> Lanes {
        Lanes {
            x: [0.0; 4],
            y: [0.0; 4],
            z: [0.0; 4],
        }
    }
    #[inline(always)]
    fn add(&mut self, l: usize, f: f64, d: Vec3) {
        [self.x[l], self.y[l], self.z[l]] = add_term([self.x[l], self.y[l], self.z[l]], f, d);
    }
    #[inline(always)]
    fn total(&self) -> Vec3 {
        let s = |a: &[f64; 4]| (a[0] + a[1]) + (a[2] + a[3]);
        [s(&self.x), s(&self.y), s(&self.z)]
    }
}

/// `pos[k] - ci` for a partner index taken from the model's own lists.
#[inline(always)]
fn delta(pos: &[Vec3], k: u32, ci: Vec3) -> Vec3 {
    debug_assert!((k as usize) < pos.len());
    // SAFETY: bond partners and listed collision partners are atom indices of this model, checked
    // when the model (bonds) or the list (grid members) was built, and `pos` has one row per atom.
    sub(unsafe { *pos.get_unchecked(k as usize) }, ci)
}

/// Sum of the bond forces `d (1 - r^2 / |d|^2)` on atom `i` over its `count` bonds, bond `s`
/// being partner `partners[4 s]` with squared desired distance `r2[4 s]` (a lane of the model's
/// [`BondRows`](crate::model::BondRows)), in four interleaved partial sums (bond `s` into lane
/// `s % 4`).
#[inline(always)]
fn bond_sum(ci: Vec3, pos: &[Vec3], partners: &[u32], r2: &[f64], count: usize) -> Vec3 {
    let mut acc = Lanes::new();
    let full = count / 4 * 4;
    let mut term = |l: usize, s: usize| {
        let d = delta(pos, partners[4 * s], ci);
        acc.add(l, 1.0 - r2[4 * s] / length2(d), d);
    };
    for s in (0..full).step_by(4) {
        for l in 0..4 {
            term(l, s + l);
        }
    }
    for s in full..count {
        term(s - full, s);
    }
    acc.total()
}

/// The coordinates of the four atoms `ks` by axis, as `(x, y, z)` vectors: each atom's `(x, y)`
/// and `z` loaded and shuffled into place, which measured faster than three gathers here.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load4(
    pos: &[Vec3],
    ks: [u32; 4],
) -> (
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
) {
    // SAFETY (caller): `ks` are rows of `pos`.
    let row = |l: usize| pos.as_ptr().add(ks[l] as usize) as *const f64;
    load4_at([row(0), row(1), row(2), row(3)])
}

/// [`load4`] from the four positions at `rows`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load4_at(
    [r0, r1, r2, r3]: [*const f64; 4],
) -> (
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
) {
    use std::arch::x86_64::*;
    // SAFETY (caller): each of `rows` points at a position (three coordinates).
    let a02 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(r0)), _mm_loadu_pd(r2));
    let a13 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(r1)), _mm_loadu_pd(r3));
    let z01 = _mm_loadh_pd(_mm_load_sd(r0.add(2)), r1.add(2));
    let z23 = _mm_loadh_pd(_mm_load_sd(r2.add(2)), r3.add(2));
    (
        _mm256_unpacklo_pd(a02, a13),
        _mm256_unpackhi_pd(a02, a13),
        _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(z01), z23),
    )
}

/// [`bond_sum`] with explicit AVX2 and FMA: the same four lanes, the same operations in the same
/// order (its fused multiply-adds as `_mm256_fmadd_pd`), so bit-identical results; partners'
/// coordinates come from [`load4`]. For one atom alone (the rows of four go through
/// [`row_step_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn bond_sum_avx2(ci: Vec3, pos: &[Vec3], partners: &[u32], r2: &[f64], count: usize) -> Vec3 {
    use std::arch::x86_64::*;
    debug_assert!(count == 0 || 4 * (count - 1) < partners.len().min(r2.len()));
    let (cx, cy, cz) = (
        _mm256_set1_pd(ci[0]),
        _mm256_set1_pd(ci[1]),
        _mm256_set1_pd(ci[2]),
    );
    let one = _mm256_set1_pd(1.0);
    let (mut ax, mut ay, mut az) = (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
    let mut b = 0;
    while b < count {
        // Bonds b .. b + 4 in lanes 0..4; past `count` the lanes repeat the last bond and are
        // masked to an exact zero below (f and d forced to 0).
        let last = count - 1;
        let e = |l: usize| 4 * (b + l).min(last);
        let k = |l: usize| *partners.get_unchecked(e(l));
        let r = |l: usize| *r2.get_unchecked(e(l));
        // SAFETY: entries `4 s` for `s < count` exist (asserted above); partners are rows of
        // `pos` (see `delta`).
        let (x, y, z) = load4(pos, [k(0), k(1), k(2), k(3)]);
        let mut dx = _mm256_sub_pd(x, cx);
        let mut dy = _mm256_sub_pd(y, cy);
        let mut dz = _mm256_sub_pd(z, cz);
        let live = if count - b >= 4 {
            None
        } else {
            let lane = _mm256_set_epi64x(3, 2, 1, 0);
            let m = _mm256_cmpgt_epi64(_mm256_set1_epi64x((count - b) as i64), lane);
            let m = _mm256_castsi256_pd(m);
            dx = _mm256_and_pd(dx, m);
            dy = _mm256_and_pd(dy, m);
            dz = _mm256_and_pd(dz, m);
            Some(m)
        };
        let s2 = length2_axes([dx, dy, dz]);
        let mut f = _mm256_sub_pd(one, _mm256_div_pd(_mm256_set_pd(r(3), r(2), r(1), r(0)), s2));
        if let Some(m) = live {
            f = _mm256_and_pd(f, m);
        }
        [ax, ay, az] = add_terms([ax, ay, az], ([dx, dy, dz], f));
        b += 4;
    }
    let mut acc = Lanes::new();
    _mm256_storeu_pd(acc.x.as_mut_ptr(), ax);
    _mm256_storeu_pd(acc.y.as_mut_ptr(), ay);
    _mm256_storeu_pd(acc.z.as_mut_ptr(), az);
    acc.total()
}

/// Sum of the collision forces `d min(0, 1 - 4 / |d|^2)` on atom `i` over its listed partners,
/// one running sum in the list's (ascending) order. A listed pair at `|d| >= 2` adds exactly zero,
/// so the sum equals the sum over the pairs in contact, in index order, whatever else the list
/// holds: results do not depend on the skin or on when the list was built. Returns the sum and
/// how many pairs were in contact.
#[inline(always)]
fn collision_sum(ci: Vec3, pos: &[Vec3], partners: &[u32]) -> (Vec3, u64) {
    let mut j = [0.0; 3];
    let mut touching = 0u64;
    for &k in partners {
        let d = delta(pos, k, ci);
        let s2 = length2(d);
        let t = s2 < CONTACT2;
        let f = if t { 1.0 - CONTACT2 / s2 } else { 0.0 };
        j = add_term(j, f, d);
        touching += t as u64;
    }
    (j, touching)
}

/// Atom `i`'s bonds: its lane of the model's bond rows from its first entry, and their number.
#[inline(always)]
fn bonds_of(m: &Model, i: usize) -> (&[u32], &[f64], usize) {
    let (e, count) = m.rows.of(i);
    let r = &m.rows;
    (
        &r.partner[e.min(r.partner.len())..],
        &r.r2[e.min(r.r2.len())..],
        count,
    )
}

#[inline(always)]
fn list_of(blocks: &[BlockList], c: usize, o: usize) -> &[u32] {
    match blocks.get(c) {
        Some(l) if !l.start.is_empty() => &l.partner[l.start[o] as usize..l.start[o + 1] as usize],
        _ => &[],
    }
}

/// `v(n+1)`, `c(n+1)` of atom `i` from its impulse, with the soundness and displacement checks.
#[inline(always)]
fn integrate(inp: &RoundIn<'_>, i: usize, j: Option<Vec3>, out: &mut BlockOut) -> (Vec3, Vec3) {
    let m = inp.m;
    let (pi, vi) = (inp.pos[i], inp.vel[i]);
    let v = match j {
        Some(j) => add(vi, j),
        None => vi,
    };
    let p = [pi[0] + m.tau * v[0], pi[1] + m.tau * v[1], pi[2] + m.tau * v[2]];
    out.bad |= !sound(p, v);
    if m.collides[i] && !inp.disp_from.is_empty() {
        let d2 = norm2(sub(p, inp.disp_from[i]));
        if inp.tracked[i] {
            top_two(out, d2);
        } else if d2 > out.far_disp2 {
            out.far_disp2 = d2;
        }
    }
    (p, v)
}

/// The bond sum of atom `i`: the AVX2 kernel if `SIMD` (the caller checked the CPU).
#[inline(always)]
fn bonds_impulse<const SIMD: bool>(m: &Model, pos: &[Vec3], i: usize) -> Vec3 {
    let (bp, br, n) = bonds_of(m, i);
    #[cfg(target_arch = "x86_64")]
    if SIMD {
        // SAFETY: only instantiated with `SIMD` in the AVX2 and AVX-512 builds (`cpu_builds!`),
        // entered only where the CPU has AVX2.
        return unsafe { bond_sum_avx2(pos[i], pos, bp, br, n) };
    }
    bond_sum(pos[i], pos, bp, br, n)
}

/// One atom of a round, all phases fused: its new position and velocity.
#[inline(always)]
fn atom_step<const SIMD: bool>(inp: &RoundIn<'_>, c: usize, o: usize, out: &mut BlockOut) -> (Vec3, Vec3) {
    let m = inp.m;
    let i = c * CHUNK + o;
    let j = if m.held[i] {
        None
    } else {
        let ci = inp.pos[i];
        // Without bonds the sum is (0 + 0) + (0 + 0) = +0.0, added all the same.
        let b = if m.bonds.is_empty() {
            [0.0; 3]
        } else {
            bonds_impulse::<SIMD>(m, inp.pos, i)
        };
        let mut j = add(base_impulse(inp, i), b);
        let list = list_of(inp.blocks, c, o);
        if !list.is_empty() {
            j = add(j, collision_sum(ci, inp.pos, list).0);
        }
        Some(j)
    };
    integrate(inp, i, j, out)
}

/// One block of a round, all phases fused. The AVX2 build takes the atoms four at a time, one per
/// lane ([`row_step_avx2`]), where a whole row of four is to be computed and none of it is held;
/// every other atom goes alone.
#[inline(always)]
fn block_body<const SIMD: bool, const WIDE: bool>(
    inp: &RoundIn<'_>,
    c: usize,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
) -> BlockOut {
    let mut out = BlockOut::default();
    let mut whole = [(0, 0)];
    for &(lo, hi) in runs_of(inp, c, pn.len(), &mut whole) {
        let (lo, hi) = (lo as usize, hi as usize);
        let mut o = lo;
        while o < hi {
            #[cfg(target_arch = "x86_64")]
            if SIMD && whole_row(inp.m, o, hi, c * CHUNK + o) {
                // SAFETY: `SIMD` is only instantiated in the AVX2 and AVX-512 builds
                // (`cpu_builds!`); atoms `o .. o + 4` are in this block (`o + 4 <= hi`).
                unsafe { row_step_avx2::<WIDE>(inp, c, o, &mut pn[o..o + 4], &mut vn[o..o + 4], &mut out) };
                o += 4;
                continue;
            }
            let (p, v) = atom_step::<SIMD>(inp, c, o, &mut out);
            pn[o] = p;
            vn[o] = v;
            o += 1;
        }
    }
    out
}

/// `(x, y, z)` by axis of four consecutive rows `r[0..4]` (12 contiguous coordinates).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn by_axis(
    r: &[Vec3],
) -> (
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
) {
    use std::arch::x86_64::*;
    debug_assert!(r.len() >= 4);
    // SAFETY (caller): four rows, 12 doubles.
    let q = r.as_ptr() as *const f64;
    let (a, b, c) = (
        _mm256_loadu_pd(q),
        _mm256_loadu_pd(q.add(4)),
        _mm256_loadu_pd(q.add(8)),
    );
    // a = x0 y0 z0 x1, b = y1 z1 x2 y2, c = z2 x3 y3 z3.
    let p = _mm256_permute2f128_pd::<0x30>(a, b); // x0 y0 x2 y2
    let t = _mm256_permute2f128_pd::<0x21>(a, c); // z0 x1 z2 x3
    let u = _mm256_permute2f128_pd::<0x30>(b, c); // y1 z1 y3 z3
    (
        _mm256_blend_pd::<0b1010>(p, t),
        _mm256_shuffle_pd::<0b0101>(p, u),
        _mm256_blend_pd::<0b1010>(t, u),
    )
}

/// Store `(x, y, z)` by axis into four consecutive rows: the inverse of [`by_axis`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_rows(
    r: &mut [Vec3],
    x: std::arch::x86_64::__m256d,
    y: std::arch::x86_64::__m256d,
    z: std::arch::x86_64::__m256d,
) {
    use std::arch::x86_64::*;
    assert!(r.len() >= 4);
    let p = _mm256_unpacklo_pd(x, y); // x0 y0 x2 y2
    let u = _mm256_unpackhi_pd(y, z); // y1 z1 y3 z3
    let t = _mm256_shuffle_pd::<0b1010>(z, x); // z0 x1 z2 x3
    let q = r.as_mut_ptr() as *mut f64;
    _mm256_storeu_pd(q, _mm256_permute2f128_pd::<0x20>(p, t));
    _mm256_storeu_pd(q.add(4), _mm256_permute2f128_pd::<0x30>(u, p));
    _mm256_storeu_pd(q.add(8), _mm256_permute2f128_pd::<0x31>(t, u));
}

/// The term of one slot of a row of four (partners at `(x, y, z)` by axis, desired distances
/// squared `r2` by lane) for atoms at `c`, as its `d` by axis and its factor `f` (added by
/// [`add_terms`]); with `masked`, `f` is forced to `+0` in the lanes whose atom has no bond `s`
/// (`counts <= s`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn slot_term(
    (x, y, z): (
        std::arch::x86_64::__m256d,
        std::arch::x86_64::__m256d,
        std::arch::x86_64::__m256d,
    ),
    r2: std::arch::x86_64::__m256d,
    c: [std::arch::x86_64::__m256d; 3],
    counts: std::arch::x86_64::__m256i,
    s: usize,
    masked: bool,
) -> (Axes, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let (dx, dy, dz) = (
        _mm256_sub_pd(x, c[0]),
        _mm256_sub_pd(y, c[1]),
        _mm256_sub_pd(z, c[2]),
    );
    let s2 = length2_axes([dx, dy, dz]);
    let mut f = _mm256_sub_pd(_mm256_set1_pd(1.0), _mm256_div_pd(r2, s2));
    if masked {
        let live = _mm256_cmpgt_epi64(counts, _mm256_set1_epi64x(s as i64));
        f = _mm256_and_pd(f, _mm256_castsi256_pd(live));
    }
    ([dx, dy, dz], f)
}

/// `|d|^2` lane by lane from `d` by axis, as [`length2`]: `dz dz + (dy dy + dx dx)`, both
/// additions fused.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn length2_axes([dx, dy, dz]: Axes) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    _mm256_fmadd_pd(dz, dz, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dx, dx)))
}

/// `a + f d` by axis, one fused multiply-add an axis, as [`add_term`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn add_terms(a: Axes, (d, f): (Axes, std::arch::x86_64::__m256d)) -> Axes {
    use std::arch::x86_64::*;
    [
        _mm256_fmadd_pd(f, d[0], a[0]),
        _mm256_fmadd_pd(f, d[1], a[1]),
        _mm256_fmadd_pd(f, d[2], a[2]),
    ]
}

/// `a + t` by axis.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn add3(
    a: [std::arch::x86_64::__m256d; 3],
    t: [std::arch::x86_64::__m256d; 3],
) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    [
        _mm256_add_pd(a[0], t[0]),
        _mm256_add_pd(a[1], t[1]),
        _mm256_add_pd(a[2], t[2]),
    ]
}

/// `|x| < limit` lane by lane (`sign` is `-0.0`; false for NaN), as `sound`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn below(
    x: std::arch::x86_64::__m256d,
    sign: std::arch::x86_64::__m256d,
    limit: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, x), limit)
}

/// Four atoms `i .. i + 4` (`i = c CHUNK + o`, a row of the model's bond rows, none held), one per
/// lane, all phases: exactly [`atom_step`]'s operations in its order, so the same bits. Bond `s`
/// of each atom goes into partial sum `s % 4` of its lane; an atom with fewer bonds than its row
/// has slots adds exact zeros (`f` forced to `+0` past its count, and a partial sum that starts at
/// `+0` is never `-0`, so adding `+-0` leaves it unchanged). The collision lists are walked side by
/// side ([`row_collisions`]). Writes the four new positions and velocities into `pn`, `vn`.
///
/// Not compiled on its own: always inlined into the AVX2 and the AVX-512 builds of the block
/// (`fused_block`), whose instruction sets its intrinsics then use.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn row_step_avx2<const WIDE: bool>(
    inp: &RoundIn<'_>,
    c: usize,
    o: usize,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
    out: &mut BlockOut,
) {
    let i = c * CHUNK + o;
    let (at, vel) = (axes(&inp.pos[i..i + 4]), axes(&inp.vel[i..i + 4]));
    let j = row_impulse::<WIDE>(inp, i, at, vel);
    let (j, _) = row_collisions::<false, WIDE>(inp, c, o, at, j);
    row_integrate(inp, i, at, vel, j, pn, vn, out);
}

/// Four atoms' coordinates (or velocities, impulses) by axis.
#[cfg(target_arch = "x86_64")]
type Axes = [std::arch::x86_64::__m256d; 3];

/// [`by_axis`] as [`Axes`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn axes(r: &[Vec3]) -> Axes {
    let (x, y, z) = by_axis(r);
    [x, y, z]
}

/// The impulse without collisions on the row of four atoms `i .. i + 4` at `at` with velocities
/// `vel`, by axis: the base impulse plus the bond sum, as `atom_step` (see [`row_step_avx2`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn row_impulse<const WIDE: bool>(inp: &RoundIn<'_>, i: usize, at: Axes, vel: Axes) -> Axes {
    use std::arch::x86_64::*;
    let m = inp.m;
    let rows = &m.rows;
    let g = i / 4;
    let (s0, s1) = (rows.start[g] as usize, rows.start[g + 1] as usize);
    let cnt = &rows.count[i..i + 4];
    let full = cnt[0].min(cnt[1]).min(cnt[2]).min(cnt[3]) as usize;

    // Bonds: slot s of the row into partial sum s % 4.
    let zero = _mm256_setzero_pd();
    let counts = _mm256_cvtepu32_epi64(_mm_loadu_si128(cnt.as_ptr() as *const __m128i));
    let (mut a0, mut a1, mut a2, mut a3) = ([zero; 3], [zero; 3], [zero; 3], [zero; 3]);
    let slots = s1 - s0;
    // Every lane has a bond in the slots below `full`; the rest are masked. Slot s goes into
    // partial sum s % 4, from the bond rows or from their patterns (the same bonds). With
    // AVX-512's 32 registers, the four partial sums (twelve registers) go side by side; in the
    // AVX2 build's sixteen they spilled (docs/performance.md), so there one at a time where a
    // row has more than two groups of four slots (three accumulators live, the centres kept in
    // registers): each still adds its slots in ascending order, so the same sums.
    macro_rules! slot_loop {
        ($term:expr) => {{
            let term = $term;
            if !WIDE && slots > 8 {
                for k in 0..4 {
                    let mut p = [zero; 3];
                    let mut s = k;
                    while s < full {
                        p = add_terms(p, term(s, false));
                        s += 4;
                    }
                    while s < slots {
                        p = add_terms(p, term(s, true));
                        s += 4;
                    }
                    match k {
                        0 => a0 = p,
                        1 => a1 = p,
                        2 => a2 = p,
                        _ => a3 = p,
                    }
                }
            } else {
                let mut s = 0;
                while s + 4 <= full {
                    a0 = add_terms(a0, term(s, false));
                    a1 = add_terms(a1, term(s + 1, false));
                    a2 = add_terms(a2, term(s + 2, false));
                    a3 = add_terms(a3, term(s + 3, false));
                    s += 4;
                }
                while s < slots {
                    let masked = s + 4 > full;
                    a0 = add_terms(a0, term(s, masked));
                    if s + 1 < slots {
                        a1 = add_terms(a1, term(s + 1, masked));
                    }
                    if s + 2 < slots {
                        a2 = add_terms(a2, term(s + 2, masked));
                    }
                    if s + 3 < slots {
                        a3 = add_terms(a3, term(s + 3, masked));
                    }
                    s += 4;
                }
            }
        }};
    }
    match &rows.patterns {
        Some(sp) => {
            let (cp, tp) = (sp.code.as_ptr().add(s0), sp.table.as_ptr());
            let base = inp.pos.as_ptr().add(i) as *const u8;
            slot_loop!(|s: usize, masked: bool| {
                // SAFETY: `code` has an entry per slot and each names a pattern of `table`,
                // whose offsets lead from atom `i` to rows of `pos` (`SlotPatterns::new`).
                let p = &*tp.add(*cp.add(s) as usize);
                let row = |l: usize| base.offset(p.at[l] as isize) as *const f64;
                let xyz = load4_at([row(0), row(1), row(2), row(3)]);
                slot_term(xyz, _mm256_loadu_pd(p.r2.as_ptr()), at, counts, s, masked)
            });
        }
        None => {
            let (pp, rp) = (rows.partner.as_ptr(), rows.r2.as_ptr());
            slot_loop!(|s: usize, masked: bool| {
                // SAFETY: entries `4 s0 .. 4 s1` exist (`s < s1 - s0`); their partners are
                // rows of `pos`.
                let (pp, rp) = (pp.add(4 * (s0 + s)), rp.add(4 * (s0 + s)));
                let xyz = load4(inp.pos, [*pp, *pp.add(1), *pp.add(2), *pp.add(3)]);
                slot_term(xyz, _mm256_loadu_pd(rp), at, counts, s, masked)
            });
        }
    }
    let b = add3(add3(a0, a1), add3(a2, a3));
    let (bx, by, bz) = (b[0], b[1], b[2]);

    // The impulse without partners, as `base_impulse`.
    let [vx, vy, vz] = vel;
    // A row of four has no held atom: where every free atom has the same gravity and damping,
    // the row takes them from the model, not from its arrays (the same values).
    let (mut jx, mut jy, mut jz) = match (m.any_gravity, m.free_gravity) {
        (false, _) => (zero, zero, zero),
        (true, Some(g)) => (_mm256_set1_pd(g[0]), _mm256_set1_pd(g[1]), _mm256_set1_pd(g[2])),
        (true, None) => by_axis(&m.gravity[i..i + 4]),
    };
    if let Some(e) = inp.extra {
        let (ex, ey, ez) = by_axis(&e[i..i + 4]);
        jx = _mm256_add_pd(jx, ex);
        jy = _mm256_add_pd(jy, ey);
        jz = _mm256_add_pd(jz, ez);
    }
    if m.any_damping {
        let damp = match m.free_damping {
            Some(d) => _mm256_set1_pd(d),
            None => _mm256_loadu_pd(m.damping[i..i + 4].as_ptr()),
        };
        let on = _mm256_cmp_pd::<_CMP_NEQ_UQ>(damp, zero);
        jx = _mm256_blendv_pd(jx, _mm256_sub_pd(jx, _mm256_mul_pd(damp, vx)), on);
        jy = _mm256_blendv_pd(jy, _mm256_sub_pd(jy, _mm256_mul_pd(damp, vy)), on);
        jz = _mm256_blendv_pd(jz, _mm256_sub_pd(jz, _mm256_mul_pd(damp, vz)), on);
    }
    [
        _mm256_add_pd(jx, bx),
        _mm256_add_pd(jy, by),
        _mm256_add_pd(jz, bz),
    ]
}

/// `j` plus the collision sums of the row of four atoms `o .. o + 4` of block `c` (those that have
/// a list), by axis: each lane runs through its atom's list in order (one running sum per atom,
/// as `collision_sum`), the lanes whose list has ended adding exact zeros. With `COUNT`, also how
/// many listed pairs were in contact.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn row_collisions<const COUNT: bool, const WIDE: bool>(
    inp: &RoundIn<'_>,
    c: usize,
    o: usize,
    at: Axes,
    j: Axes,
) -> (Axes, u64) {
    use std::arch::x86_64::*;
    let [mut jx, mut jy, mut jz] = j;
    let [cx, cy, cz] = at;
    let one = _mm256_set1_pd(1.0);
    let zero = _mm256_setzero_pd();
    let mut touching = 0u64;
    let lists = [
        list_of(inp.blocks, c, o),
        list_of(inp.blocks, c, o + 1),
        list_of(inp.blocks, c, o + 2),
        list_of(inp.blocks, c, o + 3),
    ];
    let lens = [lists[0].len(), lists[1].len(), lists[2].len(), lists[3].len()];
    let longest = lens[0].max(lens[1]).max(lens[2]).max(lens[3]);
    if longest > 0 {
        // Each lane reads `longest` entries from its list's start: past its end (an empty list
        // included) it reads the next lists or the block's padding, which are atoms too, and
        // masks them out.
        let src = [
            lists[0].as_ptr(),
            lists[1].as_ptr(),
            lists[2].as_ptr(),
            lists[3].as_ptr(),
        ];
        let lens_v = _mm256_set_epi64x(lens[3] as i64, lens[2] as i64, lens[1] as i64, lens[0] as i64);
        let four = _mm256_set1_pd(CONTACT2);
        let (mut sx, mut sy, mut sz) = (zero, zero, zero);
        for t in 0..longest {
            // SAFETY: a block's lists are followed by as many entries as its longest list holds
            // (`BlockList`), and `t < longest`; every entry is a row of `pos`.
            let ks = [*src[0].add(t), *src[1].add(t), *src[2].add(t), *src[3].add(t)];
            let (x, y, z) = load4(inp.pos, ks);
            let (dx, dy, dz) = (_mm256_sub_pd(x, cx), _mm256_sub_pd(y, cy), _mm256_sub_pd(z, cz));
            let s2 = length2_axes([dx, dy, dz]);
            let f = if WIDE {
                // The same lanes in AVX-512 mask registers: `f` is `+0` outside them.
                let live = _mm256_cmpgt_epi64_mask(lens_v, _mm256_set1_epi64x(t as i64));
                let touch = _mm256_mask_cmp_pd_mask::<_CMP_LT_OQ>(live, s2, four);
                if COUNT {
                    touching += touch.count_ones() as u64;
                }
                _mm256_maskz_sub_pd(touch, one, _mm256_div_pd(four, s2))
            } else {
                let live = _mm256_castsi256_pd(_mm256_cmpgt_epi64(lens_v, _mm256_set1_epi64x(t as i64)));
                let touch = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(s2, four), live);
                if COUNT {
                    touching += _mm256_movemask_pd(touch).count_ones() as u64;
                }
                _mm256_and_pd(_mm256_sub_pd(one, _mm256_div_pd(four, s2)), touch)
            };
            [sx, sy, sz] = add_terms([sx, sy, sz], ([dx, dy, dz], f));
        }
        // Only the atoms with a list add their sum (`atom_step` adds none otherwise).
        let has = _mm256_castsi256_pd(_mm256_cmpgt_epi64(lens_v, _mm256_setzero_si256()));
        jx = _mm256_blendv_pd(jx, _mm256_add_pd(jx, sx), has);
        jy = _mm256_blendv_pd(jy, _mm256_add_pd(jy, sy), has);
        jz = _mm256_blendv_pd(jz, _mm256_add_pd(jz, sz), has);
    }
    ([jx, jy, jz], touching)
}

/// The new positions and velocities of the row of four atoms `i .. i + 4` (none held) from their
/// impulses `j` by axis, into `pn`, `vn`, with the soundness and displacement checks, as
/// `integrate`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn row_integrate(
    inp: &RoundIn<'_>,
    i: usize,
    at: Axes,
    vel: Axes,
    j: Axes,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
    out: &mut BlockOut,
) {
    use std::arch::x86_64::*;
    let m = inp.m;
    let [jx, jy, jz] = j;
    let [cx, cy, cz] = at;
    let [vx, vy, vz] = vel;
    let (vx, vy, vz) = (
        _mm256_add_pd(vx, jx),
        _mm256_add_pd(vy, jy),
        _mm256_add_pd(vz, jz),
    );
    let tau = _mm256_set1_pd(m.tau);
    let px = _mm256_add_pd(cx, _mm256_mul_pd(tau, vx));
    let py = _mm256_add_pd(cy, _mm256_mul_pd(tau, vy));
    let pz = _mm256_add_pd(cz, _mm256_mul_pd(tau, vz));
    let sign = _mm256_set1_pd(-0.0);
    let limit = _mm256_set1_pd(RUNAWAY_COORDINATE);
    let all = _mm256_and_pd(
        _mm256_and_pd(
            _mm256_and_pd(below(px, sign, limit), below(py, sign, limit)),
            below(pz, sign, limit),
        ),
        _mm256_and_pd(
            _mm256_and_pd(below(vx, sign, limit), below(vy, sign, limit)),
            below(vz, sign, limit),
        ),
    );
    out.bad |= _mm256_movemask_pd(all) != 0xf;
    if !inp.disp_from.is_empty() {
        let (rx, ry, rz) = by_axis(&inp.disp_from[i..i + 4]);
        let (dx, dy, dz) = (
            _mm256_sub_pd(px, rx),
            _mm256_sub_pd(py, ry),
            _mm256_sub_pd(pz, rz),
        );
        let d2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
            _mm256_mul_pd(dz, dz),
        );
        let above = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(d2, _mm256_set1_pd(out.second_disp2)));
        if above != 0 {
            // Rare: the running top two, lane by lane in atom order, as `integrate`.
            let mut d = [0.0f64; 4];
            _mm256_storeu_pd(d.as_mut_ptr(), d2);
            for (l, &d2) in d.iter().enumerate() {
                if inp.tracked[i + l] {
                    top_two(out, d2);
                } else if m.collides[i + l] && d2 > out.far_disp2 {
                    out.far_disp2 = d2;
                }
            }
        }
    }
    store_rows(pn, px, py, pz);
    store_rows(vn, vx, vy, vz);
}

// The fused round in its three builds. With AVX-512 F/VL the same 256-bit code has 32 vector
// registers instead of 16, so the row kernel's twelve partial sums, its centres and its
// temporaries need no spills (7-16% on bond-heavy rounds, measured).
cpu_builds!(
    fn fused_block(inp: &RoundIn<'_>, c: usize, pn: &mut [Vec3], vn: &mut [Vec3]) -> BlockOut =
        block_body::<[false, false], [true, false], [true, true]>
);

/// Are atoms `i .. i + 4` a row the SIMD builds take four at a time: inside `0..len` of the block
/// (`o = i % CHUNK`), row-aligned, none held?
#[inline(always)]
fn whole_row(m: &Model, o: usize, hi: usize, i: usize) -> bool {
    o.is_multiple_of(4) && o + 4 <= hi && {
        let h = &m.held[i..i + 4];
        !(h[0] | h[1] | h[2] | h[3])
    }
}

/// The profiled round's first pass over block `c`: `jb` = base impulse plus bonds (rows of four in
/// the SIMD builds, as the fused round).
#[inline(always)]
fn bonds_pass<const SIMD: bool, const WIDE: bool>(inp: &RoundIn<'_>, c: usize, jb: &mut [Vec3]) -> BlockOut {
    let m = inp.m;
    let mut out = BlockOut::default();
    let mut o = 0;
    while o < jb.len() {
        let i = c * CHUNK + o;
        #[cfg(target_arch = "x86_64")]
        if SIMD && whole_row(m, o, jb.len(), i) {
            // SAFETY: as in `block_body`.
            unsafe {
                let at = axes(&inp.pos[i..i + 4]);
                let [x, y, z] = row_impulse::<WIDE>(inp, i, at, axes(&inp.vel[i..i + 4]));
                store_rows(&mut jb[o..o + 4], x, y, z);
            }
            out.bond_terms += m.rows.count[i..i + 4].iter().map(|&n| n as u64).sum::<u64>();
            o += 4;
            continue;
        }
        if !m.held[i] {
            jb[o] = add(base_impulse(inp, i), bonds_impulse::<SIMD>(m, inp.pos, i));
            out.bond_terms += m.rows.count[i] as u64;
        }
        o += 1;
    }
    out
}

/// The second pass: `jb` plus the collision sums, counting the listed pairs and those in contact.
#[inline(always)]
fn collisions_pass<const SIMD: bool, const WIDE: bool>(
    inp: &RoundIn<'_>,
    c: usize,
    jb: &mut [Vec3],
) -> BlockOut {
    let m = inp.m;
    let mut out = BlockOut::default();
    let mut o = 0;
    while o < jb.len() {
        let i = c * CHUNK + o;
        #[cfg(target_arch = "x86_64")]
        if SIMD && whole_row(m, o, jb.len(), i) {
            // SAFETY: as in `block_body`.
            unsafe {
                let at = axes(&inp.pos[i..i + 4]);
                let ([x, y, z], touching) = row_collisions::<true, WIDE>(inp, c, o, at, axes(&jb[o..o + 4]));
                store_rows(&mut jb[o..o + 4], x, y, z);
                out.contact_terms += touching;
            }
            out.list_terms += (0..4)
                .map(|l| list_of(inp.blocks, c, o + l).len() as u64)
                .sum::<u64>();
            o += 4;
            continue;
        }
        let list = list_of(inp.blocks, c, o);
        if !m.held[i] && !list.is_empty() {
            let (s, touching) = collision_sum(inp.pos[i], inp.pos, list);
            jb[o] = add(jb[o], s);
            out.list_terms += list.len() as u64;
            out.contact_terms += touching;
        }
        o += 1;
    }
    out
}

/// The third pass: new positions and velocities of the atoms the round computes, from `jbuf`.
#[inline(always)]
fn integration_pass<const SIMD: bool>(
    inp: &RoundIn<'_>,
    jbuf: &[Vec3],
    c: usize,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
) -> BlockOut {
    let m = inp.m;
    let mut out = BlockOut::default();
    let mut whole = [(0, 0)];
    for &(lo, hi) in runs_of(inp, c, pn.len(), &mut whole) {
        let (lo, hi) = (lo as usize, hi as usize);
        let mut o = lo;
        while o < hi {
            let i = c * CHUNK + o;
            #[cfg(target_arch = "x86_64")]
            if SIMD && whole_row(m, o, hi, i) {
                // SAFETY: as in `block_body`.
                unsafe {
                    let (at, vel) = (axes(&inp.pos[i..i + 4]), axes(&inp.vel[i..i + 4]));
                    let (pn, vn) = (&mut pn[o..o + 4], &mut vn[o..o + 4]);
                    row_integrate(inp, i, at, vel, axes(&jbuf[i..i + 4]), pn, vn, &mut out);
                }
                o += 4;
                continue;
            }
            let j = (!m.held[i]).then(|| jbuf[i]);
            let (p, v) = integrate(inp, i, j, &mut out);
            pn[o] = p;
            vn[o] = v;
            o += 1;
        }
    }
    out
}

// The profiled passes in the same three builds as the fused round.
cpu_builds!(
    fn bonds_pass_in(inp: &RoundIn<'_>, c: usize, jb: &mut [Vec3]) -> BlockOut =
        bonds_pass::<[false, false], [true, false], [true, true]>
);
cpu_builds!(
    fn collisions_pass_in(inp: &RoundIn<'_>, c: usize, jb: &mut [Vec3]) -> BlockOut =
        collisions_pass::<[false, false], [true, false], [true, true]>
);
cpu_builds!(
    fn integration_pass_in(
        inp: &RoundIn<'_>,
        jbuf: &[Vec3],
        c: usize,
        pn: &mut [Vec3],
        vn: &mut [Vec3],
    ) -> BlockOut = integration_pass::<false, true, true>
);

/// One round as three timed passes through `jbuf` (bonds with the base impulse, collisions,
/// integration), in the same builds and rows of four as the fused round: the same sums in the
/// same order, so the same results, and phase times that divide the fused round's work.
#[allow(clippy::too_many_arguments)]
fn profiled_round(
    inp: &RoundIn<'_>,
    simd: bool,
    wide: bool,
    pool: Option<&rayon::ThreadPool>,
    jbuf: &mut [Vec3],
    pos_next: &mut [Vec3],
    vel_next: &mut [Vec3],
    prof: &mut Profile,
) -> BlockOut {
    let t = Instant::now();
    let ob = run_blocks1(pool, jbuf, |c, jb| bonds_pass_in(simd, wide, inp, c, jb));
    let t1 = Instant::now();
    let oc = run_blocks1(pool, jbuf, |c, jb| collisions_pass_in(simd, wide, inp, c, jb));
    let t2 = Instant::now();
    let jb: &[Vec3] = jbuf;
    let oi = run_blocks(pool, pos_next, vel_next, |c, pn, vn| {
        integration_pass_in(simd, wide, inp, jb, c, pn, vn)
    });
    let t3 = Instant::now();
    prof.rounds += 1;
    prof.bonds_s += (t1 - t).as_secs_f64();
    prof.collisions_s += (t2 - t1).as_secs_f64();
    prof.integration_s += (t3 - t2).as_secs_f64();
    prof.bond_terms += ob.bond_terms;
    prof.list_terms += oc.list_terms;
    prof.contact_terms += oc.contact_terms;
    oi
}

#[cfg(test)]
mod tests {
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
}
