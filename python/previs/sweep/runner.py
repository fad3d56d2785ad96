"""Running a sweep: its runs on a backend, the table as rows arrive, resuming, Ctrl-C.

:func:`run` is the one entry point (``previs sweep`` calls it): it expands the sweep, leaves out
the runs whose resume key is already in the output folder's journal (done or failed; ``lost``
ones, whose worker died, are tried again), sends the rest to the backend, appends each row to the
journal as it comes, shows a progress bar, and writes ``results.parquet`` / ``results.csv`` at the
end, also when interrupted (the finished rows are kept; a rerun goes on from them).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import backends as B
from .spec import RunSpec, Sweep, SweepError
from .table import Journal, need_pyarrow, write_table
from .worker import Task

__all__ = ["run", "Results"]


@dataclass
class Results:
    """What a sweep left: ``rows`` (every run's row, by run), the table's paths, how many ran now
    and were skipped, whether it was ``interrupted``, and the backend's ``startup_s``."""

    sweep: Sweep
    rows: list[dict[str, Any]]
    folder: Path
    ran: int = 0
    skipped: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    startup_s: float = 0.0
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def done(self) -> int:
        return sum(r["status"] == "done" for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r["status"] != "done" for r in self.rows)

    @property
    def table(self):
        """The table as a ``pyarrow.Table``."""
        import pyarrow.parquet

        return pyarrow.parquet.read_table(self.paths["parquet"])

    def measure_columns(self) -> list[str]:
        fixed = {"run", "scene", "seed", *self.sweep.seeds.jitter, *(a.name for a in self.sweep.axes)}
        from .table import TAIL

        cols: list[str] = []
        for r in self.rows:
            for k, v in r.items():
                if k not in fixed and k not in TAIL and k not in cols and isinstance(v, (int, float)):
                    cols.append(k)
        return cols


class _Progress:
    """Runs done, failed and the time left: a rich bar on a terminal, a line every 10 s otherwise."""

    def __init__(self, total: int, label: str, quiet: bool) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = self.last = time.perf_counter()
        self.quiet, self.bar = quiet, None
        if quiet or not sys.stderr.isatty() or not total:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("runs, [red]{task.fields[failed]} failed[/red], time left"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self.task = self.bar.add_task(label, total=total, failed=0)
        self.bar.start()

    def left(self) -> str:
        n = self.done + self.failed
        if not n:
            return "-"
        s = (time.perf_counter() - self.t0) / n * (self.total - n)
        return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"

    def update(self, ok: bool) -> None:
        self.done += ok
        self.failed += not ok
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done + self.failed, failed=self.failed)
        elif not self.quiet and (
            time.perf_counter() - self.last > 10 or self.done + self.failed == self.total
        ):
            self.last = time.perf_counter()
            print(f"  {self.done + self.failed}/{self.total} runs, {self.failed} failed, {self.left()} left",
                  file=sys.stderr, flush=True)  # fmt: skip

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _row(spec: RunSpec, sw: Sweep, out: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"run": spec.index, "scene": spec.scene}
    row.update(spec.point)
    row["seed"] = spec.seed
    for k in sw.seeds.jitter:
        row[k] = spec.settings[k]
    out = dict(out)
    out.pop("index", None)
    out.pop("traceback", None)
    row.update(out)
    return row


def first_columns(sw: Sweep) -> list[str]:
    return ["run", "scene", *(a.name for a in sw.axes), "seed", *sw.seeds.jitter]


def run(sweep: Sweep, out: str | Path, *, backend: str = "local", workers: int | None = None,
        threads: int = 1, retries: int = 1, address: str | None = None, keep_trajectories: bool = False,
        retry_failed: bool = False, quiet: bool = False, runtime_env: dict | None = None,
        plot: bool = True) -> Results:  # fmt: skip
    """Run ``sweep`` into the folder ``out`` and return its :class:`Results` (see the module)."""
    need_pyarrow()
    folder = Path(out)
    specs = sweep.runs()
    journal = Journal(folder)
    keep = {k: r for k, r in journal.rows.items() if r["status"] == "done" or
            (r["status"] == "failed" and not retry_failed)}  # fmt: skip
    todo = [s for s in specs if s.key not in keep]
    by_index = {s.index: s for s in specs}
    res = Results(sweep, [], folder, skipped=len(specs) - len(todo))
    paths = sweep.import_paths
    t0 = time.perf_counter()
    errors = folder / "errors.log"
    be = None
    progress = _Progress(len(todo), sweep.name or "sweep", quiet)
    try:
        if todo:
            be = B.make(backend, workers, threads, retries=retries, address=address, runtime_env=runtime_env)
            res.startup_s = getattr(be, "startup_s", 0.0)
            for s in todo:
                traj = str((folder / "trajectories" / f"{s.index:05d}-{s.key}.gsd").resolve()) \
                    if keep_trajectories else None  # fmt: skip
                be.submit(Task(s.index, s.key, sweep.scenes[s.scene], s.settings, sweep.every,
                               sweep.measures, threads, traj, paths))  # fmt: skip
            for out_row in be.results():
                spec = by_index[out_row["index"]]
                if "traceback" in out_row:
                    with errors.open("a", encoding="utf-8") as f:
                        f.write(f"== {spec.label()}\n{out_row['traceback']}\n")
                row = _row(spec, sweep, out_row)
                journal.add(row)
                res.ran += 1
                progress.update(row["status"] == "done")
    except KeyboardInterrupt:
        res.interrupted = True
    finally:
        progress.stop()
        if be is not None:
            be.close()
        journal.close()
        spec_of = {s.key: s for s in specs}
        rows = [dict(r, run=spec_of[r["key"]].index) for r in journal.rows.values() if r["key"] in spec_of]
        res.rows = sorted(rows, key=lambda r: r["run"])
        res.wall_s = time.perf_counter() - t0
        if res.rows:
            pq, csv = write_table(res.rows, folder, first_columns(sweep))
            res.paths = {"parquet": pq, "csv": csv}
    if plot and res.rows and not res.interrupted:
        from .plot import plot_measures

        res.paths.update(plot_measures(res))
    return res


def summary(res: Results) -> list[dict[str, Any]]:
    """Per combination of swept values (over its seeds), per measure: count, median, mean, min,
    max of the finite values; ``runs`` and ``failed`` of the combination."""
    import numpy as np

    groups: dict[tuple, list[dict[str, Any]]] = {}
    names = ["scene", *(a.name for a in res.sweep.axes)]
    for r in res.rows:
        groups.setdefault(tuple(_hashable(r.get(n)) for n in names), []).append(r)
    out = []
    cols = res.measure_columns()
    for g, rows in groups.items():
        e: dict[str, Any] = dict(zip(names, g))
        e["runs"] = len(rows)
        e["failed"] = sum(r["status"] != "done" for r in rows)
        for c in cols:
            v = np.array([r.get(c, math.nan) for r in rows if r["status"] == "done"], float)
            v = v[np.isfinite(v)]
            e[c] = {"n": len(v), "median": float(np.median(v)) if len(v) else math.nan,
                    "mean": float(v.mean()) if len(v) else math.nan,
                    "min": float(v.min()) if len(v) else math.nan,
                    "max": float(v.max()) if len(v) else math.nan}  # fmt: skip
        out.append(e)
    return out


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


__all__ += ["summary", "SweepError"]
