//! A cell grid over a given set of atoms, for building neighbour lists: cells of a chosen size
//! (at least the list's cutoff), so that every atom within the cutoff of a point lies in the 27
//! cells around it.
//!
//! Two layouts, chosen per build. **Dense** when the members' bounding box holds few enough cells
//! (at most `4 members + 64`): cells numbered `(z ny + y) nx + x`, so a query reads 9 contiguous
//! runs of 3 cells. **Hashed** otherwise (atoms far apart, huge coordinates): a spatial hash
//! (cells hashed into 2^k >= 2 members buckets, filtered by exact cell), O(members) whatever the
//! extent. Members are counting-sorted by cell (or bucket)
//! in the order given, so the visiting order depends on positions only, never on threads.
//! Nothing here knows of collision rules: the caller filters the candidates.

use rayon::prelude::*;

use crate::forces::Vec3;

/// Dense layouts may use at most this many cells per member (plus [`DENSE_SLACK`]).
const DENSE_CELLS_PER_MEMBER: usize = 8;
/// Dense layouts use cells of a half cutoff where they fit (a query then scans 5 x 5 x 5 cells,
/// about 0.58 of the volume of 3 x 3 x 3 cells of a whole cutoff), else a whole cutoff; unless
/// the caller asks for whole cells ([`CellGrid::build_with`]): fewer, longer runs suit a SIMD scan.
const DENSE_REACH: i64 = 2;
const DENSE_SLACK: usize = 64;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Layout {
    #[default]
    Empty,
    Dense,
    Hashed,
}

/// Single-precision copies are made only while the members' box is at most this many cutoffs
/// across, so that their rounding (and the margin that covers it) stays far below an atom radius.
const NARROW_MAX_CUTOFFS: f64 = 16384.0;

/// Some members of a grid, in its order: their atoms and their positions at the build by axis
/// (`f64`), or those positions less the grid's corner rounded to `f32`
/// ([`CellGrid::narrow_items`]).
#[derive(Debug, Clone, Copy)]
pub struct Run<'a, T = f64> {
    pub atoms: &'a [u32],
    pub x: &'a [T],
    pub y: &'a [T],
    pub z: &'a [T],
}

impl<'a, T> Run<'a, T> {
    /// The members `lo..hi` of this run.
    #[inline(always)]
    pub fn part(self, lo: usize, hi: usize) -> Run<'a, T> {
        Run {
            atoms: &self.atoms[lo..hi],
            x: &self.x[lo..hi],
            y: &self.y[lo..hi],
            z: &self.z[lo..hi],
        }
    }
}

/// One chunk of the members' positions by axis and their atoms, zipped.
type AxisChunks<'a, T> = (((&'a mut [T], &'a mut [T]), &'a mut [T]), &'a [u32]);

/// Fill `xs`, `ys`, `zs` (resized to `items`) chunk by chunk with `fill` (of the positions of the
/// chunk's `items`), on `pool` if given, in chunks of `chunk`.
fn fill_by_axis<T: Copy + Default + Send>(
    (xs, ys, zs): (&mut Vec<T>, &mut Vec<T>, &mut Vec<T>),
    items: &[u32],
    pool: Option<(&rayon::ThreadPool, usize)>,
    fill: impl Fn(AxisChunks<'_, T>) + Sync + Send,
) {
    let m = items.len();
    xs.resize(m, T::default());
    ys.resize(m, T::default());
    zs.resize(m, T::default());
    match pool {
        None => fill((((&mut xs[..], &mut ys[..]), &mut zs[..]), items)),
        Some((pl, chunk)) => pl.install(|| {
            xs.par_chunks_mut(chunk)
                .zip(ys.par_chunks_mut(chunk))
                .zip(zs.par_chunks_mut(chunk))
                .zip(items.par_chunks(chunk))
                .for_each(fill)
        }),
    }
}

/// The filler of [`fill_by_axis`] that stores `f` of each item's position, one at a time.
fn each_item<'p, T>(
    pos: &'p [Vec3],
    f: impl Fn(Vec3) -> [T; 3] + Sync + Send + 'p,
) -> impl Fn(AxisChunks<'_, T>) + Sync + Send + 'p {
    move |(((xs, ys), zs), its)| {
        for t in 0..its.len() {
            [xs[t], ys[t], zs[t]] = f(pos[its[t] as usize]);
        }
    }
}

/// The grid's passes over its members eight at a time with AVX-512 F/VL, gathering their
/// positions: the bounding box, the dense cells and the single-precision copies, each the same
/// as its scalar pass gives. Each takes the whole groups of eight and returns how many members
/// it took; the scalar pass does the rest. Callers check [`usable`](gathers::usable) first.
#[cfg(target_arch = "x86_64")]
mod gathers {
    use std::arch::x86_64::*;

    use crate::forces::Vec3;

    /// Can the passes run on `pos` here: the CPU has the instruction sets, and every coordinate's
    /// offset fits a 32-bit gather index.
    pub(super) fn usable(pos: &[Vec3]) -> bool {
        crate::cpu::has_avx512() && pos.len() <= (i32::MAX / 3) as usize
    }

    /// The offsets `3 i` of the x coordinates of atoms `ms[t..t + 8]`, which must be rows of
    /// `pos` (`n` of them): checked here, so that the gathers read only `pos`.
    #[inline(always)]
    unsafe fn offsets(ms: &[u32], t: usize, n: usize) -> __m256i {
        let i = _mm256_loadu_si256(ms[t..t + 8].as_ptr() as *const __m256i);
        assert!(
            _mm256_cmpge_epu32_mask(i, _mm256_set1_epi32(n as i32)) == 0,
            "member out of range"
        );
        _mm256_add_epi32(i, _mm256_add_epi32(i, i))
    }

    /// Axis `a` of the eight positions at `off`.
    #[inline(always)]
    unsafe fn axis(pos: &[Vec3], off: __m256i, a: usize) -> __m512d {
        _mm512_i32gather_pd::<8>(off, (pos.as_ptr() as *const f64).add(a))
    }

    /// The two smallest and two largest coordinates per axis ([`super::Extremes`]) of the
    /// positions of `ms[..done]`, and `done` (min and max are exact, so any order gives the
    /// scalar pass's).
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn extremes(pos: &[Vec3], ms: &[u32]) -> (usize, super::Extremes) {
        let inf = _mm512_set1_pd(f64::INFINITY);
        let (mut lo, mut lo2) = ([inf; 3], [inf; 3]);
        let ninf = _mm512_set1_pd(f64::NEG_INFINITY);
        let (mut hi, mut hi2) = ([ninf; 3], [ninf; 3]);
        let whole = ms.len() / 8 * 8;
        for t in (0..whole).step_by(8) {
            let off = offsets(ms, t, pos.len());
            for a in 0..3 {
                let v = axis(pos, off, a);
                lo2[a] = _mm512_min_pd(lo2[a], _mm512_max_pd(lo[a], v));
                lo[a] = _mm512_min_pd(lo[a], v);
                hi2[a] = _mm512_max_pd(hi2[a], _mm512_min_pd(hi[a], v));
                hi[a] = _mm512_max_pd(hi[a], v);
            }
        }
        let mut e = super::Extremes::NONE;
        let lanes = |v: __m512d| {
            let mut x = [0.0; 8];
            _mm512_storeu_pd(x.as_mut_ptr(), v);
            x
        };
        for a in 0..3 {
            let (l, l2, h, h2) = (lanes(lo[a]), lanes(lo2[a]), lanes(hi[a]), lanes(hi2[a]));
            for k in 0..8 {
                e.lo[a] = super::least2(e.lo[a], [l[k], l2[k]]);
                e.hi[a] = super::most2(e.hi[a], [h[k], h2[k]]);
            }
        }
        (whole, e)
    }

    /// The dense cell numbers of the members `ms[..done]` into `keys`, and `done`, as
    /// [`super::CellGrid::member_cell`] and the numbering `(z ny + y) nx + x` give them:
    /// `min(trunc(u), d - 1) = trunc(min(u, d - 1))` for the cell coordinate `u >= 0`, and the
    /// numbers fit 32 bits.
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn dense_keys(
        keys: &mut [u32],
        ms: &[u32],
        pos: &[Vec3],
        lo: Vec3,
        inv: f64,
        dims: [i64; 3],
    ) -> usize {
        assert_eq!(keys.len(), ms.len());
        let inv_v = _mm512_set1_pd(inv);
        let lo_v = lo.map(|x| _mm512_set1_pd(x));
        let top = dims.map(|d| _mm512_set1_pd((d - 1) as f64));
        let (nx, ny) = (
            _mm256_set1_epi32(dims[0] as i32),
            _mm256_set1_epi32(dims[1] as i32),
        );
        let whole = ms.len() / 8 * 8;
        for t in (0..whole).step_by(8) {
            let off = offsets(ms, t, pos.len());
            let c = [0, 1, 2].map(|a| {
                let u = _mm512_mul_pd(_mm512_sub_pd(axis(pos, off, a), lo_v[a]), inv_v);
                _mm512_cvttpd_epu32(_mm512_min_pd(u, top[a]))
            });
            let k = _mm256_add_epi32(
                _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(c[2], ny), c[1]), nx),
                c[0],
            );
            _mm256_storeu_si256(keys[t..t + 8].as_mut_ptr() as *mut __m256i, k);
        }
        whole
    }

    /// The single-precision copies `fl32(p - lo)` by axis (rounded to nearest, as `as f32`) of
    /// a chunk's items `[..done]` ([`super::fill_by_axis`]), and `done`.
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn narrow_copies(
        (((xs, ys), zs), its): super::AxisChunks<'_, f32>,
        pos: &[Vec3],
        lo: Vec3,
    ) -> usize {
        let n = its.len();
        assert!(xs.len() == n && ys.len() == n && zs.len() == n);
        let lo_v = lo.map(|x| _mm512_set1_pd(x));
        let whole = n / 8 * 8;
        for t in (0..whole).step_by(8) {
            let off = offsets(its, t, pos.len());
            for (a, out) in [&mut *xs, &mut *ys, &mut *zs].into_iter().enumerate() {
                let f = _mm512_cvtpd_ps(_mm512_sub_pd(axis(pos, off, a), lo_v[a]));
                _mm256_storeu_ps(out[t..t + 8].as_mut_ptr(), f);
            }
        }
        whole
    }
}

/// Elsewhere there are no gathering passes: `usable` is false, and nothing else is called.
#[cfg(not(target_arch = "x86_64"))]
mod gathers {
    use crate::forces::Vec3;

    pub(super) fn usable(_: &[Vec3]) -> bool {
        false
    }
    pub(super) unsafe fn bbox(_: &[Vec3], _: &[u32]) -> (usize, (Vec3, Vec3)) {
        unreachable!()
    }
    pub(super) unsafe fn dense_keys(
        _: &mut [u32],
        _: &[u32],
        _: &[Vec3],
        _: Vec3,
        _: f64,
        _: [i64; 3],
    ) -> usize {
        unreachable!()
    }
    pub(super) unsafe fn narrow_copies(_: super::AxisChunks<'_, f32>, _: &[Vec3], _: Vec3) -> usize {
        unreachable!()
    }
}

/// The two smallest and the two largest coordinates per axis of some positions, with
/// multiplicity (two members at the smallest give it twice): what the bounding box of all members
/// but one is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Extremes {
    /// Per axis: the smallest and the second smallest coordinate (`+inf` where there are fewer).
    lo: [[f64; 2]; 3],
    /// Per axis: the largest and the second largest coordinate (`-inf` where there are fewer).
    hi: [[f64; 2]; 3],
}

impl Default for Extremes {
    fn default() -> Extremes {
        Extremes::NONE
    }
}

impl Extremes {
    const NONE: Extremes = Extremes {
        lo: [[f64::INFINITY; 2]; 3],
        hi: [[f64::NEG_INFINITY; 2]; 3],
    };

    #[inline(always)]
    fn insert(&mut self, p: Vec3) {
        for a in 0..3 {
            self.lo[a] = least2(self.lo[a], [p[a], f64::INFINITY]);
            self.hi[a] = most2(self.hi[a], [p[a], f64::NEG_INFINITY]);
        }
    }

    fn merge(self, o: Extremes) -> Extremes {
        Extremes {
            lo: [0, 1, 2].map(|a| least2(self.lo[a], o.lo[a])),
            hi: [0, 1, 2].map(|a| most2(self.hi[a], o.hi[a])),
        }
    }
}

// Plain comparisons (positions are finite: the world checks every round): no NaN-aware min / max
// in the grid's pass over its members.
#[inline(always)]
fn lesser(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn greater(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The two smallest of `a` and `b`, each its two smallest ascending.
#[inline(always)]
fn least2(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [
        lesser(a[0], b[0]),
        lesser(greater(a[0], b[0]), lesser(a[1], b[1])),
    ]
}

/// The two largest of `a` and `b`, each its two largest descending.
#[inline(always)]
fn most2(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [
        greater(a[0], b[0]),
        greater(lesser(a[0], b[0]), greater(a[1], b[1])),
    ]
}

/// The distance from `p` to the box `[lo, hi]` (0 inside; infinite for an empty box, `lo > hi`
/// along some axis).
fn gap_to_box(p: Vec3, lo: Vec3, hi: Vec3) -> f64 {
    let mut s2 = 0.0;
    for a in 0..3 {
        if lo[a] > hi[a] {
            return f64::INFINITY;
        }
        let g = (lo[a] - p[a]).max(p[a] - hi[a]).max(0.0);
        s2 += g * g;
    }
    s2.sqrt()
}

/// A cell grid of some atoms. Buffers are kept between builds.
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    layout: Layout,
    inv: f64,
    /// Bounding box of the members.
    lo: Vec3,
    hi: Vec3,
    /// The members' extremes, for the box of all members but one ([`CellGrid::others_distance`]).
    extremes: Extremes,
    /// Dense: cells per axis, and how many cells along an axis a query reaches (the cell size is
    /// the cutoff divided by it).
    dims: [i64; 3],
    reach: i64,
    /// Hashed: bucket mask.
    mask: u64,
    /// `(cells or buckets + 1,)`: members of cell `q` are `items[start[q]..start[q + 1]]`.
    start: Vec<u32>,
    /// `(members,)`: atom indices sorted by cell, and their positions at the build by axis (so
    /// that a SIMD scan loads eight of a coordinate at once); the positions are empty where the
    /// build made single-precision copies instead.
    items: Vec<u32>,
    item_x: Vec<f64>,
    item_y: Vec<f64>,
    item_z: Vec<f64>,
    /// Dense with single-precision copies only (see [`CellGrid::narrow_items`]), `(members,)`: the
    /// members' positions at the build less `lo`, by axis, rounded to `f32`.
    item_xf: Vec<f32>,
    item_yf: Vec<f32>,
    item_zf: Vec<f32>,
    /// The squared cutoff that the single-precision copies are tested against: `(cutoff + margin)^2`
    /// rounded up, with a margin for their rounding; 0 where there are no copies.
    narrow_rc2: f32,
    /// Hashed only, `(members,)`: the cell of `items[t]`.
    item_cell: Vec<[i64; 3]>,
    /// `(members,)`: scratch, the cell (dense) or bucket (hashed) of the t-th member as given.
    key: Vec<u32>,
    /// Scratch of a parallel build, `(parts * buckets,)`: each part's count of members by cell,
    /// then where its next member of each cell goes.
    part_counts: Vec<u32>,
    /// Dense, where [`CellGrid::mark_empty_around`] made it (`(cells,)`, else empty): is there no
    /// member in the cells a query from each cell reaches ([`CellGrid::nothing_near`])?
    empty_around: Vec<bool>,
}

/// `floor(x)` as an integer, without a call into libm where the target lacks a rounding
/// instruction: exact for |x| < 2^53 (beyond, `as` saturates as `floor` then `as` would; dense
/// grids only see small coordinates).
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(((t as f64) > x) as i64)
}

#[inline(always)]
fn hash(c: [i64; 3], mask: u64) -> usize {
    let h = (c[0] as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c[1] as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (c[2] as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    ((h ^ (h >> 29)) & mask) as usize
}

impl CellGrid {
    /// Rebuild over the atoms `members` (indices into `pos`) for queries within `cell` (the
    /// cutoff) of a point.
    pub fn build(&mut self, pos: &[Vec3], members: &[u32], cell: f64) {
        self.build_with(pos, members, cell, DENSE_REACH, false, None)
    }

    /// [`CellGrid::build`] with dense cells of at least `cell / reach` (`reach` 1 or 2), the
    /// passes over the members that need no order (bounding box, cells, positions) on `pool` if
    /// given. The grid is the same either way. With `narrow`, a dense grid whose box is small
    /// enough also keeps single-precision copies of the positions ([`CellGrid::narrow_items`]),
    /// and where the CPU has AVX-512 the passes gather eight members at a time (the same grid).
    pub fn build_with(
        &mut self,
        pos: &[Vec3],
        members: &[u32],
        cell: f64,
        reach: i64,
        narrow: bool,
        pool: Option<&rayon::ThreadPool>,
    ) {
        self.empty_around.clear();
        debug_assert!(reach == 1 || reach == 2);
        // Below this many members a pass is not worth a parallel region.
        const PAR_MIN: usize = 1 << 14;
        let pool = pool.filter(|_| members.len() >= PAR_MIN);
        self.items.clear();
        self.item_x.clear();
        self.item_y.clear();
        self.item_z.clear();
        self.item_cell.clear();
        self.item_xf.clear();
        self.item_yf.clear();
        self.item_zf.clear();
        self.narrow_rc2 = 0.0;
        if members.is_empty() {
            self.layout = Layout::Empty;
            return;
        }
        // The AVX-512 passes, where the caller asks for copies (its scan is the AVX-512 one).
        let gather = narrow && gathers::usable(pos);
        let extremes = |ms: &[u32]| {
            let (done, gathered) = match gather {
                // SAFETY: `usable` checked the CPU.
                true => unsafe { gathers::extremes(pos, ms) },
                false => (0, Extremes::NONE),
            };
            let mut e = Extremes::NONE;
            for &i in &ms[done..] {
                e.insert(pos[i as usize]);
            }
            gathered.merge(e)
        };
        // min and max are exact in any order: the same extremes for any split.
        let e = match pool {
            None => extremes(members),
            Some(pl) => pl.install(|| {
                members
                    .par_chunks(PAR_MIN)
                    .map(extremes)
                    .reduce(|| Extremes::NONE, Extremes::merge)
            }),
        };
        let (lo, hi) = ([0, 1, 2].map(|a| e.lo[a][0]), [0, 1, 2].map(|a| e.hi[a][0]));
        self.lo = lo;
        self.hi = hi;
        self.extremes = e;
        let m = members.len();
        let cap = (DENSE_CELLS_PER_MEMBER * m + DENSE_SLACK) as f64;
        let mut dense = false;
        let mut ext = [0.0; 3];
        for reach in [reach, 1] {
            self.reach = reach;
            self.inv = reach as f64 / cell;
            ext = [0, 1, 2].map(|a| ((hi[a] - lo[a]) * self.inv).floor() + 1.0);
            dense = ext.iter().all(|e| e.is_finite()) && ext[0] * ext[1] * ext[2] <= cap;
            if dense {
                break;
            }
        }
        if !dense {
            self.inv = 1.0 / cell;
        }
        self.key.resize(m, 0);
        let buckets;
        if dense {
            self.layout = Layout::Dense;
            self.dims = [ext[0] as i64, ext[1] as i64, ext[2] as i64];
            buckets = (self.dims[0] * self.dims[1] * self.dims[2]) as usize;
        } else {
            self.layout = Layout::Hashed;
            buckets = (2 * m).next_power_of_two();
            self.mask = (buckets - 1) as u64;
        }
        let mut key = std::mem::take(&mut self.key);
        {
            let this = &*self;
            let keys = |(ks, ms): (&mut [u32], &[u32])| {
                let done = match dense && gather {
                    // SAFETY: `usable` checked the CPU.
                    true => unsafe { gathers::dense_keys(ks, ms, pos, this.lo, this.inv, this.dims) },
                    false => 0,
                };
                for (k, &i) in ks[done..].iter_mut().zip(&ms[done..]) {
                    let p = pos[i as usize];
                    *k = if dense {
                        let c = this.member_cell(p);
                        ((c[2] * this.dims[1] + c[1]) * this.dims[0] + c[0]) as u32
                    } else {
                        hash(this.hashed_cell(p), this.mask) as u32
                    };
                }
            };
            match pool {
                None => keys((&mut key[..], members)),
                Some(pl) => pl.install(|| {
                    key.par_chunks_mut(PAR_MIN)
                        .zip(members.par_chunks(PAR_MIN))
                        .for_each(keys)
                }),
            }
        }
        self.key = key;
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        self.items.resize(m, 0);
        self.counting_sort(members, buckets, pool);
        // Single-precision copies where asked and small enough; else double-precision ones. Reused
        // buffers: a build allocates nothing once the grid has seen as many members.
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let pool = pool.map(|p| (p, PAR_MIN));
        if narrow && dense && extent <= NARROW_MAX_CUTOFFS * cell {
            self.fill_narrow(pos, cell, extent, gather, pool);
        } else {
            let axes = (&mut self.item_x, &mut self.item_y, &mut self.item_z);
            fill_by_axis(axes, &self.items, pool, each_item(pos, |p| p));
        }
        if self.layout == Layout::Hashed {
            for t in 0..m {
                let c = self.hashed_cell([self.item_x[t], self.item_y[t], self.item_z[t]]);
                self.item_cell.push(c);
            }
        }
    }

    /// The counting sort of the members by their cells (`key`) into `items` and `start`: on this
    /// thread, or in as many parts of consecutive members as `pool` has threads. Each part counts
    /// its members by cell, and places them after the earlier parts' members of the same cell. So
    /// every cell holds its members in the order given, for any number of parts.
    fn counting_sort(&mut self, members: &[u32], buckets: usize, pool: Option<&rayon::ThreadPool>) {
        /// The items' buffer, written by every part at slots no other part writes.
        struct Slots(*mut u32);
        // SAFETY: the parts write disjoint slots (below), and nothing reads them until all are done.
        unsafe impl Sync for Slots {}
        impl Slots {
            /// SAFETY: `s` is within the buffer, and no other thread writes or reads slot `s`
            /// meanwhile.
            unsafe fn put(&self, s: usize, i: u32) {
                unsafe { *self.0.add(s) = i };
            }
        }
        let parts = pool.map_or(1, |p| p.current_num_threads().max(1));
        let per = members.len().div_ceil(parts);
        let counts = &mut self.part_counts;
        counts.clear();
        counts.resize(parts * buckets, 0);
        let key = &self.key;
        let count = |(c, ks): (&mut [u32], &[u32])| ks.iter().for_each(|&q| c[q as usize] += 1);
        match pool {
            None => count((&mut counts[..], &key[..])),
            Some(pl) => pl.install(|| {
                counts
                    .par_chunks_mut(buckets)
                    .zip(key.par_chunks(per))
                    .for_each(count)
            }),
        }
        // Cell by cell, part by part: where each part's first member of each cell goes.
        let mut next = 0u32;
        for q in 0..buckets {
            self.start[q] = next;
            for p in 0..parts {
                let c = counts[p * buckets + q];
                counts[p * buckets + q] = next;
                next += c;
            }
        }
        self.start[buckets] = next;
        debug_assert_eq!(next as usize, members.len());
        let slots = Slots(self.items.as_mut_ptr());
        let m = self.items.len();
        let place = |(at, (ks, ms)): (&mut [u32], (&[u32], &[u32]))| {
            for (&q, &i) in ks.iter().zip(ms) {
                let s = at[q as usize] as usize;
                at[q as usize] += 1;
                assert!(s < m);
                // SAFETY: the slots of part `p`'s members of cell `q` are the `c[p][q]` from its
                // offset above, which no other part's members of any cell share; `s` is within
                // `items` (asserted).
                unsafe { slots.put(s, i) };
            }
        };
        match pool {
            None => place((&mut counts[..], (&key[..], members))),
            Some(pl) => pl.install(|| {
                counts
                    .par_chunks_mut(buckets)
                    .zip(key.par_chunks(per).zip(members.par_chunks(per)))
                    .for_each(place)
            }),
        }
    }

    /// The single-precision copies of a dense build whose box is `extent` across, and the squared
    /// cutoff to test them against.
    ///
    /// A member's copy `fl32(x - lo)` and a query's `fl32(p - lo)` (the query at most `cell`
    /// outside the box) are each within `(extent + cell) 2^-24` of the exact difference, their
    /// difference and its square sum add relative errors of a few `2^-24`: so a member closer than
    /// `cell` in double precision has a single-precision squared distance below
    /// `(cell + 8 (extent + cell + 1) 2^-24)^2 (1 + 2^-20)`, which is the bound kept. A scan against
    /// it finds every member the double-precision test finds, and possibly a few more just beyond
    /// the cutoff (harmless in a neighbour list, whose users test the distance themselves).
    fn fill_narrow(
        &mut self,
        pos: &[Vec3],
        cell: f64,
        extent: f64,
        gather: bool,
        pool: Option<(&rayon::ThreadPool, usize)>,
    ) {
        let lo = self.lo;
        let axes = (&mut self.item_xf, &mut self.item_yf, &mut self.item_zf);
        let each = each_item(pos, |p| [0, 1, 2].map(|a| (p[a] - lo[a]) as f32));
        fill_by_axis(
            axes,
            &self.items,
            pool,
            |(((xs, ys), zs), its): AxisChunks<'_, f32>| {
                let done = match gather {
                    // SAFETY: `usable` checked the CPU.
                    true => unsafe { gathers::narrow_copies((((xs, ys), zs), its), pos, lo) },
                    false => 0,
                };
                each((
                    ((&mut xs[done..], &mut ys[done..]), &mut zs[done..]),
                    &its[done..],
                ))
            },
        );
        let margin = 8.0 * (extent + cell + 1.0) * f64::from(f32::EPSILON) / 2.0;
        let bound = (cell + margin).powi(2) * (1.0 + 2f64.powi(-20));
        // Rounded up to the next f32, so that the bound only grows.
        let b = bound as f32;
        self.narrow_rc2 = if f64::from(b) >= bound { b } else { b.next_up() };
    }

    /// Cell of a member in the dense layout: members lie in the box (`p >= lo`, so the floor is a
    /// truncation; the top face belongs to the last cell).
    #[inline(always)]
    fn member_cell(&self, p: Vec3) -> [i64; 3] {
        let mut c = [0i64; 3];
        for a in 0..3 {
            c[a] = (((p[a] - self.lo[a]) * self.inv) as i64).min(self.dims[a] - 1);
        }
        c
    }

    #[inline(always)]
    fn hashed_cell(&self, p: Vec3) -> [i64; 3] {
        [
            (p[0] * self.inv).floor() as i64,
            (p[1] * self.inv).floor() as i64,
            (p[2] * self.inv).floor() as i64,
        ]
    }

    /// Is `p` farther than `r` from the members' bounding box along some axis (so no member is
    /// within `r` of it)?
    #[inline(always)]
    pub fn out_of_reach(&self, p: Vec3, r: f64) -> bool {
        self.layout == Layout::Empty || (0..3).any(|a| p[a] < self.lo[a] - r || p[a] > self.hi[a] + r)
    }

    /// The distance from `p` to the members' bounding box at the build (0 inside it): no member
    /// was nearer. Infinite for an empty grid.
    pub fn box_distance(&self, p: Vec3) -> f64 {
        if self.layout == Layout::Empty {
            return f64::INFINITY;
        }
        gap_to_box(p, self.lo, self.hi)
    }

    /// The distance from a member at `p` to the bounding box of the other members at the build,
    /// from their extremes: along an axis where `p` holds the smallest (largest) coordinate,
    /// the others' box starts at the second smallest (ends at the second largest). No other member
    /// was nearer. Infinite if there is no other member.
    pub fn others_distance(&self, p: Vec3) -> f64 {
        if self.layout == Layout::Empty {
            return f64::INFINITY;
        }
        let e = &self.extremes;
        let lo = [0, 1, 2].map(|a| e.lo[a][(p[a] == e.lo[a][0]) as usize]);
        let hi = [0, 1, 2].map(|a| e.hi[a][(p[a] == e.hi[a][0]) as usize]);
        gap_to_box(p, lo, hi)
    }

    /// Dense layout only: the runs `items[lo..hi]` that hold every member in the cells around
    /// `p` (3 x 3 x 3 or 5 x 5 x 5), as `(lo, hi)` into [`CellGrid::items`]; `None` for the hashed layout (use
    /// [`CellGrid::for_each_run`]). An empty grid or a point out of the box gives no runs.
    #[inline(always)]
    pub fn dense_runs(&self, p: Vec3, runs: &mut [(u32, u32); 25]) -> Option<usize> {
        match self.layout {
            Layout::Empty => Some(0),
            Layout::Hashed => None,
            Layout::Dense => {
                let mut c = [0i64; 3];
                for a in 0..3 {
                    c[a] = floor_i64((p[a] - self.lo[a]) * self.inv);
                }
                let [nx, ny, nz] = self.dims;
                let r = self.reach;
                let x0 = (c[0] - r).clamp(0, nx);
                let x1 = (c[0] + r + 1).clamp(0, nx);
                let mut n = 0;
                if x0 < x1 {
                    for z in (c[2] - r).max(0)..(c[2] + r + 1).min(nz) {
                        for y in (c[1] - r).max(0)..(c[1] + r + 1).min(ny) {
                            let row = (z * ny + y) * nx;
                            runs[n] = (self.start[(row + x0) as usize], self.start[(row + x1) as usize]);
                            n += 1;
                        }
                    }
                }
                Some(n)
            }
        }
    }

    /// Is the layout dense with whole-cutoff cells (3 x 3 x 3 around a query)? A member's cell is
    /// the cell of the point it was built from, so [`CellGrid::dense_runs`] gives every member of
    /// one cell the same runs.
    pub(crate) fn whole_cells(&self) -> bool {
        self.layout == Layout::Dense && self.reach == 1
    }

    /// Dense layout only: where the members of the `t`-th member's cell (the `t`-th as given to
    /// the build) are in [`CellGrid::items`].
    #[inline(always)]
    pub(crate) fn cell_of_member(&self, t: usize) -> std::ops::Range<usize> {
        debug_assert!(self.layout == Layout::Dense);
        let q = self.key[t] as usize;
        self.start[q] as usize..self.start[q + 1] as usize
    }

    /// Every member, sorted by cell, with its position at the build (only where the build made no
    /// single-precision copies: [`CellGrid::narrow_items`]).
    #[inline(always)]
    pub fn items(&self) -> Run<'_> {
        debug_assert!(
            self.narrow_rc2 == 0.0,
            "positions are in the single-precision copies"
        );
        Run {
            atoms: &self.items,
            x: &self.item_x,
            y: &self.item_y,
            z: &self.item_z,
        }
    }

    /// The single-precision copies, if this build made them: every member (in the order of
    /// [`CellGrid::items`]) and its position less the box's corner; `None` otherwise.
    #[inline(always)]
    pub fn narrow_items(&self) -> Option<Run<'_, f32>> {
        (self.narrow_rc2 > 0.0).then(|| Run {
            atoms: &self.items,
            x: &self.item_xf,
            y: &self.item_yf,
            z: &self.item_zf,
        })
    }

    /// A query point for [`CellGrid::narrow_items`] (`p` less the box's corner, rounded to
    /// `f32`) and the squared distance to test against.
    #[inline(always)]
    pub fn narrow_query(&self, p: Vec3) -> ([f32; 3], f32) {
        let lo = self.lo;
        (
            [
                (p[0] - lo[0]) as f32,
                (p[1] - lo[1]) as f32,
                (p[2] - lo[2]) as f32,
            ],
            self.narrow_rc2,
        )
    }

    /// Call `f(run)` for runs of members that together hold every member in the cells around
    /// `p` (each once): a superset of the members within the cutoff of `p`, in an order that
    /// depends on positions only.
    #[inline(always)]
    pub fn for_each_run(&self, p: Vec3, mut f: impl FnMut(Run<'_>)) {
        let all = self.items();
        match self.layout {
            Layout::Empty => {}
            Layout::Dense => {
                let mut runs = [(0u32, 0u32); 25];
                let n = self.dense_runs(p, &mut runs).unwrap_or(0);
                for &(lo, hi) in &runs[..n] {
                    f(all.part(lo as usize, hi as usize));
                }
            }
            Layout::Hashed => {
                let c = self.hashed_cell(p);
                for dz in -1i64..=1 {
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let q = [
                                c[0].wrapping_add(dx),
                                c[1].wrapping_add(dy),
                                c[2].wrapping_add(dz),
                            ];
                            let b = hash(q, self.mask);
                            for t in self.start[b] as usize..self.start[b + 1] as usize {
                                if self.item_cell[t] == q {
                                    f(all.part(t, t + 1));
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Call `f(k)` for every member `k` in the cells around `p`: a superset of the members
    /// within the cutoff of `p`, each once, in an order that depends on positions only.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, mut f: impl FnMut(usize)) {
        self.for_each_run(p, |run| run.atoms.iter().for_each(|&k| f(k as usize)));
    }

    /// Is the current build dense (for tests and profiles)?
    pub fn is_dense(&self) -> bool {
        self.layout == Layout::Dense
    }
}

mod empty;

#[cfg(test)]
mod tests;
