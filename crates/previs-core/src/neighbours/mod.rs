//! The collision neighbour list (a Verlet list with a skin): for every atom that may feel a
//! collision impulse, the atoms it may collide with that were closer than `2 + skin` at the last
//! build, sorted by index. While the two largest displacements since the build (of two different
//! atoms) add up to less than `skin`, every pair closer than 2 is in the list (two atoms close in
//! by at most the sum of their displacements), so a round only evaluates the listed pairs, with the
//! force law's own `|d| < 2` test. The list is rebuilt when they add up to more, or the positions
//! were set from outside.
//!
//! Far atoms are the exception: a listed atom whose list is empty and which was farther than
//! `2 + c` from every atom it may collide with (`c`, its clearance, bounded from the bounding boxes
//! of those atoms' components, at least twice the skin). Its displacement is left out of the two
//! largest; its own pairs are safe while its displacement plus the largest of all is below `c`.
//! So an atom that falls past the floor or is thrown far away does not make every list rebuild
//! every round (paper-balls past its 4000 rounds: from every round to one in a hundred).
//!
//! Built from one [`CellGrid`] per component (cells of size `2 + skin`); an atom queries only the
//! grids of components it may collide with, and only if it is within reach of their bounding box.
//! Held atoms get no list: their impulse is cancelled anyway. Lists are stored per block of
//! [`CHUNK`] atoms, so that a parallel build writes each block's list on its own and a round reads
//! it back block by block; a list's content depends on positions only, never on threads. Where
//! a component collides only with itself (a fluid), the SIMD builds (AVX2, AVX-512) find the
//! lists of up to four members of a cell in one scan of the cells around it, within a task of
//! consecutive blocks.

use rayon::prelude::*;

use crate::cells::CellGrid;
use crate::cpu::Build;
use crate::forces::{dot, sub, Vec3, CONTACT};
use crate::model::Model;
use crate::spans::{by_spans, Disjoint};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod block_list;
mod cell_scan;
mod fill;
mod gather;
#[cfg(test)]
mod tests;

pub(crate) use block_list::listed;
use block_list::{keep_fastest, Far, FAR_MOST};
pub use block_list::{BlockList, CHUNK};
use cell_scan::{Caches, CellCache};
use fill::fill_block;

/// The default skin (atom radii): a wider one rebuilds the lists less often, and makes them longer.
pub const DEFAULT_SKIN: f64 = 1.0;

/// The Verlet list of a model and what it needs to rebuild itself.
#[derive(Debug, Clone)]
pub struct Neighbours {
    skin: f64,
    valid: bool,
    /// Does any atom need a list at all?
    any: bool,
    /// `(n_atoms, 3)`: positions at the last build.
    pub(crate) ref_pos: Vec<Vec3>,
    /// Per component: its atoms (ascending), whether some listed atom may collide with it, and
    /// its grid.
    members: Vec<Vec<u32>>,
    used: Vec<bool>,
    grids: Vec<CellGrid>,
    /// Per component: is its grid current for every later build (all its atoms held and at rest
    /// when it was built, so they cannot move until the state is set from outside)?
    frozen: Vec<bool>,
    /// Per component `g`: the components its atoms may collide with (`g` itself if it has a
    /// self-collision rule).
    targets: Vec<Vec<usize>>,
    /// `(ceil(n_atoms / CHUNK),)`: the lists, block by block.
    pub(crate) blocks: Vec<BlockList>,
    /// Per component, at the last build: were its atoms' lists within it found a cell at a time
    /// (it collides with itself, every member with every other, and the SIMD scan has its
    /// single-precision copies in whole-cutoff cells)? The candidates around a cell are then
    /// loaded once for up to four of its members in the same task of the fill, not once for
    /// each; the other components it may collide with (a fluid's tank) are searched atom by atom
    /// and the list sorted whole. The lists are the same.
    grouped: Vec<bool>,
    /// Find lists a cell at a time where it can ([`Neighbours::set_cell_scan`]).
    cell_scan: bool,
    /// The lists a task found a cell at a time: one for each thread of the last pool, and one
    /// for the caller (only one task at a time takes each).
    caches: Caches,
    /// `(n_atoms,)`, empty if no atom has a list: does the atom's displacement count in the two
    /// largest that decide a rebuild (it may collide and is not far)?
    pub(crate) tracked: Vec<bool>,
    /// The far atoms of the last build, ascending: listed atoms with an empty list that
    /// were farther than `2 + clearance` from every atom they may collide with, with a clearance
    /// of at least twice the skin, faster than `far_speed` (at most [`FAR_MOST`], the fastest,
    /// so that checking them costs next to nothing). Their displacements do not count in the two
    /// largest; instead each far atom's list stands while its displacement plus the largest of
    /// all is below its clearance ([`Neighbours::far_stale`]). So one fast atom far from
    /// everything (a ball thrown away, an atom falling past the floor) does not make every list
    /// rebuild every round.
    far: Vec<Far>,
    /// The smallest clearance of the far atoms.
    far_least: f64,
    /// Look for far atoms at all (tests turn it off to compare).
    far_on: bool,
    /// Only atoms faster than this at the build become far ([`Neighbours::set_far_speed`]).
    far_speed: f64,
    /// Builds since the world was made.
    pub rebuilds: u64,
    /// Allow the AVX-512 build where the SIMD builds are asked for ([`Neighbours::set_wide`]).
    wide: bool,
}

/// What is known of the far atoms' displacements (see [`Neighbours::far_stale`]): each has moved
/// at most `moved` since it was last measured (or the build), when the largest was `most` and the
/// largest `d_f - 0.999 c_f` was `worst`.
#[derive(Debug, Clone, Copy, Default)]
pub struct FarSince {
    pub moved: f64,
    pub worst: f64,
    pub most: f64,
}

impl Neighbours {
    /// An empty (invalid) list for `m` with the given skin.
    pub fn new(m: &Model, skin: f64) -> Neighbours {
        let n = m.n_atoms();
        let g = m.n_groups;
        let mut members = vec![vec![]; g];
        for i in 0..n {
            members[m.group[i] as usize].push(i as u32);
        }
        let targets: Vec<Vec<usize>> = (0..g)
            .map(|a| {
                (0..g)
                    .filter(|&b| {
                        if a == b {
                            m.self_gap[a] > 0
                        } else {
                            m.allow[a * g + b] && !members[b].is_empty()
                        }
                    })
                    .collect()
            })
            .collect();
        let mut used = vec![false; g];
        let mut any = false;
        for i in 0..n {
            if listed(m, i) {
                any = true;
                for &h in &targets[m.group[i] as usize] {
                    used[h] = true;
                }
            }
        }
        Neighbours {
            skin,
            valid: false,
            any,
            ref_pos: if any { vec![[0.0; 3]; n] } else { vec![] },
            members,
            used,
            grids: vec![CellGrid::default(); g],
            frozen: vec![false; g],
            targets,
            blocks: vec![BlockList::default(); n.div_ceil(CHUNK)],
            grouped: vec![false; g],
            cell_scan: true,
            caches: Caches::default(),
            tracked: if any { m.collides.clone() } else { vec![] },
            far: vec![],
            far_least: f64::INFINITY,
            far_on: true,
            far_speed: 0.0,
            rebuilds: 0,
            wide: true,
        }
    }

    /// The skin, in atom radii.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Use the AVX-512 list build where the CPU has it (the default), or stop at AVX2 (tests):
    /// the lists are the same either way.
    pub fn set_wide(&mut self, on: bool) {
        self.wide = on;
        self.invalidate();
    }

    /// Find the lists of a component that collides only with itself a cell at a time where a
    /// SIMD build can (the default), or atom by atom (tests): the lists are the same.
    pub fn set_cell_scan(&mut self, on: bool) {
        self.cell_scan = on;
        self.invalidate();
    }

    /// Change the skin; the list is rebuilt before the next round.
    pub fn set_skin(&mut self, skin: f64) {
        assert!(skin.is_finite() && skin >= 0.0, "skin must be finite and >= 0");
        self.skin = skin;
        self.invalidate();
    }

    /// Does any atom of the model have a list (some collision can act)?
    pub fn any(&self) -> bool {
        self.any
    }

    /// Forget the list and every grid (state set from outside): rebuilt before the next round.
    pub fn invalidate(&mut self) {
        self.valid = false;
        self.frozen.iter_mut().for_each(|f| *f = false);
    }

    /// Must the list be rebuilt before a round at positions whose largest and second-largest
    /// squared displacements since the build (of two different atoms) are `max_disp2` and
    /// `second_disp2`? A pair at `2 + skin` or farther at the build is now at least
    /// `2 + skin - d_i - d_k >= 2 + skin - (d1 + d2)` apart: not in contact while `d1 + d2 < skin`.
    #[inline]
    pub fn stale(&self, max_disp2: f64, second_disp2: f64) -> bool {
        // 0.999: a margin far above rounding, so that a pair can never reach contact unlisted.
        !self.valid || max_disp2.sqrt() + second_disp2.sqrt() >= 0.999 * self.skin
    }

    /// Must the list be rebuilt when every atom may have moved up to `bound` since the build (so
    /// the two largest displacements add up to at most `2 bound`)? As [`Neighbours::stale`].
    pub fn stale_within(&self, bound: f64) -> bool {
        !self.valid || 2.0 * bound >= 0.999 * self.skin
    }

    /// Must the list be rebuilt for a far atom, at positions `pos` where every other atom may have
    /// moved up to `near` since the build? A pair of far atom `f` and any atom `k` it may collide
    /// with was at least `2 + c_f` apart (its clearance), so it is now at least
    /// `2 + c_f - d_f - d_k` apart: not in contact while `d_f + max_k d_k < c_f`. While `since`
    /// shows that for every far atom (each moved at most `since.moved` more than when last
    /// measured), nothing is read; otherwise their displacements are measured, and `since`
    /// starts again from them.
    pub fn far_stale(&self, pos: &[Vec3], near: f64, since: &mut FarSince) -> bool {
        let FarSince { moved, worst, most } = *since;
        // 0.999: as in `stale` (`worst` holds it).
        if self.far.is_empty() || worst + moved + near.max(most + moved) < 0.0 {
            return false;
        }
        let mut moved2 = [0.0f64; FAR_MOST];
        let mut most2 = 0.0f64;
        for (m2, f) in moved2.iter_mut().zip(&self.far) {
            let d = sub(pos[f.atom as usize], self.ref_pos[f.atom as usize]);
            *m2 = dot(d, d);
            most2 = most2.max(*m2);
        }
        let most = most2.sqrt();
        let largest = near.max(most);
        let mut worst = f64::NEG_INFINITY;
        for (f, &m2) in self.far.iter().zip(&moved2) {
            // `d_f + largest >= 0.999 c_f`?
            let d = m2.sqrt();
            if d + largest >= 0.999 * f.clear {
                return true;
            }
            worst = worst.max(d - 0.999 * f.clear);
        }
        *since = FarSince {
            moved: 0.0,
            worst,
            most,
        };
        false
    }

    /// What [`Neighbours::far_stale`] starts from at a build: no far atom has moved.
    pub fn far_at_build(&self) -> FarSince {
        FarSince {
            moved: 0.0,
            worst: -0.999 * self.far_least,
            most: 0.0,
        }
    }

    /// The far atoms of the last build (see [`Neighbours`]' `far`), for tests and diagnostics.
    pub fn far_atoms(&self) -> impl Iterator<Item = usize> + '_ {
        self.far.iter().map(|f| f.atom as usize)
    }

    /// At the next builds, only atoms faster than `speed` become far. Leaving a slow atom out of
    /// the two largest gains nothing, and costs: the round then compares more steps against a
    /// lower second largest (a still sheet far from two balls would make every one of its atoms
    /// far). The world gives half the speed of its fastest tracked atom in the last
    /// round it measured, so that a fast atom stays far and atoms at rest never are.
    pub fn set_far_speed(&mut self, speed: f64) {
        self.far_speed = speed;
    }

    /// Look for far atoms at builds (the default), or count every colliding atom's displacement
    /// in the two largest (tests): the same results either way, more rebuilds without.
    pub fn set_far(&mut self, on: bool) {
        self.far_on = on;
        self.invalidate();
    }

    /// Is the list built for the current state (not invalidated since)?
    pub fn valid(&self) -> bool {
        self.valid
    }

    /// The list's cutoff, `2 + skin`.
    pub fn cutoff(&self) -> f64 {
        CONTACT + self.skin
    }

    /// Rebuild at `pos` (velocities `vel`), on `pool` if given (the blocks in parallel) or on this
    /// thread, with the SIMD builds if `simd` (where the CPU has AVX2; AVX-512 where it has that
    /// too and [`Neighbours::set_wide`] allows it).
    pub fn rebuild(
        &mut self,
        m: &Model,
        pos: &[Vec3],
        vel: &[Vec3],
        pool: Option<&rayon::ThreadPool>,
        simd: bool,
    ) {
        let rc = self.cutoff();
        // The SIMD scans test eight (AVX2) or sixteen (AVX-512) candidates at a time on
        // single-precision copies: whole-cutoff cells (9 runs of about 12 candidates in a fluid)
        // beat half cells (25 runs of about 2.5) there, and lose in the scalar scan, which tests
        // one candidate at a time.
        let build = Build::allowed(simd, self.wide);
        let simd = build >= Build::Avx2;
        let reach = if simd { 1 } else { 2 };
        for h in 0..self.grids.len() {
            if self.used[h] && !self.frozen[h] {
                self.grids[h].build_with(pos, &self.members[h], rc, reach, simd, pool);
                // Held atoms keep their velocity, so held atoms at rest stay where they are until
                // positions or velocities are set from outside (which calls `invalidate`).
                self.frozen[h] = self.members[h]
                    .iter()
                    .all(|&i| m.held[i as usize] && vel[i as usize] == [0.0; 3]);
                if self.frozen[h] {
                    // Built once: worth a map of its empty neighbourhoods for the queries.
                    self.grids[h].mark_empty_around();
                }
            }
        }
        // The reference positions: 24 MB at a million atoms, copied on every thread.
        match pool.filter(|_| pos.len() >= 1 << 16) {
            None => self.ref_pos.copy_from_slice(pos),
            Some(p) => p.install(|| {
                self.ref_pos
                    .par_chunks_mut(1 << 14)
                    .zip(pos.par_chunks(1 << 14))
                    .for_each(|(r, q)| r.copy_from_slice(q))
            }),
        }
        for g in 0..self.grids.len() {
            let grid = &self.grids[g];
            self.grouped[g] = simd
                && self.cell_scan
                && self.used[g]
                && self.targets[g].contains(&g)
                && m.self_gap[g] == 1
                && grid.narrow_items().is_some()
                && grid.whole_cells();
        }
        let (grids, targets, grouped) = (&self.grids, &self.targets, &self.grouped[..]);
        let any_grouped = grouped.contains(&true);
        let far_min = if self.far_on {
            2.0 * self.skin
        } else {
            f64::INFINITY
        };
        let far_speed2 = self.far_speed * self.far_speed;
        let fill = |c: usize, blocks: &mut [BlockList], cache: &mut CellCache| {
            if any_grouped {
                cache.start(c * CHUNK, blocks.len() * CHUNK);
            }
            for (k, list) in blocks.iter_mut().enumerate() {
                fill_block(
                    build,
                    m,
                    pos,
                    vel,
                    grids,
                    targets,
                    rc,
                    (far_min, far_speed2),
                    (grouped, &mut *cache),
                    c + k,
                    list,
                )
            }
        };
        let threads = pool.map_or(1, |p| p.current_num_threads());
        let task = task_blocks(self.blocks.len(), threads);
        // A cache for each thread of the pool and one for the caller, kept between builds.
        if self.caches.0.len() < threads + 1 {
            self.caches.0.resize_with(threads + 1, Default::default);
        }
        let caches = &self.caches.0;
        let mine = || {
            let t = rayon::current_thread_index().map_or(threads, |t| t.min(threads - 1));
            caches[t].0.lock().unwrap_or_else(|e| e.into_inner())
        };
        match pool {
            None => {
                let mut cache = mine();
                for (t, b) in self.blocks.chunks_mut(task).enumerate() {
                    fill(t * task, b, &mut cache)
                }
            }
            Some(p) => {
                // Each thread first fills the blocks of its own span, as in the rounds (see `spans`).
                let (n, blocks) = (self.blocks.len(), Disjoint::new(&mut self.blocks));
                // SAFETY: `by_spans` hands out each block once.
                let piece = |s: usize, e: usize| fill(s, unsafe { blocks.range(s, e) }, &mut mine());
                by_spans(p, n, task, piece, |_, _| ());
                self.caches.even_out();
            }
        }
        self.gather_far();
        self.valid = true;
        self.rebuilds += 1;
    }

    /// The far atoms of the build just made, from its blocks': at most [`FAR_MOST`], the fastest,
    /// so that checking them every round costs next to nothing.
    fn gather_far(&mut self) {
        for f in &self.far {
            self.tracked[f.atom as usize] = true;
        }
        self.far.clear();
        self.far
            .extend(self.blocks.iter().flat_map(|b| b.far.iter().copied()));
        keep_fastest(&mut self.far, FAR_MOST);
        self.far_least = f64::INFINITY;
        for f in &self.far {
            self.tracked[f.atom as usize] = false;
            self.far_least = self.far_least.min(f.clear);
        }
    }

    /// The listed partners of atom `i` (for tests).
    pub fn partners(&self, i: usize) -> &[u32] {
        let l = &self.blocks[i / CHUNK];
        let o = i % CHUNK;
        if l.start.is_empty() {
            return &[];
        }
        &l.partner[l.start[o] as usize..l.start[o + 1] as usize]
    }
}

/// Blocks a task of the list fill takes together, for `blocks` in all on `threads`: the members
/// of a cell in one task share its scan (see [`Neighbours`]' `grouped`), and a cell of a fluid
/// in lattice order holds atoms of two of its layers (10^4 atoms apart at 10^6 atoms), so the
/// more blocks the better, up to 128 (64 Ki atoms, whose lists a cache keeps); but at least four
/// tasks a thread where the blocks allow, so that the threads share them evenly. The lists do
/// not depend on it.
fn task_blocks(blocks: usize, threads: usize) -> usize {
    (blocks / (4 * threads)).clamp(2, 128)
}
