//! The AVX2 parts of the list search: eight single-precision candidates tested and packed at a
//! time, and a sorting network for lists of up to 32 entries in registers.

use crate::cells::Run;

/// For each mask of eight lanes, its set lanes in ascending order (then zeros): the permutation
/// that packs the kept lanes of an AVX2 vector to its front, and how many it keeps. AVX2 has no
/// compress-store; this table (8 KiB) and a permute stand in for it.
#[cfg(target_arch = "x86_64")]
pub(super) static PACK8: ([[u32; 8]; 256], [u8; 256]) = {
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
pub(super) unsafe fn load8(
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
/// the members [`gather_narrow`](super::gather::gather_narrow) and the AVX-512 scan keep.
///
/// # Safety
/// As [`load8`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn hits8(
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
pub(super) unsafe fn pack8(dst: *mut u32, idx: std::arch::x86_64::__m256i, hit: u32) -> usize {
    use std::arch::x86_64::*;
    let h = hit as usize & 0xff;
    let order = _mm256_loadu_si256(PACK8.0[h].as_ptr() as *const __m256i);
    _mm256_storeu_si256(dst as *mut __m256i, _mm256_permutevar8x32_epi32(idx, order));
    PACK8.1[h] as usize
}

/// The lanes of a step at `t` of a run ending at `hi`.
#[inline(always)]
pub(super) fn valid8(t: usize, hi: usize) -> u32 {
    (1u32 << (hi - t).min(8)) - 1
}

/// [`gather_narrow_avx512`](super::avx512::gather_narrow_avx512) with AVX2: eight candidates at a
/// time, the same members.
///
/// # Safety
/// The CPU must have AVX2. Always inlined into the AVX2 build of the list fill.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn gather_narrow_avx2(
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

/// Lane `l` of a compare-exchange at distance `j < 8` within eight lanes: its partner `l ^ j`.
pub(super) const fn partner8(j: usize) -> [i32; 8] {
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
/// value: as [`upper_lanes`](super::avx512::upper_lanes).
pub(super) const fn upper8(j: usize, k: usize) -> [[i32; 8]; 4] {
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
pub(super) unsafe fn exchange8<const J: usize, const K: usize, const R: usize>(
    v: &mut [std::arch::x86_64::__m256i; R],
) {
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
pub(super) unsafe fn sort8x<const R: usize>(v: &mut [std::arch::x86_64::__m256i; R]) {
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
pub(super) unsafe fn sort_in8x<const R: usize>(a: &mut [u32]) {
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
pub(super) unsafe fn sort32_avx2(a: &mut [u32]) {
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
pub(super) unsafe fn sort_append8x<const R: usize>(out: &mut Vec<u32>, src: &[u32], n: usize) {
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
pub(super) unsafe fn copy_avx2(out: &mut Vec<u32>, src: &[u32], n: usize) {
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
