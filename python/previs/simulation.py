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

__all__ = ["Simulation", "Hook", "Frame", "Senses", "Controller", "frozen", "resolve_atoms"]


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
        self._frame: Frame | None = None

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


# ------------------------------------------------------------------------------------------
# What a controller sees and how it is called (named for users in previs.control)
# ------------------------------------------------------------------------------------------


def frozen(a: Any) -> np.ndarray:
    """``a`` as an array that cannot be written (a view, not a copy, where it already is one)."""
    a = np.asarray(a)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


def resolve_atoms(sim: Simulation, of: Any) -> np.ndarray:
    """A component name, a list of names, ``(name, local indices)`` (atoms of one component, by
    their index in it: ``("thread", [0, -1])`` for its ends), or atom indices -> (K,) int64."""
    if isinstance(of, str):
        return sim.atoms(of)
    if isinstance(of, tuple) and len(of) == 2 and isinstance(of[0], str):
        comp = sim.atoms(of[0])
        local = np.atleast_1d(np.asarray(of[1], np.int64))
        bad = (local < -len(comp)) | (local >= len(comp))
        if bad.any():
            raise ModelError(f"{of[0]!r} has {len(comp)} atoms; there is no atom {int(local[bad][0])} in it")
        return comp[local]
    if isinstance(of, (list, tuple)) and of and all(isinstance(x, str) for x in of):
        return np.concatenate([sim.atoms(x) for x in of])
    idx = np.atleast_1d(np.asarray(of))
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise ModelError(f"atoms must be a component name or integer indices, got dtype {idx.dtype}")
    idx = idx.astype(np.int64)
    n = sim.world.model.n_atoms
    bad = (idx < 0) | (idx >= n)
    if bad.any():
        raise ModelError(f"atoms names atom {int(idx[bad][0])}, but the model has {n} atoms (0..{n})")
    return idx


class Frame:
    """The world's state at one round, read lazily and at most once.

    ``positions``, ``velocities``: (N, 3) float64, read-only; ``contacts``: (P, 2) int64 pairs
    ``i < k`` colliding now, read-only. ``round``: the round they belong to.
    """

    def __init__(self, sim: Simulation) -> None:
        self._sim = sim
        self.round = sim.world.round
        self._pos: np.ndarray | None = None
        self._vel: np.ndarray | None = None
        self._contacts: np.ndarray | None = None

    @property
    def positions(self) -> np.ndarray:
        if self._pos is None:
            self._pos = frozen(self._sim.world.positions)
        return self._pos

    @property
    def velocities(self) -> np.ndarray:
        if self._vel is None:
            self._vel = frozen(self._sim.world.velocities)
        return self._vel

    @property
    def contacts(self) -> np.ndarray:
        if self._contacts is None:
            self._contacts = frozen(self._sim.world.contacts())
        return self._contacts


class Senses(Mapping):
    """What one controller gets each time it runs.

    ``round``: the round about to be computed; ``every``: the controller's period in rounds;
    ``readings``: name -> read-only array (also as
    ``s[name]`` and ``s.name``); ``impulse``: (K, 3) float64 zeros to write into; ``atoms``: (K,)
    the atoms it acts on (read-only); ``frame``: the shared :class:`~previs.control.Frame`;
    ``sim``: the simulation (for actions other than impulses, such as bonds: see
    :mod:`previs.control.grasp`).
    """

    def __init__(self, sim: Simulation, frame: Frame, atoms: np.ndarray, readings: dict) -> None:
        self.sim = sim
        self.frame = frame
        self.round = frame.round
        self.atoms = atoms
        self.readings = readings
        self.impulse = np.zeros((len(atoms), 3))
        self.every = 1

    def __getitem__(self, key: str) -> np.ndarray:
        return self.readings[key]

    def __iter__(self):
        return iter(self.readings)

    def __len__(self) -> int:
        return len(self.readings)

    def __getattr__(self, key: str) -> np.ndarray:
        try:
            return self.__dict__["readings"][key]
        except KeyError:
            raise AttributeError(f"no reading named {key!r} (readings: {', '.join(self.readings)})") from None


class Controller:
    """A software component attached to a simulation; made by
    :meth:`previs.Simulation.add_controller`, which documents the arguments.

    ``calls``: how many times it ran; ``seconds``: wall time spent in it (sensing included).
    """

    def __init__(
        self,
        fn: Any,
        atoms: Any = None,
        every: int = 1,
        senses: Mapping[str, Any] | None = None,
        name: str = "",
    ) -> None:
        self.target = fn
        if hasattr(fn, "step"):
            self._step = fn.step
            self._reset = getattr(fn, "reset", None)
        elif callable(fn):
            self._step, self._reset = fn, None
        else:
            raise ModelError(f"a controller must be callable or have a step method, got {type(fn).__name__}")
        self.of = atoms
        self.every = int(every)
        if self.every < 1:
            raise ModelError(f"every must be >= 1, got {every}")
        self.sensors = dict(senses or {})
        for k, s in self.sensors.items():
            if not (callable(getattr(s, "bind", None)) and callable(getattr(s, "read", None))):
                raise ModelError(f"sense {k!r} must be a previs.control sensor, got {type(s).__name__}")
        self.name = name or getattr(fn, "__name__", None) or type(fn).__name__
        self.atoms = frozen(np.zeros(0, np.int64))
        self.calls = 0
        self.seconds = 0.0
        self._fresh = True

    def bind(self, sim: Simulation) -> None:
        """Resolve names to atoms and bind the sensors (at the world's current round)."""
        if self.of is not None:
            self.atoms = frozen(resolve_atoms(sim, self.of))
        for s in self.sensors.values():
            s.bind(sim)

    def reset(self) -> None:
        """Make the next run call the target's ``reset`` first (done by ``Simulation.reset``)."""
        self._fresh = True

    def __call__(self, sim: Simulation) -> None:
        frame = sim.frame()
        s = Senses(sim, frame, self.atoms, {k: v.read(frame) for k, v in self.sensors.items()})
        s.every = self.every
        if self._fresh:
            self._fresh = False
            if self._reset is not None:
                self._reset(s)
        out = self._step(s)
        self.calls += 1
        j = s.impulse if out is None else np.asarray(out, dtype=float)
        if out is None and not j.any():
            return
        k = len(self.atoms)
        if j.shape not in ((3,), (k, 3)):
            raise ModelError(
                f"returned impulses of shape {j.shape}; expected (3,) or ({k}, 3) for its {k} atoms"
            )
        if k == 0:
            raise ModelError("returned impulses but was attached to no atoms (pass atoms=...)")
        if not np.isfinite(j).all():
            raise ModelError("returned impulses that are not finite")
        sim.world.add_impulse(self.atoms, j)

    def __repr__(self) -> str:
        return f"Controller({self.name!r}, {len(self.atoms)} atoms, every={self.every})"
