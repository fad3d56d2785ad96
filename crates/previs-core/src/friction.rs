//! Coulomb friction between colliding atoms (off unless a model names a coefficient `mu > 0` for a
//! pair of components that may collide; docs/grasping.md has the derivation and the oracles).
//!
//! For a pair `(i, k)` of components `(a, b)` with `mu = mu(a, b) > 0`, in contact in round `n`
//! (`s2 = |d|^2 < 4`, `d = c_k - c_i`, everything from round `n`'s state):
//!
//! ```text
//! s = sqrt(s2),  n = d / s,  N = (4 / s2 - 1) s          (the collision impulse's size)
//! u = v_i - v_k,  u_t = u - (u . n) n,  w = |u_t|        (nothing if w = 0)
//! j_t(i, k) = -min(mu N, h_ik w) u_t / w                 (the friction impulse on i)
//! h_ik = 1 / (z_i + z_k)   (k free),   1 / (z_i + 1)   (k held)
//! ```
//!
//! with `z_i` the number of atoms in contact with `i` this round through pairs with `mu > 0`.
//! `h_ik w` is the impulse that stops the pair's tangential slip, shared among the contacts: alone
//! (`z = 1`) it is `w / 2` against a free partner (equal unit masses: exactly the slip-stopping
//! impulse) and `w / 2` against a held one (half of it: the slip halves each round). With many
//! simultaneous contacts, impulses computed independently from the same state (Jacobi style)
//! would overshoot; with these gains the friction update is `v' = v - A v` (on the sticking
//! contacts, `A` the tangential Laplacian weighted by `h`) whose rows have diagonal
//! `sum_k h_ik <= 1` and off-diagonal sum of the same size, so by Gershgorin the eigenvalues of
//! the symmetric `A` lie in `[0, 2]` and `|v'|^2 <= |v|^2`: friction alone never adds kinetic
//! energy; a sliding contact (the `mu N` cap) only scales a sticking one's impulse down. The
//! impulse on `k` is computed from the same operands with `d`, `u` negated, which negates every
//! rounding exactly, so the two impulses are exact negations and momentum is conserved.
//!
//! Static friction is approached geometrically, not reached: an atom held by friction against a
//! steady tangential push `g_t` a round keeps a slip of `g_t / h` (radii a round) per round, so it
//! creeps at `tau g_t / h` radii a round (`h = 1/2` for one contact with a held surface).
//!
//! Each free atom sums its friction impulses in the order of its collision list (ascending
//! partner index), one running sum, and adds it to the caller's impulse of the round:
//! `j = gravity + (caller's + friction) - m v + bonds + collisions`. A round with friction is
//! then: count `z` (one pass over the lists), the friction sums (a second pass), the unchanged
//! round. Held atoms get no friction but impart it. Both passes run over the blocks of
//! [`CHUNK`] atoms like the round, each atom writing only its own entries, so the results do not
//! depend on the threads; the buffers grow once.

use crate::forces::{length2, sub, Vec3, CONTACT2};
use crate::model::Model;
use crate::neighbours::{BlockList, CHUNK};
use crate::spans::{by_spans, Disjoint};

/// The buffers of the two passes: contacts with friction per atom, and the caller's impulse plus
/// friction per atom (what the round then reads as the caller's impulse).
#[derive(Debug, Default)]
pub(crate) struct Friction {
    z: Vec<u32>,
    slot: Vec<Vec3>,
}

/// Atom `o` of block `c`'s collision partners (ascending); empty without a list.
#[inline(always)]
fn list_of(blocks: &[BlockList], c: usize, o: usize) -> &[u32] {
    match blocks.get(c) {
        Some(l) if !l.start.is_empty() => &l.partner[l.start[o] as usize..l.start[o + 1] as usize],
        _ => &[],
    }
}

/// How many partners of `i` (from `list`) touch it through pairs with friction.
#[inline(always)]
fn contacts(m: &Model, pos: &[Vec3], i: usize, list: &[u32]) -> u32 {
    let (ci, row) = (pos[i], &m.mu[m.group[i] as usize * m.n_groups..]);
    let mut z = 0;
    for &k in list {
        let k = k as usize;
        let s2 = length2(sub(pos[k], ci));
        z += (s2 < CONTACT2 && row[m.group[k] as usize] > 0.0) as u32;
    }
    z
}

/// The friction impulse on free atom `i` from the partners in `list`, summed in list order.
#[inline(always)]
fn friction_sum(m: &Model, pos: &[Vec3], vel: &[Vec3], z: &[u32], i: usize, list: &[u32]) -> Vec3 {
    let (ci, vi, zi) = (pos[i], vel[i], z[i]);
    let row = &m.mu[m.group[i] as usize * m.n_groups..];
    let mut j = [0.0; 3];
    for &k in list {
        let k = k as usize;
        let d = sub(pos[k], ci);
        let s2 = length2(d);
        let mu = row[m.group[k] as usize];
        if !(s2 < CONTACT2 && mu > 0.0) {
            continue;
        }
        let jt = pair_impulse(d, s2, sub(vi, vel[k]), mu, zi + if m.held[k] { 1 } else { z[k] });
        j = [j[0] + jt[0], j[1] + jt[1], j[2] + jt[2]];
    }
    j
}

/// The friction impulse on `i` of a pair in contact: `d = c_k - c_i`, `s2 = |d|^2 < 4`,
/// `u = v_i - v_k`, `zz` = `z_i + z_k` (or `z_i + 1` against a held `k`). Every operation is
/// odd in `(d, u)`, so the pair's other end gets the exact negation.
#[inline(always)]
pub fn pair_impulse(d: Vec3, s2: f64, u: Vec3, mu: f64, zz: u32) -> Vec3 {
    let s = s2.sqrt();
    let n = [d[0] / s, d[1] / s, d[2] / s];
    let un = u[0] * n[0] + u[1] * n[1] + u[2] * n[2];
    let ut = [u[0] - un * n[0], u[1] - un * n[1], u[2] - un * n[2]];
    let w2 = ut[0] * ut[0] + ut[1] * ut[1] + ut[2] * ut[2];
    if w2 == 0.0 {
        return [0.0; 3];
    }
    let w = w2.sqrt();
    let normal = (CONTACT2 / s2 - 1.0) * s;
    let f = (mu * normal).min(w / zz as f64) / w;
    [-f * ut[0], -f * ut[1], -f * ut[2]]
}

impl Friction {
    /// Round `n`'s caller's impulse plus friction for every atom (held atoms: the caller's
    /// impulse alone), from the state `pos`, `vel` and the collision lists `blocks`, on `pool` if
    /// given. The buffers grow on the first call only.
    pub(crate) fn impulses(
        &mut self,
        m: &Model,
        pos: &[Vec3],
        vel: &[Vec3],
        extra: Option<&[Vec3]>,
        blocks: &[BlockList],
        pool: Option<&rayon::ThreadPool>,
    ) -> &[Vec3] {
        let n = pos.len();
        if self.z.len() != n {
            self.z = vec![0; n];
            self.slot = vec![[0.0; 3]; n];
        }
        let count = |c: usize, z: &mut [u32]| {
            for (o, zo) in z.iter_mut().enumerate() {
                let i = c * CHUNK + o;
                *zo = if m.held[i] {
                    0
                } else {
                    contacts(m, pos, i, list_of(blocks, c, o))
                };
            }
        };
        over_blocks(pool, &mut self.z, count);
        let z: &[u32] = &self.z;
        let sums = |c: usize, slot: &mut [Vec3]| {
            for (o, so) in slot.iter_mut().enumerate() {
                let i = c * CHUNK + o;
                let e = extra.map_or([0.0; 3], |e| e[i]);
                *so = if m.held[i] || z[i] == 0 {
                    e
                } else {
                    let f = friction_sum(m, pos, vel, z, i, list_of(blocks, c, o));
                    [e[0] + f[0], e[1] + f[1], e[2] + f[2]]
                };
            }
        };
        over_blocks(pool, &mut self.slot, sums);
        &self.slot
    }
}

/// `f(block, its entries of a)` over the blocks of [`CHUNK`] entries of `a`, on `pool` if given
/// (each thread first on its own span: [`by_spans`]).
fn over_blocks<T: Send, F>(pool: Option<&rayon::ThreadPool>, a: &mut [T], f: F)
where
    F: Fn(usize, &mut [T]) + Sync,
{
    match pool {
        None => a.chunks_mut(CHUNK).enumerate().for_each(|(c, x)| f(c, x)),
        Some(p) => {
            let (blocks, a) = (a.len().div_ceil(CHUNK), Disjoint::new(a));
            // SAFETY: `by_spans` hands out each block once.
            let block = |c: usize| unsafe { f(c, a.range(c * CHUNK, c * CHUNK + CHUNK)) };
            by_spans(p, blocks, 1, |c, _| block(c), |_, _| ());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pairs_two_impulses_are_exact_negations() {
        let mut u = crate::testing::uniform(7);
        for _ in 0..1000 {
            let mut r = || 2.0 * u() - 1.0;
            let d = [r(), r(), r()];
            let v = [r(), r(), r()];
            let s2 = length2(d);
            let mu = 0.5 * (r() + 1.0);
            let a = pair_impulse(d, s2, v, mu, 3);
            let b = pair_impulse(d.map(|x| -x), length2(d.map(|x| -x)), v.map(|x| -x), mu, 3);
            assert_eq!(a, b.map(|x| -x));
        }
    }

    #[test]
    fn the_impulse_is_tangential_opposes_slip_and_is_capped() {
        let d = [1.5, 0.0, 0.0];
        let s2 = 2.25;
        let normal = (4.0 / s2 - 1.0) * 1.5;
        let j = pair_impulse(d, s2, [0.3, 0.2, 0.0], 10.0, 2);
        assert_eq!(j, [0.0, -0.1, 0.0]);
        // mu N = 0.058 < w / 2 = 0.1: sliding, the impulse is mu N.
        let j = pair_impulse(d, s2, [0.3, 0.2, 0.0], 0.05, 2);
        assert!((j[1] + 0.05 * normal).abs() < 1e-15 && j[0] == 0.0);
        assert_eq!(pair_impulse(d, s2, [0.3, 0.0, 0.0], 1.0, 2), [0.0; 3]);
    }
}
