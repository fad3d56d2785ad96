//! AVX2 and FMA helpers of the round: loads and stores of four atoms by axis, the lane-by-lane
//! terms of a pair (`|d|^2`, `a + f d`, as `forces::length2` and `forces::add_term` fuse them),
//! and one atom's bond sum with four bonds a step.

use crate::forces::Vec3;

use super::scalar::Lanes;

/// The coordinates of the four atoms `ks` by axis, as `(x, y, z)` vectors: each atom's `(x, y)`
/// and `z` loaded and shuffled into place: five loads and a few shuffles, where three gathers
/// would each load the four atoms again.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn load4(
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
pub(super) unsafe fn load4_at(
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

/// [`bond_sum`](super::scalar::bond_sum) with explicit AVX2 and FMA: the same four lanes, the same
/// operations in the same order (its fused multiply-adds as `_mm256_fmadd_pd`), so bit-identical
/// results; partners' coordinates come from [`load4`]. For one atom alone (the rows of four go
/// through [`row_step_avx2`](super::rows::row_step_avx2)).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn bond_sum_avx2(
    ci: Vec3,
    pos: &[Vec3],
    partners: &[u32],
    r2: &[f64],
    count: usize,
) -> Vec3 {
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

/// `(x, y, z)` by axis of four consecutive rows `r[0..4]` (12 contiguous coordinates).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn by_axis(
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
pub(super) unsafe fn store_rows(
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
pub(super) unsafe fn slot_term(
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

/// `|d|^2` lane by lane from `d` by axis, as [`length2`](crate::forces::length2): `dz dz + (dy dy +
/// dx dx)`, both additions fused.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) unsafe fn length2_axes([dx, dy, dz]: Axes) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    _mm256_fmadd_pd(dz, dz, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dx, dx)))
}

/// `a + f d` by axis, one fused multiply-add an axis, as [`add_term`](crate::forces::add_term).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) unsafe fn add_terms(a: Axes, (d, f): (Axes, std::arch::x86_64::__m256d)) -> Axes {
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
pub(super) unsafe fn add3(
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
pub(super) unsafe fn below(
    x: std::arch::x86_64::__m256d,
    sign: std::arch::x86_64::__m256d,
    limit: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, x), limit)
}

/// Four atoms' coordinates (or velocities, impulses) by axis.
#[cfg(target_arch = "x86_64")]
pub(super) type Axes = [std::arch::x86_64::__m256d; 3];

/// [`by_axis`] as [`Axes`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn axes(r: &[Vec3]) -> Axes {
    let (x, y, z) = by_axis(r);
    [x, y, z]
}
