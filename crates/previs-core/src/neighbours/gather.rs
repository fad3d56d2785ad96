//! Gathering one atom's candidates from a grid (double precision, or the grid's
//! single-precision copies in the portable, AVX2 or AVX-512 scan), and sorting and appending the
//! lists found.

use crate::cells::{CellGrid, Run};
use crate::forces::{dot, sub, Vec3};

#[cfg(target_arch = "x86_64")]
use super::avx2::{gather_narrow_avx2, sort32_avx2};
#[cfg(target_arch = "x86_64")]
use super::avx512::{gather_narrow_avx512, sort32_avx512};

/// Append to `out` the members `k` of `run` closer than `sqrt(rc2)` to `p` that pass `keep(k)`,
/// without a branch per candidate.
#[inline(always)]
pub(super) fn gather_run(out: &mut Vec<u32>, p: Vec3, rc2: f64, run: Run<'_>, keep: impl Fn(u32) -> bool) {
    out.reserve(run.atoms.len());
    let mut len = out.len();
    let dst = out.as_mut_ptr();
    for (t, &k) in run.atoms.iter().enumerate() {
        let d = sub([run.x[t], run.y[t], run.z[t]], p);
        let ok = (dot(d, d) < rc2) & keep(k);
        // SAFETY: capacity for `atoms.len()` more entries was reserved above, and `len` grows by
        // at most one per candidate.
        unsafe { *dst.add(len) = k };
        len += ok as usize;
    }
    // SAFETY: the first `len` entries are initialised (the old ones, and the ones written above).
    unsafe { out.set_len(len) };
}

/// [`gather_run`] on a grid's single-precision copies ([`CellGrid::narrow_items`]), against their
/// bound `rc2`: every member the double-precision test keeps, and possibly a few just beyond the
/// cutoff.
#[inline(always)]
pub(super) fn gather_narrow(
    out: &mut Vec<u32>,
    q: [f32; 3],
    rc2: f32,
    run: Run<'_, f32>,
    keep: impl Fn(u32) -> bool,
) {
    out.reserve(run.atoms.len());
    let mut len = out.len();
    let dst = out.as_mut_ptr();
    for (t, &k) in run.atoms.iter().enumerate() {
        let (dx, dy, dz) = (run.x[t] - q[0], run.y[t] - q[1], run.z[t] - q[2]);
        let ok = (dx * dx + dy * dy + dz * dz < rc2) & keep(k);
        // SAFETY: as in `gather_run`.
        unsafe { *dst.add(len) = k };
        len += ok as usize;
    }
    // SAFETY: as in `gather_run`.
    unsafe { out.set_len(len) };
}

/// Append the members of `grid` but `own` closer than `sqrt(rc2)` to `p` that pass `keep`: from
/// the grid's single-precision copies where it made them (then also a few just beyond), else from
/// its positions; with `ALL` (`keep` passes every member) and copies, sixteen candidates at a
/// time with `WIDE` (the CPU has AVX-512), eight with `AVX2`.
#[inline(always)]
pub(super) fn gather_near<const AVX2: bool, const WIDE: bool, const ALL: bool>(
    grid: &CellGrid,
    p: Vec3,
    rc2: f64,
    runs: &mut [(u32, u32); 25],
    out: &mut Vec<u32>,
    own: u32,
    keep: impl Fn(u32) -> bool + Copy,
) {
    let keep = move |k: u32| k != own && keep(k);
    match grid.dense_runs(p, runs) {
        Some(n) => {
            if let Some(all) = grid.narrow_items() {
                let (q, q2) = grid.narrow_query(p);
                #[cfg(target_arch = "x86_64")]
                if WIDE && ALL {
                    // SAFETY: `WIDE` is only set in builds entered where the CPU has AVX-512.
                    unsafe { gather_narrow_avx512(out, q, q2, all, &runs[..n], own) };
                    return;
                }
                #[cfg(target_arch = "x86_64")]
                if AVX2 && ALL {
                    // SAFETY: `AVX2` is only set in builds entered where the CPU has AVX2.
                    unsafe { gather_narrow_avx2(out, q, q2, all, &runs[..n], own) };
                    return;
                }
                for &(lo, hi) in &runs[..n] {
                    let run = all.part(lo as usize, hi as usize);
                    gather_narrow(out, q, q2, run, keep);
                }
                return;
            }
            // Double precision (no copies: not asked for, or a box too long for them), one
            // candidate at a time.
            let all = grid.items();
            for &(lo, hi) in &runs[..n] {
                gather_run(out, p, rc2, all.part(lo as usize, hi as usize), keep);
            }
        }
        None => grid.for_each_run(p, |run| gather_run(out, p, rc2, run, keep)),
    }
}

/// Sort one atom's list: in registers where it holds up to 32, with `WIDE` (the CPU has AVX-512)
/// or `AVX2`.
#[inline(always)]
pub(super) fn sort_list<const AVX2: bool, const WIDE: bool>(got: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if WIDE && got.len() <= 32 {
        // SAFETY: `WIDE` builds run only where the CPU has AVX-512.
        unsafe { sort32_avx512(got) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if AVX2 && got.len() <= 32 {
        // SAFETY: `AVX2` builds run only where the CPU has AVX2.
        unsafe { sort32_avx2(got) };
        return;
    }
    got.sort_unstable();
}

/// Append `list` to `out`: with `WIDE` (the CPU has AVX-512) by two masked 64-byte moves where it
/// holds up to 32 entries (lists are that short in most models), not a call to `memcpy` each.
#[inline(always)]
pub(super) fn append_list<const WIDE: bool>(out: &mut Vec<u32>, list: &[u32]) {
    #[cfg(target_arch = "x86_64")]
    if WIDE && list.len() <= 32 {
        use std::arch::x86_64::*;
        let n = list.len();
        out.reserve(n);
        let lanes = |k: usize| ((1u32 << k.min(16)) - 1) as __mmask16;
        let (lo, hi) = (lanes(n), lanes(n.saturating_sub(16)));
        // SAFETY: `WIDE` builds run only where the CPU has AVX-512; the masked loads
        // read `list[..n]`, the masked stores write `out[len..len + n]`, reserved above (the
        // second half's pointers, past the end where `n <= 16`, only with no lane set).
        unsafe {
            let (src, dst) = (
                list.as_ptr() as *const i32,
                out.as_mut_ptr().add(out.len()) as *mut i32,
            );
            _mm512_mask_storeu_epi32(dst, lo, _mm512_maskz_loadu_epi32(lo, src));
            let (src, dst) = (src.wrapping_add(16), dst.wrapping_add(16));
            _mm512_mask_storeu_epi32(dst, hi, _mm512_maskz_loadu_epi32(hi, src));
            out.set_len(out.len() + n);
        }
        return;
    }
    out.extend_from_slice(list);
}
