"""A :class:`Simulation`: a world and what acts on it between rounds.

The engine's :class:`~previs.World` computes rounds; everything else that takes part in a run —
software components that set impulses on atoms (controllers, drivers), and observers that only
look (trajectory recorders, the live view, plots) — hooks in here, so the CLI, the viewer and user
scripts all drive a run the same way.

Order within one call of :meth:`Simulation.run`, for each round ``n`` that is due:
hooks whose ``every`` divides ``n`` run (controllers first, in the order added, then observers),
then the engine computes as many rounds as it can before the next hook is due, in one call (GIL
released). A hook that runs every 10 rounds therefore costs one Python call per 10 rounds.

A hook that raises stops the run with :class:`~previs.HookError` (for a controller,
:class:`~previs.ControllerError`) naming it and the round, the user's exception chained as its
cause; the world keeps the round it had reached, and observers with a ``flush`` method are flushed
first, so frames already written are kept.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ControllerError, HookError, ModelError
from .model import World

__all__ = ["Simulation", "Hook"]


@dataclass
class Hook:
    """``fn(sim)`` called at every round divisible by ``every`` (or, if ``rounds`` is given, at
    exactly those rounds); ``acts`` = it may set impulses or change bonds."""

    fn: Callable[[Simulation], object]
    every: int = 1
    acts: bool = False
    name: str = ""
    rounds: tuple[int, ...] | None = None

    def due(self, r: int) -> bool:
        return r in self.rounds if self.rounds is not None else r % self.every == 0

    def next_due(self, r: int) -> int | None:
        """The first round after ``r`` at which it is due (None: never again)."""
        if self.rounds is not None:
            later = [x for x in self.rounds if x > r]
            return min(later) if later else None
        return (r // self.every + 1) * self.every


def _user_frames(e: BaseException) -> str:
    """The traceback of ``e`` without the frames of previs itself: the part a user wrote."""
    tb = traceback.extract_tb(e.__traceback__)
    mine = [f for f in tb if "/previs/" not in f.filename.replace("\\", "/")] or tb[-1:]
    return "".join(traceback.format_list(mine)).rstrip()


class Simulation:
    """A :class:`~previs.World` with named components and hooks.

    ``names`` maps a component's name to its atoms' indices ``(k,)`` int64.
    ``timing``: wall seconds spent so far in ``"engine"`` (rounds) and ``"hooks"`` (Python).
    ``logs``: name -> ``(reading, kind)`` that trajectory writers log in every frame (contact
    forces, joint angles: :mod:`previs.control.contacts`, :mod:`previs.control.joints`).
    """

    def __init__(self, world: World, names: Mapping[str, np.ndarray] | None = None) -> None:
        self.world = world
        self.names = {k: np.asarray(v, np.int64) for k, v in (names or {}).items()}
        self.hooks: list[Hook] = []
        self.timing = {"engine": 0.0, "hooks": 0.0}
        self.logs: dict[str, tuple[Callable[[], Any], str]] = {}  # trajectory readings: (fn, kind)
        self._frame = None

    def atoms(self, component: str) -> np.ndarray:
        """The atom indices of a component, by name."""
        try:
            return self.names[component]
        except KeyError:
            known = ", ".join(sorted(self.names)) or "none"
            raise ModelError(f"no component named {component!r} (components: {known})") from None

    def add_hook(self, fn: Callable[[Simulation], object], every: int = 1, *, acts: bool = False,
                 name: str = "", rounds: Any = None) -> Hook:  # fmt: skip
        """Call ``fn(sim)`` before each round divisible by ``every`` (or at the given ``rounds``
        only); controllers pass ``acts=True`` and run before observers."""
        if int(every) < 1:
            raise ModelError(f"every must be >= 1, got {every}")
        at = None if rounds is None else tuple(sorted({int(x) for x in np.atleast_1d(rounds)}))
        h = Hook(fn, int(every), acts, name or getattr(fn, "__name__", type(fn).__name__), at)
        self.hooks.append(h)
        self.hooks.sort(key=lambda h: not h.acts)  # stable: controllers first, in order added
        return h

    def remove_hook(self, hook: Any) -> None:
        """Detach a hook (a :class:`Hook`, or the function or controller it calls)."""
        self.hooks = [h for h in self.hooks if h is not hook and h.fn is not hook]

    def add_controller(
        self,
        controller: Any,
        atoms: Any = None,
        *,
        every: int = 1,
        senses: Mapping[str, Any] | None = None,
        name: str = "",
    ):
        """Attach a software component that acts on ``atoms``; returns its
        :class:`~previs.control.Controller`.

        ``controller``: a callable ``fn(s)`` or an object with ``step(s)`` (and optionally
        ``reset(s)``, called before its first step and after :meth:`reset`), or a ready
        ``Controller``. ``atoms``: a component name, names, or atom indices it may push.
        ``every``: it runs at rounds divisible by ``every``. ``senses``: name -> sensor from
        :mod:`previs.control` (``Positions``, ``CentreOfMass``, ``Orientation``, ``Contacts``,
        ``BondStrain``, ...), read at each run as read-only arrays ``s[name]``.
        """
        from .control.controller import Controller

        c = controller
        if not isinstance(c, Controller):
            c = Controller(controller, atoms, every, senses, name)
        c.bind(self)
        self.add_hook(c, c.every, acts=True, name=c.name)
        return c

    # -- the state as hooks see it -------------------------------------------------------------
    def frame(self):
        """The world's state at the current round (:class:`~previs.control.Frame`), read lazily
        and shared by every hook due in this round."""
        from .control.sensors import Frame

        f = self._frame
        if f is None or f.round != self.world.round:
            f = self._frame = Frame(self)
        return f

    def invalidate(self) -> None:
        """Forget the shared frame: call after changing positions or velocities in a hook."""
        self._frame = None

    def set_velocities(self, atoms: Any, velocities: Any) -> None:
        """Set the velocities (K, 3) or (3,) of ``atoms`` (indices) now; other atoms keep theirs.

        Held atoms keep a velocity set this way through every later round: the kinematic drivers'
        way of moving them along a path."""
        v = self.world.velocities
        v[np.asarray(atoms, np.int64)] = velocities
        self.world.velocities = v
        self.invalidate()

    # -- running -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to round 0; controllers call their ``reset`` again before their next step."""
        self.world.reset()
        self.invalidate()
        for h in self.hooks:
            r = getattr(h.fn, "reset", None)
            if callable(r):
                r()

    def _fail(self, h: Hook, r: int, e: Exception) -> Exception:
        for o in self.hooks:
            flush = getattr(o.fn, "flush", None)
            if o is not h and callable(flush):
                try:
                    flush()
                except Exception:  # noqa: S110 - the first error is the one to report
                    pass
        kind = ControllerError if h.acts else HookError
        what = "controller" if h.acts else "hook"
        msg = f"{what} {h.name!r} raised {type(e).__name__} at round {r}: {e}\n{_user_frames(e)}"
        return kind(msg, name=h.name, round=r)

    def run(self, rounds: int) -> int:
        """Compute ``rounds`` rounds, calling the hooks that are due. Returns rounds done.

        Raises :class:`~previs.ControllerError` / :class:`~previs.HookError` if a hook raises
        (the world stays at the round where it did)."""
        w = self.world
        end = w.round + int(rounds)
        clock = time.perf_counter
        while w.round < end:
            r = w.round
            t0 = clock()
            for h in self.hooks:
                if h.due(r):
                    try:
                        h.fn(self)
                    except Exception as e:
                        self.timing["hooks"] += clock() - t0
                        raise self._fail(h, r, e) from e
            t1 = clock()
            nxt = min((x for h in self.hooks if (x := h.next_due(r)) is not None), default=end)
            w.step(min(nxt, end) - r)
            t2 = clock()
            self.timing["hooks"] += t1 - t0
            self.timing["engine"] += t2 - t1
        return int(rounds)
