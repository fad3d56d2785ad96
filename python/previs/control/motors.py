"""Bounded actuators: motors that push atoms toward a target with at most a given force and torque.

**What force means in atom units.** An atom has unit mass, and a round adds the impulse ``j`` on
an atom (velocity per round) to its velocity: ``v(n+1) = v(n) + j(n)`` (docs/model.md). So the
*force* of an actuator is its impulse per round **summed over the atoms it pushes**: momentum per
round. A force ``F`` spread evenly over a body of ``M`` atoms is an impulse ``F / M`` on each atom
each round; gravity ``g`` on ``M`` atoms weighs ``M |g|``; two colliding atoms ``s`` apart push
each other with ``4 / s - s``. A *torque* is ``sum_i r_i x j_i`` per round, ``r_i`` from the
centre of the pushed atoms (radii x force). An actuator that runs every ``k`` rounds gives ``k``
rounds' impulse at once (the same momentum), so its bound is ``k`` times the per-round one.
With a ``[units]`` table (:mod:`previs.units`) the same numbers read in newtons and newton-metres.

**The PD law** (:class:`Motor`). Each time it runs, for its ``M`` atoms with centre ``x``, mean
velocity ``V``, orientation ``R`` (the Kabsch fit of :class:`~previs.control.Orientation`),
angular velocity ``w`` (the rigid-body fit to the atoms' velocities) and inertia tensor ``I``
about ``x``::

    a     = kp (x* - x) / tau + kd (v* - V)          velocity per round every atom should gain
    F     = M a, scaled down to |F| <= max_force
    alpha = kp theta / tau + kd (w* - w)             theta: rotation vector of R* R^T
    T     = I alpha, scaled down to |T| <= max_torque
    j_i   = (F / M + (I^-1 T) x r_i) k               the impulse on atom i (k: every)

``kp`` (per round squared) and ``kd`` (per round) default to a critically damped response of
``response`` rounds: ``kp = 1 / response^2``, ``kd = 2 / response``. The position term divides by
``tau`` because an engine velocity ``v`` moves an atom ``tau v`` radii a round. A term is off
when its target is None: ``velocity=`` alone is a velocity motor, ``orientation=`` alone holds a
heading. The torque's impulses sum to zero (``sum r_i = 0``): a pure torque. ``against=`` names
the atoms the motor pushes from (a palm, a base): they get the opposite of the motor's total
impulse, spread evenly, so momentum is conserved; without it the motor is an external push (a
thruster). Motors act on free atoms only: a held atom ignores every impulse.

**Bounded paths.** ``Driver(path, max_force=F)`` (and ``drive(..., max_force=F)``, keyframes in a
scene file with ``max_force``) computes the impulses that put its atoms on the path at its next
run, as the unbounded :class:`~previs.control.Driver` does, then scales them down together so
that the sum of their sizes is at most ``F`` per round: the net force, and every part of it, stays
within the limit, and a finger driven into a ball stops there, pressing with at most ``F``.

Every actuator keeps ``force`` (the size of the net force it gave last run, per round) and
``torque``; ``peak_force`` and ``peak_torque`` are the largest so far.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from .controller import Controller, Senses
from .sensors import resolve_atoms

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = [
    "Motor",
    "motor",
    "rigid_state",
    "rotation_vector",
    "check_limit",
    "bounded_impulses",
    "kabsch",
    "rigid_reaction",
]


def check_limit(name: str, value: Any) -> float | None:
    """A force or torque limit: None (unbounded) or a finite number > 0."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number > 0, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ModelError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis x angle, radians) of a rotation matrix."""
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(c))
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = np.linalg.norm(w)
    if s < 1e-12:
        if angle < 1e-6:
            return 0.5 * w
        # a half turn: the axis is the eigenvector of eigenvalue 1
        vals, vecs = np.linalg.eigh(0.5 * (r + r.T))
        return np.pi * vecs[:, int(np.argmax(vals))]
    return w / s * angle


def rigid_state(p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centre, mean velocity, angular velocity, inertia tensor) of unit-mass atoms ``p``, ``v``.

    The angular velocity is the least-squares rigid fit ``v_i - V ~ w x r_i``: ``I w = L`` with
    ``L = sum r_i x (v_i - V)``. The inertia tensor ``I = sum |r|^2 1 - r r^T`` of a line of atoms
    is singular; the pseudo-inverse then leaves out the spin about the line."""
    x = p.mean(axis=0)
    vm = v.mean(axis=0)
    r = p - x
    inertia = np.eye(3) * (r * r).sum() - r.T @ r
    ang = np.cross(r, v - vm).sum(axis=0)
    w = np.linalg.pinv(inertia, rcond=1e-9) @ ang
    return x, vm, w, inertia


def kabsch(ref: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The rotation R that best carries ``ref`` (K, 3), centred, onto ``p`` (K, 3) about its centre."""
    h = ref.T @ (p - p.mean(axis=0))
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def rigid_reaction(p: np.ndarray, atoms: np.ndarray, j: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Impulses on the unit-mass atoms ``at`` (positions ``p[at]``) that cancel both the total
    ``j`` (K, 3) on ``atoms`` and its moment: a rigid body's reaction, so that linear and angular
    momentum are conserved exactly (to rounding)."""
    q = p[at]
    x = q.mean(axis=0)
    r = q - x
    inertia = np.eye(3) * (r * r).sum() - r.T @ r
    total = j.sum(axis=0)
    moment = np.cross(p[atoms] - x, j).sum(axis=0)
    alpha = np.linalg.pinv(inertia, rcond=1e-9) @ moment
    return -total / len(at) - np.cross(alpha, r)


def _value(x: Any, n: int) -> Any:
    return x(n) if callable(x) else x


class Motor:
    """A PD motor with limits on its atoms (see the module's doc for the law and the units).

    ``position``: (3,) target for the atoms' centre, or a function of the round (a
    :class:`~previs.control.Keyframes`); with ``relative=True`` (default) a displacement from where
    the centre was at the first run. ``velocity``: (3,) target mean velocity (or a function of the
    round); with ``position`` it is the velocity the target moves at (default: the path's, by finite
    difference, or 0). ``orientation``: (3, 3) target rotation from the shape at the first run (or a
    function of the round). ``max_force``, ``max_torque``: the limits (> 0; None: unbounded).
    ``kp``, ``kd``: gains per round squared and per round, default from ``response`` rounds.
    ``against``: atoms (a component name) taking the reaction.
    """

    def __init__(
        self,
        position: Any = None,
        velocity: Any = None,
        orientation: Any = None,
        *,
        max_force: float | None = None,
        max_torque: float | None = None,
        response: float = 50.0,
        kp: float | None = None,
        kd: float | None = None,
        relative: bool = True,
        against: Any = None,
    ) -> None:
        if position is None and velocity is None and orientation is None:
            raise ModelError("a Motor needs a target: position, velocity or orientation")
        self.position, self.velocity, self.orientation = position, velocity, orientation
        self.max_force = check_limit("max_force", max_force)
        self.max_torque = check_limit("max_torque", max_torque)
        if not (np.isfinite(response) and response > 0):
            raise ModelError(f"response must be a number of rounds > 0, got {response!r}")
        self.kp = 1.0 / response**2 if kp is None else float(kp)
        self.kd = 2.0 / response if kd is None else float(kd)
        if self.kp < 0 or self.kd < 0:
            raise ModelError(f"gains must be >= 0, got kp={self.kp}, kd={self.kd}")
        self.relative, self.against = relative, against
        self.force = self.torque = self.peak_force = self.peak_torque = 0.0
        self.error = 0.0

    def reset(self, s: Senses) -> None:
        if len(s.atoms) == 0:
            raise ModelError("a Motor needs atoms to push")
        held = s.sim.world.model.held[s.atoms]
        if held.any():
            raise ModelError(
                f"a Motor pushes free atoms only, but atom {int(s.atoms[held][0])} is held (drive held atoms"
                " with a Driver)"
            )
        p = s.frame.positions[s.atoms]
        self.origin = p.mean(axis=0)
        self.shape = p - self.origin
        self.reaction = None if self.against is None else resolve_atoms(s.sim, self.against)
        self.peak_force = self.peak_torque = 0.0

    def _orientation(self, p: np.ndarray) -> np.ndarray:
        return kabsch(self.shape, p)

    def step(self, s: Senses) -> None:
        w = s.sim.world
        tau, k, n = w.model.tau, s.every, s.round
        p, v = s.frame.positions[s.atoms], s.frame.velocities[s.atoms]
        m = len(s.atoms)
        x, vm, omega, inertia = rigid_state(p, v)
        a = np.zeros(3)
        if self.position is not None:
            target = np.asarray(_value(self.position, n + k), float)
            if self.relative:
                target = self.origin + target
            if self.velocity is not None:
                vt = np.asarray(_value(self.velocity, n), float)
            elif callable(self.position):
                ahead = np.asarray(self.position(n + 2 * k), float) - np.asarray(self.position(n + k), float)
                vt = ahead / (k * tau)
            else:
                vt = np.zeros(3)
            self.error = float(np.linalg.norm(target - x))
            a = self.kp * (target - x) / tau + self.kd * (vt - vm)
        elif self.velocity is not None:
            vt = np.asarray(_value(self.velocity, n), float)
            self.error = float(np.linalg.norm(vt - vm))
            a = self.kd * (vt - vm)
        f = m * a
        size = float(np.linalg.norm(f))
        if self.max_force is not None and size > self.max_force:
            f *= self.max_force / size
        j = np.broadcast_to(f / m, (m, 3)).copy()
        t = np.zeros(3)
        if self.orientation is not None:
            rt = np.asarray(_value(self.orientation, n + k), float)
            theta = rotation_vector(rt @ self._orientation(p).T)
            alpha = self.kp * theta / tau - self.kd * omega
            t = inertia @ alpha
            size_t = float(np.linalg.norm(t))
            if self.max_torque is not None and size_t > self.max_torque:
                t *= self.max_torque / size_t
            j += np.cross(np.linalg.pinv(inertia, rcond=1e-9) @ t, p - x)
        self.force, self.torque = float(np.linalg.norm(f)), float(np.linalg.norm(t))
        self.peak_force, self.peak_torque = (
            max(self.peak_force, self.force),
            max(self.peak_torque, self.torque),
        )
        j *= k
        s.impulse[:] = j
        if self.reaction is not None:
            w.add_impulse(self.reaction, -j.sum(axis=0) / len(self.reaction))


def motor(sim: Simulation, atoms: Any, *, every: int = 1, name: str = "motor", **kw: Any) -> Controller:
    """Attach a :class:`Motor` (``kw``: its arguments) to ``atoms``; returns the controller
    (``.target`` is the motor: ``.force``, ``.peak_force``)."""
    return sim.add_controller(Motor(**kw), atoms, every=every, name=name)


def bounded_impulses(j: np.ndarray, max_force: float, every: int) -> tuple[np.ndarray, float]:
    """``j`` (K, 3) scaled so that the sum of its sizes is at most ``max_force * every``; returns
    it and the net force per round it gives."""
    total = float(np.linalg.norm(j, axis=1).sum())
    cap = max_force * every
    if total > cap:
        j = j * (cap / total)
    return j, float(np.linalg.norm(j.sum(axis=0))) / every
