//! The neighbour search timed on its own, for changes of a few percent that whole rounds on a
//! shared machine cannot resolve. Run the old and the new build of this
//! example in turn, several times, and compare minima:
//!
//!     cargo run --release --example build_time -- fill 97336    # list builds, one thread
//!     cargo run --release --example build_time -- grid 1000000  # grid builds, two threads
//!     cargo run --release --example build_time -- far           # far atoms off and on
//!
//! `THREADS=k` sets the threads of `fill` (1 by default) and `grid` (2). `fill` times the lists
//! found atom by atom and a cell at a time in turn, after checking that they are the same
//! (`ONLY=atom` or `ONLY=cell`: one of them, for a profiler).
//! `pair N` times a list build alone, two at once on two threads (each its own), and one on a
//! pool of two: what the second core gives, and what a pooled build makes of it.
//!
//! `fill` and `grid` use the benchmark's `fluid-N` after 30 rounds; `far` times paper-ring's and
//! paper-balls' models with far atoms off and on in one process (all from
//! `previs_core::workloads`, as the benchmark builds them).

use std::time::Instant;

use previs_core::cells::CellGrid;
use previs_core::workloads;
use previs_core::{Model, Neighbours, Vec3, World};

/// The benchmark's fluid of about `n` atoms (`workloads::fluid`) after 30 rounds, and its model.
fn fluid(n: usize) -> (Model, Vec<Vec3>) {
    let side = (n as f64).cbrt().round() as usize;
    let m = Model::new(&workloads::fluid(side).spec).expect("a valid fluid");
    let mut w = World::new(m.clone(), Some(1));
    w.step(30).expect("a sound fluid");
    let pos = w.positions().to_vec();
    (m, pos)
}

/// Median and minimum of `reps` timings of `f`, in seconds.
fn time(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let mut ts: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    ts.sort_by(f64::total_cmp);
    (ts[reps / 2], ts[0])
}

/// `THREADS` from the environment (`default` if unset), and a pool of that many (none for one).
fn threads(default: usize) -> (usize, Option<rayon::ThreadPool>) {
    let t = std::env::var("THREADS").map_or(default, |s| s.parse().expect("THREADS: a number"));
    let pool = (t > 1).then(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .expect("a pool")
    });
    (t, pool)
}

/// List builds of the fluid, atom by atom and a cell at a time in turn (the same lists, checked).
fn fill(n: usize) {
    let (m, pos) = fluid(n);
    let vel = vec![[0.0; 3]; pos.len()];
    let mut nb = [Neighbours::new(&m, 1.0), Neighbours::new(&m, 1.0)];
    nb[0].set_cell_scan(false);
    for b in nb.iter_mut() {
        b.rebuild(&m, &pos, &vel, None, true);
    }
    for i in 0..pos.len() {
        assert_eq!(nb[0].partners(i), nb[1].partners(i), "atom {i}");
    }
    let (threads, pool) = threads(1);
    // `ONLY=atom` or `ONLY=cell` times one of the two (for a profiler).
    let only = std::env::var("ONLY").ok();
    let per = 1e9 / pos.len() as f64;
    for _ in 0..3 {
        let [a, c] = [0, 1].map(|k| match only.as_deref() {
            Some(o) if o != ["atom", "cell"][k] => (f64::NAN, f64::NAN),
            _ => time(21, || nb[k].rebuild(&m, &pos, &vel, pool.as_ref(), true)),
        });
        println!(
            "fill {}: list build on {threads} thread(s), ns an atom, median (min): atom by atom {:.1} ({:.1}), a cell at a time {:.1} ({:.1})",
            pos.len(),
            a.0 * per,
            a.1 * per,
            c.0 * per,
            c.1 * per
        );
    }
}

/// One thread's list build alone, two at once, and one build on a pool of two.
fn pair(n: usize) {
    let (m, pos) = fluid(n);
    let vel = vec![[0.0; 3]; pos.len()];
    let run = |m: &previs_core::Model, pos: &[previs_core::Vec3]| {
        let mut nb = Neighbours::new(m, 1.0);
        time(21, || nb.rebuild(m, pos, &vel, None, true)).1 * 1e9 / pos.len() as f64
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for _ in 0..3 {
        let alone = run(&m, &pos);
        let (m2, p2) = (m.clone(), pos.clone());
        let both = std::thread::scope(|s| {
            let h = s.spawn(|| run(&m2, &p2));
            let a = run(&m, &pos);
            (a, h.join().unwrap())
        });
        let mut nb = Neighbours::new(&m, 1.0);
        let pooled = time(21, || nb.rebuild(&m, &pos, &vel, Some(&pool), true)).1 * 1e9 / pos.len() as f64;
        println!("pair {}: min ns an atom alone {alone:.1}, two at once {:.1} and {:.1}, pooled on two {pooled:.1}", pos.len(), both.0, both.1);
    }
}

fn grid(n: usize) {
    let (_, pos) = fluid(n);
    let members: Vec<u32> = (0..pos.len() as u32).collect();
    let (threads, pool) = threads(2);
    let mut g = CellGrid::default();
    let (med, min) = time(41, || g.build_with(&pos, &members, 3.0, 1, true, pool.as_ref()));
    println!(
        "grid {}: grid build on {threads} thread(s), median {:.2} ms, min {:.2}",
        pos.len(),
        med * 1e3,
        min * 1e3
    );
}

fn far() {
    for w in [workloads::paper_ring(), workloads::paper_balls()] {
        let (name, m) = (w.name, Model::new(&w.spec).expect("a valid workload"));
        let mut got = [vec![], vec![]];
        let mut rebuilds = [0; 2];
        for _ in 0..15 {
            for (k, on) in [(0, false), (1, true)] {
                let mut w = World::new(m.clone(), Some(1));
                w.set_far_atoms(on);
                w.step(1).expect("a sound model");
                let t = Instant::now();
                w.step(4000).expect("a sound model");
                got[k].push(t.elapsed().as_secs_f64() / 4000.0 * 1e9);
                rebuilds[k] = w.neighbours().rebuilds;
            }
        }
        for g in got.iter_mut() {
            g.sort_by(f64::total_cmp);
        }
        println!(
            "{name}: far atoms off / on: {} / {} rebuilds, ns a round median {:.0} / {:.0}, min {:.0} / {:.0}",
            rebuilds[0], rebuilds[1], got[0][7], got[1][7], got[0][0], got[1][0]
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n = |d: usize| args.get(1).map_or(d, |s| s.parse().expect("a number of atoms"));
    match args.first().map(String::as_str) {
        Some("fill") => fill(n(97_336)),
        Some("grid") => grid(n(1_000_000)),
        Some("far") => far(),
        Some("pair") => pair(n(97_336)),
        _ => eprintln!("usage: build_time fill [N] | grid [N] | far | pair [N]"),
    }
}
