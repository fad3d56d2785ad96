//! A round's friction (`crate::friction`): after the round has computed every atom without it
//! and marked its contacts, each free atom with contacts through pairs with friction gets their
//! sum `f`: `v(n+1) = (v + j) + f`, `c(n+1) = c(n) + tau v(n+1)`, with the soundness and
//! displacement checks of `scalar::integrate` on its new state.
//!
//! Where every pair that may collide has friction and no list is longer than the marks (64),
//! an atom's contacts are its marked list entries and `z` is the number of its marks (which the
//! round counts as it marks); otherwise [`Friction::contacts`] first lists them. The SIMD builds take the
//! atoms four at a time, one per lane, each lane through its own contacts (the lanes whose
//! contacts have ended adding exact zeros), in exactly the operations and order of
//! `crate::friction::pair_impulse` and the running sum: the same bits as the portable build.

use crate::forces::{length2, sub, Vec3, CONTACT2};
use crate::friction::{pair_impulse, Friction};
use crate::model::Model;
use crate::neighbours::{BlockList, CHUNK};

#[cfg(target_arch = "x86_64")]
use super::avx2::{axes, length2_axes, load4};
use super::blocks::{run_blocks, BlockOut, RoundIn};
use super::fused::whole_row;
use super::scalar::{add, checks, list_of};

/// Where an atom's contacts with friction come from.
#[derive(Clone, Copy)]
enum Source<'a> {
    /// The round's marks and their numbers (every colliding pair has friction, every list fits
    /// the marks); a held atom's number is 1, set when the buffer is made (the round writes only
    /// free atoms').
    Marks(&'a [u64], &'a [u8]),
    /// [`Friction::contacts`]' lists.
    Listed(&'a Friction),
}

impl<'a> Source<'a> {
    /// `z` of free atom `k`; 1 for a held one (`z_i + 1` is the law's sum against it).
    #[inline(always)]
    fn z(self, k: usize) -> u32 {
        match self {
            Source::Marks(_, n) => n[k] as u32,
            Source::Listed(fr) => fr.z(k),
        }
    }

    /// Free atom `i`'s (offset `o` of block `c`) partners in contact with friction, in list
    /// order.
    #[inline(always)]
    fn partners(self, blocks: &'a [BlockList], c: usize, o: usize) -> Partners<'a> {
        match self {
            Source::Marks(mk, n) => Partners {
                marks: mk[c * CHUNK + o],
                n: n[c * CHUNK + o] as usize,
                list: list_of(blocks, c, o),
                listed: false,
            },
            Source::Listed(fr) => Partners {
                marks: 0,
                n: 0,
                list: fr.partners(c, o),
                listed: true,
            },
        }
    }
}

/// An atom's partners in contact with friction, in list order: its marked list entries, or a
/// list of them.
#[derive(Clone, Copy)]
struct Partners<'a> {
    marks: u64,
    /// How many marks (the round's count).
    n: usize,
    list: &'a [u32],
    listed: bool,
}

impl Partners<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        match self.listed {
            false => self.n,
            true => self.list.len(),
        }
    }

    /// The `t`-th partner, `t` counting up from 0 one call at a time.
    #[inline(always)]
    fn next(&mut self, t: usize) -> usize {
        match self.listed {
            false => {
                let k = self.list[self.marks.trailing_zeros() as usize];
                self.marks &= self.marks - 1;
                k as usize
            }
            true => self.list[t] as usize,
        }
    }
}

/// The friction on free atom `i` from `partners`: the pair impulses summed in order.
#[inline(always)]
fn friction_sum(
    m: &Model,
    src: Source<'_>,
    pos: &[Vec3],
    vel: &[Vec3],
    i: usize,
    mut partners: Partners<'_>,
) -> Vec3 {
    let (ci, vi, zi) = (pos[i], vel[i], src.z(i));
    let row = &m.mu[m.group[i] as usize * m.n_groups..];
    let mut j = [0.0; 3];
    for t in 0..partners.len() {
        let k = partners.next(t);
        let d = sub(pos[k], ci);
        let mu = row[m.group[k] as usize];
        let f = pair_impulse(d, length2(d), sub(vi, vel[k]), mu, zi + src.z(k));
        j = add(j, f);
    }
    j
}

/// Atom `i`'s new state `(p, v)` from its velocity `v` (the round's plus friction), with the
/// round's checks.
#[inline(always)]
fn settle(inp: &RoundIn<'_>, i: usize, v: Vec3, out: &mut BlockOut) -> (Vec3, Vec3) {
    let (m, pi) = (inp.m, inp.pos[i]);
    let p = [pi[0] + m.tau * v[0], pi[1] + m.tau * v[1], pi[2] + m.tau * v[2]];
    checks(inp, i, p, v, out);
    (p, v)
}

/// Friction on the atoms of block `c` (new states `pn`, `vn` from the round): rows of four in the
/// SIMD build, the other atoms alone.
#[inline(always)]
fn friction_block<const SIMD: bool>(
    inp: &RoundIn<'_>,
    src: Source<'_>,
    c: usize,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
) -> BlockOut {
    let m = inp.m;
    let mut out = BlockOut::default();
    let mut o = 0;
    while o < pn.len() {
        let i = c * CHUNK + o;
        #[cfg(target_arch = "x86_64")]
        if SIMD && whole_row(m, o, pn.len(), i) {
            // SAFETY: only instantiated with `SIMD` in the AVX2 and AVX-512 builds; atoms
            // `o .. o + 4` are in this block and free.
            unsafe { row_friction(inp, src, c, o, &mut pn[o..o + 4], &mut vn[o..o + 4], &mut out) };
            o += 4;
            continue;
        }
        if !m.held[i] {
            let partners = src.partners(inp.blocks, c, o);
            if partners.len() > 0 {
                let f = friction_sum(m, src, inp.pos, inp.vel, i, partners);
                (pn[o], vn[o]) = settle(inp, i, add(vn[o], f), &mut out);
            }
        }
        o += 1;
    }
    out
}

/// The row of four free atoms `o .. o + 4` of block `c`: [`friction_block`]'s work for each, one
/// per lane.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn row_friction(
    inp: &RoundIn<'_>,
    src: Source<'_>,
    c: usize,
    o: usize,
    pn: &mut [Vec3],
    vn: &mut [Vec3],
    out: &mut BlockOut,
) {
    use std::arch::x86_64::*;
    let m = inp.m;
    let i = c * CHUNK + o;
    let mut lists = [
        src.partners(inp.blocks, c, o),
        src.partners(inp.blocks, c, o + 1),
        src.partners(inp.blocks, c, o + 2),
        src.partners(inp.blocks, c, o + 3),
    ];
    let lens = [lists[0].len(), lists[1].len(), lists[2].len(), lists[3].len()];
    let longest = lens[0].max(lens[1]).max(lens[2]).max(lens[3]);
    if longest == 0 {
        return;
    }
    let zi = [src.z(i), src.z(i + 1), src.z(i + 2), src.z(i + 3)];
    let one_mu = (m.n_groups == 1).then(|| m.mu[0]);
    let rows = [
        m.group[i] as usize * m.n_groups,
        m.group[i + 1] as usize * m.n_groups,
        m.group[i + 2] as usize * m.n_groups,
        m.group[i + 3] as usize * m.n_groups,
    ];
    let [cx, cy, cz] = axes(&inp.pos[i..i + 4]);
    let [ux0, uy0, uz0] = axes(&inp.vel[i..i + 4]);
    let zero = _mm256_setzero_pd();
    let (four, sign) = (_mm256_set1_pd(CONTACT2), _mm256_set1_pd(-0.0));
    let (mut jx, mut jy, mut jz) = (zero, zero, zero);
    let lens_v = _mm256_set_epi64x(lens[3] as i64, lens[2] as i64, lens[1] as i64, lens[0] as i64);
    for t in 0..longest {
        // A lane past its contacts takes its own atom as partner and is masked out. The lanes'
        // `mu` and `zz` go into vectors from registers (a vector load of four scalar stores
        // would wait for them).
        let mut ks = [0u32; 4];
        let (mut mu, mut zz) = ([0.0f64; 4], [0.0f64; 4]);
        for l in 0..4 {
            let k = if t < lens[l] { lists[l].next(t) } else { i + l };
            ks[l] = k as u32;
            if one_mu.is_none() {
                mu[l] = m.mu[rows[l] + m.group[k] as usize];
            }
            zz[l] = (zi[l] + src.z(k)) as f64;
        }
        let mu = match one_mu {
            Some(x) => _mm256_set1_pd(x),
            None => _mm256_set_pd(mu[3], mu[2], mu[1], mu[0]),
        };
        let zz = _mm256_set_pd(zz[3], zz[2], zz[1], zz[0]);
        let live = _mm256_cmpgt_epi64(lens_v, _mm256_set1_epi64x(t as i64));
        let (px, py, pz) = load4(inp.pos, ks);
        let (vx, vy, vz) = load4(inp.vel, ks);
        let (dx, dy, dz) = (
            _mm256_sub_pd(px, cx),
            _mm256_sub_pd(py, cy),
            _mm256_sub_pd(pz, cz),
        );
        let (ux, uy, uz) = (
            _mm256_sub_pd(ux0, vx),
            _mm256_sub_pd(uy0, vy),
            _mm256_sub_pd(uz0, vz),
        );
        // `pair_impulse`, lane by lane.
        let s2 = length2_axes([dx, dy, dz]);
        let dot = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(ux, dx), _mm256_mul_pd(uy, dy)),
            _mm256_mul_pd(uz, dz),
        );
        let tx = _mm256_sub_pd(_mm256_mul_pd(ux, s2), _mm256_mul_pd(dot, dx));
        let ty = _mm256_sub_pd(_mm256_mul_pd(uy, s2), _mm256_mul_pd(dot, dy));
        let tz = _mm256_sub_pd(_mm256_mul_pd(uz, s2), _mm256_mul_pd(dot, dz));
        let w2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(tx, tx), _mm256_mul_pd(ty, ty)),
            _mm256_mul_pd(tz, tz),
        );
        let r = _mm256_sqrt_pd(_mm256_mul_pd(s2, w2));
        let zs = _mm256_mul_pd(zz, s2);
        let a = _mm256_mul_pd(_mm256_mul_pd(mu, _mm256_sub_pd(four, s2)), zs);
        let f = _mm256_div_pd(_mm256_min_pd(a, r), _mm256_mul_pd(r, zs));
        let nf = _mm256_xor_pd(f, sign);
        // Exact `+0` where the lane has no contact now or no slip (as `pair_impulse`).
        let on = _mm256_and_pd(_mm256_castsi256_pd(live), _mm256_cmp_pd::<_CMP_NEQ_UQ>(w2, zero));
        jx = _mm256_add_pd(jx, _mm256_and_pd(_mm256_mul_pd(nf, tx), on));
        jy = _mm256_add_pd(jy, _mm256_and_pd(_mm256_mul_pd(nf, ty), on));
        jz = _mm256_add_pd(jz, _mm256_and_pd(_mm256_mul_pd(nf, tz), on));
    }
    let mut f = [[0.0f64; 4]; 3];
    _mm256_storeu_pd(f[0].as_mut_ptr(), jx);
    _mm256_storeu_pd(f[1].as_mut_ptr(), jy);
    _mm256_storeu_pd(f[2].as_mut_ptr(), jz);
    // Only the atoms with contacts take a new state (another's velocity plus `+0` is the same
    // but for the sign of a zero), as in the portable build.
    for l in 0..4 {
        if lens[l] > 0 {
            let v = add(vn[l], [f[0][l], f[1][l], f[2][l]]);
            (pn[l], vn[l]) = settle(inp, i + l, v, out);
        }
    }
}

// The friction pass in the round's three builds (the AVX-512 one runs the same 256-bit code).
cpu_builds!(
    fn friction_in(inp: &RoundIn<'_>, src: Source<'_>, c: usize, pn: &mut [Vec3], vn: &mut [Vec3]) -> BlockOut =
        friction_block::<false, true, true>
);

/// Add the friction of the round `inp` (whose new state is in `pos_next`, `vel_next`, its marks
/// in `inp.marks`) to the atoms with contacts, on `pool` if given, in the round's `build`. The
/// displacement checks see such an atom twice (without friction in the round, with it here):
/// the two largest may then be one atom's, an overestimate, which can only rebuild the list
/// sooner (results never depend on when).
pub(super) fn add_friction(
    fr: &mut Friction,
    inp: &RoundIn<'_>,
    pool: Option<&rayon::ThreadPool>,
    build: crate::cpu::Build,
    pos_next: &mut [Vec3],
    vel_next: &mut [Vec3],
) -> BlockOut {
    let m = inp.m;
    // SAFETY: the round that wrote the marks has ended; nothing writes them while they are read.
    let marks: &[u64] = unsafe {
        inp.marks
            .expect("a round with friction marks")
            .range(0, usize::MAX)
    };
    // A block's lists are followed by as many entries as its longest list holds.
    let fits = || {
        inp.blocks
            .iter()
            .all(|l| l.partner.len() - l.start.last().map_or(0, |&s| s as usize) <= 64)
    };
    // SAFETY: as the marks.
    let counts: &[u8] = unsafe {
        inp.counts
            .expect("a round with friction counts")
            .range(0, usize::MAX)
    };
    let src = if m.every_collision_rubs && fits() {
        Source::Marks(marks, counts)
    } else {
        fr.contacts(m, inp.pos, marks, inp.blocks, pool);
        Source::Listed(fr)
    };
    run_blocks(pool, pos_next, vel_next, |c, pn, vn| {
        friction_in(build, inp, src, c, pn, vn)
    })
}
