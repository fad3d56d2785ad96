//! The AVX-512 parts of the list search: sixteen single-precision candidates tested and
//! compressed at a time, and a sorting network for lists of up to 32 entries in two registers.

use crate::cells::Run;

/// [`gather_narrow`](super::gather::gather_narrow) for every member but `own` (no `keep`) of the
/// runs `items[lo..hi]` of a grid's single-precision copies, sixteen candidates at a time with
/// AVX-512: the same products and sums in the same order (no fused multiply-add), so the same
/// members.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,popcnt,bmi2")]
pub(super) unsafe fn gather_narrow_avx512(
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
            // count, so a run of 256 or more must not pass `hi - t` itself (it would lose lanes).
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

/// `[i ^ j for i in 0..16]`: the partner of each lane in a compare-exchange at distance `j`.
pub(super) const fn partner_lanes(j: usize) -> [i32; 16] {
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
pub(super) const fn upper_lanes(j: usize, k: usize) -> u16 {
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
pub(super) unsafe fn exchange<const J: usize, const K: usize>(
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
pub(super) unsafe fn sort16(v: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512i {
    let v = exchange::<1, 2>(v);
    let v = exchange::<1, 4>(exchange::<2, 4>(v));
    let v = exchange::<1, 8>(exchange::<2, 8>(exchange::<4, 8>(v)));
    merge16(v)
}

/// The last four stages of [`sort16`]: sort a bitonic sequence of 16 lanes ascending.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
pub(super) unsafe fn merge16(v: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512i {
    exchange::<1, 16>(exchange::<2, 16>(exchange::<4, 16>(exchange::<8, 16>(v))))
}

/// Sort up to 32 atom indices ascending with a bitonic network (lists are that short in most
/// models; longer ones use the standard sort). Unused lanes hold `u32::MAX` and sort last.
///
/// # Safety
/// The CPU must have AVX-512 F. Always inlined, into the AVX-512 build of the list fill (which
/// enables the feature), not compiled with it on its own: with `#[target_feature]` it would stay
/// a call of its own for every list.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn sort32_avx512(a: &mut [u32]) {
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
