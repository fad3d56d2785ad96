"""``previs sweep SWEEP [--out DIR] [--backend local|serial|ray] [--workers N] [--threads T] ...``:
many runs of a scene (``docs/sweeps.md``): the table in ``--out`` (Parquet and CSV), a plot per
measure, and a summary of each measure per setting printed at the end.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["register", "cmd_sweep"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a scene over swept values and seeds; one table of measures")
    p.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    p.add_argument("sweep", help="sweep file (TOML, docs/sweeps.md)")
    p.add_argument("--out", help="folder for the table and plots (default: runs/sweeps/<sweep name>)")
    p.add_argument("--backend", default="local", help="local (a process pool; default), serial, or ray")
    p.add_argument("--workers", type=int, help="runs at once (default: the cores / --threads)")
    p.add_argument("--threads", type=int, default=1, help="engine threads per run (default 1)")
    p.add_argument("--address", help="Ray cluster to join (HOST:PORT, ray://HOST:PORT or auto)")
    p.add_argument(
        "--retries", type=int, default=1, help="tries again of a run whose worker died (default 1)"
    )
    p.add_argument("--keep-trajectories", action="store_true", help="write each run's GSD trajectory")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs that failed before")
    p.add_argument("--working-dir", help="Ray: ship this folder to the cluster's workers (your modules)")
    p.add_argument("--no-plot", action="store_true", help="no summary plots")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def _fmt(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.4g}"


def cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep as S

    sw = S.load(args.sweep)
    out = Path(args.out) if args.out else Path("runs") / "sweeps" / (sw.name or Path(args.sweep).stem)
    env = {"working_dir": args.working_dir} if args.working_dir else None
    res = S.run(sw, out, backend=args.backend, workers=args.workers, threads=args.threads,
                retries=args.retries, address=args.address, keep_trajectories=args.keep_trajectories,
                retry_failed=args.retry_failed, quiet=args.quiet, runtime_env=env,
                plot=not args.no_plot)  # fmt: skip
    cols = res.measure_columns()
    axes = ["scene", *(a.name for a in sw.axes)]
    print(f"sweep       {sw.name} ({args.sweep}): {len(res.rows)} runs in the table")
    print(
        f"this time   {res.ran} ran, {res.skipped} already in the table, {res.wall_s:.1f} s ({args.backend})"
    )
    print(f"status      {res.done} done, {res.failed} failed or lost")
    for row in S.summary(res):
        head = ", ".join(f"{k}={row[k]}" for k in axes if len(sw.scenes) > 1 or k != "scene") or "all runs"
        print(f"  {head}: {row['runs']} runs, {row['failed']} failed")
        for c in cols:
            s = row[c]
            print(f"    {c:<28} median {_fmt(s['median']):>9}  mean {_fmt(s['mean']):>9}  "
                  f"[{_fmt(s['min'])} .. {_fmt(s['max'])}]  ({s['n']} finite)")  # fmt: skip
    for r in res.rows:
        if r["status"] != "done":
            print(f"  run {r['run']} {r['status']}: {r['error']}", file=sys.stderr)
    for k, p in res.paths.items():
        if not k.startswith("plot:"):
            print(f"table       {p}")
    plots = [p for k, p in res.paths.items() if k.startswith("plot:")]
    if plots:
        print(f"plots       {len(plots)} in {plots[0].parent}")
    if res.interrupted:
        print(f"previs: interrupted; the table keeps the {len(res.rows)} finished runs (run again to go on)",
              file=sys.stderr)  # fmt: skip
        return 130
    return 0
