//! The grids against a brute force: both layouts, parallel and gathering builds, extreme coordinates.

use super::*;
use crate::forces::{dot, sub};

fn scatter(n: usize, seed: u64, scale: f64) -> Vec<Vec3> {
    let mut r = crate::testing::uniform(seed);
    (0..n)
        .map(|_| [r() * scale - scale / 2.0, r() * scale - scale / 2.0, r() * 4.0])
        .collect()
}

fn pairs(g: &CellGrid, pos: &[Vec3], members: &[u32], rc: f64) -> Vec<(usize, usize)> {
    let mut v = vec![];
    for i in 0..pos.len() {
        if g.out_of_reach(pos[i], rc) {
            continue;
        }
        g.for_each_near(pos[i], |k| {
            let d = sub(pos[k], pos[i]);
            if k != i && dot(d, d) < rc * rc {
                v.push((i, k));
            }
        });
    }
    let _ = members;
    v.sort();
    v
}

fn brute(pos: &[Vec3], members: &[u32], rc: f64) -> Vec<(usize, usize)> {
    let mut v = vec![];
    for i in 0..pos.len() {
        for &k in members {
            let k = k as usize;
            let d = sub(pos[k], pos[i]);
            if k != i && dot(d, d) < rc * rc {
                v.push((i, k));
            }
        }
    }
    v.sort();
    v
}

#[test]
fn dense_and_hashed_layouts_find_exactly_the_brute_force_pairs() {
    for (scale, far) in [(20.0, false), (20.0, true)] {
        let mut pos = scatter(500, 7, scale);
        if far {
            pos.push([1e9, -1e9, 3.0]); // one outlier forces the hashed layout
            pos.push([1e9 + 1.0, -1e9, 3.0]);
        }
        // members: every other atom; queries from all atoms
        let members: Vec<u32> = (0..pos.len() as u32)
            .filter(|i| i % 2 == 0 || *i as usize >= 500)
            .collect();
        for rc in [2.0, 2.3, 3.1] {
            let mut g = CellGrid::default();
            g.build(&pos, &members, rc);
            assert_eq!(g.is_dense(), !far);
            assert_eq!(pairs(&g, &pos, &members, rc), brute(&pos, &members, rc));
        }
    }
}

#[test]
fn a_parallel_build_gives_the_same_grid() {
    // The counting sort runs in as many parts as the pool has threads.
    for threads in [2, 3] {
        parallel_build_gives_the_same_grid(threads);
    }
}

fn parallel_build_gives_the_same_grid(threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    for far in [false, true] {
        let mut pos = scatter(40_000, 11, 120.0);
        if far {
            pos.push([1e9, 0.0, 0.0]); // the hashed layout
        }
        let members: Vec<u32> = (0..pos.len() as u32).filter(|i| i % 5 != 1).collect();
        for narrow in [false, true] {
            let (mut a, mut b) = (CellGrid::default(), CellGrid::default());
            a.build_with(&pos, &members, 3.0, 1, narrow, None);
            b.build_with(&pos, &members, 3.0, 1, narrow, Some(&pool));
            assert_eq!(a.is_dense(), !far);
            assert_eq!((a.lo, a.hi, &a.start), (b.lo, b.hi, &b.start));
            match (a.narrow_items(), b.narrow_items()) {
                (Some(na), Some(nb)) => {
                    assert!(narrow && !far);
                    assert_eq!((na.atoms, na.x, na.y, na.z), (nb.atoms, nb.x, nb.y, nb.z));
                }
                (None, None) => {
                    assert!(!narrow || far);
                    let (ra, rb) = (a.items(), b.items());
                    assert_eq!((ra.atoms, ra.x, ra.y, ra.z), (rb.atoms, rb.x, rb.y, rb.z));
                }
                _ => panic!("one build made single-precision copies, the other not"),
            }
        }
    }
}

#[test]
fn the_gathering_passes_give_the_scalar_passes_grid() {
    // A box of three different lengths, a member count that is not a multiple of eight, gaps
    // in the members, the top face.
    let mut pos: Vec<Vec3> = scatter(40_003, 5, 90.0)
        .into_iter()
        .map(|p| [p[0], 0.6 * p[1], 1.4 * p[2]])
        .collect();
    pos.push([90.0, 54.0, 126.0]);
    let members: Vec<u32> = (0..pos.len() as u32).filter(|i| i % 7 != 3).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for pl in [None, Some(&pool)] {
        // Without copies the passes are the scalar ones; with them, the AVX-512 ones where
        // the CPU has it.
        let (mut a, mut b) = (CellGrid::default(), CellGrid::default());
        a.build_with(&pos, &members, 3.0, 1, false, pl);
        b.build_with(&pos, &members, 3.0, 1, true, pl);
        assert!(a.is_dense() && b.narrow_items().is_some());
        assert_eq!((a.lo, a.hi, a.dims, &a.start), (b.lo, b.hi, b.dims, &b.start));
        let (ra, rb) = (a.items(), b.narrow_items().unwrap());
        assert_eq!(ra.atoms, rb.atoms);
        for t in 0..ra.atoms.len() {
            let p = [ra.x[t], ra.y[t], ra.z[t]];
            let want = [0, 1, 2].map(|k| (p[k] - a.lo[k]) as f32);
            assert_eq!([rb.x[t], rb.y[t], rb.z[t]], want, "member {t}");
        }
    }
}

#[test]
fn the_others_box_is_the_box_of_every_other_member() {
    // Members sharing the smallest or largest coordinate (multiplicity), a lone member, and
    // the scalar, gathered and parallel passes.
    let mut pos = scatter(20_011, 9, 60.0);
    pos[17] = [-80.0, 0.0, 2.0];
    pos[18] = [-80.0, 1.0, 3.0];
    pos[19] = [0.0, 95.0, 1.0];
    pos.push([5.0, 5.0, 40.0]);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let want_box = |ms: &[u32], p: Vec3, own: u32| {
        let others = ms.iter().filter(|&&k| k != own).map(|&k| pos[k as usize]);
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for q in others {
            for a in 0..3 {
                lo[a] = lo[a].min(q[a]);
                hi[a] = hi[a].max(q[a]);
            }
        }
        gap_to_box(p, lo, hi)
    };
    let n = pos.len() as u32;
    let some = (0..n)
        .filter(|&i| i % 3 != 1 || i < 40 || i == n - 1)
        .collect::<Vec<u32>>();
    for members in [some, vec![19]] {
        for (narrow, pl) in [(false, None), (true, None), (true, Some(&pool))] {
            let mut g = CellGrid::default();
            g.build_with(&pos, &members, 3.0, 1, narrow, pl);
            for &i in members.iter().filter(|&&i| i < 40 || i == n - 1) {
                let p = pos[i as usize];
                assert_eq!(g.others_distance(p), want_box(&members, p, i), "member {i}");
            }
            let far = [200.0, 0.0, 0.0];
            assert_eq!(g.box_distance(far), want_box(&members, far, u32::MAX));
        }
    }
    // Two members at the lowest x: each one's others' box still starts there.
    let mut g = CellGrid::default();
    g.build(&pos, &(0..n).collect::<Vec<u32>>(), 3.0);
    assert_eq!(g.others_distance(pos[17]), 0.0);
    assert!(g.others_distance(pos[n as usize - 1]) > 30.0);
    assert_eq!(CellGrid::default().others_distance([0.0; 3]), f64::INFINITY);
}

#[test]
fn huge_coordinates_and_one_cell_stay_correct() {
    // 1e300 saturates the hashed cell coordinates; the distance test still decides.
    let huge = vec![
        [1e300, 0.0, 0.0],
        [1e300, 1.0, 0.0],
        [-1e300, 0.0, 0.0],
        [0.0, 0.0, 0.0],
    ];
    let one_cell: Vec<Vec3> = (0..40).map(|i| [0.5 + 0.01 * i as f64, 0.5, 0.5]).collect();
    for pos in [huge, one_cell] {
        let members: Vec<u32> = (0..pos.len() as u32).collect();
        let mut g = CellGrid::default();
        g.build(&pos, &members, 2.0);
        assert_eq!(pairs(&g, &pos, &members, 2.0), brute(&pos, &members, 2.0));
    }
}
