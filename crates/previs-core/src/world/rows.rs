//! The round's kernel for a row of four atoms with AVX2 and FMA, one atom per lane: the base
//! impulse and the bond sums from the model's bond rows, the collision sums along the four lists
//! side by side, and the integration, in exactly the per-atom order of `super::scalar`.

use crate::forces::{Vec3, CONTACT2};
use crate::neighbours::CHUNK;

use super::avx2::{
    add3, add_terms, axes, below, by_axis, length2_axes, load4, load4_at, slot_term, store_rows, Axes,
};
use super::blocks::{top_two, BlockOut, RoundIn, RUNAWAY_COORDINATE};
use super::scalar::list_of;

/// Four atoms `i .. i + 4` (`i = c CHUNK + o`, a row of the model's bond rows, none held), one per
/// lane, all phases: exactly [`atom_step`](super::fused::atom_step)'s operations in its order, so
/// the same bits. Bond `s` of each atom goes into partial sum `s % 4` of its lane; an atom with
/// fewer bonds than its row has slots adds exact zeros (`f` forced to `+0` past its count, and a
/// partial sum that starts at `+0` is never `-0`, so adding `+-0` leaves it unchanged). The
/// collision lists are walked side by side ([`row_collisions`]; with `MARK` recording the
/// contacts for friction). Writes the four new positions and velocities into `pn`, `vn`.
///
/// Not compiled on its own: always inlined into the AVX2 and the AVX-512 builds of the block
/// (`fused_block`), whose instruction sets its intrinsics then use.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn row_step_avx2<const WIDE: bool, const MARK: bool>(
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
    let (j, _) = row_collisions::<false, WIDE, MARK>(inp, c, o, at, j);
    row_integrate(inp, i, at, vel, j, pn, vn, out);
}

/// The impulse without collisions on the row of four atoms `i .. i + 4` at `at` with velocities
/// `vel`, by axis: the base impulse plus the bond sum, as `atom_step` (see [`row_step_avx2`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn row_impulse<const WIDE: bool>(inp: &RoundIn<'_>, i: usize, at: Axes, vel: Axes) -> Axes {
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
    // AVX2 build's sixteen they would spill to the stack, so there one at a time where a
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
/// many listed pairs were in contact; with `MARK`, each atom's contact marks into `inp.marks`
/// (as `collision_sum`'s).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn row_collisions<const COUNT: bool, const WIDE: bool, const MARK: bool>(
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
        // With `MARK`: bit `t` of each lane, shifted out (to zero) past entry 63.
        let (mut marks, mut bit) = (_mm256_setzero_si256(), _mm256_set1_epi64x(1));
        // And how many: each lane's count of marks (a set lane of `bit & touch` is one of them).
        let mut counts = _mm256_setzero_si256();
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
                if MARK {
                    marks = _mm256_mask_or_epi64(marks, touch, marks, bit);
                    counts = _mm256_mask_add_epi64(
                        counts,
                        touch,
                        counts,
                        _mm256_srli_epi64::<63>(_mm256_sub_epi64(_mm256_setzero_si256(), bit)),
                    );
                }
                _mm256_maskz_sub_pd(touch, one, _mm256_div_pd(four, s2))
            } else {
                let live = _mm256_castsi256_pd(_mm256_cmpgt_epi64(lens_v, _mm256_set1_epi64x(t as i64)));
                let touch = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(s2, four), live);
                if COUNT {
                    touching += _mm256_movemask_pd(touch).count_ones() as u64;
                }
                if MARK {
                    let got = _mm256_and_si256(_mm256_castpd_si256(touch), bit);
                    marks = _mm256_or_si256(marks, got);
                    // `got` is 0 or a power of two: `0 - got` has its top bit set exactly when it is not 0.
                    counts = _mm256_add_epi64(
                        counts,
                        _mm256_srli_epi64::<63>(_mm256_sub_epi64(_mm256_setzero_si256(), got)),
                    );
                }
                _mm256_and_pd(_mm256_sub_pd(one, _mm256_div_pd(four, s2)), touch)
            };
            [sx, sy, sz] = add_terms([sx, sy, sz], ([dx, dy, dz], f));
            if MARK {
                bit = _mm256_slli_epi64::<1>(bit);
            }
        }
        if MARK {
            let (mut m, mut n) = ([0u64; 4], [0u64; 4]);
            _mm256_storeu_si256(m.as_mut_ptr() as *mut __m256i, marks);
            _mm256_storeu_si256(n.as_mut_ptr() as *mut __m256i, counts);
            inp.mark(c * CHUNK + o, &m, &n.map(|x| x as u8));
        }
        // Only the atoms with a list add their sum (`atom_step` adds none otherwise).
        let has = _mm256_castsi256_pd(_mm256_cmpgt_epi64(lens_v, _mm256_setzero_si256()));
        jx = _mm256_blendv_pd(jx, _mm256_add_pd(jx, sx), has);
        jy = _mm256_blendv_pd(jy, _mm256_add_pd(jy, sy), has);
        jz = _mm256_blendv_pd(jz, _mm256_add_pd(jz, sz), has);
    } else if MARK {
        inp.mark(c * CHUNK + o, &[0; 4], &[0; 4]);
    }
    ([jx, jy, jz], touching)
}

/// The new positions and velocities of the row of four atoms `i .. i + 4` (none held) from their
/// impulses `j` by axis, into `pn`, `vn`, with the soundness and displacement checks, as
/// `integrate`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn row_integrate(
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
