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

use std::sync::Mutex;

use rayon::prelude::*;

use crate::cells::{CellGrid, Run};
use crate::forces::{dot, sub, Vec3, CONTACT};
use crate::model::Model;
use crate::spans::{by_spans, Disjoint};

/// Atoms per block, for rounds and list builds alike. Fixed, so that nothing depends on threads.
pub const CHUNK: usize = 512;

/// The default skin (atom radii): measured on the benchmark workloads (docs/performance.md).
pub const DEFAULT_SKIN: f64 = 1.0;

/// The list of one block of atoms: atom `base + o`'s partners are
/// `partner[start[o]..start[o + 1]]`, ascending. After the last list come as many entries as the
/// longest list has, each the block's first atom: from any list's start, that many entries can
/// be read.
#[derive(Debug, Clone, Default)]
pub struct BlockList {
    pub(crate) start: Vec<u32>,
    pub(crate) partner: Vec<u32>,
    /// The block's far atoms at the build (see [`Neighbours`]' `far`).
    far: Vec<Far>,
}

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
    /// Per component, at the last build: were its atoms' lists found a cell at a time (its only
    /// target is itself, every member may collide with every other, and the SIMD scan has its
    /// single-precision copies in whole-cutoff cells)? The candidates around a cell are then
    /// loaded once for up to four of its members in the same task of the fill, not once for
    /// each (docs/performance.md). The lists are the same.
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
    /// Use the AVX-512 build where `simd` builds are asked for (the CPU must have it).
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

/// Does atom `i` get a list: it may collide and is not held.
#[inline(always)]
pub(crate) fn listed(m: &Model, i: usize) -> bool {
    m.collides[i] && !m.held[i]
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
            wide: wide_available(),
        }
    }

    /// The skin, in atom radii.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Use the AVX-512 list build where the CPU has it (the default), or stop at AVX2 (tests):
    /// the lists are the same either way.
    pub fn set_wide(&mut self, on: bool) {
        self.wide = on && wide_available();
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
    /// lower second largest (paper-balls, whose sheet atoms far from the balls had been far,
    /// ran 3-4% slower). The world gives half the speed of its fastest tracked atom in the last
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

    /// Rebuild at `pos` (velocities `vel`), on `pool` if given (the blocks in parallel) or on this thread, with the
    /// SIMD build if `simd` (the CPU must have AVX2; AVX-512 is used where it has that too).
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
        // beat half cells (25 runs of about 2.5) there, and lose in the scalar scan
        // (docs/performance.md).
        let wide = simd && self.wide;
        let reach = if simd { 1 } else { 2 };
        for h in 0..self.grids.len() {
            if self.used[h] && !self.frozen[h] {
                self.grids[h].build_with(pos, &self.members[h], rc, reach, simd, pool);
                // Held atoms keep their velocity, so held atoms at rest stay where they are until
                // positions or velocities are set from outside (which calls `invalidate`).
                self.frozen[h] = self.members[h]
                    .iter()
                    .all(|&i| m.held[i as usize] && vel[i as usize] == [0.0; 3]);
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
                && self.targets[g] == [g]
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
                    simd,
                    wide,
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

/// Append to `out` the members `k` of `run` closer than `sqrt(rc2)` to `p` that pass `keep(k)`,
/// without a branch per candidate.
#[inline(always)]
fn gather_run(out: &mut Vec<u32>, p: Vec3, rc2: f64, run: Run<'_>, keep: impl Fn(u32) -> bool) {
    out.reserve(run.atoms.len());
    let mut len = out.len();
    let dst = out.as_mut_ptr();
    for (t, &k) in run.atoms.iter().enumerate() {
        let d = sub([run.x[t], run.y[t], run.z[t]], p);
        let ok = (dot(d, d) < rc2) & keep(k);
        // SAFETY: capacity for `atoms.len()` more entries was reserved above, and `len` grows by
        // at most one per candidate.
        unsafe { *dst.add(len) = k };
        len += ok as usize;
    }
    // SAFETY: the first `len` entries are initialised (the old ones, and the ones written above).
    unsafe { out.set_len(len) };
}

/// [`gather_run`] on a grid's single-precision copies ([`CellGrid::narrow_items`]), against their
/// bound `rc2`: every member the double-precision test keeps, and possibly a few just beyond the
/// cutoff.
#[inline(always)]
fn gather_narrow(out: &mut Vec<u32>, q: [f32; 3], rc2: f32, run: Run<'_, f32>, keep: impl Fn(u32) -> bool) {
    out.reserve(run.atoms.len());
    let mut len = out.len();
    let dst = out.as_mut_ptr();
    for (t, &k) in run.atoms.iter().enumerate() {
        let (dx, dy, dz) = (run.x[t] - q[0], run.y[t] - q[1], run.z[t] - q[2]);
        let ok = (dx * dx + dy * dy + dz * dz < rc2) & keep(k);
        // SAFETY: as in `gather_run`.
        unsafe { *dst.add(len) = k };
        len += ok as usize;
    }
    // SAFETY: as in `gather_run`.
    unsafe { out.set_len(len) };
}

/// [`gather_narrow`] for every member but `own` (no `keep`) of the runs `items[lo..hi]` of a
/// grid's single-precision copies, sixteen candidates at a time with AVX-512: the same products
/// and sums in the same order (no fused multiply-add), so the same members.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,popcnt,bmi2")]
unsafe fn gather_narrow_avx512(
    out: &mut Vec<u32>,
    p: [f32; 3],
    rc2: f32,
    all: Run<'_, f32>,
    runs: &[(u32, u32)],
    own: u32,
) {
    use std::arch::x86_64::*;
    let Run { atoms, x, y, z } = all;
    let n = atoms.len();
    assert!(x.len() == n && y.len() == n && z.len() == n);
    let mut len = out.len();
    let mut dst = out.as_mut_ptr();
    let (px, py, pz, r2) = (
        _mm512_set1_ps(p[0]),
        _mm512_set1_ps(p[1]),
        _mm512_set1_ps(p[2]),
        _mm512_set1_ps(rc2),
    );
    let me = _mm512_set1_epi32(own as i32);
    for &(lo, hi) in runs {
        let (mut t, hi) = (lo as usize, hi as usize);
        assert!(hi <= n);
        // Each step stores sixteen indices, of which the first `count` are kept.
        let room = hi.saturating_sub(t) + 16;
        if out.capacity() - len < room {
            out.set_len(len);
            out.reserve(room);
            dst = out.as_mut_ptr();
        }
        while t < hi {
            // The lanes `t..hi` (all sixteen from 16 on). `bzhi` reads only the low byte of its
            // count, so a run of 256 or more must not pass `hi - t` itself: it lost lanes there.
            let m = _bzhi_u32(0xffff, (hi - t).min(16) as u32) as __mmask16;
            // SAFETY: masked loads read only lanes `t..hi` of the members (asserted in bounds);
            // the store writes sixteen entries at `len`, within the capacity reserved above
            // for this run (`len` grows by at most its length).
            let dx = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, x.as_ptr().add(t)), px);
            let dy = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, y.as_ptr().add(t)), py);
            let dz = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, z.as_ptr().add(t)), pz);
            let s2 = _mm512_add_ps(
                _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                _mm512_mul_ps(dz, dz),
            );
            let idx = _mm512_maskz_loadu_epi32(m, atoms.as_ptr().add(t) as *const i32);
            let hit =
                _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_mask_cmpneq_epu32_mask(m, idx, me), s2, r2);
            _mm512_storeu_si512(
                dst.add(len) as *mut __m512i,
                _mm512_maskz_compress_epi32(hit, idx),
            );
            len += hit.count_ones() as usize;
            t += 16;
        }
    }
    // SAFETY: the first `len` entries are initialised (the old ones, and the kept ones above).
    out.set_len(len);
}

/// For each mask of eight lanes, its set lanes in ascending order (then zeros): the permutation
/// that packs the kept lanes of an AVX2 vector to its front, and how many it keeps. AVX2 has no
/// compress-store; this table (8 KiB) and a permute stand in for it.
#[cfg(target_arch = "x86_64")]
static PACK8: ([[u32; 8]; 256], [u8; 256]) = {
    let (mut lanes, mut count) = ([[0u32; 8]; 256], [0u8; 256]);
    let mut m = 0;
    while m < 256 {
        let (mut k, mut l) = (0, 0);
        while l < 8 {
            if (m >> l) & 1 == 1 {
                lanes[m][k] = l as u32;
                k += 1;
            }
            l += 1;
        }
        count[m] = k as u8;
        m += 1;
    }
    (lanes, count)
};

/// Eight candidates of the single-precision copies `all` from `t` on (positions by axis and
/// atoms), of which the caller keeps only lanes below the end of its run; read past `all`'s end
/// only through a mask.
///
/// # Safety
/// The CPU must have AVX2; `t < all.atoms.len()`. Always inlined into the AVX2 build.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn load8(
    all: Run<'_, f32>,
    t: usize,
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256i,
) {
    use std::arch::x86_64::*;
    let Run { atoms, x, y, z } = all;
    let n = atoms.len();
    assert!(t < n && x.len() == n && y.len() == n && z.len() == n);
    let (px, py, pz, pa) = (
        x.as_ptr().add(t),
        y.as_ptr().add(t),
        z.as_ptr().add(t),
        atoms.as_ptr().add(t) as *const i32,
    );
    // SAFETY: whole loads read `t..t + 8 <= n`; at the end, masked loads read only `t..n`.
    if t + 8 <= n {
        (
            _mm256_loadu_ps(px),
            _mm256_loadu_ps(py),
            _mm256_loadu_ps(pz),
            _mm256_loadu_si256(pa as *const __m256i),
        )
    } else {
        let m = _mm256_cmpgt_epi32(
            _mm256_set1_epi32((n - t) as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        (
            _mm256_maskload_ps(px, m),
            _mm256_maskload_ps(py, m),
            _mm256_maskload_ps(pz, m),
            _mm256_maskload_epi32(pa, m),
        )
    }
}

/// The lanes (bits) of `valid` whose candidate `c` is not `me` and is closer to `q` than
/// `sqrt(rc2)`, by the scalar test's products and sums in its order (no fused multiply-add):
/// the members [`gather_narrow`] and the AVX-512 scan keep.
///
/// # Safety
/// As [`load8`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn hits8(
    c: (
        std::arch::x86_64::__m256,
        std::arch::x86_64::__m256,
        std::arch::x86_64::__m256,
        std::arch::x86_64::__m256i,
    ),
    q: [std::arch::x86_64::__m256; 3],
    me: std::arch::x86_64::__m256i,
    rc2: std::arch::x86_64::__m256,
    valid: u32,
) -> u32 {
    use std::arch::x86_64::*;
    let (dx, dy, dz) = (
        _mm256_sub_ps(c.0, q[0]),
        _mm256_sub_ps(c.1, q[1]),
        _mm256_sub_ps(c.2, q[2]),
    );
    let s2 = _mm256_add_ps(
        _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
        _mm256_mul_ps(dz, dz),
    );
    let near = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(s2, rc2)) as u32;
    let mine = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(c.3, me))) as u32;
    near & !mine & valid
}

/// Store the atoms `idx` of the lanes `hit` (eight bits) packed at `dst` (eight entries written),
/// and return how many.
///
/// # Safety
/// As [`load8`]; `dst` must have room for eight entries.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn pack8(dst: *mut u32, idx: std::arch::x86_64::__m256i, hit: u32) -> usize {
    use std::arch::x86_64::*;
    let h = hit as usize & 0xff;
    let order = _mm256_loadu_si256(PACK8.0[h].as_ptr() as *const __m256i);
    _mm256_storeu_si256(dst as *mut __m256i, _mm256_permutevar8x32_epi32(idx, order));
    PACK8.1[h] as usize
}

/// The lanes of a step at `t` of a run ending at `hi`.
#[inline(always)]
fn valid8(t: usize, hi: usize) -> u32 {
    (1u32 << (hi - t).min(8)) - 1
}

/// [`gather_narrow_avx512`] with AVX2: eight candidates at a time, the same members.
///
/// # Safety
/// The CPU must have AVX2. Always inlined into the AVX2 build of the list fill.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn gather_narrow_avx2(
    out: &mut Vec<u32>,
    p: [f32; 3],
    rc2: f32,
    all: Run<'_, f32>,
    runs: &[(u32, u32)],
    own: u32,
) {
    use std::arch::x86_64::*;
    let n = all.atoms.len();
    let mut len = out.len();
    let mut dst = out.as_mut_ptr();
    let q = p.map(|c| _mm256_set1_ps(c));
    let (r2, me) = (_mm256_set1_ps(rc2), _mm256_set1_epi32(own as i32));
    for &(lo, hi) in runs {
        let (mut t, hi) = (lo as usize, hi as usize);
        assert!(hi <= n);
        // Each step stores eight indices, of which the first `count` are kept.
        let room = hi.saturating_sub(t) + 8;
        if out.capacity() - len < room {
            out.set_len(len);
            out.reserve(room);
            dst = out.as_mut_ptr();
        }
        while t < hi {
            // SAFETY: `t < hi <= n`; the store writes eight entries at `len`, within the capacity
            // reserved above for this run (`len` grows by at most its length).
            let c = load8(all, t);
            len += pack8(dst.add(len), c.3, hits8(c, q, me, r2, valid8(t, hi)));
            t += 8;
        }
    }
    // SAFETY: the first `len` entries are initialised (the old ones, and the kept ones above).
    out.set_len(len);
}

/// Append the members of `grid` but `own` closer than `sqrt(rc2)` to `p` that pass `keep`: from
/// the grid's single-precision copies where it made them (then also a few just beyond), else from
/// its positions; with `ALL` (`keep` passes every member) and copies, sixteen candidates at a
/// time with `WIDE` (the CPU has AVX-512), eight with `AVX2`.
#[inline(always)]
fn gather_near<const AVX2: bool, const WIDE: bool, const ALL: bool>(
    grid: &CellGrid,
    p: Vec3,
    rc2: f64,
    runs: &mut [(u32, u32); 25],
    out: &mut Vec<u32>,
    own: u32,
    keep: impl Fn(u32) -> bool + Copy,
) {
    let keep = move |k: u32| k != own && keep(k);
    match grid.dense_runs(p, runs) {
        Some(n) => {
            if let Some(all) = grid.narrow_items() {
                let (q, q2) = grid.narrow_query(p);
                #[cfg(target_arch = "x86_64")]
                if WIDE && ALL {
                    // SAFETY: `WIDE` is only set in builds entered where the CPU has AVX-512.
                    unsafe { gather_narrow_avx512(out, q, q2, all, &runs[..n], own) };
                    return;
                }
                #[cfg(target_arch = "x86_64")]
                if AVX2 && ALL {
                    // SAFETY: `AVX2` is only set in builds entered where the CPU has AVX2.
                    unsafe { gather_narrow_avx2(out, q, q2, all, &runs[..n], own) };
                    return;
                }
                for &(lo, hi) in &runs[..n] {
                    let run = all.part(lo as usize, hi as usize);
                    gather_narrow(out, q, q2, run, keep);
                }
                return;
            }
            // Double precision (no copies: not asked for, or a box too long for them), one
            // candidate at a time.
            let all = grid.items();
            for &(lo, hi) in &runs[..n] {
                gather_run(out, p, rc2, all.part(lo as usize, hi as usize), keep);
            }
        }
        None => grid.for_each_run(p, |run| gather_run(out, p, rc2, run, keep)),
    }
}

/// `[i ^ j for i in 0..16]`: the partner of each lane in a compare-exchange at distance `j`.
const fn partner_lanes(j: usize) -> [i32; 16] {
    let mut a = [0; 16];
    let mut i = 0;
    while i < 16 {
        a[i] = (i ^ j) as i32;
        i += 1;
    }
    a
}

/// The lanes that keep the larger value in the bitonic network's compare-exchange at distance `j`
/// within sequences of `k`: the upper lane of a pair in an ascending sequence, the lower in a
/// descending one.
const fn upper_lanes(j: usize, k: usize) -> u16 {
    let mut m = 0u16;
    let mut i = 0;
    while i < 16 {
        if ((i & j) != 0) != ((i & k) != 0) {
            m |= 1 << i;
        }
        i += 1;
    }
    m
}

/// One compare-exchange stage of a bitonic network on 16 lanes (unsigned).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn exchange<const J: usize, const K: usize>(
    v: std::arch::x86_64::__m512i,
) -> std::arch::x86_64::__m512i {
    use std::arch::x86_64::*;
    let lanes = const { partner_lanes(J) };
    let other = _mm512_permutexvar_epi32(_mm512_loadu_epi32(lanes.as_ptr()), v);
    let (lo, hi) = (_mm512_min_epu32(v, other), _mm512_max_epu32(v, other));
    _mm512_mask_blend_epi32(const { upper_lanes(J, K) }, lo, hi)
}

/// Sort 16 lanes ascending (a bitonic network: 10 stages).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn sort16(v: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512i {
    let v = exchange::<1, 2>(v);
    let v = exchange::<1, 4>(exchange::<2, 4>(v));
    let v = exchange::<1, 8>(exchange::<2, 8>(exchange::<4, 8>(v)));
    merge16(v)
}

/// The last four stages of [`sort16`]: sort a bitonic sequence of 16 lanes ascending.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn merge16(v: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512i {
    exchange::<1, 16>(exchange::<2, 16>(exchange::<4, 16>(exchange::<8, 16>(v))))
}

/// Sort up to 32 atom indices ascending with a bitonic network (lists are that short in most
/// models; longer ones use the standard sort). Unused lanes hold `u32::MAX` and sort last.
///
/// # Safety
/// The CPU must have AVX-512 F. Always inlined, into the AVX-512 build of the list fill (which
/// enables the feature), not compiled with it on its own: with `#[target_feature]` it stayed a
/// call of its own for every list (perf showed it apart from the fill); inlined, the build is
/// about 1% faster (`examples/build_time.rs`, minima of six alternations, 10^4 and 10^5 atoms).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sort32_avx512(a: &mut [u32]) {
    use std::arch::x86_64::*;
    let n = a.len();
    debug_assert!(n <= 32);
    if n < 2 {
        return;
    }
    let pad = _mm512_set1_epi32(-1);
    let p = a.as_mut_ptr() as *mut i32;
    let lanes = |k: usize| if k >= 16 { 0xffff } else { ((1u32 << k) - 1) as u16 };
    // SAFETY: masked loads and stores touch only `a[..n]`.
    if n <= 16 {
        let m = lanes(n);
        let v = sort16(_mm512_mask_loadu_epi32(pad, m, p));
        _mm512_mask_storeu_epi32(p, m, v);
        return;
    }
    let m = lanes(n - 16);
    let lo = sort16(_mm512_loadu_epi32(p));
    let hi = sort16(_mm512_mask_loadu_epi32(pad, m, p.add(16)));
    // Reversed, the upper half makes the 32 lanes bitonic; one exchange at distance 16 splits it
    // into two bitonic halves, every lane of the first at most every lane of the second.
    let rev = _mm512_permutexvar_epi32(
        _mm512_set_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
        hi,
    );
    let (a16, b16) = (_mm512_min_epu32(lo, rev), _mm512_max_epu32(lo, rev));
    _mm512_storeu_epi32(p, merge16(a16));
    _mm512_mask_storeu_epi32(p.add(16), m, merge16(b16));
}

/// Lane `l` of a compare-exchange at distance `j < 8` within eight lanes: its partner `l ^ j`.
const fn partner8(j: usize) -> [i32; 8] {
    let mut a = [0; 8];
    let mut l = 0;
    while l < 8 {
        a[l] = (l ^ j) as i32;
        l += 1;
    }
    a
}

/// For each of four registers of eight lanes (lane `i = 8 r + l` of up to 32), all ones where the
/// bitonic network's compare-exchange at distance `j` within sequences of `k` keeps the larger
/// value: as [`upper_lanes`].
const fn upper8(j: usize, k: usize) -> [[i32; 8]; 4] {
    let mut a = [[0; 8]; 4];
    let mut i = 0;
    while i < 32 {
        if ((i & j) != 0) != ((i & k) != 0) {
            a[i / 8][i % 8] = -1;
        }
        i += 1;
    }
    a
}

/// One compare-exchange stage of a bitonic network over `R` registers of eight lanes (unsigned).
///
/// # Safety
/// The CPU must have AVX2. Always inlined into the AVX2 build of the list fill.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn exchange8<const J: usize, const K: usize, const R: usize>(v: &mut [std::arch::x86_64::__m256i; R]) {
    use std::arch::x86_64::*;
    if J >= 8 {
        // Between registers `r` and `r ^ (J / 8)`, lane by lane; a sequence of `K >= 2 J` lanes
        // is ascending or descending as a whole register.
        for r in 0..R {
            let p = r ^ (J / 8);
            if p > r {
                let (lo, hi) = (_mm256_min_epu32(v[r], v[p]), _mm256_max_epu32(v[r], v[p]));
                (v[r], v[p]) = if (8 * r) & K == 0 { (lo, hi) } else { (hi, lo) };
            }
        }
    } else {
        let lanes = const { partner8(J) };
        let upper = const { upper8(J, K) };
        let order = _mm256_loadu_si256(lanes.as_ptr() as *const __m256i);
        for r in 0..R {
            let other = _mm256_permutevar8x32_epi32(v[r], order);
            let (lo, hi) = (_mm256_min_epu32(v[r], other), _mm256_max_epu32(v[r], other));
            let keep = _mm256_loadu_si256(upper[r].as_ptr() as *const __m256i);
            v[r] = _mm256_blendv_epi8(lo, hi, keep);
        }
    }
}

/// Sort the `8 R` lanes of `v` ascending (a bitonic network).
///
/// # Safety
/// As [`exchange8`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sort8x<const R: usize>(v: &mut [std::arch::x86_64::__m256i; R]) {
    exchange8::<1, 2, R>(v);
    exchange8::<2, 4, R>(v);
    exchange8::<1, 4, R>(v);
    exchange8::<4, 8, R>(v);
    exchange8::<2, 8, R>(v);
    exchange8::<1, 8, R>(v);
    if R >= 2 {
        exchange8::<8, 16, R>(v);
        exchange8::<4, 16, R>(v);
        exchange8::<2, 16, R>(v);
        exchange8::<1, 16, R>(v);
    }
    if R >= 4 {
        exchange8::<16, 32, R>(v);
        exchange8::<8, 32, R>(v);
        exchange8::<4, 32, R>(v);
        exchange8::<2, 32, R>(v);
        exchange8::<1, 32, R>(v);
    }
}

/// Sort up to `8 R` atom indices ascending in `R` registers: unused lanes hold `u32::MAX` and
/// sort last.
///
/// # Safety
/// As [`exchange8`]; `a.len() <= 8 R`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sort_in8x<const R: usize>(a: &mut [u32]) {
    use std::arch::x86_64::*;
    let n = a.len();
    debug_assert!(n <= 8 * R);
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let pad = _mm256_set1_epi32(-1);
    let p = a.as_mut_ptr() as *mut i32;
    let mut v = [pad; R];
    let mut m = [pad; R];
    for r in 0..R {
        // Lanes `8 r..n` of the list; masked loads and stores touch only `a[..n]` (a masked
        // lane's address is never accessed).
        m[r] = _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32 - 8 * r as i32), iota);
        let got = _mm256_maskload_epi32(p.wrapping_add(8 * r), m[r]);
        v[r] = _mm256_blendv_epi8(pad, got, m[r]);
    }
    sort8x::<R>(&mut v);
    for r in 0..R {
        _mm256_maskstore_epi32(p.wrapping_add(8 * r), m[r], v[r]);
    }
}

/// Sort up to 32 atom indices ascending with AVX2: in one, two or four registers by length.
///
/// # Safety
/// As [`exchange8`]; `a.len() <= 32`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sort32_avx2(a: &mut [u32]) {
    match a.len() {
        0..=1 => {}
        2..=8 => sort_in8x::<1>(a),
        9..=16 => sort_in8x::<2>(a),
        _ => sort_in8x::<4>(a),
    }
}

/// Append the first `n <= 8 R` entries of `src` (which holds at least `8 R`) to `out`, sorted
/// ascending in `R` registers, by whole loads and stores: masked stores are slow on some CPUs
/// with AVX2 (AMD's), and the entries past `n` land in `out`'s spare capacity.
///
/// # Safety
/// As [`exchange8`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sort_append8x<const R: usize>(out: &mut Vec<u32>, src: &[u32], n: usize) {
    use std::arch::x86_64::*;
    assert!(n <= 8 * R && src.len() >= 8 * R);
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let pad = _mm256_set1_epi32(-1);
    let mut v = [pad; R];
    for r in 0..R {
        let keep = _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32 - 8 * r as i32), iota);
        // SAFETY: `src` holds `8 R` entries (asserted).
        let got = _mm256_loadu_si256(src.as_ptr().add(8 * r) as *const __m256i);
        v[r] = _mm256_blendv_epi8(pad, got, keep);
    }
    sort8x::<R>(&mut v);
    out.reserve(8 * R);
    // SAFETY: `8 R` entries reserved past the end; the first `n` are then initialised.
    let dst = out.as_mut_ptr().add(out.len());
    for (r, x) in v.iter().enumerate() {
        _mm256_storeu_si256(dst.add(8 * r) as *mut __m256i, *x);
    }
    out.set_len(out.len() + n);
}

/// Append the first `n <= 32` entries of `src` (which holds at least `n` rounded up to a multiple
/// of eight) to `out` by whole 32-byte loads and stores, as [`sort_append8x`] (unsorted).
///
/// # Safety
/// As [`exchange8`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn copy_avx2(out: &mut Vec<u32>, src: &[u32], n: usize) {
    use std::arch::x86_64::*;
    let groups = n.div_ceil(8);
    assert!(n <= 32 && src.len() >= 8 * groups);
    out.reserve(8 * groups);
    // SAFETY: `src` holds the groups read (asserted); `8 groups` entries reserved past the end.
    let dst = out.as_mut_ptr().add(out.len());
    for r in 0..groups {
        let x = _mm256_loadu_si256(src.as_ptr().add(8 * r) as *const __m256i);
        _mm256_storeu_si256(dst.add(8 * r) as *mut __m256i, x);
    }
    out.set_len(out.len() + n);
}

/// Sort one atom's list: in registers where it holds up to 32, with `WIDE` (the CPU has AVX-512)
/// or `AVX2`.
#[inline(always)]
fn sort_list<const AVX2: bool, const WIDE: bool>(got: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if WIDE && got.len() <= 32 {
        // SAFETY: `WIDE` builds run only where the CPU has AVX-512.
        unsafe { sort32_avx512(got) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if AVX2 && got.len() <= 32 {
        // SAFETY: `AVX2` builds run only where the CPU has AVX2.
        unsafe { sort32_avx2(got) };
        return;
    }
    got.sort_unstable();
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

/// The lists a task of the fill found a cell at a time: atom `base + o`'s is
/// `lists[span[o][0]..][..span[o][1]]`, or not found yet where `span[o][1]` is [`NOT_YET`].
#[derive(Debug, Default)]
struct CellCache {
    base: usize,
    lists: Vec<u32>,
    span: Vec<[u32; 2]>,
    /// Up to four lists being gathered, side by side.
    scratch: Vec<u32>,
}

const NOT_YET: u32 = u32::MAX;

/// [`Neighbours`]' caches (scratch: a clone starts without), each on cache lines of its own: a
/// task writes its cache's lengths at every list, and two threads' caches sharing a line made
/// the fill of 10^4 atoms on two threads 1.4x slower.
#[derive(Debug, Default)]
struct Caches(Vec<Lines<Mutex<CellCache>>>);

/// A value on 128-byte lines of its own (two, where the prefetcher fetches pairs of lines).
#[derive(Debug, Default)]
#[repr(align(128))]
struct Lines<T>(T);

impl Caches {
    /// Give every cache room for what any of them has held. Which thread fills which task
    /// changes from build to build (a thread helps with another's span), so without this a
    /// thread's cache could grow in any build until each had once taken the largest task; with
    /// it, a build allocates only for a task larger than any before it.
    fn even_out(&mut self) {
        let mut most = |f: fn(&CellCache) -> usize| {
            self.0
                .iter_mut()
                .map(|c| f(c.0.get_mut().unwrap_or_else(|e| e.into_inner())))
                .max()
                .unwrap_or(0)
        };
        let (lists, span, scratch) = (
            most(|c| c.lists.capacity()),
            most(|c| c.span.capacity()),
            most(|c| c.scratch.capacity()),
        );
        for c in &mut self.0 {
            let c = c.0.get_mut().unwrap_or_else(|e| e.into_inner());
            c.lists.reserve_exact(lists.saturating_sub(c.lists.len()));
            c.span.reserve_exact(span.saturating_sub(c.span.len()));
            c.scratch.reserve_exact(scratch.saturating_sub(c.scratch.len()));
        }
    }
}

impl Clone for Caches {
    fn clone(&self) -> Self {
        Caches::default()
    }
}

impl CellCache {
    /// Start a task of the atoms `base..base + n`.
    fn start(&mut self, base: usize, n: usize) {
        self.base = base;
        self.lists.clear();
        self.span.clear();
        self.span.resize(n, [0, NOT_YET]);
    }

    /// Where atom `i`'s list is in `lists` (of the task, in a grouped component of `grid`): found
    /// now with the other listed members of its cell in the task if not before.
    #[inline(always)]
    fn list_of<const AVX2: bool, const WIDE: bool>(
        &mut self,
        m: &Model,
        pos: &[Vec3],
        grid: &CellGrid,
        i: usize,
    ) -> [u32; 2] {
        let o = i - self.base;
        if self.span[o][1] == NOT_YET {
            #[cfg(target_arch = "x86_64")]
            if WIDE {
                // SAFETY: `WIDE` builds run only where the CPU has AVX-512.
                unsafe { self.scan_cell(m, pos, grid, i) };
            } else if AVX2 {
                // SAFETY: `AVX2` builds run only where the CPU has AVX2.
                unsafe { self.scan_cell_avx2(m, pos, grid, i) };
            }
            assert!(
                self.span[o][1] != NOT_YET,
                "a grouped component needs a SIMD build"
            );
        }
        self.span[o]
    }

    /// The lists of the listed members of atom `i`'s cell of `grid` (whole-cutoff cells with
    /// single-precision copies) that are in this task, sorted: its 3 x 3 x 3 cells' candidates are
    /// loaded sixteen at a time and tested against up to four members at once. Each member gets
    /// what [`gather_narrow_avx512`] would give it: the same runs (a member's cell is the cell of
    /// the point it queries from), the same test, in the same order.
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and VL, POPCNT and BMI2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,popcnt,bmi2")]
    unsafe fn scan_cell(&mut self, m: &Model, pos: &[Vec3], grid: &CellGrid, i: usize) {
        // Each step stores sixteen entries, of which at most the candidates' count are kept.
        let (all, rc2, runs, n, stride) = self.cell_runs(grid, pos[i], 16);
        let runs = &runs[..n];
        self.each_cell_group(m, grid, i, |c, ts, g| match g {
            1 => c.scan::<1>(all, runs, rc2, stride, ts),
            2 => c.scan::<2>(all, runs, rc2, stride, ts),
            3 => c.scan::<3>(all, runs, rc2, stride, ts),
            _ => c.scan::<4>(all, runs, rc2, stride, ts),
        });
    }

    /// What a cell scan needs of `grid` (whole-cutoff cells with single-precision copies) for
    /// the cell of the member at `p`: the copies, the squared cutoff they are tested against,
    /// the runs around the cell (`runs[..n]`), and the stride of each member's list in the
    /// scratch, which now holds four of them: the runs' candidates and `room` more.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn cell_runs<'g>(
        &mut self,
        grid: &'g CellGrid,
        p: Vec3,
        room: usize,
    ) -> (Run<'g, f32>, f32, [(u32, u32); 25], usize, usize) {
        let (Some(all), true) = (grid.narrow_items(), grid.whole_cells()) else {
            unreachable!("a grouped component has whole cells and copies");
        };
        let (_, rc2) = grid.narrow_query([0.0; 3]);
        let mut runs = [(0u32, 0u32); 25];
        let n = grid.dense_runs(p, &mut runs).unwrap_or(0);
        let total: usize = runs[..n].iter().map(|&(lo, hi)| (hi - lo) as usize).sum();
        let stride = total + room;
        if self.scratch.len() < 4 * stride {
            self.scratch.resize(4 * stride, 0);
        }
        (all, rc2, runs, n, stride)
    }

    /// Atom `k`'s list, of `len` entries, is the next appended to the task's lists.
    #[inline(always)]
    fn record(&mut self, k: usize, len: usize) {
        let at = self.lists.len();
        assert!(
            at + len <= u32::MAX as usize,
            "a task's lists exceed 2^32 entries"
        );
        self.span[k - self.base] = [at as u32, len as u32];
    }

    /// `scan(self, ts, g)` for the listed members of atom `i`'s cell of `grid` that are in this
    /// task, `g` of them at a time (up to four), at `ts[..g]` in the grid's order.
    #[inline(always)]
    fn each_cell_group(
        &mut self,
        m: &Model,
        grid: &CellGrid,
        i: usize,
        mut scan: impl FnMut(&mut Self, [usize; 4], usize),
    ) {
        let atoms = &grid.narrow_items().expect("a grouped component has copies").atoms;
        let (lo, hi) = (self.base, self.base + self.span.len());
        let mut ts = [0usize; 4];
        let mut g = 0;
        for t in grid.cell_of_member(m.local[i] as usize) {
            let k = atoms[t] as usize;
            // Members of one cell are in ascending order: those of this task are together.
            if k >= hi {
                break;
            }
            if k >= lo && listed(m, k) {
                ts[g] = t;
                g += 1;
                if g == 4 {
                    scan(self, ts, 4);
                    g = 0;
                }
            }
        }
        if g > 0 {
            scan(self, ts, g);
        }
    }

    /// The lists of the `G` members `items[ts[..G]]` of one cell, within `runs` of the copies
    /// `all` and `rc2`: gathered into `scratch` side by side (`stride` apart), sorted, appended
    /// to `lists`, and recorded in `span`.
    ///
    /// # Safety
    /// As [`CellCache::scan_cell`]; always inlined into it.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn scan<const G: usize>(
        &mut self,
        all: Run<'_, f32>,
        runs: &[(u32, u32)],
        rc2: f32,
        stride: usize,
        ts: [usize; 4],
    ) {
        use std::arch::x86_64::*;
        let Run { atoms, x, y, z } = all;
        let n = atoms.len();
        assert!(x.len() == n && y.len() == n && z.len() == n);
        let (mut qx, mut qy, mut qz) = (
            [_mm512_setzero_ps(); G],
            [_mm512_setzero_ps(); G],
            [_mm512_setzero_ps(); G],
        );
        let mut me = [_mm512_setzero_si512(); G];
        for j in 0..G {
            // A member's own copy is its query point (`narrow_query` of its position).
            qx[j] = _mm512_set1_ps(x[ts[j]]);
            qy[j] = _mm512_set1_ps(y[ts[j]]);
            qz[j] = _mm512_set1_ps(z[ts[j]]);
            me[j] = _mm512_set1_epi32(atoms[ts[j]] as i32);
        }
        let r2 = _mm512_set1_ps(rc2);
        assert!(self.scratch.len() >= G * stride);
        let dst = self.scratch.as_mut_ptr();
        let mut len = [0usize; G];
        for &(lo, hi) in runs {
            let (mut t, hi) = (lo as usize, hi as usize);
            assert!(hi <= n);
            while t < hi {
                // `bzhi` reads only the low byte of its count (see `gather_narrow_avx512`).
                let m = _bzhi_u32(0xffff, (hi - t).min(16) as u32) as __mmask16;
                // SAFETY: masked loads read only lanes `t..hi` (asserted in bounds); member `j`'s
                // store writes sixteen entries at `j * stride + len[j]`, and `len[j]` grows by
                // at most the runs' candidates (`stride - 16` in all).
                let cx = _mm512_maskz_loadu_ps(m, x.as_ptr().add(t));
                let cy = _mm512_maskz_loadu_ps(m, y.as_ptr().add(t));
                let cz = _mm512_maskz_loadu_ps(m, z.as_ptr().add(t));
                let idx = _mm512_maskz_loadu_epi32(m, atoms.as_ptr().add(t) as *const i32);
                for j in 0..G {
                    let (dx, dy, dz) = (
                        _mm512_sub_ps(cx, qx[j]),
                        _mm512_sub_ps(cy, qy[j]),
                        _mm512_sub_ps(cz, qz[j]),
                    );
                    let s2 = _mm512_add_ps(
                        _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                        _mm512_mul_ps(dz, dz),
                    );
                    let hit = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(
                        _mm512_mask_cmpneq_epu32_mask(m, idx, me[j]),
                        s2,
                        r2,
                    );
                    _mm512_storeu_si512(
                        dst.add(j * stride + len[j]) as *mut __m512i,
                        _mm512_maskz_compress_epi32(hit, idx),
                    );
                    len[j] += hit.count_ones() as usize;
                }
                t += 16;
            }
        }
        for j in 0..G {
            self.record(atoms[ts[j]] as usize, len[j]);
            let list = &mut self.scratch[j * stride..j * stride + len[j]];
            sort_list::<false, true>(list);
            append_list::<true>(&mut self.lists, list);
        }
    }

    /// [`CellCache::scan_cell`] with AVX2: the candidates loaded eight at a time, the same lists.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn scan_cell_avx2(&mut self, m: &Model, pos: &[Vec3], grid: &CellGrid, i: usize) {
        // Each step stores eight entries, of which at most the candidates' count are kept; and
        // each member's list is read back by whole groups of eight, up to 32.
        let (all, rc2, runs, n, stride) = self.cell_runs(grid, pos[i], 32);
        let runs = &runs[..n];
        self.each_cell_group(m, grid, i, |c, ts, g| match g {
            1 => c.scan_avx2::<1>(all, runs, rc2, stride, ts),
            2 => c.scan_avx2::<2>(all, runs, rc2, stride, ts),
            3 => c.scan_avx2::<3>(all, runs, rc2, stride, ts),
            _ => c.scan_avx2::<4>(all, runs, rc2, stride, ts),
        });
    }

    /// [`CellCache::scan`] with AVX2, eight candidates a step.
    ///
    /// # Safety
    /// As [`CellCache::scan_cell_avx2`]; always inlined into it.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn scan_avx2<const G: usize>(
        &mut self,
        all: Run<'_, f32>,
        runs: &[(u32, u32)],
        rc2: f32,
        stride: usize,
        ts: [usize; 4],
    ) {
        use std::arch::x86_64::*;
        let Run { atoms, x, y, z } = all;
        let n = atoms.len();
        let mut q = [[_mm256_setzero_ps(); 3]; G];
        let mut me = [_mm256_setzero_si256(); G];
        for j in 0..G {
            // A member's own copy is its query point (`narrow_query` of its position).
            q[j] = [x[ts[j]], y[ts[j]], z[ts[j]]].map(|c| _mm256_set1_ps(c));
            me[j] = _mm256_set1_epi32(atoms[ts[j]] as i32);
        }
        let r2 = _mm256_set1_ps(rc2);
        assert!(self.scratch.len() >= G * stride);
        let dst = self.scratch.as_mut_ptr();
        let mut len = [0usize; G];
        for &(lo, hi) in runs {
            let (mut t, hi) = (lo as usize, hi as usize);
            assert!(hi <= n);
            while t < hi {
                // SAFETY: `t < hi <= n`; member `j`'s store writes eight entries at
                // `j * stride + len[j]`, and `len[j]` grows by at most the runs' candidates
                // (`stride - 8` in all).
                let c = load8(all, t);
                let valid = valid8(t, hi);
                for j in 0..G {
                    let hit = hits8(c, q[j], me[j], r2, valid);
                    len[j] += pack8(dst.add(j * stride + len[j]), c.3, hit);
                }
                t += 8;
            }
        }
        for j in 0..G {
            self.record(atoms[ts[j]] as usize, len[j]);
            // Sorted in registers and appended by whole stores where it holds up to 32 (the
            // scratch has `stride >= 32` entries a member to load from).
            let from = &self.scratch[j * stride..(j + 1) * stride];
            match len[j] {
                0 => {}
                1..=8 => sort_append8x::<1>(&mut self.lists, from, len[j]),
                9..=16 => sort_append8x::<2>(&mut self.lists, from, len[j]),
                17..=32 => sort_append8x::<4>(&mut self.lists, from, len[j]),
                _ => {
                    let list = &mut self.scratch[j * stride..j * stride + len[j]];
                    list.sort_unstable();
                    self.lists.extend_from_slice(list);
                }
            }
        }
    }
}

/// Append `list` to `out`: with `WIDE` (the CPU has AVX-512) by two masked 64-byte moves where it
/// holds up to 32 entries (lists are that short in most models), not a call to `memcpy` each.
#[inline(always)]
fn append_list<const WIDE: bool>(out: &mut Vec<u32>, list: &[u32]) {
    #[cfg(target_arch = "x86_64")]
    if WIDE && list.len() <= 32 {
        use std::arch::x86_64::*;
        let n = list.len();
        out.reserve(n);
        let lanes = |k: usize| ((1u32 << k.min(16)) - 1) as __mmask16;
        let (lo, hi) = (lanes(n), lanes(n.saturating_sub(16)));
        // SAFETY: `WIDE` builds run only where the CPU has AVX-512; the masked loads
        // read `list[..n]`, the masked stores write `out[len..len + n]`, reserved above (the
        // second half's pointers, past the end where `n <= 16`, only with no lane set).
        unsafe {
            let (src, dst) = (
                list.as_ptr() as *const i32,
                out.as_mut_ptr().add(out.len()) as *mut i32,
            );
            _mm512_mask_storeu_epi32(dst, lo, _mm512_maskz_loadu_epi32(lo, src));
            let (src, dst) = (src.wrapping_add(16), dst.wrapping_add(16));
            _mm512_mask_storeu_epi32(dst, hi, _mm512_maskz_loadu_epi32(hi, src));
            out.set_len(out.len() + n);
        }
        return;
    }
    out.extend_from_slice(list);
}

/// The most far atoms of a build, and of a block (its fastest). Up to that many, none are
/// sorted: choosing the fastest at every build had cost a ring of 20 atoms 5% of its rounds.
const FAR_MOST: usize = 64;

/// Fill block `c`'s lists at `pos` (velocities `vel`); with `far_min` finite, also its far atoms
/// (see [`Neighbours`]' `far`): of its atoms with an empty list faster than `sqrt(far_speed2)`,
/// the [`FAR_MOST`] fastest, and of those the ones with a clearance of at least
/// `far_min`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fill_block_body<const AVX2: bool, const WIDE: bool>(
    m: &Model,
    pos: &[Vec3],
    vel: &[Vec3],
    grids: &[CellGrid],
    targets: &[Vec<usize>],
    rc: f64,
    (far_min, far_speed2): (f64, f64),
    (grouped, cache): (&[bool], &mut CellCache),
    c: usize,
    list: &mut BlockList,
) {
    let rc2 = rc * rc;
    let base = c * CHUNK;
    let end = (base + CHUNK).min(pos.len());
    list.start.clear();
    list.partner.clear();
    list.far.clear();
    list.start.push(0);
    let mut runs = [(0u32, 0u32); 25];
    let mut widest = 0;
    let mut behind = 0..0;
    for i in base..end {
        if listed(m, i) {
            let from = list.partner.len();
            let gi = m.group[i] as usize;
            if grouped[gi] {
                // Found with the other members of its cell in this task, sorted.
                let [o, l] = cache
                    .list_of::<AVX2, WIDE>(m, pos, &grids[gi], i)
                    .map(|x| x as usize);
                // By whole groups of eight with AVX2 where the task's lists hold them.
                let whole = cfg!(target_arch = "x86_64")
                    && AVX2
                    && l <= 32
                    && cache.lists.len() >= o + l.div_ceil(8) * 8;
                if whole {
                    // SAFETY: `AVX2` builds run only where the CPU has AVX2; the lists hold
                    // whole groups of eight from `o` (checked).
                    #[cfg(target_arch = "x86_64")]
                    unsafe {
                        copy_avx2(&mut list.partner, &cache.lists[o..], l)
                    };
                } else {
                    append_list::<WIDE>(&mut list.partner, &cache.lists[o..o + l]);
                }
            } else {
                let p = pos[i];
                for &h in &targets[gi] {
                    let grid = &grids[h];
                    if grid.out_of_reach(p, rc) {
                        continue;
                    }
                    // `i` itself (in its own component's grid, at distance 0) is left out.
                    let own = if h == gi { i as u32 } else { u32::MAX };
                    if h == gi && m.self_gap[gi] > 1 {
                        // Within a component with a gap rule above 1, the rule decides.
                        let keep = |k: u32| m.may_collide(i, k as usize);
                        gather_near::<AVX2, WIDE, false>(
                            grid,
                            p,
                            rc2,
                            &mut runs,
                            &mut list.partner,
                            own,
                            keep,
                        );
                    } else {
                        // Every other member may collide with `i`.
                        gather_near::<AVX2, WIDE, true>(
                            grid,
                            p,
                            rc2,
                            &mut runs,
                            &mut list.partner,
                            own,
                            |_| true,
                        );
                    }
                }
                // The previous scanned list is sorted now, one atom behind its scan: its entries
                // were stored sixteen at a time, and reading them back while those stores are in
                // flight stalls (they cannot be forwarded to a load that spans several of them).
                sort_list::<AVX2, WIDE>(&mut list.partner[behind.clone()]);
                behind = from..list.partner.len();
            }
            let len = list.partner.len() - from;
            widest = widest.max(len);
            if len == 0 && far_min.is_finite() {
                // Only an atom with an empty list reads its velocity here.
                let speed2 = dot(vel[i], vel[i]);
                if speed2 > far_speed2 {
                    list.far.push(Far {
                        atom: i as u32,
                        speed2,
                        clear: 0.0,
                    });
                }
            }
        }
        list.start.push(list.partner.len() as u32);
    }
    sort_list::<AVX2, WIDE>(&mut list.partner[behind]);
    // The fastest of the atoms with an empty list, then those of them far enough.
    keep_fastest(&mut list.far, FAR_MOST);
    list.far.retain_mut(|f| {
        let (i, g) = (f.atom as usize, m.group[f.atom as usize] as usize);
        f.clear = clearance(grids, &targets[g], g, pos[i]);
        f.clear >= far_min && f.clear > 0.0
    });
    // Padding: a round walks four lists side by side for as many steps as the longest, reading
    // past the end of the shorter ones (and masking what it reads) without a bounds check.
    list.partner.extend(std::iter::repeat_n(base as u32, widest));
}

/// A lower bound on how much farther than contact (2) the atom at `p` of component `own` was from
/// every atom it may collide with (the members of the components `targets`): the distance to
/// each one's bounding box, or to the box of its other members for `own` itself.
fn clearance(grids: &[CellGrid], targets: &[usize], own: usize, p: Vec3) -> f64 {
    let nearest = targets
        .iter()
        .map(|&h| match h == own {
            true => grids[h].others_distance(p),
            false => grids[h].box_distance(p),
        })
        .fold(f64::INFINITY, f64::min);
    nearest - CONTACT
}

/// A far atom (or, in a block's build, a candidate).
#[derive(Debug, Clone, Copy)]
struct Far {
    atom: u32,
    /// Its squared speed at the build.
    speed2: f64,
    /// Its clearance (once computed).
    clear: f64,
}

/// Keep the `most` fastest of `far` (ties by index), in ascending atom order.
fn keep_fastest(far: &mut Vec<Far>, most: usize) {
    if far.len() > most {
        far.select_nth_unstable_by(most, |a, b| {
            b.speed2.total_cmp(&a.speed2).then(a.atom.cmp(&b.atom))
        });
        far.truncate(most);
        far.sort_unstable_by_key(|f| f.atom);
    }
}

// The list build in three builds: the portable one scans in double precision, the AVX2 one eight
// single-precision candidates at a time (`AVX2`), the AVX-512 one sixteen (`WIDE`).
cpu_builds!(
    fn fill_block(
        m: &Model,
        pos: &[Vec3],
        vel: &[Vec3],
        grids: &[CellGrid],
        targets: &[Vec<usize>],
        rc: f64,
        far: (f64, f64),
        cells: (&[bool], &mut CellCache),
        c: usize,
        list: &mut BlockList,
    ) -> () = fill_block_body::<[false, false], [true, false], [false, true]>
);

/// Does the CPU have what the wide list build is compiled for (AVX-512 F and VL, POPCNT, BMI2)?
pub(crate) fn wide_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("popcnt")
            && std::is_x86_feature_detected!("bmi2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelSpec;
    use crate::testing::{lcg, uniform};

    /// Pairs `(i, k)` whose double-precision squared distance is below `rc^2`, brute force.
    fn within(pos: &[Vec3], rc: f64) -> Vec<(u32, u32)> {
        let mut v = vec![];
        for i in 0..pos.len() {
            for k in 0..pos.len() {
                let d = sub(pos[k], pos[i]);
                if k != i && dot(d, d) < rc * rc {
                    v.push((i as u32, k as u32));
                }
            }
        }
        v
    }

    #[test]
    fn every_build_lists_every_pair_within_the_cutoff_even_far_from_the_origin() {
        // Atoms in a box of side 40 about (3000, -2000, 700), where a single-precision coordinate
        // is off by up to 2^-13; plus pairs placed just inside and just outside the cutoff, which
        // the single-precision scan must keep and may drop.
        let mut r = uniform(5);
        let skin = DEFAULT_SKIN;
        let rc = CONTACT + skin;
        let centre = [3000.0, -2000.0, 700.0];
        let mut positions: Vec<Vec3> = (0..1500)
            .map(|_| [0, 1, 2].map(|a| centre[a] + 40.0 * r() - 20.0))
            .collect();
        for t in 0..40 {
            let u = [r() - 0.5, r() - 0.5, r() - 0.5];
            let n = dot(u, u).sqrt();
            let p = [0, 1, 2].map(|a| centre[a] + 36.0 * r() - 18.0);
            let gap = rc * (1.0 + if t % 2 == 0 { -1e-12 } else { 1e-12 });
            positions.push(p);
            positions.push([0, 1, 2].map(|a| p[a] + gap * u[a] / n));
        }
        let m = Model::new(&ModelSpec {
            positions: positions.clone(),
            tau: 0.05,
            collide: vec![[0, 0]],
            ..Default::default()
        })
        .unwrap();
        let want = within(&positions, rc);
        let builds: &[(bool, bool)] = if wide_available() {
            &[(false, false), (true, false), (true, true)]
        } else if cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2") {
            &[(false, false), (true, false)]
        } else {
            &[(false, false)]
        };
        for &(simd, wide) in builds {
            let mut nb = Neighbours::new(&m, skin);
            nb.set_wide(wide);
            nb.rebuild(&m, &positions, &vec![[0.0; 3]; positions.len()], None, simd);
            let mut got = vec![];
            for i in 0..positions.len() {
                let l = nb.partners(i);
                assert!(l.windows(2).all(|w| w[0] < w[1]), "atom {i}: not ascending");
                got.extend(l.iter().map(|&k| (i as u32, k)));
            }
            for p in &want {
                assert!(
                    got.binary_search(p).is_ok(),
                    "{p:?} missing (simd {simd}, wide {wide})"
                );
            }
            // Extra pairs only just beyond the cutoff.
            let near = within(&positions, rc + 1e-3);
            assert!(got.iter().all(|p| near.binary_search(p).is_ok()));
            if !simd {
                assert_eq!(got, want, "the double-precision scan lists exactly the pairs");
            }
        }
    }

    #[test]
    fn finding_lists_a_cell_at_a_time_changes_no_list() {
        if !(cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2")) {
            return;
        }
        let mut r = uniform(11);
        // Component 0: a jittered lattice of 20^3 in shuffled order (a cell's members far apart
        // in index, across the fill's tasks), some held; it collides with itself only (found a
        // cell at a time). Component 1: a cluster colliding with itself and with 2 (atom by
        // atom). Component 2: a cluster colliding with itself and with 1, one member a billion
        // radii away (a hashed grid: atom by atom). Component 3: a lattice in order, itself only
        // (a cell at a time, its cells' members in one task).
        let mut positions = vec![];
        let mut groups = vec![];
        let mut lattice: Vec<Vec3> = vec![];
        for z in 0..20 {
            for y in 0..20 {
                for x in 0..20 {
                    lattice.push([x, y, z].map(|c| 1.9 * c as f64 + 0.4 * r() - 0.2));
                }
            }
        }
        for t in (1..lattice.len()).rev() {
            lattice.swap(t, (r() * (t + 1) as f64) as usize % (t + 1));
        }
        for p in lattice {
            positions.push(p);
            groups.push(0);
        }
        for _ in 0..300 {
            positions.push([0, 1, 2].map(|_| 30.0 + 8.0 * r()));
            groups.push(1);
        }
        for _ in 0..200 {
            positions.push([0, 1, 2].map(|_| 34.0 + 10.0 * r()));
            groups.push(2);
        }
        positions.push([1e9, 0.0, 0.0]);
        groups.push(2);
        for z in 0..12 {
            for y in 0..12 {
                for x in 0..12 {
                    positions.push([x, y, z].map(|c| 80.0 + 1.7 * c as f64 + 0.3 * r()));
                    groups.push(3);
                }
            }
        }
        let n = positions.len();
        let held = (0..n).map(|i| groups[i] == 0 && i % 7 == 3).collect();
        let m = Model::new(&ModelSpec {
            positions: positions.clone(),
            tau: 0.05,
            groups,
            collide: vec![[0, 0], [1, 1], [1, 2], [2, 2], [3, 3]],
            held,
            ..Default::default()
        })
        .unwrap();
        let vel = vec![[0.0; 3]; n];
        let lists = |nb: &Neighbours| (0..n).map(|i| nb.partners(i).to_vec()).collect::<Vec<_>>();
        let mut by_atom = Neighbours::new(&m, DEFAULT_SKIN);
        by_atom.set_cell_scan(false);
        by_atom.rebuild(&m, &positions, &vel, None, true);
        let want = lists(&by_atom);
        assert!(want.iter().map(Vec::len).sum::<usize>() > 8 * n, "a dense model");
        let wides: &[bool] = if super::wide_available() {
            &[false, true]
        } else {
            &[false]
        };
        for (&wide, threads) in wides.iter().flat_map(|w| [1, 2, 3].map(|t| (w, t))) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut nb = Neighbours::new(&m, DEFAULT_SKIN);
            nb.set_wide(wide);
            for _ in 0..2 {
                nb.rebuild(&m, &positions, &vel, (threads > 1).then_some(&pool), true);
                assert_eq!(nb.grouped, [true, false, false, true], "which components");
                assert_eq!(lists(&nb), want, "{threads} threads, wide {wide}");
            }
        }
    }

    #[test]
    fn a_dense_cluster_lists_every_pair_in_every_build() {
        // 1,500 atoms in a ball of radius 2.5: 2 x 2 x 2 whole cells of some 190 members each,
        // so the wide scan's runs hold 256 candidates and more (its lane masks once lost lanes
        // there: `bzhi` reads only the low byte of its count), and every list is long.
        let mut r = uniform(17);
        let mut positions = vec![];
        while positions.len() < 1500 {
            let p = [0, 1, 2].map(|_| 5.0 * r() - 2.5);
            if dot(p, p) < 2.5 * 2.5 {
                positions.push(p);
            }
        }
        let m = Model::new(&ModelSpec {
            positions: positions.clone(),
            tau: 0.01,
            collide: vec![[0, 0]],
            ..Default::default()
        })
        .unwrap();
        let want = within(&positions, CONTACT + DEFAULT_SKIN);
        let vel = vec![[0.0; 3]; positions.len()];
        let simd = cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2");
        for (simd, wide, cells) in [
            (false, false, false),
            (simd, false, false),
            (simd, true, false),
            (simd, true, true),
        ] {
            let mut nb = Neighbours::new(&m, DEFAULT_SKIN);
            nb.set_wide(wide);
            nb.set_cell_scan(cells);
            nb.rebuild(&m, &positions, &vel, None, simd);
            let mut got = vec![];
            for i in 0..positions.len() {
                got.extend(nb.partners(i).iter().map(|&k| (i as u32, k)));
            }
            let missing = want.iter().filter(|p| got.binary_search(p).is_err()).count();
            assert_eq!(
                missing, 0,
                "pairs missing (simd {simd}, wide {wide}, a cell at a time {cells})"
            );
        }
    }

    #[test]
    fn the_avx2_sort_sorts_every_length_up_to_32() {
        if !(cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2")) {
            return;
        }
        let mut g = lcg(2);
        for n in 0..=32 {
            for _ in 0..50 {
                let mut a: Vec<u32> = (0..n)
                    .map(|_| {
                        let s = g();
                        (s >> 40) as u32 % 1000 + if s.is_multiple_of(7) { u32::MAX - 1005 } else { 0 }
                    })
                    .collect();
                let mut want = a.clone();
                want.sort_unstable();
                // In a longer buffer: the entries past the list stay as they were.
                let mut buf = a.clone();
                buf.extend([7, 8, 9]);
                // SAFETY: the CPU has AVX2 (checked above).
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    super::sort32_avx2(&mut buf[..n]);
                    super::sort32_avx2(&mut a);
                }
                assert_eq!(a, want, "length {n}");
                assert_eq!(buf[..n], want[..], "length {n}");
                assert_eq!(buf[n..], [7, 8, 9], "length {n}: past the list");
            }
        }
    }

    #[test]
    fn the_wide_sort_sorts_every_length_up_to_32() {
        if !super::wide_available() {
            return;
        }
        let mut g = lcg(1);
        for n in 0..=32 {
            for _ in 0..50 {
                let mut a: Vec<u32> = (0..n)
                    .map(|_| {
                        let s = g();
                        (s >> 40) as u32 % 1000 + if s.is_multiple_of(7) { u32::MAX - 1005 } else { 0 }
                    })
                    .collect();
                let mut want = a.clone();
                want.sort_unstable();
                // SAFETY: the CPU has AVX-512 (checked above).
                unsafe { super::sort32_avx512(&mut a) };
                assert_eq!(a, want, "length {n}");
            }
        }
    }
}
