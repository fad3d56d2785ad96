"""Bonds made and broken while running: grip, release, weld, tear; and scene events.

Grasping by bonding: a gripper holds an object by new bonds between its atoms and the object's
(desired distance = their distance at the moment of gripping), so the object hangs from it and
keeps its own dynamics (a thread still sags and swings). Every change takes effect from the next
round (``World.set_bonds``). Events (:class:`At`, :class:`When`) run an action at a round or when
a condition on the state first holds, for scene files and scripts alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from .sensors import resolve_atoms

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = ["pairs_within", "Grip", "GripEvents", "weld", "Tear", "At", "When"]


def pairs_within(sim: Simulation, a: Any, b: Any, reach: float = 2.0) -> np.ndarray:
    """(P, 2) int64 pairs ``(i in a, k in b)`` whose centres are closer than ``reach`` now."""
    ia, ib = resolve_atoms(sim, a), resolve_atoms(sim, b)
    p = sim.world.positions
    d = np.linalg.norm(p[ia][:, None, :] - p[ib][None, :, :], axis=2)
    i, k = np.nonzero((d < reach) & (ia[:, None] != ib[None, :]))
    return np.stack([ia[i], ib[k]], axis=1).astype(np.int64)


def _pairs_key(pairs: np.ndarray) -> set:
    return {tuple(sorted(p)) for p in np.asarray(pairs).tolist()}


class Grip:
    """A grip of ``gripper`` atoms on ``obj`` atoms (names or indices), by bonds.

    ``close()`` bonds every gripper atom to every object atom within ``reach`` (pairs already bonded
    are left alone) and returns how many bonds it made; ``open()`` removes them. ``bonds``: (P, 2)
    the grip's bonds now; ``closed``: whether it holds anything.
    """

    def __init__(self, sim: Simulation, gripper: Any, obj: Any, reach: float = 2.2) -> None:
        self.sim, self.gripper, self.obj, self.reach = sim, gripper, obj, float(reach)
        self.bonds = np.zeros((0, 2), np.int64)

    @property
    def closed(self) -> bool:
        return len(self.bonds) > 0

    def close(self) -> int:
        new = pairs_within(self.sim, self.gripper, self.obj, self.reach)
        have = _pairs_key(self.sim.world.bonds)
        new = np.array([p for p in new.tolist() if tuple(sorted(p)) not in have], np.int64).reshape(-1, 2)
        if len(new):
            self.sim.world.add_bonds(new)
            self.bonds = np.vstack([self.bonds, new])
        return len(new)

    def open(self) -> int:
        if not len(self.bonds):
            return 0
        n = self.sim.world.remove_bonds(self.bonds)
        self.bonds = np.zeros((0, 2), np.int64)
        return n


def weld(sim: Simulation, a: Any, b: Any, reach: float = 2.2) -> np.ndarray:
    """Bond every atom of ``a`` to every atom of ``b`` within ``reach`` now, for good; returns the
    (P, 2) bonds made (a :class:`Tear` may still break them)."""
    new = pairs_within(sim, a, b, reach)
    if len(new):
        sim.world.add_bonds(new)
    return new


class Tear:
    """A hook that breaks bonds stretched past ``limit`` times their desired distance.

    ``between``: None for every bond, or ``(a, b)`` for bonds with one atom in ``a`` and the other
    in ``b`` (a weld, a grip). Attach with ``sim.add_hook(tear, every=k, acts=True)`` or
    :func:`previs.control.tear`. ``torn``: list of ``(round, i, k)`` bonds broken so far.
    """

    def __init__(self, limit: float = 1.5, between: tuple[Any, Any] | None = None) -> None:
        if limit <= 1:
            raise ModelError(f"a tear limit must exceed 1 (times the desired distance), got {limit}")
        self.limit, self.between = float(limit), between
        self.torn: list[tuple[int, int, int]] = []
        self._masks: list[np.ndarray] | None = None

    def __call__(self, sim: Simulation) -> None:
        w = sim.world
        if self.between is not None and self._masks is None:
            n = w.model.n_atoms
            self._masks = [np.zeros(n, bool), np.zeros(n, bool)]
            for m, x in zip(self._masks, self.between):
                m[resolve_atoms(sim, x)] = True
        b, r = w.bonds, w.desired
        p = sim.frame().positions
        far = np.linalg.norm(p[b[:, 1]] - p[b[:, 0]], axis=1) > self.limit * np.maximum(r, 1e-12)
        if self._masks is not None:
            ma, mb = self._masks
            far &= (ma[b[:, 0]] & mb[b[:, 1]]) | (mb[b[:, 0]] & ma[b[:, 1]])
        if far.any():
            self.torn += [(w.round, int(i), int(k)) for i, k in b[far]]
            w.set_bonds(b[~far], r[~far])


class At:
    """Run ``action(sim)`` once, at ``round``: ``sim.add_hook(At(500, fn), acts=True,
    rounds=[500])``, or :func:`previs.control.at`."""

    def __init__(self, round: int, action: Callable[[Simulation], Any]) -> None:
        self.round, self.action = int(round), action

    def __call__(self, sim: Simulation) -> None:
        if sim.world.round == self.round:
            self.action(sim)


class When:
    """Run ``action(sim)`` the first time ``condition(sim)`` is true (checked every ``every``
    rounds where attached); with ``once=False``, each time it becomes true again. ``fired``: rounds
    at which it ran."""

    def __init__(self, condition: Callable[[Simulation], bool], action: Callable[[Simulation], Any],
                 once: bool = True) -> None:  # fmt: skip
        self.condition, self.action, self.once = condition, action, once
        self.fired: list[int] = []
        self._was = False

    def reset(self) -> None:
        self.fired, self._was = [], False

    def __call__(self, sim: Simulation) -> None:
        if self.once and self.fired:
            return
        now = bool(self.condition(sim))
        if now and not self._was:
            self.fired.append(sim.world.round)
            self.action(sim)
        self._was = now


class GripEvents:
    """Scene events for a grip, usable from a scene file's ``[[controller]]`` table::

        [[controller]]
        object = "previs.control.grasp:GripEvents"
        params = { gripper = "hand", obj = "cable", at = 200, release = 1500, reach = 2.2, tear = 3.0 }

    Bonds ``gripper`` to ``obj`` (names) at round ``at``, removes those bonds at ``release``
    (None: never), and, with ``tear``, breaks any of them stretched past ``tear`` x its desired
    distance (checked every ``every`` rounds). ``grip``: the :class:`Grip`; ``made``: bonds made.
    """

    def __init__(self, gripper: str, obj: str, at: int = 0, release: int | None = None,
                 reach: float = 2.2, tear: float | None = None) -> None:  # fmt: skip
        self.gripper, self.obj, self.at, self.release = gripper, obj, int(at), release
        self.reach, self.tear = reach, tear
        self.made = 0

    def attach(self, sim: Simulation, every: int = 10) -> None:
        self.grip = Grip(sim, self.gripper, self.obj, self.reach)

        def close(sim: Simulation) -> None:
            self.made = self.grip.close()

        sim.add_hook(At(self.at, close), acts=True, rounds=[self.at], name=f"grip {self.gripper}")
        if self.release is not None:
            sim.add_hook(At(self.release, lambda sim: self.grip.open()), acts=True, rounds=[self.release],
                         name=f"release {self.gripper}")  # fmt: skip
        if self.tear is not None:
            sim.add_hook(Tear(self.tear, (self.gripper, self.obj)), every, acts=True, name="tear")
