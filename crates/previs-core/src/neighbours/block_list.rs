//! The lists of a block of atoms, as the rounds read them, and the far atoms a build finds.

use crate::model::Model;

/// Atoms per block, for rounds and list builds alike. Fixed, so that nothing depends on threads.
pub const CHUNK: usize = 512;

/// The list of one block of atoms: atom `base + o`'s partners are
/// `partner[start[o]..start[o + 1]]`, ascending. After the last list come as many entries as the
/// longest list has, each the block's first atom: from any list's start, that many entries can
/// be read.
#[derive(Debug, Clone, Default)]
pub struct BlockList {
    pub(crate) start: Vec<u32>,
    pub(crate) partner: Vec<u32>,
    /// The block's far atoms at the build (see [`Neighbours`](super::Neighbours)' `far`).
    pub(super) far: Vec<Far>,
}

/// Does atom `i` get a list: it may collide and is not held.
#[inline(always)]
pub(crate) fn listed(m: &Model, i: usize) -> bool {
    m.collides[i] && !m.held[i]
}

/// The most far atoms of a build, and of a block (its fastest). Up to that many, none are
/// sorted: a build with few candidates chooses nothing (a small model's build is a few
/// microseconds, and a selection a noticeable part of it).
pub(super) const FAR_MOST: usize = 64;

/// A far atom (or, in a block's build, a candidate).
#[derive(Debug, Clone, Copy)]
pub(super) struct Far {
    pub(super) atom: u32,
    /// Its squared speed at the build.
    pub(super) speed2: f64,
    /// Its clearance (once computed).
    pub(super) clear: f64,
}

/// Keep the `most` fastest of `far` (ties by index), in ascending atom order.
pub(super) fn keep_fastest(far: &mut Vec<Far>, most: usize) {
    if far.len() > most {
        far.select_nth_unstable_by(most, |a, b| {
            b.speed2.total_cmp(&a.speed2).then(a.atom.cmp(&b.atom))
        });
        far.truncate(most);
        far.sort_unstable_by_key(|f| f.atom);
    }
}
