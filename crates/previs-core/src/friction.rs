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
//! contacts, `A` the tangential Laplacian weighted by `h`, plus `h P` on the diagonal for held
//! partners) whose block rows have diagonal `sum_k h_ik <= z_i / (z_i + 1) < 1` and off-diagonal
//! sum no larger, so by Gershgorin the eigenvalues of the symmetric, positive semi-definite `A`
//! lie in `[0, 2)` and `|v'|^2 - |v|^2 = -v^T A (2 - A) v <= 0`: friction alone never adds
//! kinetic energy (held atoms at rest); a sliding contact (the `mu N` cap) only scales a sticking
//! one's term down. The
//! impulse on `k` is computed from the same operands with `d`, `u` negated, which negates every
//! rounding exactly, so the two impulses are exact negations and momentum is conserved.
//!
//! Static friction is approached geometrically, not reached: an atom held by friction against a
//! steady tangential push `g_t` a round keeps the slip `w = g_t / H`, `H = sum_k h_ik`, so it
//! creeps `tau g_t / H` radii a round (`H = 1/2` for one contact with a held surface). Friction
//! adds no stiffness: tau is chosen for the bonds and collisions as before.
//!
//! Each free atom sums its friction impulses in the order of its collision list (ascending
//! partner index), one running sum `f`, computing every pair's impulse at its own end (the same
//! operands as the partner's, negated: the exact negation of the partner's), and the round's
//! velocity becomes `v(n+1) = (v + j) + f`, `c(n+1) = c + tau v(n+1)`, with `j` the impulse of the
//! round without friction (`gravity + caller's - m v + bonds + collisions`). A round with friction
//! is the round, which also marks, per free atom, which of its list's first 64 partners it
//! touches (a bit a partner, set where the collision sum tests the distance anyway), then one
//! pass over the atoms with contacts (`world::friction`): where every colliding pair has friction
//! and every list fits the marks, an atom's contacts are its marks and `z` their number;
//! otherwise `Friction::contacts` first lists them. No pass walks the whole list again, so the
//! cost beyond the round is in the contacts. Held atoms get no friction but impart it. The passes
//! run over the blocks of [`CHUNK`] atoms like the round, each writing only its own block's
//! entries, so the results do not depend on the threads; the buffers grow to the contacts once.

use crate::forces::{length2, sub, Vec3, CONTACT2};
use crate::model::Model;
use crate::neighbours::{BlockList, CHUNK};
use crate::spans::{by_spans, Disjoint};

/// The buffers of the friction passes: each atom's number of contacts with friction and, per
/// block, who they are.
#[derive(Debug, Default)]
pub(crate) struct Friction {
    z: Vec<u32>,
    touch: Vec<Touching>,
}

/// One block's atoms' partners in contact with friction this round, in list order: atom `o`'s
/// are `partner[start[o]..start[o + 1]]`.
#[derive(Debug, Default)]
struct Touching {
    start: Vec<u32>,
    partner: Vec<u32>,
}

/// Atom `o` of block `c`'s collision partners (ascending); empty without a list.
#[inline(always)]
fn list_of(blocks: &[BlockList], c: usize, o: usize) -> &[u32] {
    match blocks.get(c) {
        Some(l) if !l.start.is_empty() => &l.partner[l.start[o] as usize..l.start[o + 1] as usize],
        _ => &[],
    }
}

/// Does the pair of `i` and `k` have friction?
#[inline(always)]
fn rubs(m: &Model, i: usize, k: usize) -> bool {
    m.n_groups == 1 || m.mu[m.group[i] as usize * m.n_groups + m.group[k] as usize] > 0.0
}

/// The partners of `i` (from `list`) that touch it through pairs with friction, into `out`, from
/// the round's `marks` of its first 64 entries, or by testing the distances of a longer list
/// (the same test as the round's, so the same pairs); their number.
#[inline(always)]
fn contacts_of(m: &Model, pos: &[Vec3], i: usize, list: &[u32], marks: u64, out: &mut Vec<u32>) -> u32 {
    let before = out.len();
    if list.len() <= 64 {
        let mut b = marks;
        while b != 0 {
            let k = list[b.trailing_zeros() as usize];
            if rubs(m, i, k as usize) {
                out.push(k);
            }
            b &= b - 1;
        }
    } else {
        let ci = pos[i];
        for &k in list {
            if length2(sub(pos[k as usize], ci)) < CONTACT2 && rubs(m, i, k as usize) {
                out.push(k);
            }
        }
    }
    (out.len() - before) as u32
}

/// The friction impulse on `i` of a pair in contact: `d = c_k - c_i`, `s2 = |d|^2 < 4`,
/// `u = v_i - v_k`, `zz` = `z_i + z_k` (or `z_i + 1` against a held `k`). The law's terms scaled
/// by `s2` so that one square root and one division remain: with `U = s2 u - (u . d) d`
/// (`= s2 u_t`), `r = sqrt(s2 |U|^2)` (`= s2 s w`) and `N = (4 - s2) / s`,
/// `min(mu N, w / zz) / w` times `u_t` is `min(a, r) / (r zz s2)` times `U`, `a = mu (4 - s2) zz s2`
/// (sliding where `a < r`, sticking otherwise). Every operation is odd in `(d, u)` or even, so the
/// pair's other end gets the exact negation.
#[inline(always)]
pub fn pair_impulse(d: Vec3, s2: f64, u: Vec3, mu: f64, zz: u32) -> Vec3 {
    let dot = u[0] * d[0] + u[1] * d[1] + u[2] * d[2];
    let ut = [
        u[0] * s2 - dot * d[0],
        u[1] * s2 - dot * d[1],
        u[2] * s2 - dot * d[2],
    ];
    let w2 = ut[0] * ut[0] + ut[1] * ut[1] + ut[2] * ut[2];
    if w2 == 0.0 {
        return [0.0; 3];
    }
    let r = (s2 * w2).sqrt();
    let zs = zz as f64 * s2;
    let a = (mu * (CONTACT2 - s2)) * zs;
    // No branch: whether a contact sticks is as good as random to the CPU's predictor.
    let f = a.min(r) / (r * zs);
    [-f * ut[0], -f * ut[1], -f * ut[2]]
}

/// The contacts of block `c`: `z` of each of its atoms (1 for held atoms: the law's `z_i + 1`
/// against one) and who they touch.
fn contacts_block(
    m: &Model,
    pos: &[Vec3],
    marks: &[u64],
    blocks: &[BlockList],
    c: usize,
    z: &mut [u32],
    t: &mut Touching,
) {
    t.start.clear();
    t.partner.clear();
    t.start.push(0);
    for (o, zo) in z.iter_mut().enumerate() {
        let i = c * CHUNK + o;
        *zo = if m.held[i] {
            1
        } else {
            contacts_of(m, pos, i, list_of(blocks, c, o), marks[i], &mut t.partner)
        };
        t.start.push(t.partner.len() as u32);
    }
}

impl Friction {
    /// After a round has written the contact `marks` (one entry per atom) of the state `pos`:
    /// every atom's contacts with friction and `z`, from the collision lists `blocks`, on `pool`
    /// if given. The buffers grow to the model on first use.
    pub(crate) fn contacts(
        &mut self,
        m: &Model,
        pos: &[Vec3],
        marks: &[u64],
        blocks: &[BlockList],
        pool: Option<&rayon::ThreadPool>,
    ) {
        let n = pos.len();
        if self.z.len() != n {
            self.z = vec![0; n];
            self.touch = (0..n.div_ceil(CHUNK)).map(|_| Touching::default()).collect();
        }
        let touch = Disjoint::new(&mut self.touch);
        over_blocks(pool, &mut self.z, |c, z| {
            // SAFETY: each block's entry is handed to the one task that has the block.
            let t = unsafe { &mut touch.range(c, c + 1)[0] };
            contacts_block(m, pos, marks, blocks, c, z, t)
        });
    }

    /// `z` of atom `i` (after [`Friction::contacts`]): 1 if held.
    #[inline(always)]
    pub(crate) fn z(&self, i: usize) -> u32 {
        self.z[i]
    }

    /// The partners in contact with friction of atom `o` of block `c`, in list order (after
    /// [`Friction::contacts`]).
    #[inline(always)]
    pub(crate) fn partners(&self, c: usize, o: usize) -> &[u32] {
        let t = &self.touch[c];
        &t.partner[t.start[o] as usize..t.start[o + 1] as usize]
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
        let near = |a: Vec3, b: Vec3| (0..3).all(|x| (a[x] - b[x]).abs() < 1e-15);
        // Sticking: half the slip (two free atoms, one contact each).
        let j = pair_impulse(d, s2, [0.3, 0.2, 0.0], 10.0, 2);
        assert!(near(j, [0.0, -0.1, 0.0]), "{j:?}");
        // mu N = 0.058 < w / 2 = 0.1: sliding, the impulse is mu N.
        let j = pair_impulse(d, s2, [0.3, 0.2, 0.0], 0.05, 2);
        assert!(near(j, [0.0, -0.05 * normal, 0.0]), "{j:?}");
        // No tangential slip, no friction.
        assert!(near(pair_impulse(d, s2, [0.3, 0.0, 0.0], 1.0, 2), [0.0; 3]));
        assert_eq!(pair_impulse(d, s2, [0.0; 3], 1.0, 2), [0.0; 3]);
    }
}
