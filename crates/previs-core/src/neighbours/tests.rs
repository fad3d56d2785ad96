//! The neighbour list's unit tests.

use super::*;
use crate::model::ModelSpec;
use crate::testing::{lcg, uniform};

/// Pairs `(i, k)` whose double-precision squared distance is below `rc^2`, brute force.
fn within(pos: &[Vec3], rc: f64) -> Vec<(u32, u32)> {
    let mut v = vec![];
    for i in 0..pos.len() {
        for k in 0..pos.len() {
            let d = sub(pos[k], pos[i]);
            if k != i && dot(d, d) < rc * rc {
                v.push((i as u32, k as u32));
            }
        }
    }
    v
}

#[test]
fn every_build_lists_every_pair_within_the_cutoff_even_far_from_the_origin() {
    // Atoms in a box of side 40 about (3000, -2000, 700), where a single-precision coordinate
    // is off by up to 2^-13; plus pairs placed just inside and just outside the cutoff, which
    // the single-precision scan must keep and may drop.
    let mut r = uniform(5);
    let skin = DEFAULT_SKIN;
    let rc = CONTACT + skin;
    let centre = [3000.0, -2000.0, 700.0];
    let mut positions: Vec<Vec3> = (0..1500)
        .map(|_| [0, 1, 2].map(|a| centre[a] + 40.0 * r() - 20.0))
        .collect();
    for t in 0..40 {
        let u = [r() - 0.5, r() - 0.5, r() - 0.5];
        let n = dot(u, u).sqrt();
        let p = [0, 1, 2].map(|a| centre[a] + 36.0 * r() - 18.0);
        let gap = rc * (1.0 + if t % 2 == 0 { -1e-12 } else { 1e-12 });
        positions.push(p);
        positions.push([0, 1, 2].map(|a| p[a] + gap * u[a] / n));
    }
    let m = Model::new(&ModelSpec {
        positions: positions.clone(),
        tau: 0.05,
        collide: vec![[0, 0]],
        ..Default::default()
    })
    .unwrap();
    let want = within(&positions, rc);
    let builds: &[(bool, bool)] = if crate::cpu::has_avx512() {
        &[(false, false), (true, false), (true, true)]
    } else if cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2") {
        &[(false, false), (true, false)]
    } else {
        &[(false, false)]
    };
    for &(simd, wide) in builds {
        let mut nb = Neighbours::new(&m, skin);
        nb.set_wide(wide);
        nb.rebuild(&m, &positions, &vec![[0.0; 3]; positions.len()], None, simd);
        let mut got = vec![];
        for i in 0..positions.len() {
            let l = nb.partners(i);
            assert!(l.windows(2).all(|w| w[0] < w[1]), "atom {i}: not ascending");
            got.extend(l.iter().map(|&k| (i as u32, k)));
        }
        for p in &want {
            assert!(
                got.binary_search(p).is_ok(),
                "{p:?} missing (simd {simd}, wide {wide})"
            );
        }
        // Extra pairs only just beyond the cutoff.
        let near = within(&positions, rc + 1e-3);
        assert!(got.iter().all(|p| near.binary_search(p).is_ok()));
        if !simd {
            assert_eq!(got, want, "the double-precision scan lists exactly the pairs");
        }
    }
}

#[test]
fn finding_lists_a_cell_at_a_time_changes_no_list() {
    if !(cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2")) {
        return;
    }
    let mut r = uniform(11);
    // Component 0: a jittered lattice of 20^3 in shuffled order (a cell's members far apart
    // in index, across the fill's tasks), some held; it collides with itself only (found a
    // cell at a time). Component 1: a cluster colliding with itself and with 2 (atom by
    // atom). Component 2: a cluster colliding with itself and with 1, one member a billion
    // radii away (a hashed grid: atom by atom). Component 3: a lattice in order, itself only
    // (a cell at a time, its cells' members in one task).
    let mut positions = vec![];
    let mut groups = vec![];
    let mut lattice: Vec<Vec3> = vec![];
    for z in 0..20 {
        for y in 0..20 {
            for x in 0..20 {
                lattice.push([x, y, z].map(|c| 1.9 * c as f64 + 0.4 * r() - 0.2));
            }
        }
    }
    for t in (1..lattice.len()).rev() {
        lattice.swap(t, (r() * (t + 1) as f64) as usize % (t + 1));
    }
    for p in lattice {
        positions.push(p);
        groups.push(0);
    }
    for _ in 0..300 {
        positions.push([0, 1, 2].map(|_| 30.0 + 8.0 * r()));
        groups.push(1);
    }
    for _ in 0..200 {
        positions.push([0, 1, 2].map(|_| 34.0 + 10.0 * r()));
        groups.push(2);
    }
    positions.push([1e9, 0.0, 0.0]);
    groups.push(2);
    for z in 0..12 {
        for y in 0..12 {
            for x in 0..12 {
                positions.push([x, y, z].map(|c| 80.0 + 1.7 * c as f64 + 0.3 * r()));
                groups.push(3);
            }
        }
    }
    let n = positions.len();
    let held = (0..n).map(|i| groups[i] == 0 && i % 7 == 3).collect();
    let m = Model::new(&ModelSpec {
        positions: positions.clone(),
        tau: 0.05,
        groups,
        collide: vec![[0, 0], [1, 1], [1, 2], [2, 2], [3, 3]],
        held,
        ..Default::default()
    })
    .unwrap();
    let vel = vec![[0.0; 3]; n];
    let lists = |nb: &Neighbours| (0..n).map(|i| nb.partners(i).to_vec()).collect::<Vec<_>>();
    let mut by_atom = Neighbours::new(&m, DEFAULT_SKIN);
    by_atom.set_cell_scan(false);
    by_atom.rebuild(&m, &positions, &vel, None, true);
    let want = lists(&by_atom);
    assert!(want.iter().map(Vec::len).sum::<usize>() > 8 * n, "a dense model");
    let wides: &[bool] = if crate::cpu::has_avx512() {
        &[false, true]
    } else {
        &[false]
    };
    for (&wide, threads) in wides.iter().flat_map(|w| [1, 2, 3].map(|t| (w, t))) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut nb = Neighbours::new(&m, DEFAULT_SKIN);
        nb.set_wide(wide);
        for _ in 0..2 {
            nb.rebuild(&m, &positions, &vel, (threads > 1).then_some(&pool), true);
            assert_eq!(nb.grouped, [true, true, false, true], "which components");
            assert_eq!(lists(&nb), want, "{threads} threads, wide {wide}");
        }
    }
}

#[test]
fn a_dense_cluster_lists_every_pair_in_every_build() {
    // 1,500 atoms in a ball of radius 2.5: 2 x 2 x 2 whole cells of some 190 members each,
    // so the wide scan's runs hold 256 candidates and more (its lane masks once lost lanes
    // there: `bzhi` reads only the low byte of its count), and every list is long.
    let mut r = uniform(17);
    let mut positions = vec![];
    while positions.len() < 1500 {
        let p = [0, 1, 2].map(|_| 5.0 * r() - 2.5);
        if dot(p, p) < 2.5 * 2.5 {
            positions.push(p);
        }
    }
    let m = Model::new(&ModelSpec {
        positions: positions.clone(),
        tau: 0.01,
        collide: vec![[0, 0]],
        ..Default::default()
    })
    .unwrap();
    let want = within(&positions, CONTACT + DEFAULT_SKIN);
    let vel = vec![[0.0; 3]; positions.len()];
    let simd = cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2");
    for (simd, wide, cells) in [
        (false, false, false),
        (simd, false, false),
        (simd, true, false),
        (simd, true, true),
    ] {
        let mut nb = Neighbours::new(&m, DEFAULT_SKIN);
        nb.set_wide(wide);
        nb.set_cell_scan(cells);
        nb.rebuild(&m, &positions, &vel, None, simd);
        let mut got = vec![];
        for i in 0..positions.len() {
            got.extend(nb.partners(i).iter().map(|&k| (i as u32, k)));
        }
        let missing = want.iter().filter(|p| got.binary_search(p).is_err()).count();
        assert_eq!(
            missing, 0,
            "pairs missing (simd {simd}, wide {wide}, a cell at a time {cells})"
        );
    }
}

#[test]
fn the_avx2_sort_sorts_every_length_up_to_32() {
    if !(cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx2")) {
        return;
    }
    let mut g = lcg(2);
    for n in 0..=32 {
        for _ in 0..50 {
            let mut a: Vec<u32> = (0..n)
                .map(|_| {
                    let s = g();
                    (s >> 40) as u32 % 1000 + if s.is_multiple_of(7) { u32::MAX - 1005 } else { 0 }
                })
                .collect();
            let mut want = a.clone();
            want.sort_unstable();
            // In a longer buffer: the entries past the list stay as they were.
            let mut buf = a.clone();
            buf.extend([7, 8, 9]);
            // SAFETY: the CPU has AVX2 (checked above).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                super::avx2::sort32_avx2(&mut buf[..n]);
                super::avx2::sort32_avx2(&mut a);
            }
            assert_eq!(a, want, "length {n}");
            assert_eq!(buf[..n], want[..], "length {n}");
            assert_eq!(buf[n..], [7, 8, 9], "length {n}: past the list");
        }
    }
}

#[test]
fn the_wide_sort_sorts_every_length_up_to_32() {
    if !crate::cpu::has_avx512() {
        return;
    }
    let mut g = lcg(1);
    for n in 0..=32 {
        for _ in 0..50 {
            let mut a: Vec<u32> = (0..n)
                .map(|_| {
                    let s = g();
                    (s >> 40) as u32 % 1000 + if s.is_multiple_of(7) { u32::MAX - 1005 } else { 0 }
                })
                .collect();
            let mut want = a.clone();
            want.sort_unstable();
            // SAFETY: the CPU has AVX-512 (checked above).
            unsafe { super::avx512::sort32_avx512(&mut a) };
            assert_eq!(a, want, "length {n}");
        }
    }
}
