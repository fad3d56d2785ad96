//! One atom's terms of a round, portable: its base impulse, its bond and collision sums in their
//! fixed orders, and its integration. The SIMD builds compute the same operations in the same
//! order for four atoms at once (`super::rows`).

use crate::forces::{add_term, length2, sub, Vec3, CONTACT2};
use crate::model::Model;
use crate::neighbours::BlockList;

use super::blocks::{norm2, sound, top_two, BlockOut, RoundIn};

#[inline(always)]
pub(super) fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// The impulse on atom `i` that needs no partner: gravity, the caller's impulse, damping `-m v`.
#[inline(always)]
pub(super) fn base_impulse(inp: &RoundIn<'_>, i: usize) -> Vec3 {
    let m = inp.m;
    // Without gravity anywhere every entry is +0.0, so the constant is the same bits.
    let mut j = if m.any_gravity { m.gravity[i] } else { [0.0; 3] };
    if let Some(e) = inp.extra {
        j = add(j, e[i]);
    }
    if m.any_damping {
        let damp = m.damping[i];
        if damp != 0.0 {
            let v = inp.vel[i];
            j = [j[0] - damp * v[0], j[1] - damp * v[1], j[2] - damp * v[2]];
        }
    }
    j
}

/// Four partial sums `acc[l] += f d` of one pair term, combined as `(a0 + a1) + (a2 + a3)`.
#[derive(Clone, Copy)]
pub(super) struct Lanes {
    pub(super) x: [f64; 4],
    pub(super) y: [f64; 4],
    pub(super) z: [f64; 4],
}

impl Lanes {
    #[inline(always)]
    pub(super) fn new() -> Lanes {
        Lanes {
            x: [0.0; 4],
            y: [0.0; 4],
            z: [0.0; 4],
        }
    }
    #[inline(always)]
    pub(super) fn add(&mut self, l: usize, f: f64, d: Vec3) {
        [self.x[l], self.y[l], self.z[l]] = add_term([self.x[l], self.y[l], self.z[l]], f, d);
    }
    #[inline(always)]
    pub(super) fn total(&self) -> Vec3 {
        let s = |a: &[f64; 4]| (a[0] + a[1]) + (a[2] + a[3]);
        [s(&self.x), s(&self.y), s(&self.z)]
    }
}

/// `pos[k] - ci` for a partner index taken from the model's own lists.
#[inline(always)]
pub(super) fn delta(pos: &[Vec3], k: u32, ci: Vec3) -> Vec3 {
    debug_assert!((k as usize) < pos.len());
    // SAFETY: bond partners and listed collision partners are atom indices of this model, checked
    // when the model (bonds) or the list (grid members) was built, and `pos` has one row per atom.
    sub(unsafe { *pos.get_unchecked(k as usize) }, ci)
}

/// Sum of the bond forces `d (1 - r^2 / |d|^2)` on atom `i` over its `count` bonds, bond `s`
/// being partner `partners[4 s]` with squared desired distance `r2[4 s]` (a lane of the model's
/// [`BondRows`](crate::model::BondRows)), in four interleaved partial sums (bond `s` into lane
/// `s % 4`).
#[inline(always)]
pub(super) fn bond_sum(ci: Vec3, pos: &[Vec3], partners: &[u32], r2: &[f64], count: usize) -> Vec3 {
    let mut acc = Lanes::new();
    let full = count / 4 * 4;
    let mut term = |l: usize, s: usize| {
        let d = delta(pos, partners[4 * s], ci);
        acc.add(l, 1.0 - r2[4 * s] / length2(d), d);
    };
    for s in (0..full).step_by(4) {
        for l in 0..4 {
            term(l, s + l);
        }
    }
    for s in full..count {
        term(s - full, s);
    }
    acc.total()
}

/// Sum of the collision forces `d min(0, 1 - 4 / |d|^2)` on atom `i` over its listed partners,
/// one running sum in the list's (ascending) order. A listed pair at `|d| >= 2` adds exactly zero,
/// so the sum equals the sum over the pairs in contact, in index order, whatever else the list
/// holds: results do not depend on the skin or on when the list was built. Returns the sum, how
/// many pairs were in contact and, with `MARK`, which of the list's first 64 entries were (bit
/// `t` for entry `t`: what the friction pass reads, `crate::friction`).
#[inline(always)]
pub(super) fn collision_sum<const MARK: bool>(ci: Vec3, pos: &[Vec3], partners: &[u32]) -> (Vec3, u64, u64) {
    let mut j = [0.0; 3];
    let mut touching = 0u64;
    let mut marks = 0u64;
    for (t, &k) in partners.iter().enumerate() {
        let d = delta(pos, k, ci);
        let s2 = length2(d);
        let c = s2 < CONTACT2;
        let f = if c { 1.0 - CONTACT2 / s2 } else { 0.0 };
        j = add_term(j, f, d);
        touching += c as u64;
        if MARK && t < 64 {
            marks |= (c as u64) << t;
        }
    }
    (j, touching, marks)
}

/// Atom `i`'s bonds: its lane of the model's bond rows from its first entry, and their number.
#[inline(always)]
pub(super) fn bonds_of(m: &Model, i: usize) -> (&[u32], &[f64], usize) {
    let (e, count) = m.rows.of(i);
    let r = &m.rows;
    (
        &r.partner[e.min(r.partner.len())..],
        &r.r2[e.min(r.r2.len())..],
        count,
    )
}

#[inline(always)]
pub(super) fn list_of(blocks: &[BlockList], c: usize, o: usize) -> &[u32] {
    match blocks.get(c) {
        Some(l) if !l.start.is_empty() => &l.partner[l.start[o] as usize..l.start[o + 1] as usize],
        _ => &[],
    }
}

/// `v(n+1)`, `c(n+1)` of atom `i` from its impulse, with the soundness and displacement checks.
#[inline(always)]
pub(super) fn integrate(inp: &RoundIn<'_>, i: usize, j: Option<Vec3>, out: &mut BlockOut) -> (Vec3, Vec3) {
    let m = inp.m;
    let (pi, vi) = (inp.pos[i], inp.vel[i]);
    let v = match j {
        Some(j) => add(vi, j),
        None => vi,
    };
    let p = [pi[0] + m.tau * v[0], pi[1] + m.tau * v[1], pi[2] + m.tau * v[2]];
    checks(inp, i, p, v, out);
    (p, v)
}

/// The checks of atom `i`'s new state `(p, v)`: soundness, and its displacement into the running
/// top two (or the far atoms' bound).
#[inline(always)]
pub(super) fn checks(inp: &RoundIn<'_>, i: usize, p: Vec3, v: Vec3, out: &mut BlockOut) {
    out.bad |= !sound(p, v);
    if inp.m.collides[i] && !inp.disp_from.is_empty() {
        let d2 = norm2(sub(p, inp.disp_from[i]));
        if inp.tracked[i] {
            top_two(out, d2);
        } else if d2 > out.far_disp2 {
            out.far_disp2 = d2;
        }
    }
}
