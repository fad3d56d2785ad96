"""A :class:`Simulation`: a world and what acts on it between rounds.

The engine's :class:`~previs.World` computes rounds; everything else that takes part in a run —
software components that set impulses on atoms (controllers, drivers), and observers that only
look (trajectory recorders, the live view, plots) — hooks in here, so the CLI, the viewer and user
scripts all drive a run the same way.

Order within one call of :meth:`Simulation.run`, for each round ``n`` that is due:
hooks whose ``every`` divides ``n`` run (controllers first, then observers), then the engine
computes as many rounds as it can before the next hook is due, in one call (GIL released).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .model import World

__all__ = ["Simulation", "Hook"]


@dataclass
class Hook:
    """``fn(sim)`` called at every round divisible by ``every``; ``acts`` = it may set impulses."""

    fn: Callable[[Simulation], object]
    every: int = 1
    acts: bool = False
    name: str = ""


class Simulation:
    """A :class:`~previs.World` with named components and hooks.

    ``names`` maps a component's name to its atoms' indices ``(k,)`` int64.
    """

    def __init__(self, world: World, names: Mapping[str, np.ndarray] | None = None) -> None:
        self.world = world
        self.names = {k: np.asarray(v, np.int64) for k, v in (names or {}).items()}
        self.hooks: list[Hook] = []

    def atoms(self, component: str) -> np.ndarray:
        """The atom indices of a component, by name."""
        try:
            return self.names[component]
        except KeyError:
            known = ", ".join(sorted(self.names)) or "none"
            raise ModelError(f"no component named {component!r} (components: {known})") from None

    def add_hook(self, fn: Callable[[Simulation], object], every: int = 1, *, acts: bool = False,
                 name: str = "") -> Hook:  # fmt: skip
        """Call ``fn(sim)`` before each round divisible by ``every``; controllers pass ``acts=True``
        and run before observers."""
        if int(every) < 1:
            raise ModelError(f"every must be >= 1, got {every}")
        h = Hook(fn, int(every), acts, name or getattr(fn, "__name__", type(fn).__name__))
        self.hooks.append(h)
        self.hooks.sort(key=lambda h: not h.acts)  # stable: controllers first, in order added
        return h

    def run(self, rounds: int) -> int:
        """Compute ``rounds`` rounds, calling the hooks that are due. Returns rounds done."""
        w = self.world
        end = w.round + int(rounds)
        while w.round < end:
            r = w.round
            for h in self.hooks:
                if r % h.every == 0:
                    h.fn(self)
            nxt = min((r // h.every + 1) * h.every for h in self.hooks) if self.hooks else end
            w.step(min(nxt, end) - r)
        return int(rounds)
