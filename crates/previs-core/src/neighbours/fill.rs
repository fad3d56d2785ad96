//! The fill of one block's lists, in the three builds: each listed atom's list from the grids of
//! the components it may collide with (or from the cell scan's cache), sorted, and the block's
//! far atoms.

use crate::cells::CellGrid;
use crate::forces::{dot, Vec3, CONTACT};
use crate::model::Model;

#[cfg(target_arch = "x86_64")]
use super::avx2::copy_avx2;
use super::block_list::{keep_fastest, listed, BlockList, Far, CHUNK, FAR_MOST};
use super::cell_scan::CellCache;
use super::gather::{append_list, gather_near, sort_list};

/// Fill block `c`'s lists at `pos` (velocities `vel`); with `far_min` finite, also its far atoms
/// (see [`Neighbours`](super::Neighbours)' `far`): of its atoms with an empty list faster than
/// `sqrt(far_speed2)`, the [`FAR_MOST`] fastest, and of those the ones with a clearance of at least
/// `far_min`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn fill_block_body<const AVX2: bool, const WIDE: bool>(
    m: &Model,
    pos: &[Vec3],
    vel: &[Vec3],
    grids: &[CellGrid],
    targets: &[Vec<usize>],
    rc: f64,
    (far_min, far_speed2): (f64, f64),
    (grouped, cache): (&[bool], &mut CellCache),
    c: usize,
    list: &mut BlockList,
) {
    let rc2 = rc * rc;
    let base = c * CHUNK;
    let end = (base + CHUNK).min(pos.len());
    list.start.clear();
    list.partner.clear();
    list.far.clear();
    list.start.push(0);
    let mut runs = [(0u32, 0u32); 25];
    let mut widest = 0;
    let mut behind = 0..0;
    for i in base..end {
        if listed(m, i) {
            let from = list.partner.len();
            let gi = m.group[i] as usize;
            if grouped[gi] {
                // Found with the other members of its cell in this task, sorted.
                let [o, l] = cache
                    .list_of::<AVX2, WIDE>(m, pos, &grids[gi], i)
                    .map(|x| x as usize);
                // By whole groups of eight with AVX2 where the task's lists hold them.
                let whole = cfg!(target_arch = "x86_64")
                    && AVX2
                    && l <= 32
                    && cache.lists.len() >= o + l.div_ceil(8) * 8;
                if whole {
                    // SAFETY: `AVX2` builds run only where the CPU has AVX2; the lists hold
                    // whole groups of eight from `o` (checked).
                    #[cfg(target_arch = "x86_64")]
                    unsafe {
                        copy_avx2(&mut list.partner, &cache.lists[o..], l)
                    };
                } else {
                    append_list::<WIDE>(&mut list.partner, &cache.lists[o..o + l]);
                }
                // The other components it may collide with (a fluid's tank), then the whole list
                // sorted.
                let p = pos[i];
                let mut more = false;
                for &h in targets[gi].iter().filter(|&&h| h != gi) {
                    if !grids[h].out_of_reach(p, rc) && !grids[h].nothing_near(p) {
                        let before = list.partner.len();
                        gather_near::<AVX2, WIDE, true>(
                            &grids[h],
                            p,
                            rc2,
                            &mut runs,
                            &mut list.partner,
                            u32::MAX,
                            |_| true,
                        );
                        more |= list.partner.len() > before;
                    }
                }
                if more {
                    sort_list::<AVX2, WIDE>(&mut list.partner[from..]);
                }
            } else {
                let p = pos[i];
                for &h in &targets[gi] {
                    let grid = &grids[h];
                    if grid.out_of_reach(p, rc) || grid.nothing_near(p) {
                        continue;
                    }
                    // `i` itself (in its own component's grid, at distance 0) is left out.
                    let own = if h == gi { i as u32 } else { u32::MAX };
                    if h == gi && m.self_gap[gi] > 1 {
                        // Within a component with a gap rule above 1, the rule decides.
                        let keep = |k: u32| m.may_collide(i, k as usize);
                        gather_near::<AVX2, WIDE, false>(
                            grid,
                            p,
                            rc2,
                            &mut runs,
                            &mut list.partner,
                            own,
                            keep,
                        );
                    } else {
                        // Every other member may collide with `i`.
                        gather_near::<AVX2, WIDE, true>(
                            grid,
                            p,
                            rc2,
                            &mut runs,
                            &mut list.partner,
                            own,
                            |_| true,
                        );
                    }
                }
                // The previous scanned list is sorted now, one atom behind its scan: its entries
                // were stored sixteen at a time, and reading them back while those stores are in
                // flight stalls (they cannot be forwarded to a load that spans several of them).
                sort_list::<AVX2, WIDE>(&mut list.partner[behind.clone()]);
                behind = from..list.partner.len();
            }
            let len = list.partner.len() - from;
            widest = widest.max(len);
            if len == 0 && far_min.is_finite() {
                // Only an atom with an empty list reads its velocity here.
                let speed2 = dot(vel[i], vel[i]);
                if speed2 > far_speed2 {
                    list.far.push(Far {
                        atom: i as u32,
                        speed2,
                        clear: 0.0,
                    });
                }
            }
        }
        list.start.push(list.partner.len() as u32);
    }
    sort_list::<AVX2, WIDE>(&mut list.partner[behind]);
    // The fastest of the atoms with an empty list, then those of them far enough.
    keep_fastest(&mut list.far, FAR_MOST);
    list.far.retain_mut(|f| {
        let (i, g) = (f.atom as usize, m.group[f.atom as usize] as usize);
        f.clear = clearance(grids, &targets[g], g, pos[i]);
        f.clear >= far_min && f.clear > 0.0
    });
    // Padding: a round walks four lists side by side for as many steps as the longest, reading
    // past the end of the shorter ones (and masking what it reads) without a bounds check.
    list.partner.extend(std::iter::repeat_n(base as u32, widest));
}

/// A lower bound on how much farther than contact (2) the atom at `p` of component `own` was from
/// every atom it may collide with (the members of the components `targets`): the distance to
/// each one's bounding box, or to the box of its other members for `own` itself.
pub(super) fn clearance(grids: &[CellGrid], targets: &[usize], own: usize, p: Vec3) -> f64 {
    let nearest = targets
        .iter()
        .map(|&h| match h == own {
            true => grids[h].others_distance(p),
            false => grids[h].box_distance(p),
        })
        .fold(f64::INFINITY, f64::min);
    nearest - CONTACT
}

// The list build in three builds: the portable one scans in double precision, the AVX2 one eight
// single-precision candidates at a time (`AVX2`), the AVX-512 one sixteen (`WIDE`).
cpu_builds!(
    pub(super) fn fill_block(
        m: &Model,
        pos: &[Vec3],
        vel: &[Vec3],
        grids: &[CellGrid],
        targets: &[Vec<usize>],
        rc: f64,
        far: (f64, f64),
        cells: (&[bool], &mut CellCache),
        c: usize,
        list: &mut BlockList,
    ) -> () = fill_block_body::<[false, false], [true, false], [false, true]>
);
