"""Kinematic drivers: atoms that follow a prescribed path (a gripper's fingers, a robot's base).

A path is any function of the round ``n`` returning (3,) or (K, 3): a :class:`Keyframes`
interpolation, or user code. A :class:`Driver` is a controller that moves its atoms so that their
positions at the next call hit the path — the paper's external forces "forcing the atoms to move
into desired direction". Two ways:

- ``"hold"`` (exact, for held atoms: ``Model(held=...)``): a held atom's velocity never changes from
  impulses, so the driver sets ``v = (path(n + k) - c(n)) / (k tau)`` and the atoms reach the path
  exactly every ``k`` rounds, moving in straight lines between, whatever pushes on them.
- ``"impulse"`` (for free atoms): the impulse ``(path(n + k) - c(n)) / (k tau) - v(n)``, which sets
  the velocity the path needs, to which the round's bond and collision forces still add.
  With ``max_force`` it is bounded (:mod:`.motors`): each atom heads for the path no faster than
  the limit can stop it (``sqrt(a |e| / tau)`` toward it, ``a = max_force / K`` a round, ``e``
  its distance from the path; plus the path's own velocity), the impulses are scaled down
  together so the sum of their sizes is at most ``max_force`` per round, and what blocks the path
  stops the atoms.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import ModelError
from .controller import Senses

__all__ = ["Keyframes", "Driver"]


class Keyframes:
    """A path through keyframes: ``Keyframes(rounds, points, interp)``; call it with a round.

    ``rounds``: (T,) increasing rounds; ``points``: (T, 3) or (T, K, 3) values there.
    ``interp``: ``"linear"``; ``"smooth"`` (each segment eased by ``3s^2 - 2s^3``: the path stops
    at every keyframe, no jolt when a gripper starts or stops); ``"cubic"`` (Catmull-Rom through
    the keyframes: passes through them without stopping). Before the first round and after the last
    the path stays at the first or last point.
    """

    def __init__(self, rounds: Any, points: Any, interp: str = "smooth") -> None:
        self.rounds = np.asarray(rounds, float)
        self.points = np.asarray(points, float)
        if self.rounds.ndim != 1 or len(self.rounds) < 1 or len(self.points) != len(self.rounds):
            raise ModelError("Keyframes needs (T,) rounds and (T, 3) or (T, K, 3) points, T >= 1")
        if self.points.shape[-1] != 3 or self.points.ndim not in (2, 3):
            raise ModelError(f"Keyframes points must be (T, 3) or (T, K, 3), got {self.points.shape}")
        if np.any(np.diff(self.rounds) <= 0):
            raise ModelError("Keyframes rounds must increase")
        if interp not in ("linear", "smooth", "cubic"):
            raise ModelError(f"interp must be linear, smooth or cubic, got {interp!r}")
        self.interp = interp

    def __call__(self, n: float) -> np.ndarray:
        t, p = self.rounds, self.points
        if n <= t[0] or len(t) == 1:
            return p[0].copy()
        if n >= t[-1]:
            return p[-1].copy()
        i = int(np.searchsorted(t, n, side="right")) - 1
        s = (n - t[i]) / (t[i + 1] - t[i])
        a, b = p[i], p[i + 1]
        if self.interp == "linear":
            return a + s * (b - a)
        if self.interp == "smooth":
            return a + (3 * s * s - 2 * s**3) * (b - a)
        # Catmull-Rom with tangents from the neighbours (scaled for uneven spacing).
        h = t[i + 1] - t[i]
        m0 = (b - p[i - 1]) / (t[i + 1] - t[i - 1]) * h if i > 0 else b - a
        m1 = (p[i + 2] - a) / (t[i + 2] - t[i]) * h if i + 2 < len(t) else b - a
        s2, s3 = s * s, s**3
        return (2 * s3 - 3 * s2 + 1) * a + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * b + (s3 - s2) * m1


class Driver:
    """Moves its atoms along ``path``; attach with ``sim.add_controller(Driver(path), atoms,
    every=k)`` or :func:`previs.control.drive`.

    ``relative=True``: ``path(n)`` is a displacement from where the atoms were at the driver's first
    run, (3,) for all of them or (K, 3). ``relative=False``: (K, 3) absolute positions, or (3,)
    where the atoms' centre goes (their shape kept as at the first run). ``mode``: ``"hold"``,
    ``"impulse"`` or ``"auto"`` (hold if every driven atom is held). ``error``: after each run, the
    largest distance (K atoms) between the atoms and the path where they should be now.
    ``max_force`` (> 0, free atoms only): the bound on the driver's force (see :mod:`.motors`);
    ``force``, ``peak_force``: the net force it gave last run and the largest so far.
    """

    def __init__(self, path: Callable[[int], Any], *, relative: bool = True, mode: str = "auto",
                 max_force: float | None = None) -> None:  # fmt: skip
        from .motors import check_limit

        if mode not in ("auto", "hold", "impulse"):
            raise ModelError(f"mode must be auto, hold or impulse, got {mode!r}")
        self.path, self.relative, self.mode = path, relative, mode
        self.max_force = check_limit("max_force", max_force)
        self.error = self.force = self.peak_force = 0.0
        self._due: np.ndarray | None = None

    def _target(self, n: int) -> np.ndarray:
        p = np.asarray(self.path(n), float)
        if p.shape not in ((3,), self.base.shape):
            raise ModelError(f"path returned shape {p.shape}; expected (3,) or {self.base.shape}")
        if self.relative:
            return self.base + p
        if p.shape == (3,):
            return self.base - self.base.mean(axis=0) + p
        return p

    def reset(self, s: Senses) -> None:
        if len(s.atoms) == 0:
            raise ModelError("a Driver needs atoms to drive")
        self.base = s.frame.positions[s.atoms].copy()
        held = s.sim.world.model.held[s.atoms]
        if self.mode == "hold" and not held.all():
            raise ModelError(f"mode 'hold' needs held atoms, but atom {int(s.atoms[~held][0])} is not held")
        self._hold = self.mode == "hold" or (self.mode == "auto" and held.all())
        if self.max_force is not None and held.any():
            raise ModelError(
                f"max_force bounds the push on free atoms, but atom {int(s.atoms[held][0])} is held"
            )
        self._due = None
        self.peak_force = 0.0

    def step(self, s: Senses) -> np.ndarray | None:
        pos = s.frame.positions[s.atoms]
        if self._due is not None:
            self.error = float(np.linalg.norm(pos - self._due, axis=1).max())
        k = s.every
        target = self._target(s.round + k)
        self._due = target
        v = (target - pos) / (k * s.sim.world.model.tau)
        if self._hold:
            s.sim.set_velocities(s.atoms, v)
            return None
        if self.max_force is not None:
            from .motors import bounded_impulses

            # approach no faster than the limit can stop (half of it, for the rounds' steps):
            # |w| <= sqrt(a |e| / tau), a = max_force / K a round, w the speed toward the path
            tau = s.sim.world.model.tau
            ahead = (self._target(s.round + 2 * k) - target) / (k * tau)
            e = target - pos
            en = np.linalg.norm(e, axis=1, keepdims=True)
            w = en / (k * tau)
            cap = np.sqrt(self.max_force / len(s.atoms) * en / tau)
            v = ahead + np.where(w > cap, e / np.maximum(en, 1e-300) * cap, e / (k * tau))
            j, self.force = bounded_impulses(v - s.frame.velocities[s.atoms], self.max_force, k)
        else:
            j = v - s.frame.velocities[s.atoms]
            self.force = float(np.linalg.norm(j.sum(axis=0))) / k
        self.peak_force = max(self.peak_force, self.force)
        return j
