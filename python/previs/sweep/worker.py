"""One run of a sweep: the code every backend runs, in whatever process it runs.

:func:`run_one` sets the run's values in its scene, simulates it (controllers included), records
a frame every ``every`` rounds, measures, and returns the run's row. It never raises for the run's
own failures (a bad value, a runaway, a controller or measure that raises): those are a row with
``status = "failed"`` and ``error = "ErrorName: message"``, so one failing run costs only itself.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scene import Scene
from . import keys as K
from .measures import Measure, evaluate

__all__ = ["Task", "Call", "run_one"]


@dataclass
class Task:
    """Everything a run needs, picklable: the base scene (already loaded, on the driver), the
    dotted keys to set, frames ``every`` (None: the scene's), the measures, the engine threads,
    where to write its trajectory (None: none), import paths for the user's modules."""

    index: int
    key: str
    scene: Scene
    settings: dict[str, Any]
    every: int | None
    measures: list[Measure]
    threads: int = 1
    trajectory: str | None = None
    paths: tuple[str, ...] = ()


@dataclass
class Call:
    """A run that is a plain function call ``fn(*args)`` (a controller search's candidate): its row
    has the returned ``value``. ``fn`` must be picklable (a module's function)."""

    index: int
    key: str
    fn: Any
    args: tuple = ()


def _error(e: BaseException) -> str:
    msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


def run_one(task: Task | Call) -> dict[str, Any]:
    """The row of one run: ``index``, ``key``, ``status``, ``error``, ``rounds``, ``wall_s``,
    ``cpu_s`` (its process's CPU seconds: below ``wall_s`` when other processes had the cores),
    ``worker`` and one column per measure."""
    t0, c0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"index": task.index, "key": task.key, "status": "done", "error": ""}
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    if isinstance(task, Call):
        try:
            row["value"] = task.fn(*task.args)
        except Exception as e:
            row["status"], row["error"] = "failed", _error(e)
        row["wall_s"] = time.perf_counter() - t0
        return row
    for p in task.paths:
        if p not in sys.path:
            sys.path.insert(0, p)
    sim = None
    try:
        scene = K.apply(task.scene, task.settings)
        every = int(task.every or scene.record_every)
        sim = scene.simulation(threads=task.threads)
        writer = None
        if task.trajectory:
            from .. import scenefile
            from ..trajectory import TrajectoryWriter

            Path(task.trajectory).parent.mkdir(parents=True, exist_ok=True)
            writer = TrajectoryWriter(
                task.trajectory, sim.world, sim.names, scene_text=scenefile.dumps(scene)
            )
            sim.add_hook(writer.hook, every=every, name="trajectory")
        t, P = [], []

        def frame(s: Any) -> None:
            t.append(s.world.round)
            P.append(s.world.positions)

        sim.add_hook(frame, every=every, name="measures")
        try:
            sim.run(scene.rounds)
        finally:
            row["rounds"] = sim.world.round
            if writer is not None:
                if writer.last_round != sim.world.round:
                    writer.write()
                writer.close()
        if not t or t[-1] != sim.world.round:
            frame(sim)
        ctx = {"t": np.asarray(t, np.int64), "P": np.asarray(P), "names": sim.names, "sim": sim,
               "scene": scene, "values": dict(task.settings)}  # fmt: skip
        for m in task.measures:
            row.update(evaluate(m, ctx))
    except Exception as e:  # the run's own failure: a row, not the sweep's end
        row["status"], row["error"] = "failed", _error(e)
        row["traceback"] = "".join(traceback.format_exception(e))[-4000:]
        row.setdefault("rounds", sim.world.round if sim is not None else 0)
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0
    return row
