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
//! partner index), one running sum, and adds it to the caller's impulse of the round:
//! `j = gravity + (caller's + friction) - m v + bonds + collisions`. A round with friction is
//! then: count `z` (one pass over the lists, keeping each atom's partners in contact), the
//! friction sums (each pair's impulse computed once, at its lower index or by the free end of a
//! pair with a held atom, then each atom's sum in list order, taking the exact negation of its
//! lower partners' entries: the same bits as computing them itself), the unchanged round. Held
//! atoms get no friction but impart it. The passes run over the blocks of [`CHUNK`] atoms like
//! the round, each writing only its own block's entries, so the results do not depend on the
//! threads; the buffers grow to the contacts once.

use crate::cpu::Build;
use crate::forces::{length2, sub, Vec3, CONTACT2};
use crate::model::Model;
use crate::neighbours::{BlockList, CHUNK};
use crate::spans::{by_spans, Disjoint};

/// The buffers of the two passes: contacts with friction per atom and, per block, who they are;
/// the caller's impulse plus friction per atom (what the round then reads as the caller's
/// impulse).
#[derive(Debug, Default)]
pub(crate) struct Friction {
    z: Vec<u32>,
    touch: Vec<Touching>,
    slot: Vec<Vec3>,
}

/// One block's atoms' partners in contact with friction this round, in list order: atom `o`'s
/// are `partner[start[o]..start[o + 1]]` (so the second pass reads only those).
#[derive(Debug, Default)]
struct Touching {
    start: Vec<u32>,
    partner: Vec<u32>,
    /// The friction impulse on the atom from each partner `k > i` or held (the others' are the
    /// exact negations of those their partner holds).
    impulse: Vec<Vec3>,
}

/// Atom `o` of block `c`'s collision partners (ascending); empty without a list.
#[inline(always)]
fn list_of(blocks: &[BlockList], c: usize, o: usize) -> &[u32] {
    match blocks.get(c) {
        Some(l) if !l.start.is_empty() => &l.partner[l.start[o] as usize..l.start[o + 1] as usize],
        _ => &[],
    }
}

/// The partners of `i` (from `list`) that touch it through pairs with friction, into `out`;
/// their number.
#[inline(always)]
fn contacts(m: &Model, pos: &[Vec3], i: usize, list: &[u32], out: &mut Vec<u32>) -> u32 {
    let ci = pos[i];
    let before = out.len();
    // Every partner is written and the length grows only past those in contact: no branch on
    // the contact test, which the CPU's predictor cannot learn.
    out.reserve(list.len());
    let room = &mut out.spare_capacity_mut()[..list.len()];
    let mut n = 0;
    if m.n_groups == 1 {
        // One component: `mu > 0` for every listed pair.
        for &k in list {
            room[n].write(k);
            n += (length2(sub(pos[k as usize], ci)) < CONTACT2) as usize;
        }
    } else {
        let row = &m.mu[m.group[i] as usize * m.n_groups..];
        for &k in list {
            let s2 = length2(sub(pos[k as usize], ci));
            room[n].write(k);
            n += ((s2 < CONTACT2) & (row[m.group[k as usize] as usize] > 0.0)) as usize;
        }
    }
    // SAFETY: the first `n` entries of the spare capacity were written above.
    unsafe { out.set_len(before + n) };
    n as u32
}

/// Does atom `i` compute its pair with `k` itself (the pair's lower index, or `k` held)? Otherwise
/// it takes the negation of `k`'s.
#[inline(always)]
fn computes(m: &Model, i: usize, k: usize) -> bool {
    k > i || m.held[k]
}

/// The friction impulse on free atom `i` from each of its partners `touching` (in contact with
/// friction) that it computes itself, into `out` (one entry a partner).
#[inline(always)]
fn pair_impulses(
    m: &Model,
    pos: &[Vec3],
    vel: &[Vec3],
    z: &[u32],
    i: usize,
    touching: &[u32],
    out: &mut [Vec3],
) {
    let (ci, vi, zi) = (pos[i], vel[i], z[i]);
    let row = &m.mu[m.group[i] as usize * m.n_groups..];
    for (&k, o) in touching.iter().zip(out) {
        let k = k as usize;
        if computes(m, i, k) {
            let d = sub(pos[k], ci);
            let zz = zi + if m.held[k] { 1 } else { z[k] };
            *o = pair_impulse(d, length2(d), sub(vi, vel[k]), row[m.group[k] as usize], zz);
        }
    }
}

/// The friction impulse on free atom `i` (offset `o` of block `c`) from its partners in contact,
/// summed in list order: its own entries, and for a lower free partner `k` the negation of `k`'s
/// entry for `i` (the same bits the law gives at `i`'s end).
#[inline(always)]
fn friction_sum(m: &Model, touch: &[Touching], i: usize, c: usize, o: usize) -> Vec3 {
    let t = &touch[c];
    let (a, b) = (t.start[o] as usize, t.start[o + 1] as usize);
    let mut j = [0.0; 3];
    for (&k, &own) in t.partner[a..b].iter().zip(&t.impulse[a..b]) {
        let k = k as usize;
        let jt = if computes(m, i, k) {
            own
        } else {
            let (tk, ok) = (&touch[k / CHUNK], k % CHUNK);
            let (ka, kb) = (tk.start[ok] as usize, tk.start[ok + 1] as usize);
            // `k` touches `i` exactly when `i` touches `k` (the same `s2`, the same `mu`).
            let p = tk.partner[ka..kb]
                .binary_search(&(i as u32))
                .expect("a pair in contact both ways");
            tk.impulse[ka + p].map(|x| -x)
        };
        j = [j[0] + jt[0], j[1] + jt[1], j[2] + jt[2]];
    }
    j
}

/// The friction impulse on `i` of a pair in contact: `d = c_k - c_i`, `s2 = |d|^2 < 4`,
/// `u = v_i - v_k`, `zz` = `z_i + z_k` (or `z_i + 1` against a held `k`). The law's terms with
/// fewer divisions: `u_t = u - ((u . d) / s2) d`, and `min(mu N, w / zz) / w` as
/// `min(mu N / w, 1 / zz)` (sliding, sticking). Every operation is odd in `(d, u)` or even, so the
/// pair's other end gets the exact negation.
#[inline(always)]
pub fn pair_impulse(d: Vec3, s2: f64, u: Vec3, mu: f64, zz: u32) -> Vec3 {
    let inv = 1.0 / s2;
    let q = (u[0] * d[0] + u[1] * d[1] + u[2] * d[2]) * inv;
    let ut = [u[0] - q * d[0], u[1] - q * d[1], u[2] - q * d[2]];
    let w2 = ut[0] * ut[0] + ut[1] * ut[1] + ut[2] * ut[2];
    if w2 == 0.0 {
        return [0.0; 3];
    }
    let cap = mu * ((CONTACT2 * inv - 1.0) * s2.sqrt());
    // No branch: whether a contact sticks is as good as random to the CPU's predictor.
    let f = (cap / w2.sqrt()).min(1.0 / zz as f64);
    [-f * ut[0], -f * ut[1], -f * ut[2]]
}

/// Pass 1 over block `c`: `z` of each of its atoms (0 for held atoms) and who they touch.
#[inline(always)]
fn count_block<const BUILD: u8>(
    m: &Model,
    pos: &[Vec3],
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
            0
        } else {
            contacts(m, pos, i, list_of(blocks, c, o), &mut t.partner)
        };
        t.start.push(t.partner.len() as u32);
    }
}

/// Pass 2 over block `c`: the pair impulses its atoms compute.
#[inline(always)]
fn pairs_block<const BUILD: u8>(
    m: &Model,
    pos: &[Vec3],
    vel: &[Vec3],
    z: &[u32],
    c: usize,
    t: &mut Touching,
) {
    t.impulse.resize(t.partner.len(), [0.0; 3]);
    for o in 0..t.start.len() - 1 {
        let (a, b) = (t.start[o] as usize, t.start[o + 1] as usize);
        pair_impulses(
            m,
            pos,
            vel,
            z,
            c * CHUNK + o,
            &t.partner[a..b],
            &mut t.impulse[a..b],
        );
    }
}

/// Pass 3 over block `c`: the caller's impulse plus friction of each of its atoms.
#[inline(always)]
fn sum_block(m: &Model, extra: Option<&[Vec3]>, touch: &[Touching], c: usize, slot: &mut [Vec3]) {
    let t = &touch[c];
    for (o, so) in slot.iter_mut().enumerate() {
        let i = c * CHUNK + o;
        let e = extra.map_or([0.0; 3], |e| e[i]);
        *so = if t.start[o] == t.start[o + 1] {
            e
        } else {
            let f = friction_sum(m, touch, i, c, o);
            [e[0] + f[0], e[1] + f[1], e[2] + f[2]]
        };
    }
}

// The passes with pair terms in the round's three builds: the same operations (the fused multiply-adds of
// `length2` among them, a single instruction with FMA, not a library call), so the same bits.
cpu_builds!(
    fn count_in(
        m: &Model,
        pos: &[Vec3],
        blocks: &[BlockList],
        c: usize,
        z: &mut [u32],
        t: &mut Touching,
    ) -> () = count_block::<0, 1, 2>
);
cpu_builds!(
    fn pairs_in(m: &Model, pos: &[Vec3], vel: &[Vec3], z: &[u32], c: usize, t: &mut Touching) -> () =
        pairs_block::<0, 1, 2>
);

impl Friction {
    /// Round `n`'s caller's impulse plus friction for every atom (held atoms: the caller's
    /// impulse alone), from the state `pos`, `vel` and the collision lists `blocks`, on `pool` if
    /// given, in the round's `build`. The buffers grow on the first
    /// call only.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn impulses(
        &mut self,
        m: &Model,
        pos: &[Vec3],
        vel: &[Vec3],
        extra: Option<&[Vec3]>,
        blocks: &[BlockList],
        pool: Option<&rayon::ThreadPool>,
        build: Build,
    ) -> &[Vec3] {
        let n = pos.len();
        if self.z.len() != n {
            self.z = vec![0; n];
            self.slot = vec![[0.0; 3]; n];
            self.touch = (0..n.div_ceil(CHUNK)).map(|_| Touching::default()).collect();
        }
        let touch = Disjoint::new(&mut self.touch);
        over_blocks(pool, &mut self.z, |c, z| {
            // SAFETY: each block's entry is handed to the one task that has the block.
            let t = unsafe { &mut touch.range(c, c + 1)[0] };
            count_in(build, m, pos, blocks, c, z, t)
        });
        let z: &[u32] = &self.z;
        over_each(pool, &mut self.touch, |c, t| {
            pairs_in(build, m, pos, vel, z, c, t)
        });
        let touch: &[Touching] = &self.touch;
        over_blocks(pool, &mut self.slot, |c, slot| {
            sum_block(m, extra, touch, c, slot)
        });
        &self.slot
    }
}

/// `f(index, entry)` over the entries of `a`, on `pool` if given (by spans).
fn over_each<T: Send, F>(pool: Option<&rayon::ThreadPool>, a: &mut [T], f: F)
where
    F: Fn(usize, &mut T) + Sync,
{
    match pool {
        None => a.iter_mut().enumerate().for_each(|(c, x)| f(c, x)),
        Some(p) => {
            let (n, a) = (a.len(), Disjoint::new(a));
            // SAFETY: `by_spans` hands out each index once.
            let one = |c: usize| unsafe { f(c, &mut a.range(c, c + 1)[0]) };
            by_spans(p, n, 1, |c, _| one(c), |_, _| ());
        }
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
