"""Friction's cost, A/B in one run: each workload's rounds timed (bench/run.py's child: setup,
one warm-up round, ``--reps`` timed runs, the median) with friction off on a base build, with
friction off on this build, and with friction MU on every pair that may collide on this build,
in turn, ``--turns`` times; the medians over all the runs of each.

    .venv/bin/python bench/friction_ab.py --base DIR --workloads fluid-97336,paper-balls

``--base DIR``: a folder holding another build's ``previs`` package (for example the main
branch's wheel installed with ``pip install --no-deps --target DIR``), put first on the
children's ``PYTHONPATH``, timed with friction off and on too; without it only this build runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run as bench  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workloads", default="fluid-97336,paper-balls")
    ap.add_argument("--base", default=None, help="folder with the base build's previs package")
    ap.add_argument("--friction", type=float, default=0.5, metavar="MU")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--turns", type=int, default=3)
    args = ap.parse_args()
    configs = [
        ("this build, friction off", None, 0.0),
        (f"this build, friction {args.friction}", None, args.friction),
    ]
    if args.base:
        base = os.path.abspath(args.base)
        configs[:0] = [
            ("base build, friction off", base, 0.0),
            (f"base build, friction {args.friction}", base, args.friction),
        ]
    for name in args.workloads.split(","):
        times: dict[str, list[float]] = {c[0]: [] for c in configs}
        for _ in range(args.turns):
            for label, base, mu in configs:
                old = os.environ.get("PYTHONPATH")
                if base:
                    os.environ["PYTHONPATH"] = base + (os.pathsep + old if old else "")
                try:
                    r = bench.run_child(name, args.threads, args.reps, mu)
                finally:
                    if base:
                        os.environ.pop("PYTHONPATH") if old is None else os.environ.__setitem__(
                            "PYTHONPATH", old
                        )
                if "error" in r:
                    sys.exit(f"{name} ({label}): {r['error']}")
                times[label] += r["times_s"]
                rounds, threads = r["rounds"], r["threads"]
        med = {k: statistics.median(v) for k, v in times.items()}
        off = med[configs[-2][0]]
        print(
            f"{name} ({rounds} rounds, {threads} thread(s), median of {len(times[configs[0][0]])} runs each):"
        )
        for k, v in med.items():
            print(f"  {k:32s} {v:8.3f} s  {1e3 * v / rounds:8.3f} ms/round  x{v / off:.2f}")


if __name__ == "__main__":
    main()
