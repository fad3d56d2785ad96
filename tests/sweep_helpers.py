"""User measures (``module:function``) for tests/test_sweep*.py: they run in the sweep's workers."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np


def height(P, names, component: str = "ring") -> float:
    """The component's centre height (y) at the last frame."""
    return float(P[-1][names[component]][:, 1].mean())


def energy(sim) -> float:
    """A measure of the simulation itself: its total energy at the end."""
    return float(sim.world.energy()["total"])


def kill_once(values, marker: str, key: str = "tau", at: float = 0.0) -> float:
    """Kill this worker (SIGKILL) the first time it runs the run whose ``key`` is ``at``."""
    if values.get(key) == at and not Path(marker).exists():
        Path(marker).write_text("killed once")
        os.kill(os.getpid(), signal.SIGKILL)
    return 1.0


def kill_always(values, key: str = "tau", at: float = 0.0) -> float:
    """Kill this worker whenever it runs the run whose ``key`` is ``at``."""
    if values.get(key) == at:
        os.kill(os.getpid(), signal.SIGKILL)
    return 1.0


def slow(t, seconds: float = 0.3) -> float:
    time.sleep(seconds)
    return float(np.asarray(t)[-1])


def fails(values, at: float = 0.0, key: str = "tau") -> float:
    if values.get(key) == at:
        raise ValueError(f"this measure refuses {key} = {at}")
    return 0.0


def bowl(x) -> float:
    """A score for the controller search's test: highest at (1, 1, 1)."""
    return -float(np.sum((np.asarray(x) - 1.0) ** 2))


def goal_x(sim) -> float:
    """The goal the scene's steering controller was made with (its first coordinate)."""
    for h in sim.hooks:
        goal = getattr(getattr(h.fn, "target", h.fn), "goal", None)
        if goal is not None:
            return float(np.asarray(goal)[0])
    return float("nan")
