//! The fused round over one block, in its three builds: every phase of an atom in one pass, rows
//! of four through `super::rows` where the SIMD builds can take them.

use crate::forces::Vec3;
use crate::model::Model;
use crate::neighbours::CHUNK;

#[cfg(target_arch = "x86_64")]
use super::avx2::bond_sum_avx2;
use super::blocks::{runs_of, BlockOut, RoundIn};
#[cfg(target_arch = "x86_64")]
use super::rows::row_step_avx2;
use super::scalar::{add, base_impulse, bond_sum, bonds_of, collision_sum, integrate, list_of};

/// The bond sum of atom `i`: the AVX2 kernel if `SIMD` (the caller checked the CPU).
#[inline(always)]
pub(super) fn bonds_impulse<const SIMD: bool>(m: &Model, pos: &[Vec3], i: usize) -> Vec3 {
    let (bp, br, n) = bonds_of(m, i);
    #[cfg(target_arch = "x86_64")]
    if SIMD {
        // SAFETY: only instantiated with `SIMD` in the AVX2 and AVX-512 builds (`cpu_builds!`),
        // entered only where the CPU has AVX2.
        return unsafe { bond_sum_avx2(pos[i], pos, bp, br, n) };
    }
    bond_sum(pos[i], pos, bp, br, n)
}

/// One atom of a round, all phases fused: its new position and velocity (with `MARK`, its
/// contact marks into `inp.marks`).
#[inline(always)]
pub(super) fn atom_step<const SIMD: bool, const MARK: bool>(
    inp: &RoundIn<'_>,
    c: usize,
    o: usize,
    out: &mut BlockOut,
) -> (Vec3, Vec3) {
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
        let mut marks = 0;
        if !list.is_empty() {
            let (s, _, mk) = collision_sum::<MARK>(ci, inp.pos, list);
            (j, marks) = (add(j, s), mk);
        }
        if MARK {
            inp.mark(i, &[marks], &[marks.count_ones() as u8]);
        }
        Some(j)
    };
    integrate(inp, i, j, out)
}

/// One block of a round, all phases fused. The AVX2 build takes the atoms four at a time, one per
/// lane ([`row_step_avx2`]), where a whole row of four is to be computed and none of it is held;
/// every other atom goes alone. With `MARK` (friction) the atoms' contact marks are recorded.
#[inline(always)]
pub(super) fn block_body<const SIMD: bool, const WIDE: bool, const MARK: bool>(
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
                unsafe {
                    row_step_avx2::<WIDE, MARK>(inp, c, o, &mut pn[o..o + 4], &mut vn[o..o + 4], &mut out)
                };
                o += 4;
                continue;
            }
            let (p, v) = atom_step::<SIMD, MARK>(inp, c, o, &mut out);
            pn[o] = p;
            vn[o] = v;
            o += 1;
        }
    }
    out
}

// The fused round in its three builds. With AVX-512 F/VL the same 256-bit code has 32 vector
// registers instead of 16, so the row kernel's twelve partial sums, its centres and its
// temporaries need no spills to the stack. The marking builds are the friction rounds'.
cpu_builds!(
    pub(super) fn fused_block(inp: &RoundIn<'_>, c: usize, pn: &mut [Vec3], vn: &mut [Vec3]) -> BlockOut =
        block_body::<[false, false, false], [true, false, false], [true, true, false]>
);
cpu_builds!(
    pub(super) fn fused_block_marking(inp: &RoundIn<'_>, c: usize, pn: &mut [Vec3], vn: &mut [Vec3]) -> BlockOut =
        block_body::<[false, false, true], [true, false, true], [true, true, true]>
);

/// Are atoms `i .. i + 4` a row the SIMD builds take four at a time: inside `0..len` of the block
/// (`o = i % CHUNK`), row-aligned, none held?
#[inline(always)]
pub(super) fn whole_row(m: &Model, o: usize, hi: usize, i: usize) -> bool {
    o.is_multiple_of(4) && o + 4 <= hi && {
        let h = &m.held[i..i + 4];
        !(h[0] | h[1] | h[2] | h[3])
    }
}
