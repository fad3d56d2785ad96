"""Improve the neural-net controller of the wheeled robot by random search over previs runs.

    python examples/train_mlp.py [--iterations 30] [--population 4] [--out scenes/robotics/steer_mlp.json]
                                 [--backend local|serial|ray] [--workers N] [--address HOST:PORT]

Each candidate net steers the robot from two starting headings (0.6 and -0.6 rad off the goal's
direction) on a held floor; its score is minus the closest it came to the goal, minus the rounds it
took (/ 500). Writes the best weights (JSON) and ``train_mlp.png``: best score per iteration.

An iteration's candidates x headings are independent previs runs: they go to a sweep backend
(``previs.sweep``: the local process pool by default, or Ray tasks) and run in parallel, and the
search gives the same weights, bit for bit, on every backend and worker count. Plain Ray tasks,
not Ray Tune: the (1 + lambda) strategy needs each iteration's best before it draws the next
candidates (step size by the 1/5 rule), which is one batch of tasks an iteration; Tune's
searchers and schedulers are other algorithms, and its trials, checkpoints and result folders
add a second run model beside the sweep's for no gain here.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from previs import sweep
from previs.control import robots
from previs.control.mlp import MLP, MLPSteering, random_search

ROOT = Path(__file__).resolve().parent.parent
CASES = [(0.6, (58.0, 17.0)), (-0.6, (58.0, 17.0))]  # (start yaw, goal); start at (12, 17)


def run(net: MLP, yaw: float, goal, rounds: int = 2400) -> tuple[float, int | None]:
    """One previs run: ``(closest distance to the goal, round of arrival or None)``."""
    sim = robots.wheeled_simulation("held", yaw=yaw)
    ctl = MLPSteering(net, goal)
    robots.attach_drive(sim, ctl)
    while sim.world.round < rounds and ctl.arrived is None:
        sim.run(200)
    return ctl.closest, ctl.arrived


def case_score(net: MLP, yaw: float, goal, rounds: int = 2400) -> float:
    """Minus the closest the net came to the goal from one heading, minus its rounds / 500."""
    closest, arrived = run(net, yaw, goal, rounds)
    return -(closest + (rounds if arrived is None else arrived) / 500)


def score(net: MLP, rounds: int = 2400) -> float:
    return sum(case_score(net, yaw, goal, rounds) for yaw, goal in CASES) / len(CASES)


def batch_scorer(backend, net: MLP, rounds: int):
    """Scores of a batch of weight vectors: every (candidate, heading) run at once on ``backend``."""

    def scores(points: list[np.ndarray]) -> list[float]:
        args = [(net.with_params(p), yaw, goal, rounds) for p in points for yaw, goal in CASES]
        runs = sweep.map_calls(backend, case_score, args)
        n = len(CASES)
        return [sum(runs[i * n : (i + 1) * n]) / n for i in range(len(points))]

    return scores


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--population", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=2400)
    ap.add_argument("--out", type=Path, default=ROOT / "scenes" / "robotics" / "steer_mlp.json")
    ap.add_argument("--plot", type=Path, default=ROOT / "examples" / "train_mlp.png")
    ap.add_argument("--start", type=Path, help="weights to start from (default: a small random net)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the search")
    ap.add_argument("--backend", default="local", help="where the runs go: local (default), serial, ray")
    ap.add_argument("--workers", type=int, help="runs at once (default: the cores)")
    ap.add_argument("--address", help="a Ray cluster to join (with --backend ray)")
    args = ap.parse_args(argv)

    net = MLP.load(args.start) if args.start else MLP((4, 4, 2), seed=0, scale=0.1)
    t0 = time.perf_counter()

    def log(it: int, best: float, sigma: float) -> None:
        dt = time.perf_counter() - t0
        print(f"iteration {it:3d}: best score {best:8.3f}  step {sigma:.3f}  ({dt:.0f} s)")

    backend = sweep.make(args.backend, args.workers, 1, address=args.address)
    try:
        scores = batch_scorer(backend, net, args.rounds)
        print(f"start: score {scores([net.params()])[0]:.3f} ({backend.name}, {backend.workers} workers)")
        best, history = random_search(
            None,
            net.params(),
            iterations=args.iterations,
            population=args.population,
            seed=args.seed,
            log=log,
            scores=scores,
        )
    finally:
        backend.close()
    net.with_params(best).save(args.out)
    print(f"best score {history[-1]:.3f} (start {history[0]:.3f}); weights in {args.out}")
    for yaw, goal in CASES:
        closest, arrived = run(net.with_params(best), yaw, goal, args.rounds)
        print(f"  from yaw {yaw:+.1f}: closest {closest:.1f}, arrived at round {arrived}")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(np.arange(len(history)), history, marker="o")
    ax.set_xlabel(f"iteration (each: {args.population} candidates x {len(CASES)} previs runs)")
    ax.set_ylabel("best score (higher is better)")
    ax.set_title("MLP steering the wheeled robot: random search")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"plot in {args.plot}")


if __name__ == "__main__":
    main()
