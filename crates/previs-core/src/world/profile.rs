//! The profiled round ([`super::World::set_profiling`]): the fused round's work as three timed
//! passes through a per-atom impulse buffer, in the same builds and rows of four.

use std::time::Instant;

use crate::cpu::Build;
use crate::forces::Vec3;
use crate::neighbours::CHUNK;

#[cfg(target_arch = "x86_64")]
use super::avx2::{axes, store_rows};
use super::blocks::{run_blocks, run_blocks1, runs_of, BlockOut, RoundIn};
use super::fused::{bonds_impulse, whole_row};
#[cfg(target_arch = "x86_64")]
use super::rows::{row_collisions, row_impulse, row_integrate};
use super::scalar::{add, base_impulse, collision_sum, integrate, list_of};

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
    /// Seconds for friction after the round (contacts, sums, the new state of the atoms with
    /// contacts).
    pub friction_s: f64,
    /// Neighbour-list rebuilds.
    pub rebuilds: u64,
    /// Bond terms evaluated (each bond from each unheld end).
    pub bond_terms: u64,
    /// Listed collision pairs evaluated (from each unheld end).
    pub list_terms: u64,
    /// Of those, pairs closer than 2 (an impulse acted).
    pub contact_terms: u64,
}

/// The profiled round's first pass over block `c`: `jb` = base impulse plus bonds (rows of four in
/// the SIMD builds, as the fused round).
#[inline(always)]
pub(super) fn bonds_pass<const SIMD: bool, const WIDE: bool>(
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
pub(super) fn collisions_pass<const SIMD: bool, const WIDE: bool>(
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
                let jr = axes(&jb[o..o + 4]);
                let ([x, y, z], touching) = if inp.marks.is_some() {
                    row_collisions::<true, WIDE, true>(inp, c, o, at, jr)
                } else {
                    row_collisions::<true, WIDE, false>(inp, c, o, at, jr)
                };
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
        if !m.held[i] {
            let mut marks = 0;
            if !list.is_empty() {
                let (s, touching, mk) = collision_sum::<true>(inp.pos[i], inp.pos, list);
                jb[o] = add(jb[o], s);
                out.list_terms += list.len() as u64;
                out.contact_terms += touching;
                marks = mk;
            }
            inp.mark(i, &[marks], &[marks.count_ones() as u8]);
        }
        o += 1;
    }
    out
}

/// The third pass: new positions and velocities of the atoms the round computes, from `jbuf`.
#[inline(always)]
pub(super) fn integration_pass<const SIMD: bool>(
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
    pub(super) fn bonds_pass_in(inp: &RoundIn<'_>, c: usize, jb: &mut [Vec3]) -> BlockOut =
        bonds_pass::<[false, false], [true, false], [true, true]>
);
cpu_builds!(
    pub(super) fn collisions_pass_in(inp: &RoundIn<'_>, c: usize, jb: &mut [Vec3]) -> BlockOut =
        collisions_pass::<[false, false], [true, false], [true, true]>
);
cpu_builds!(
    pub(super) fn integration_pass_in(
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
pub(super) fn profiled_round(
    inp: &RoundIn<'_>,
    build: Build,
    pool: Option<&rayon::ThreadPool>,
    jbuf: &mut [Vec3],
    pos_next: &mut [Vec3],
    vel_next: &mut [Vec3],
    prof: &mut Profile,
) -> BlockOut {
    let t = Instant::now();
    let ob = run_blocks1(pool, jbuf, |c, jb| bonds_pass_in(build, inp, c, jb));
    let t1 = Instant::now();
    let oc = run_blocks1(pool, jbuf, |c, jb| collisions_pass_in(build, inp, c, jb));
    let t2 = Instant::now();
    let jb: &[Vec3] = jbuf;
    let oi = run_blocks(pool, pos_next, vel_next, |c, pn, vn| {
        integration_pass_in(build, inp, jb, c, pn, vn)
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
