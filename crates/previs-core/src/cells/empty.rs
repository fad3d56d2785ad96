//! Which cells of a dense grid have no member within a query's reach: for a grid that stays as it
//! is (held atoms at rest), one lookup answers a query from a point in such a cell, where the
//! query itself reads the starts of its 9 or 25 runs of cells (a fluid's atoms asking the grid
//! of its tank, most of them far from every wall).

use super::{floor_i64, CellGrid, Layout};
use crate::forces::Vec3;

impl CellGrid {
    /// Mark, for every cell of a dense layout, whether the cells a query from it reaches
    /// ([`CellGrid::dense_runs`]: `reach` cells each way along each axis) hold no member: the
    /// occupied cells dilated by `reach` along x, then y, then z. Kept until the next build; does
    /// nothing for other layouts.
    pub fn mark_empty_around(&mut self) {
        if self.layout != Layout::Dense {
            return;
        }
        let [nx, ny, nz] = self.dims.map(|d| d as usize);
        let r = self.reach as usize;
        let mut near: Vec<bool> = (0..nx * ny * nz)
            .map(|q| self.start[q + 1] > self.start[q])
            .collect();
        let mut next = vec![false; near.len()];
        // Along each axis (stride, length), whether any of the cells within `r` is occupied.
        for (stride, len) in [(1, nx), (nx, ny), (nx * ny, nz)] {
            for q in 0..near.len() {
                let c = (q / stride) % len;
                let (lo, hi) = (c.saturating_sub(r), (c + r).min(len - 1));
                next[q] = (lo..=hi).any(|x| near[q - c * stride + x * stride]);
            }
            std::mem::swap(&mut near, &mut next);
        }
        self.empty_around = near.iter().map(|&x| !x).collect();
    }

    /// Is there surely no member within the query distance of `p` (from the marks of
    /// [`CellGrid::mark_empty_around`]; `false` without them, or for a point outside the grid)?
    #[inline(always)]
    pub fn nothing_near(&self, p: Vec3) -> bool {
        if self.empty_around.is_empty() {
            return false;
        }
        let mut q = 0usize;
        for a in (0..3).rev() {
            let c = floor_i64((p[a] - self.lo[a]) * self.inv);
            if c < 0 || c >= self.dims[a] {
                return false;
            }
            q = q * self.dims[a] as usize + c as usize;
        }
        self.empty_around[q]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::uniform;

    #[test]
    fn a_cell_marked_empty_has_no_member_within_reach() {
        // A hollow box of members (a tank's walls) and queries inside, on and outside it.
        let mut pos = vec![];
        for x in 0..30 {
            for y in 0..12 {
                for z in 0..20 {
                    if x == 0 || x == 29 || y == 0 || y == 11 || z == 0 {
                        pos.push([x as f64 * 2.0, y as f64 * 2.0, z as f64 * 2.0]);
                    }
                }
            }
        }
        let members: Vec<u32> = (0..pos.len() as u32).collect();
        let rc = 3.0;
        for reach in [1, 2] {
            let mut g = CellGrid::default();
            g.build_with(&pos, &members, rc, reach, false, None);
            assert!(!g.nothing_near([30.0, 11.0, 20.0]), "no marks yet");
            g.mark_empty_around();
            let mut r = uniform(5);
            let (mut empty, mut full) = (0, 0);
            for _ in 0..20_000 {
                let p = [r() * 64.0 - 2.0, r() * 26.0 - 2.0, r() * 42.0 - 2.0];
                let any = pos
                    .iter()
                    .any(|&c| (0..3).map(|a| (c[a] - p[a]).powi(2)).sum::<f64>() < rc * rc);
                if g.nothing_near(p) {
                    assert!(!any, "{p:?} marked empty, reach {reach}");
                    empty += 1;
                } else {
                    full += 1;
                }
            }
            assert!(empty > 5000 && full > 5000, "{empty} empty, {full} not");
        }
    }
}
