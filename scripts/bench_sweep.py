"""How much a sweep costs beyond its runs (docs/sweeps.md, "Speed"). Not a test: it prints figures.

    .venv/bin/python scripts/bench_sweep.py overhead [--runs 60]
    .venv/bin/python scripts/bench_sweep.py scaling [--runs 8] [--seconds 1]
    .venv/bin/python scripts/bench_sweep.py ray [--runs 8] [--seconds 1]

- ``overhead``: short runs (the paper's ring, 100 rounds) on a warm local pool of one worker: the
  wall time per run minus the run's own time (measured inside the worker), and the same through
  ``previs.sweep.run`` (expansion, a new pool from the running fork server, journal, table).
- ``scaling``: runs of about ``--seconds`` each (the balls on the surface, rounds calibrated here)
  on 1 worker and on 2; the ratio of the walls.
- ``ray``: the same sweep on a local Ray of 2 workers: Ray's start-up, then the sweep twice (its
  workers starting, then warm), beside the pool's.

Each prints the machine's load (``os.getloadavg``) before and after: other processes on these
cores change every figure.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from previs import sweep as S
from previs.sweep.worker import Task

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "scenes" / "paper" / "ring-inelastic.toml"
BALLS = ROOT / "scenes" / "paper" / "balls-on-surface.toml"


def load() -> str:
    return "load " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def overhead(args) -> None:
    sw = S.Sweep(scene=RING, seeds=S.Seeds(args.runs, {"ring.offset[0]": 0.001}), rounds=100,
                 measures=[{"use": "roundness", "atoms": "ring", "reduce": "max"}])  # fmt: skip
    specs = sw.runs()
    sc = sw.scenes[str(RING)]
    tasks = [Task(s.index, s.key, sc, s.settings, None, sw.measures) for s in specs]
    print(load())
    t0 = time.perf_counter()
    be = S.make("local", 1, 1)
    try:
        be.submit(tasks[0])
        list(be.results())
        print(f"pool start-up (fork server, imports, first run): {time.perf_counter() - t0:.2f} s")
        t0 = time.perf_counter()
        for t in tasks:
            be.submit(t)
        rows = list(be.results())
        wall = time.perf_counter() - t0
    finally:
        be.close()
    run = np.mean([r["wall_s"] for r in rows])
    print(f"warm pool, 1 worker, {len(rows)} runs: {wall / len(rows) * 1e3:.1f} ms a run, of which the run "
          f"{run * 1e3:.1f} ms: overhead {(wall / len(rows) - run) * 1e3:.1f} ms a run")  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        res = S.run(sw, d, workers=1, quiet=True, plot=False)
    run = np.mean([r["wall_s"] for r in res.rows])
    per = res.wall_s / len(res.rows)
    print(f"previs.sweep.run, a new pool, 1 worker: {per * 1e3:.1f} ms a run, of which the run "
          f"{run * 1e3:.1f} ms: overhead {(per - run) * 1e3:.1f} ms a run, its start, the journal and "
          "the table included")  # fmt: skip
    print(load())


def calibrated(seconds: float, runs: int) -> S.Sweep:
    sc = S.Sweep(scene=BALLS, rounds=500, every=100, measures=[{"use": "tilt", "surface": "surface"}])
    sim = sc.scenes[str(BALLS)].simulation(threads=1)
    t0 = time.perf_counter()
    sim.world.step(2000)
    rate = 2000 / (time.perf_counter() - t0)
    rounds = int(rate * seconds)
    seeds = S.Seeds(runs, {"ball_a.offset[0]": 1e-6})
    return S.Sweep(scene=BALLS, rounds=rounds, every=rounds // 10, seeds=seeds,
                   measures=[{"use": "tilt", "surface": "surface"}])  # fmt: skip


def scaling(args) -> None:
    print(load())
    sw = calibrated(args.seconds, args.runs)
    print(f"{args.runs} runs of {sw.rounds} rounds of the balls on the surface (~{args.seconds} s each)")
    walls = {}
    for w in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            res = S.run(sw, d, workers=w, quiet=True, plot=False)
        walls[w] = res.wall_s
        run = np.mean([r["wall_s"] for r in res.rows])
        cpu = np.mean([r["cpu_s"] for r in res.rows])
        busy = sum(r["wall_s"] for r in res.rows) / (w * res.wall_s)
        print(f"  {w} worker(s): {res.wall_s:.2f} s (a run {run:.2f} s in its worker, {cpu:.2f} s of CPU; "
              f"the workers busy {busy:.0%} of the wall)  {load()}")  # fmt: skip
    print(f"2 workers vs 1: {walls[1] / walls[2]:.2f}x")


def ray(args) -> None:
    import ray as ray_

    print(load())
    sw = calibrated(args.seconds, args.runs)
    with tempfile.TemporaryDirectory() as d:
        pool = S.run(sw, d, workers=2, quiet=True, plot=False)
    t0 = time.perf_counter()
    ray_.init(num_cpus=2, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False,
              configure_logging=False)  # fmt: skip
    start = time.perf_counter() - t0
    try:
        walls = []
        for _ in range(2):  # its workers start with the first sweep; the second finds them running
            with tempfile.TemporaryDirectory() as d:
                r = S.run(sw, d, backend="ray", workers=2, quiet=True, plot=False)
            walls.append(r.wall_s)
    finally:
        ray_.shutdown()
    same = [a["tilt"] for a in pool.rows] == [b["tilt"] for b in r.rows]
    print(f"local pool, 2 workers: {pool.wall_s:.2f} s (its start included); Ray's start-up (ray.init) "
          f"{start:.2f} s; then Ray, 2 workers: {walls[0]:.2f} s (its workers starting), {walls[1]:.2f} s "
          f"(warm); measures the same: {same}")  # fmt: skip
    print(load())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["overhead", "scaling", "ray"])
    ap.add_argument("--runs", type=int)
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    args.runs = args.runs or (60 if args.what == "overhead" else 8)
    globals()[args.what](args)


if __name__ == "__main__":
    main()
