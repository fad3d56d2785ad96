"""Controllers: software components (a rule, a state machine, a neural net) that act on atoms.

A controller is plain Python — a callable ``fn(s)`` or an object with ``reset(s)`` and
``step(s)`` — attached to a :class:`~previs.Simulation` with the atoms it may act on, how often it
runs (every ``k`` rounds) and what it senses (a mapping of names to
:mod:`~previs.control.sensors`). Each time it runs it gets one :class:`Senses`: the round, the
read-only readings, and a zeroed impulse buffer ``s.impulse`` (K, 3) for its atoms. It returns
impulses — (3,) for all its atoms or (K, 3) — or writes them into ``s.impulse`` and returns None.
They are added to its atoms in that round only (``World.add_impulse``: velocity per round), so a
controller running every ``k`` rounds that means a steady push ``f`` per round returns ``k * f``
(the same momentum, given at once). Several controllers compose: their impulses add up.

Not here: the run loop and error reporting (:mod:`previs.simulation`), paths (:mod:`.drivers`),
bonds made and broken while running (:mod:`.grasp`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from .sensors import Frame, Sensor, frozen, resolve_atoms

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = ["Controller", "Senses"]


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
        senses: Mapping[str, Sensor] | None = None,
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
            if not isinstance(s, Sensor):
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
