"""Joints made of atoms: a hinge (revolute) and a slider (prismatic) between two components, each
with limits, a bounded motor, and sensors (position, rate, effort).

**Hinge.** Two atoms of the parent, ``axle = [i, j]`` (indices within it), are the axle. When the
joint is attached (round 0, before any round), each axle atom is bonded to the ``grip`` child
atoms nearest the axle's midpoint (bonds of the model's law, desired distance = the distance
then). Every bonded child atom then keeps its distances to two points of the axis, so it can
only circle about that axis, and a rigid child (bonded within itself) can only turn about it:
the hinge is made of bonds and is as stiff as they are. The angle ``theta`` is the turn of the
child's atom farthest from the axis about the axis, in the parent's frame (its atom farthest
from the axis), from where it was at attachment; ``rate`` is ``d theta / dt`` (radians per engine
time unit: ``tau rate`` radians a round), the angle's change between runs smoothed over about 5
rounds: the atoms' vibration on their bonds moves the fitted angle a little every round, and a
motor damping that jitter would pump it.

The hinge's motor is a PD law on the angle with a bounded torque ``max_torque`` (in the sense of
:mod:`.motors`: impulse per round times radii, about the axis)::

    T = clip(I_c (kp (theta* - theta) / tau + kd (rate* - rate)), -max_torque, max_torque)

with ``I_c = sum |r_perp|^2`` over the child's atoms. It is applied as equal and opposite
torques: the child's atoms get ``(T / I_c) a x r_perp``, the parent's ``-(T / I_p) a x r_perp``,
and the axle atoms (on the axis: no torque) take what makes the impulses sum to zero, so
momentum is conserved. ``angles = [lo, hi]`` are stops: past one, a stiff PD torque (response
``stop`` rounds, not bounded by ``max_torque``) pushes back, on both components alike.

**Slider.** Two atoms of the parent, ``rail = [i, j]``, give the axis. The child keeps its
shape and place in the parent's frame (the rail and the parent's atom farthest from it) except
for a slide ``s`` along the axis: each round every child atom gets the impulse of a stiff PD law
(response ``stop`` rounds) toward where that puts it, its mean along the axis taken out so the
constraint never resists sliding; the parent's rail atoms get the opposite total (momentum is
conserved; angular momentum only to the constraint's accuracy). ``travel = [lo, hi]`` stops the
slide; the motor pushes along the axis with at most ``max_force`` (the parent's rail atoms take
the reaction).

Both need the parent and child to be rigid (bonded within) and the child's atoms free (a held
parent is the ground: it takes the reactions and does not move); a joint between
a component and itself, on atoms that do not exist, or with a limit ``<= 0`` is a
:class:`~previs.ModelError` (one sentence; a scene file adds the file, line and key).

``position``, ``rate``, ``effort`` (the motor's torque or force last run) are the joint sensors,
also as :class:`JointState` for controllers and in the trajectory's logs
(``joint/NAME/position``, ``.../rate``, ``.../effort``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from .motors import _value, check_limit, kabsch, rigid_reaction, rigid_state
from .sensors import Frame, Sensor, frozen

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = ["Hinge", "Slider", "JointState"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


class _Joint:
    kind = ""
    position_kind = rate_kind = effort_kind = ""
    # the state between runs, set by attach and reset (None: not yet measured)
    _last: float | None  # the raw coordinate at the last run (to count whole turns)
    _gain: float | None  # the effective-mass divisor of the gains (see _response)
    _was: float | None  # the coordinate at the last run (for the rate)

    def __init__(
        self,
        parent: str,
        child: str,
        ends: Any,
        *,
        target: Any = None,
        rate: Any = None,
        limit: float | None = None,
        stops: Any = None,
        response: float = 50.0,
        stop: float = 8.0,
        name: str = "",
        every: int = 1,
    ) -> None:
        if not isinstance(parent, str) or not isinstance(child, str):
            raise ModelError(f"a {self.kind} joins two components by name, got {parent!r} and {child!r}")
        if parent == child:
            raise ModelError(f"a {self.kind} joins two components; {parent!r} cannot be joined to itself")
        try:
            ends = [int(x) for x in ends]
        except (TypeError, ValueError):
            raise ModelError(f"a {self.kind} needs two atoms of {parent!r}, got {ends!r}") from None
        if len(ends) != 2 or ends[0] == ends[1]:
            raise ModelError(f"a {self.kind} needs two different atoms of {parent!r}, got {ends!r}")
        self.parent, self.child, self.ends = parent, child, ends
        self.target, self.rate_target = target, rate
        self.limit = check_limit("max_torque" if self.kind == "hinge" else "max_force", limit)
        if stops is not None:
            stops = [float(x) for x in stops]
            if len(stops) != 2 or not stops[0] < stops[1]:
                raise ModelError(f"{self.kind} limits must be [low, high] with low < high, got {stops!r}")
        self.stops = stops
        if not (response > 0 and stop > 0):
            raise ModelError(f"response and stop must be numbers of rounds > 0, got {response!r}, {stop!r}")
        self.kp, self.kd = 1.0 / response**2, 2.0 / response
        self.kps, self.kds = 1.0 / stop**2, 2.0 / stop
        self.name = name or f"{self.kind} {parent}-{child}"
        self.every = int(every)
        self.position = self.rate = self.effort = self.peak_effort = 0.0

    # ---- attaching ---------------------------------------------------------------------------
    def attach(self, sim: Simulation, every: int | None = None) -> None:
        w = sim.world
        self.pa, self.ch = sim.atoms(self.parent), sim.atoms(self.child)
        n = len(self.pa)
        for e in self.ends:
            if not -n <= e < n:
                raise ModelError(f"{self.name}: {self.parent!r} has {n} atoms; there is no atom {e} in it")
        self.e = self.pa[self.ends]
        if w.model.held[self.ch].any():
            raise ModelError(
                f"{self.name}: the atoms of {self.child!r} are held; a joint's child must be free"
            )
        self.held_parent = bool(w.model.held[self.pa].all())
        p = w.positions
        if len(self.pa) < 3 or np.linalg.matrix_rank(p[self.pa] - p[self.pa].mean(axis=0), tol=1e-9) < 2:
            raise ModelError(f"{self.name}: the parent {self.parent!r} needs three atoms not in a line")
        self._setup(sim, p)
        # the parent's frame: its shape now (Kabsch fits later); the axle and the child in it
        x = p[self.pa].mean(axis=0)
        self.shape = p[self.pa] - x
        self.axle0 = p[self.e] - x
        self.axis0 = _unit(self.axle0[1] - self.axle0[0])
        self.child0 = self._local(p, np.eye(3), x)
        if np.linalg.norm(self._perp0(self.child0), axis=1).max() < 1e-6:
            raise ModelError(f"{self.name}: every atom of {self.child!r} lies on the joint's axis")
        self.turns, self._last, self._gain, self._was = 0.0, None, None, None
        self.zero = self._raw(p)
        sim.add_hook(self, self.every if every is None else every, acts=True, name=self.name)
        key = f"joint/{self.name}"
        sim.logs[f"{key}/position"] = (lambda: self.position, self.position_kind)
        sim.logs[f"{key}/rate"] = (lambda: self.rate, self.rate_kind)
        sim.logs[f"{key}/effort"] = (lambda: self.effort, self.effort_kind)

    # ---- what each kind defines ----------------------------------------------------------------
    def _setup(self, sim: Simulation, p: np.ndarray) -> None:  # pragma: no cover - abstract
        """What the kind adds to the world at attachment (a hinge's axle bonds)."""
        raise NotImplementedError

    def _raw(self, p: np.ndarray) -> float:  # pragma: no cover - abstract
        """The joint's coordinate at positions ``p``, before the zero and the whole turns."""
        raise NotImplementedError

    def _impulses(
        self, sim: Simulation, p: np.ndarray, v: np.ndarray, tau: float, k: int
    ) -> np.ndarray:  # pragma: no cover - abstract
        """The (C, 3) impulses on the child for the next ``k`` rounds."""
        raise NotImplementedError

    def _local(self, p: np.ndarray, r: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The child's atoms in the parent's frame (rotation ``r``, centre ``x``)."""
        return (p[self.ch] - x) @ r

    def _perp0(self, q: np.ndarray) -> np.ndarray:
        d = q - self.axle0[0]
        return d - np.outer(d @ self.axis0, self.axis0)

    def _parent(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.held_parent:
            return np.eye(3), p[self.pa].mean(axis=0)
        return kabsch(self.shape, p[self.pa]), p[self.pa].mean(axis=0)

    def __call__(self, sim: Simulation) -> None:
        f = sim.frame()
        p, v = f.positions, f.velocities
        jc = self._impulses(sim, p, v, sim.world.model.tau, self.every)
        if not jc.any():
            return
        sim.world.add_impulse(self.ch, jc)
        if not self.held_parent:  # the reaction: the opposite impulse and moment, on the parent
            sim.world.add_impulse(self.pa, rigid_reaction(p, self.ch, jc, self.pa))

    def reset(self) -> None:
        self.turns, self._last, self._was, self.peak_effort = 0.0, None, None, 0.0

    def _response(self, p: np.ndarray, pattern: np.ndarray, measure) -> float:
        """How much more the joint's coordinate changes under ``pattern`` (impulses on the child)
        than it would with the parent fixed: 1 for a held parent, more for a light one (its
        reaction moves it back). The gains are divided by it (an effective mass), which keeps the
        PD laws as damped with a free parent as with a fixed one."""
        alone = measure(pattern, np.zeros((len(self.pa), 3)))
        if self.held_parent or alone == 0:
            return 1.0
        both = measure(pattern, rigid_reaction(p, self.ch, pattern, self.pa))
        return max(1.0, both / alone)

    def _spins(self, p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(parent's velocity, parent's angular velocity, child's velocity, child's angular velocity)."""
        _, vp, wp, _ = rigid_state(p[self.pa], v[self.pa])
        _, vc, wc, _ = rigid_state(p[self.ch], v[self.ch])
        return vp, wp, vc, wc


class Hinge(_Joint):
    """A revolute joint: ``Hinge(parent, child, axle=[i, j], angle=..., rate=..., max_torque=...,
    angles=[lo, hi], grip=4)``; attach with ``hinge.attach(sim)`` (see the module's doc).

    ``angle``: the motor's target angle (radians, or a function of the round: keyframes);
    ``rate``: target rate (radians per engine time unit; alone: a velocity motor). No target:
    a free hinge (stops still act)."""

    kind = "hinge"
    position_kind, rate_kind, effort_kind = "angle", "rate", "torque"

    def __init__(
        self,
        parent: str,
        child: str,
        axle: Any,
        *,
        angle: Any = None,
        rate: Any = None,
        max_torque: float | None = None,
        angles: Any = None,
        grip: int = 4,
        **kw: Any,
    ) -> None:
        super().__init__(parent, child, axle, target=angle, rate=rate, limit=max_torque, stops=angles, **kw)
        if int(grip) < 3:
            raise ModelError(f"{self.name}: grip must bond at least 3 child atoms to the axle, got {grip}")
        self.grip = int(grip)

    def _setup(self, sim: Simulation, p: np.ndarray) -> None:
        mid = p[self.e].mean(axis=0)
        d = np.linalg.norm(p[self.ch] - mid, axis=1)
        near = self.ch[np.argsort(d, kind="stable")[: self.grip]]
        pairs = np.array([(a, c) for a in self.e for c in near], np.int64)
        sim.world.add_bonds(pairs)
        self.bonds = pairs

    def _raw(self, p: np.ndarray) -> float:
        """The child's turn about the axis in the parent's frame: the least-squares 2-D rotation
        of its atoms' offsets from the axis, from their offsets at attachment (any shape)."""
        r, x = self._parent(p)
        q, q0 = self._perp0(self._local(p, r, x)), self._perp0(self.child0)
        return float(np.arctan2(np.cross(q0, q).sum(axis=0) @ self.axis0, (q0 * q).sum()))

    def _impulses(self, sim, p, v, tau, k) -> np.ndarray:
        raw = self._raw(p)
        if self._last is not None:
            self.turns -= 2 * np.pi * np.round((raw - self._last) / (2 * np.pi))
        self._last = raw
        theta = raw - self.zero + self.turns
        r, _ = self._parent(p)
        ax = r @ self.axis0
        a0 = p[self.e[0]]
        if self._was is None:  # the first run: the rigid fits of both bodies' spins
            _, wp, _, wc = self._spins(p, v)
            omega = float((wc - wp) @ ax)
        else:  # then the angle's change since the last run, smoothed over about 5 rounds
            omega = self.rate + min(1.0, 0.2 * k) * ((theta - self._was) / (k * tau) - self.rate)
        self._was = theta
        self.position, self.rate = theta, omega
        rc = p[self.ch] - a0
        rc -= np.outer(rc @ ax, ax)
        ic = float((rc * rc).sum())
        if self._gain is None:

            def turn(jc: np.ndarray, jp: np.ndarray) -> float:
                w_c = rigid_state(p[self.ch], jc)[2]
                w_p = rigid_state(p[self.pa], jp)[2]
                return float((w_c - w_p) @ ax)

            self._gain = self._response(p, np.cross(ax, rc) / ic, turn)
        ic /= self._gain
        t = 0.0
        n = sim.world.round
        if self.target is not None or self.rate_target is not None:
            want = 0.0 if self.rate_target is None else float(_value(self.rate_target, n))
            alpha = self.kd * (want - omega)
            if self.target is not None:
                alpha += self.kp * (float(_value(self.target, n + k)) - theta) / tau
            t = ic * alpha
            if self.limit is not None:
                t = float(np.clip(t, -self.limit, self.limit))
        self.effort = t
        self.peak_effort = max(self.peak_effort, abs(t))
        if self.stops is not None and not self.stops[0] <= theta <= self.stops[1]:
            edge = min(max(theta, self.stops[0]), self.stops[1])
            t += ic * (self.kps * (edge - theta) / tau - self.kds * omega)
        return (t / ic) * np.cross(ax, rc) * k


class Slider(_Joint):
    """A prismatic joint: ``Slider(parent, child, rail=[i, j], position=..., speed=...,
    max_force=..., travel=[lo, hi])``; attach with ``slider.attach(sim)`` (see the module's doc).

    ``position``: the motor's target slide (radii along the rail from where the child was, or a
    function of the round); ``speed``: target slide rate (radii per engine time unit)."""

    kind = "slider"
    position_kind, rate_kind, effort_kind = "length", "velocity", "force"

    def __init__(
        self,
        parent: str,
        child: str,
        rail: Any,
        *,
        position: Any = None,
        speed: Any = None,
        max_force: float | None = None,
        travel: Any = None,
        **kw: Any,
    ) -> None:
        super().__init__(
            parent, child, rail, target=position, rate=speed, limit=max_force, stops=travel, **kw
        )

    def _setup(self, sim: Simulation, p: np.ndarray) -> None:
        pass

    def _raw(self, p: np.ndarray) -> float:
        r, x = self._parent(p)
        return float((self._local(p, r, x) @ self.axis0).mean())

    def _impulses(self, sim, p, v, tau, k) -> np.ndarray:
        r, x = self._parent(p)
        ax = r @ self.axis0
        local = self._local(p, r, x)
        s = float((local @ self.axis0).mean()) - self.zero
        vp, wp, vc, _ = self._spins(p, v)
        rate = float((vc - vp - np.cross(wp, p[self.ch].mean(axis=0) - x)) @ ax)
        self.position, self.rate = s, rate
        # the constraint: the child's shape at attachment, slid by s, carried by the parent
        err = (self.child0 + s * self.axis0 - local) @ r.T
        carried = vp + np.cross(wp, p[self.ch] - x) + rate * ax
        if self._gain is None:

            def relative(jc: np.ndarray, jp: np.ndarray) -> float:
                d = jc[0] / np.linalg.norm(jc[0])
                _, vq, wq, _ = rigid_state(p[self.pa], jp)
                return float(((jc - vq - np.cross(wq, p[self.ch] - x)) @ d).mean())

            self._gain = max(self._response(p, np.tile(e, (len(self.ch), 1)), relative) for e in np.eye(3))
            self._gain_axis = self._response(p, np.tile(ax, (len(self.ch), 1)), relative)
        g, ga = self._gain, self._gain_axis
        jc = (self.kps * err / tau + self.kds * (carried - v[self.ch])) / g
        jc -= np.outer(np.ones(len(jc)), (jc.mean(axis=0) @ ax) * ax)
        m = len(self.ch)
        f = 0.0
        n = sim.world.round
        if self.target is not None or self.rate_target is not None:
            want_rate = 0.0 if self.rate_target is None else float(_value(self.rate_target, n))
            acc = self.kd * (want_rate - rate)
            if self.target is not None:
                acc += self.kp * (float(_value(self.target, n + k)) - s) / tau
            f = m * acc / ga
            if self.limit is not None:
                f = float(np.clip(f, -self.limit, self.limit))
        self.effort = f
        self.peak_effort = max(self.peak_effort, abs(f))
        push = f
        if self.stops is not None and not self.stops[0] <= s <= self.stops[1]:
            edge = min(max(s, self.stops[0]), self.stops[1])
            push += m * (self.kps * (edge - s) / tau - self.kds * rate) / ga
        return (jc + (push / m) * ax) * k


class JointState(Sensor):
    """(3,) read-only ``[position, rate, effort]`` of a joint (a :class:`Hinge` or
    :class:`Slider` object), as it was at its last run."""

    def __init__(self, joint: _Joint) -> None:
        self.joint = joint

    def read(self, frame: Frame) -> np.ndarray:
        j = self.joint
        return frozen(np.array([j.position, j.rate, j.effort]))
