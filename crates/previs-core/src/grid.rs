//! The broad phase: a uniform grid of cell size 2 (the contact distance), stored as a spatial hash
//! so that it costs O(atoms) whatever the extent of the model — atoms far apart, at negative or
//! very large coordinates, or all in one cell.
//!
//! Cell `(x, y, z) = floor(c / 2)`; a cell hashes to one of `2^b >= 2 n` buckets. Atoms are
//! counting-sorted by bucket in index order, so a bucket lists its atoms by ascending index. A
//! query visits the 27 cells around a point and, in each, keeps only the atoms whose own cell is
//! that cell (a bucket may hold several cells), so no atom is visited twice and the visiting order
//! depends on positions only, never on threads.

use crate::forces::{Vec3, CONTACT};

/// Cell coordinates of a point. `as` saturates, so huge coordinates land in the edge cells: still
/// correct (the distance test decides), just slower if many atoms are there.
#[inline(always)]
fn cell_of(p: Vec3) -> [i64; 3] {
    let inv = 1.0 / CONTACT;
    [
        (p[0] * inv).floor() as i64,
        (p[1] * inv).floor() as i64,
        (p[2] * inv).floor() as i64,
    ]
}

#[inline(always)]
fn hash(c: [i64; 3], mask: u64) -> usize {
    // Large odd multipliers, then a final mix: neighbouring cells spread over the table.
    let h = (c[0] as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c[1] as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (c[2] as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    ((h ^ (h >> 29)) & mask) as usize
}

/// The grid of the atoms that take part in collisions. Built once per round; buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    mask: u64,
    /// `(buckets + 1,)`: atoms of bucket `b` are `items[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    /// `(members,)`: atom indices sorted by bucket, ascending within a bucket.
    items: Vec<u32>,
    /// `(n_atoms,)`: the cell of each atom (meaningful for members only).
    cell: Vec<[i64; 3]>,
    /// `(n_atoms,)`: the bucket of each atom (meaningful for members only).
    bucket: Vec<u32>,
}

impl Grid {
    /// Rebuild for `pos`, keeping the atoms `i` with `member[i]`.
    pub fn build(&mut self, pos: &[Vec3], member: &[bool]) {
        let n = pos.len();
        let members = member.iter().filter(|&&m| m).count();
        let buckets = (2 * members.max(1)).next_power_of_two();
        self.mask = (buckets - 1) as u64;
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        self.cell.resize(n, [0; 3]);
        self.bucket.resize(n, 0);
        for i in 0..n {
            if member[i] {
                let c = cell_of(pos[i]);
                let b = hash(c, self.mask);
                self.cell[i] = c;
                self.bucket[i] = b as u32;
                self.start[b + 1] += 1;
            }
        }
        for b in 0..buckets {
            self.start[b + 1] += self.start[b];
        }
        self.items.clear();
        self.items.resize(members, 0);
        // Fill with a moving cursor per bucket: `start[b]` is advanced, then restored below.
        for i in 0..n {
            if member[i] {
                let b = self.bucket[i] as usize;
                self.items[self.start[b] as usize] = i as u32;
                self.start[b] += 1;
            }
        }
        for b in (1..=buckets).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// Call `f(k)` for every member atom `k` in the 27 cells around `p` (a superset of the atoms
    /// within distance 2 of `p`), cells in a fixed order, atoms by ascending index in each cell.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, mut f: impl FnMut(usize)) {
        let c = cell_of(p);
        for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let q = [
                        c[0].wrapping_add(dx),
                        c[1].wrapping_add(dy),
                        c[2].wrapping_add(dz),
                    ];
                    let b = hash(q, self.mask);
                    let (lo, hi) = (self.start[b] as usize, self.start[b + 1] as usize);
                    for &k in &self.items[lo..hi] {
                        let k = k as usize;
                        if self.cell[k] == q {
                            f(k);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(pos: &[Vec3]) -> Vec<(usize, usize)> {
        let mut v = vec![];
        for i in 0..pos.len() {
            for k in i + 1..pos.len() {
                let d = crate::forces::sub(pos[k], pos[i]);
                if crate::forces::dot(d, d) < 4.0 {
                    v.push((i, k));
                }
            }
        }
        v
    }

    fn via_grid(pos: &[Vec3]) -> Vec<(usize, usize)> {
        let mut g = Grid::default();
        g.build(pos, &vec![true; pos.len()]);
        let mut v = vec![];
        for i in 0..pos.len() {
            g.for_each_near(pos[i], |k| {
                let d = crate::forces::sub(pos[k], pos[i]);
                if k > i && crate::forces::dot(d, d) < 4.0 {
                    v.push((i, k));
                }
            });
        }
        v.sort();
        v
    }

    #[test]
    fn grid_pairs_equal_brute_force_pairs() {
        // A deterministic scatter over negative and positive coordinates, some clusters.
        let mut s = 12345u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pos: Vec<Vec3> = (0..600)
            .map(|_| [r() * 30.0 - 15.0, r() * 30.0 - 15.0, r() * 6.0 - 3.0])
            .collect();
        pos.extend((0..50).map(|_| [1e9 + r(), -1e9 + r(), r()])); // far away
        pos.extend((0..40).map(|_| [0.5 + 0.1 * r(), 0.5, 0.5])); // all in one cell
        assert_eq!(via_grid(&pos), brute(&pos));
    }

    #[test]
    fn huge_coordinates_saturate_but_stay_correct() {
        let pos = vec![
            [1e300, 0.0, 0.0],
            [1e300, 1.0, 0.0],
            [-1e300, 0.0, 0.0],
            [0.0, 0.0, 0.0],
        ];
        assert_eq!(via_grid(&pos), brute(&pos));
    }
}
