//! What a round reads and what its blocks report, and the running of a pass over the blocks of
//! [`CHUNK`] atoms, in parallel or not: the parts every build of the round shares.

use rayon::prelude::*;

use crate::forces::{sub, Vec3};
use crate::model::Model;
use crate::neighbours::{BlockList, FarSince, CHUNK};
use crate::spans::{by_spans, Disjoint};

/// Past this coordinate (in atom radii) a state counts as runaway: f64 then resolves positions
/// only to about 1e-4 radii, and no model of unit balls means it.
pub const RUNAWAY_COORDINATE: f64 = 1e12;

/// What a round reads.
pub(super) struct RoundIn<'a> {
    pub(super) m: &'a Model,
    pub(super) pos: &'a [Vec3],
    pub(super) vel: &'a [Vec3],
    pub(super) extra: Option<&'a [Vec3]>,
    /// The collision lists by block; empty when no collision can act.
    pub(super) blocks: &'a [BlockList],
    /// `(n_atoms,)`, empty when no collision can act: the atoms whose displacements count in the
    /// two largest ([`Neighbours`](crate::neighbours::Neighbours)' `tracked`: colliding atoms that
    /// are not far).
    pub(super) tracked: &'a [bool],
    /// The positions that colliding atoms' displacements are measured from: the list's reference
    /// positions (the displacements since its build), or `pos` (this round's steps); empty when
    /// no collision can act.
    pub(super) disp_from: &'a [Vec3],
    /// Per block, the runs of atoms to compute, if held atoms at rest may be skipped (both
    /// buffers already hold their state: a held atom keeps its velocity, so at rest it stays).
    pub(super) moving: Option<&'a [Vec<(u32, u32)>]>,
    /// With friction: where each free atom the round computes writes which of its list's first
    /// 64 entries it touches (`crate::friction`); each block writes only its own atoms' entries.
    pub(super) marks: Option<&'a Disjoint<'a, u64>>,
    /// With friction: how many marks each free atom the round computes has (`z` where every
    /// colliding pair has friction and the lists fit the marks).
    pub(super) counts: Option<&'a Disjoint<'a, u8>>,
}

impl RoundIn<'_> {
    /// Record the contact marks of atoms `i .. i + marks.len()` and their numbers (with friction
    /// only).
    #[inline(always)]
    pub(super) fn mark(&self, i: usize, marks: &[u64], counts: &[u8]) {
        if let (Some(m), Some(n)) = (self.marks, self.counts) {
            // SAFETY: each block's task writes the marks of its own atoms only.
            unsafe {
                m.range(i, i + marks.len()).copy_from_slice(marks);
                n.range(i, i + counts.len()).copy_from_slice(counts);
            }
        }
    }
}

/// Per block of [`CHUNK`] atoms, the runs of offsets of the atoms that are not held at rest.
pub(super) fn moving_runs(m: &Model, vel: &[Vec3]) -> Vec<Vec<(u32, u32)>> {
    (0..vel.len().div_ceil(CHUNK))
        .map(|c| {
            let (base, end) = (c * CHUNK, (c * CHUNK + CHUNK).min(vel.len()));
            let mut runs: Vec<(u32, u32)> = vec![];
            for i in base..end {
                if m.held[i] && vel[i] == [0.0; 3] {
                    continue;
                }
                let o = (i - base) as u32;
                match runs.last_mut() {
                    Some(r) if r.1 == o => r.1 = o + 1,
                    _ => runs.push((o, o + 1)),
                }
            }
            runs
        })
        .collect()
}

/// The runs of block `c` a round computes: [`RoundIn::moving`]'s, or the whole block.
#[inline(always)]
pub(super) fn runs_of<'a>(
    inp: &RoundIn<'a>,
    c: usize,
    len: usize,
    whole: &'a mut [(u32, u32); 1],
) -> &'a [(u32, u32)] {
    match inp.moving {
        Some(mv) => &mv[c],
        None => {
            whole[0] = (0, len as u32);
            &whole[..]
        }
    }
}

/// How far the tracked atoms (those that may collide, less the far ones, which
/// `Neighbours::far_stale` checks on their own) may have moved since the collision list's build.
/// Measuring it exactly reads the list's reference positions (24 MB a round at a million atoms, a
/// fifth of a memory-bound round's traffic). So a round measures only the largest step a tracked
/// atom takes (from the positions it has read anyway), and their sum since the build bounds
/// every displacement: the two largest add up to at most twice the sum. While twice the sum is
/// below the skin, the list stands. From the round whose sum, two more such steps on, might not be,
/// the rounds measure the displacements exactly again, so that the rebuild comes when it would
/// have; a bound that runs out between two rounds anyway (a sudden push) is followed by one
/// exact pass before the next round. Either way the list is rebuilt only where it could miss a
/// contact, and the results never depend on when (see `Neighbours`).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Displacement {
    /// Are `max2` and `second2` the exact squared displacements since the build (of two different
    /// atoms), or is only `bound` known?
    pub(super) exact: bool,
    pub(super) max2: f64,
    pub(super) second2: f64,
    /// The sum, over the rounds since the build, of the largest step of a colliding atom.
    pub(super) bound: f64,
    /// The largest step of a colliding atom in the last round that measured steps.
    pub(super) step: f64,
    /// The far atoms (see `Neighbours`) since they were last measured (or the build).
    pub(super) far: FarSince,
}

/// The two largest squared displacements of the `tracked` atoms from `from` to `pos` (as a round
/// measures them), on `pool` if given.
pub(super) fn displacements(
    pos: &[Vec3],
    from: &[Vec3],
    tracked: &[bool],
    pool: Option<&rayon::ThreadPool>,
) -> BlockOut {
    let block = |c: usize| {
        let mut out = BlockOut::default();
        for i in c * CHUNK..(c * CHUNK + CHUNK).min(pos.len()) {
            if tracked[i] {
                top_two(&mut out, norm2(sub(pos[i], from[i])));
            }
        }
        out
    };
    let blocks = pos.len().div_ceil(CHUNK);
    match pool {
        None => (0..blocks).map(block).fold(BlockOut::default(), merge),
        Some(p) => p.install(|| {
            (0..blocks)
                .into_par_iter()
                .map(block)
                .reduce(BlockOut::default, merge)
        }),
    }
}

/// Add the squared displacement `d2` of an atom to the running top two of `out`.
#[inline(always)]
pub(super) fn top_two(out: &mut BlockOut, d2: f64) {
    // The running top two change rarely: a branch the CPU predicts, not a chain of NaN-aware
    // min/max through every atom. (A NaN is caught by `sound`.)
    if d2 > out.second_disp2 {
        if d2 > out.max_disp2 {
            out.second_disp2 = out.max_disp2;
            out.max_disp2 = d2;
        } else {
            out.second_disp2 = d2;
        }
    }
}

/// `|d|^2`, in the order every build uses.
#[inline(always)]
pub(super) fn norm2(d: Vec3) -> f64 {
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// What a block of a round reports: order-independent reductions only.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BlockOut {
    pub(super) bad: bool,
    /// The two largest squared displacements, of two different atoms.
    pub(super) max_disp2: f64,
    pub(super) second_disp2: f64,
    /// A bound on the squared displacements of the far atoms (colliding, not tracked): the
    /// largest of those that exceeded the running second largest (the others did not).
    pub(super) far_disp2: f64,
    pub(super) list_terms: u64,
    pub(super) contact_terms: u64,
    pub(super) bond_terms: u64,
}

pub(super) fn merge(a: BlockOut, b: BlockOut) -> BlockOut {
    BlockOut {
        bad: a.bad | b.bad,
        max_disp2: a.max_disp2.max(b.max_disp2),
        far_disp2: a.far_disp2.max(b.far_disp2),
        second_disp2: a
            .max_disp2
            .min(b.max_disp2)
            .max(a.second_disp2.max(b.second_disp2)),
        list_terms: a.list_terms + b.list_terms,
        contact_terms: a.contact_terms + b.contact_terms,
        bond_terms: a.bond_terms + b.bond_terms,
    }
}

/// Run `f(block, a_block, b_block)` over the blocks of `a` and `b`, in parallel on `pool` if given
/// (each thread first on its own span of the blocks: [`by_spans`]).
pub(super) fn run_blocks<F>(
    pool: Option<&rayon::ThreadPool>,
    a: &mut [Vec3],
    b: &mut [Vec3],
    f: F,
) -> BlockOut
where
    F: Fn(usize, &mut [Vec3], &mut [Vec3]) -> BlockOut + Sync,
{
    assert_eq!(a.len(), b.len());
    match pool {
        None => a
            .chunks_mut(CHUNK)
            .zip(b.chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (x, y))| f(c, x, y))
            .fold(BlockOut::default(), merge),
        Some(p) => {
            let (blocks, a, b) = (a.len().div_ceil(CHUNK), Disjoint::new(a), Disjoint::new(b));
            let block = |c: usize| {
                let r = (c * CHUNK, c * CHUNK + CHUNK);
                // SAFETY: `by_spans` hands out each block once.
                unsafe { f(c, a.range(r.0, r.1), b.range(r.0, r.1)) }
            };
            by_spans(p, blocks, 1, |c, _| block(c), merge)
        }
    }
}

/// As [`run_blocks`] over one array.
pub(super) fn run_blocks1<F>(pool: Option<&rayon::ThreadPool>, a: &mut [Vec3], f: F) -> BlockOut
where
    F: Fn(usize, &mut [Vec3]) -> BlockOut + Sync,
{
    match pool {
        None => a
            .chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, x)| f(c, x))
            .fold(BlockOut::default(), merge),
        Some(p) => {
            let (blocks, a) = (a.len().div_ceil(CHUNK), Disjoint::new(a));
            // SAFETY: `by_spans` hands out each block once.
            let block = |c: usize| unsafe { f(c, a.range(c * CHUNK, c * CHUNK + CHUNK)) };
            by_spans(p, blocks, 1, |c, _| block(c), merge)
        }
    }
}

#[inline(always)]
pub(super) fn sound(p: Vec3, v: Vec3) -> bool {
    // `<` is false for NaN, so this is also the finiteness test; `&`, not `&&`: no branches.
    let ok = |x: f64| x.abs() < RUNAWAY_COORDINATE;
    ok(p[0]) & ok(p[1]) & ok(p[2]) & ok(v[0]) & ok(v[1]) & ok(v[2])
}
