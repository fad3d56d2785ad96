//! Finding lists a cell at a time: in a component that collides only with itself, the
//! candidates around a cell are loaded once for up to four of its members, with AVX-512 or AVX2,
//! and the lists kept per task until its atoms take them.

use std::sync::Mutex;

use crate::cells::{CellGrid, Run};
use crate::forces::Vec3;
use crate::model::Model;

#[cfg(target_arch = "x86_64")]
use super::avx2::{hits8, load8, pack8, sort_append8x, valid8};
use super::block_list::listed;
use super::gather::{append_list, sort_list};

/// The lists a task of the fill found a cell at a time: atom `base + o`'s is
/// `lists[span[o][0]..][..span[o][1]]`, or not found yet where `span[o][1]` is [`NOT_YET`].
#[derive(Debug, Default)]
pub(super) struct CellCache {
    pub(super) base: usize,
    pub(super) lists: Vec<u32>,
    pub(super) span: Vec<[u32; 2]>,
    /// Up to four lists being gathered, side by side.
    pub(super) scratch: Vec<u32>,
}

pub(super) const NOT_YET: u32 = u32::MAX;

/// [`Neighbours`](super::Neighbours)' caches (scratch: a clone starts without), each on cache lines
/// of its own: a task writes its cache's lengths at every list, and two threads' caches sharing a
/// line would move the line between their cores at every list.
#[derive(Debug, Default)]
pub(super) struct Caches(pub(super) Vec<Lines<Mutex<CellCache>>>);

/// A value on 128-byte lines of its own (two, where the prefetcher fetches pairs of lines).
#[derive(Debug, Default)]
#[repr(align(128))]
pub(super) struct Lines<T>(pub(super) T);

impl Caches {
    /// Give every cache room for what any of them has held. Which thread fills which task
    /// changes from build to build (a thread helps with another's span), so without this a
    /// thread's cache could grow in any build until each had once taken the largest task; with
    /// it, a build allocates only for a task larger than any before it.
    pub(super) fn even_out(&mut self) {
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
    pub(super) fn start(&mut self, base: usize, n: usize) {
        self.base = base;
        self.lists.clear();
        self.span.clear();
        self.span.resize(n, [0, NOT_YET]);
    }

    /// Where atom `i`'s list is in `lists` (of the task, in a grouped component of `grid`): found
    /// now with the other listed members of its cell in the task if not before.
    #[inline(always)]
    pub(super) fn list_of<const AVX2: bool, const WIDE: bool>(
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
    /// what [`gather_narrow_avx512`](super::avx512::gather_narrow_avx512) would give it: the same
    /// runs (a member's cell is the cell of the point it queries from), the same test, in the same
    /// order.
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and VL, POPCNT and BMI2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,popcnt,bmi2")]
    pub(super) unsafe fn scan_cell(&mut self, m: &Model, pos: &[Vec3], grid: &CellGrid, i: usize) {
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
    pub(super) fn cell_runs<'g>(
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
    pub(super) fn record(&mut self, k: usize, len: usize) {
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
    pub(super) fn each_cell_group(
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
    pub(super) unsafe fn scan<const G: usize>(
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
    pub(super) unsafe fn scan_cell_avx2(&mut self, m: &Model, pos: &[Vec3], grid: &CellGrid, i: usize) {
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
    pub(super) unsafe fn scan_avx2<const G: usize>(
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
