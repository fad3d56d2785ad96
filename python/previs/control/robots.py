"""Robots made of atoms, and the controllers that drive them (``scenes/robotics``, examples).

- :func:`wheeled_robot`: a chassis on two ring wheels and a rear skid, on a floor that is held
  (rigid) or elastic (its edges held, so it caves in under the robot like a trampoline).
  :class:`WheelMotor` spins a wheel by tangential impulses on its rim (a pure torque: they sum to
  zero), :class:`GoalSteering` keeps the robot heading to a goal by differential drive.
  :class:`Tyres` gives the wheels their grip (see there why); :func:`wheeled_simulation` puts
  it together.
- :func:`gripper_scene`: two held fingers on a held floor beside a thread lying on it;
  :class:`GripperController` closes, grips by bonding, lifts, carries and lowers it.

Every length is in atom radii and every time in rounds. The builders return a
:class:`previs.Scene` (``scenes/robotics/*.toml`` are these, saved); its components are named
(``"floor"``, ``"chassis"``, ``"wheel_l"`` ...), and controllers speak of atoms by those names.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .. import scene as S
from ..errors import ModelError
from ..model import Model
from .controller import Senses
from .drivers import Keyframes
from .grasp import Grip
from .sensors import CentreOfMass, Contacts, Orientation, Positions, Velocities

__all__ = [
    "wheeled_scene",
    "wheeled_robot",
    "WheelMotor",
    "GoalSteering",
    "wheel_state",
    "gripper_scene",
    "GripperController",
    "heading",
    "chassis_shape",
    "wheel_senses",
    "Tyres",
    "wheeled_simulation",
    "attach_drive",
]


def _floor(nx: int, ny: int, spacing: float, held: str, **kw: Any):
    """The paper's plane (each atom bound to its 8 neighbours), corner at the origin, in x-y."""
    c = ((nx - 1) * spacing / 2, (ny - 1) * spacing / 2, 0.0)
    if held == "all":
        return S.plane("floor", (nx, ny), spacing, c, bonds="none", held=True, **kw)
    i, j = np.arange(nx * ny) % nx, np.arange(nx * ny) // nx
    border = np.flatnonzero((i == 0) | (i == nx - 1) | (j == 0) | (j == ny - 1))
    return S.plane("floor", (nx, ny), spacing, c, bonds=S.within(1.5 * spacing), held=border, **kw)


def wheeled_scene(
    floor: str = "held",
    *,
    size: tuple[int, int] = (36, 18),
    spacing: float = 2.0,
    start: tuple[float, float] = (12.0, 17.0),
    yaw: float = 0.0,
    flat: str | None = None,
    gravity: float = 0.002,
    rim: int = 16,
    tau: float = 0.05,
    friction: float | None = None,
) -> S.Scene:
    """A two-wheeled robot on a floor of ``size`` atoms ``spacing`` apart (the paper's plane, each
    atom bound to its 8 neighbours), facing ``yaw`` radians from +x with its axle midpoint at
    ``start``: a :class:`previs.Scene`.

    ``floor``: ``"held"`` (rigid) or ``"elastic"`` (only its border held; gravity on the robot only,
    so the floor caves in under it). Wheels: rings of ``rim`` atoms in the robot's x-z plane, as far
    apart as the floor's atoms, each bound to all but its opposite atoms (a rigid ring), on an axle
    of two hub atoms bound to every rim atom and to the whole chassis. ``flat``: ``"wheel_l"`` or
    ``"wheel_r"`` makes that wheel a flat tyre: its rim bound only to 2 neighbours either side, and
    to the hubs by every fourth atom, so it flattens under the load. ``friction``: Coulomb's mu
    between the wheels and the floor (none: the paper's model, and the robot needs
    :class:`Tyres` to grip). Components: ``floor``,
    ``chassis`` (a rigid block with a skid at each end), ``hub_l``, ``wheel_l`` (+y side),
    ``hub_r``, ``wheel_r``.
    """
    if floor not in ("held", "elastic"):
        raise ModelError(f"floor must be 'held' or 'elastic', got {floor!r}")
    if flat not in (None, "wheel_l", "wheel_r"):
        raise ModelError(f"flat must be None, 'wheel_l' or 'wheel_r', got {flat!r}")
    name = f"wheeled robot, {floor} floor" + (f", flat tyre {flat}" if flat else "")
    sc = S.Scene(tau=tau, rounds=3000, name=name)
    sc.add(_floor(*size, spacing, "all" if floor == "held" else "border"))
    g = (0.0, 0.0, -gravity)
    c, s_ = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    at = np.array([start[0], start[1], 0.0])

    def place(p: npt.ArrayLike) -> list:
        return np.round(np.asarray(p, float) @ rot.T + at, 12).tolist()

    radius = rim * spacing / (2 * np.pi)  # rim atoms as far apart as the floor's: they mesh
    hz, half = radius + 2.0, 6.0  # axle height (rim atoms touch the floor at z = 2), half track
    sc.add(S.points("chassis", place(chassis_shape(hz)), bonds="all", gravity=g))
    for side, y in (("l", half), ("r", -half)):
        sc.add(S.points(f"hub_{side}", place([[0, y - 0.8, hz], [0, y + 0.8, hz]]), gravity=g))
        elastic = flat == f"wheel_{side}"
        k = 2 if elastic else rim // 2 - 1
        centre = place([[0, y, hz]])[0]
        u = (rot @ [1.0, 0, 0]).tolist()
        sc.add(S.ring(f"wheel_{side}", rim, radius, centre, u=u, v=(0, 0, 1), bonds=S.chain(k, cyclic=True),
                      gravity=g))  # fmt: skip
        sc.glue(f"hub_{side}", "chassis", within=100.0)
        if elastic:  # spokes to every fourth rim atom only
            sc.glue(f"hub_{side}", f"wheel_{side}", [[h, i] for h in (0, 1) for i in range(0, rim, 4)])
        else:
            sc.glue(f"hub_{side}", f"wheel_{side}", within=100.0)
        sc.collide(f"wheel_{side}", "floor", friction=friction)
        sc.collide(f"wheel_{side}", "chassis")
    sc.collide("chassis", "floor")
    return sc


def wheeled_robot(floor: str = "held", **kw: Any) -> tuple[Model, dict[str, np.ndarray]]:
    """``(model, names)`` of :func:`wheeled_scene` (same arguments)."""
    b = wheeled_scene(floor, **kw).build()
    return b.model, b.names


def chassis_shape(hz: float = 16 * 2.0 / (2 * np.pi) + 2.0) -> np.ndarray:
    """(26, 3) the chassis in the robot's own frame (x forward, y left, z up; axle at x = 0):
    a 5 x 2 x 2 block between the wheels, with a skid (a leg down to a foot just above the floor)
    at each end, so that it cannot pitch over. ``hz``: the axle's height."""
    cx, cy, cz = np.meshgrid([-4.0, -2.0, 0.0, 2.0, 4.0], [-2.0, 2.0], [hz - 1, hz + 1], indexing="ij")
    cp = np.c_[cx.ravel(), cy.ravel(), cz.ravel()]
    for x in (-6.0, 6.0):
        cp = np.vstack([cp, np.c_[np.full(3, x), np.zeros(3), np.linspace(hz - 2, 3.0, 3)]])
    return cp


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def heading(R: np.ndarray) -> float:
    """The yaw (radians from +x, in the x-y plane) of a robot built facing +x, from its
    :class:`~previs.control.Orientation` reading."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def wheel_state(rim_p: np.ndarray, rim_v: np.ndarray, hub_p: np.ndarray, hub_v: np.ndarray):
    """``(omega, tangents)`` of a wheel: its spin about the axle (radians per unit time, positive
    when it rolls the robot forward, +x of the robot) and (20, 3) unit forward tangents at its rim
    atoms, from rim and hub positions and velocities."""
    h, hv = 0.5 * (hub_p[0] + hub_p[1]), 0.5 * (hub_v[0] + hub_v[1])
    ax, ay, az = axis = (hub_p[1] - hub_p[0]) / np.linalg.norm(hub_p[1] - hub_p[0])
    r = rim_p - h
    r -= np.outer(r @ axis, axis)
    # forward tangent = axis x r (rolling forward turns the wheel about +axis, its top going +x)
    t = np.empty_like(r)
    t[:, 0] = ay * r[:, 2] - az * r[:, 1]
    t[:, 1] = az * r[:, 0] - ax * r[:, 2]
    t[:, 2] = ax * r[:, 1] - ay * r[:, 0]
    rr = (r * r).sum(axis=1)
    omega = float(((t * (rim_v - hv)).sum(axis=1) / rr).mean())
    return omega, t / np.sqrt(rr)[:, None]


def wheel_senses() -> dict:
    """The readings :class:`WheelMotor` and :class:`GoalSteering` need."""
    return {
        "com": CentreOfMass("chassis"),
        "R": Orientation("chassis", reference=chassis_shape()),
        "pl": Positions("wheel_l"),
        "vl": Velocities("wheel_l"),
        "pr": Positions("wheel_r"),
        "vr": Velocities("wheel_r"),
        "hl": Positions("hub_l"),
        "hvl": Velocities("hub_l"),
        "hr": Positions("hub_r"),
        "hvr": Velocities("hub_r"),
    }


class WheelMotor:
    """Spins both wheels towards target spins ``(left, right)`` (radians per unit time) with a
    proportional motor of ``gain``, its torque limited to ``limit`` impulse per rim atom per round.

    Acts on ``["wheel_l", "wheel_r"]`` with :func:`wheel_senses`. Subclasses set ``self.target``
    in :meth:`command`; this one keeps the targets it was given (open loop).
    """

    senses = staticmethod(lambda: wheel_senses())

    def __init__(self, left: float = 0.3, right: float = 0.3, gain: float = 0.02, limit: float = 0.004):
        self.target = (float(left), float(right))
        self.gain, self.limit = gain, limit
        self.spin = (0.0, 0.0)

    def command(self, s: Senses) -> None:
        pass

    def step(self, s: Senses) -> np.ndarray:
        self.command(s)
        wl, tl = wheel_state(s.pl, s.vl, s.hl, s.hvl)
        wr, tr = wheel_state(s.pr, s.vr, s.hr, s.hvr)
        self.spin = (wl, wr)
        k = s.every
        lim = self.limit
        ul = min(lim, max(-lim, self.gain * (self.target[0] - wl))) * k
        ur = min(lim, max(-lim, self.gain * (self.target[1] - wr))) * k
        return np.vstack([ul * tl, ur * tr])


class GoalSeeking(WheelMotor):
    """Base of the controllers that drive the wheeled robot to ``goal`` (x, y) and stop (target
    spins 0) within ``reach`` of it. Each time it runs it measures the distance to the goal, the
    heading error ``e`` (radians) and the yaw rate (radians per round) and asks :meth:`steer` for
    the wheels' target spins.

    ``arrived``: the round it first came within ``reach`` (None until then); ``closest``: the
    nearest it has been.
    """

    def __init__(self, goal: Any, speed: float = 0.15, reach: float = 5.0, **kw: Any) -> None:
        super().__init__(speed, speed, **kw)
        self.goal = np.asarray(goal, float)[:2]
        self.speed, self.reach = speed, reach
        self.arrived: int | None = None
        self.closest = np.inf
        self._last: tuple[int, float] | None = None

    def reset(self, s: Senses) -> None:
        self.arrived, self._last, self.closest = None, None, np.inf

    def steer(self, e: float, dist: float, rate: float) -> tuple[float, float]:
        """(left, right) target spins for heading error ``e``, distance ``dist``, yaw ``rate``."""
        raise NotImplementedError

    def command(self, s: Senses) -> None:
        d = self.goal - s.com[:2]
        dist = float(np.hypot(*d))
        self.closest = min(self.closest, dist)
        if self.arrived is None and dist < self.reach:
            self.arrived = s.round
        if self.arrived is not None:
            self.target = (0.0, 0.0)
            return
        h = heading(s.R)
        rate = 0.0
        if self._last is not None and s.round > self._last[0]:
            rate = _wrap(h - self._last[1]) / (s.round - self._last[0])
        self._last = (s.round, h)
        self.target = self.steer(_wrap(np.arctan2(d[1], d[0]) - h), dist, rate)


class GoalSteering(GoalSeeking):
    """Drives to ``goal`` (x, y): cruise spin ``speed``, steering by a difference between the wheels
    of ``turn`` x the heading error (radians) minus ``damp`` x the yaw rate (radians per round):
    without the damping the robot, once turning, overshoots (its yaw has inertia and only the
    tyres' grip to stop it). Stops (targets 0) within ``reach`` of the goal.
    """

    def __init__(self, goal: Any, speed: float = 0.15, turn: float = 0.25, damp: float = 100.0,
                 reach: float = 5.0, **kw: Any) -> None:  # fmt: skip
        super().__init__(goal, speed, reach, **kw)
        self.turn, self.damp = turn, damp

    def steer(self, e: float, dist: float, rate: float) -> tuple[float, float]:
        u = float(np.clip(self.turn * e - self.damp * rate, -self.speed, self.speed))
        return (self.speed - u, self.speed + u)


def gripper_scene(*, gravity: float = 0.002, tau: float = 0.05, thread: int = 24,
                  damping: float = 0.001) -> S.Scene:  # fmt: skip
    """Two fingers (held 2 x 2 x 3 blocks, driven kinematically) on either side of the middle of a
    ``thread`` of atoms (bonds to index neighbours, 1.6 apart) lying on a held floor: a
    :class:`previs.Scene`. ``damping`` on the thread (air drag) lets its swing die down and keeps it
    from sliding for ever on the frictionless floor once let go.

    Components: ``floor``, ``thread`` (gravity on it only), ``finger_l``, ``finger_r``. Collisions:
    fingers-thread, thread-floor; the thread may pass through itself (the paper's sparse matter)."""
    sc = S.Scene(tau=tau, rounds=4200, name="gripper carrying a thread")
    sc.add(S.plane("floor", (50, 14), 1.0, (14.5, -0.5, 0.0), bonds="none", held=True))
    x0 = -(thread - 1) / 2 * 1.6
    sc.add(S.string("thread", thread, (x0, 0, 2.0), (1.6, 0, 0), bonds=S.chain(1), gravity=(0, 0, -gravity),
                    damping=damping))  # fmt: skip
    sc.add(S.block("finger_l", (2, 2, 3), 1.8, (0, 3.9, 3.8), bonds="none", held=True))
    sc.add(S.block("finger_r", (2, 2, 3), 1.8, (0, -3.9, 3.8), bonds="none", held=True))
    sc.collide("finger_l", "thread")
    sc.collide("finger_r", "thread")
    sc.collide("thread", "floor")
    return sc


class GripperController:
    """Closes the fingers on the thread, grips it by bonding when both touch it, lifts it by
    ``lift``, carries it ``carry`` along +x, lowers it and lets go.

    Acts on no atoms by impulses: it steers two kinematic paths (``Keyframes`` for the fingers'
    displacement) and makes and breaks the grip's bonds. Attach with :meth:`attach`. ``log``: list of
    ``(round, event)``.
    """

    def __init__(self, lift: float = 12.0, carry: float = 20.0, close_rounds: int = 300,
                 move_rounds: int = 900) -> None:  # fmt: skip
        self.lift, self.carry = lift, carry
        self.close_rounds, self.move_rounds = close_rounds, move_rounds
        self.log: list[tuple[int, str]] = []

    def attach(self, sim, every: int = 5):
        from . import drive

        self.sim = sim
        self.grip = Grip(sim, ["finger_l", "finger_r"], "thread", reach=2.3)
        self.phase, self.t0 = "close", 0
        self.path_l = _Segments()
        self.path_r = _Segments()
        self.path_l.go(0, self.close_rounds, [0, -1.6, 0])
        self.path_r.go(0, self.close_rounds, [0, 1.6, 0])
        drive(sim, "finger_l", self.path_l, every=every, name="finger_l")
        drive(sim, "finger_r", self.path_r, every=every, name="finger_r")
        senses = {"touch_l": Contacts("finger_l", "thread"), "touch_r": Contacts("finger_r", "thread")}
        return sim.add_controller(self, every=every, senses=senses, name="gripper")

    def step(self, s: Senses) -> None:
        n = s.round
        if self.phase == "close" and len(s.touch_l) and len(s.touch_r):
            self.path_l.stop(n)
            self.path_r.stop(n)
            made = self.grip.close()
            self.log.append((n, f"grip ({made} bonds)"))
            self.phase, self.t0 = "lift", n + 50
            for p in (self.path_l, self.path_r):
                p.go(self.t0, self.t0 + self.move_rounds, [0, 0, self.lift])
                p.go(self.t0 + self.move_rounds, self.t0 + 2 * self.move_rounds, [self.carry, 0, 0])
                p.go(self.t0 + 2 * self.move_rounds + 600, self.t0 + 3 * self.move_rounds + 600,
                     [0, 0, -self.lift + 1.5])  # fmt: skip
        elif self.phase == "lift" and n >= self.t0 + 3 * self.move_rounds + 600:
            self.grip.open()
            self.log.append((n, "release"))
            self.phase = "done"
        elif self.phase == "close" and n > self.close_rounds + 100:
            raise RuntimeError("the fingers closed without touching the thread")


class _Segments:
    """A displacement path made of smooth moves appended while running."""

    def __init__(self) -> None:
        self.keys = Keyframes([0], [[0.0, 0.0, 0.0]])
        self.moves: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        self.here = np.zeros(3)

    def go(self, t0: float, t1: float, by: Any) -> None:
        a = self.here.copy()
        self.here = a + np.asarray(by, float)
        self.moves.append((t0, t1, a, self.here.copy()))

    def stop(self, n: float) -> None:
        """Stay where the path is at round ``n``: drop later moves."""
        p = self(n)
        self.moves = [m for m in self.moves if m[1] <= n]
        self.here = p
        self.moves.append((n, n + 1, p, p))

    def __call__(self, n: float) -> np.ndarray:
        for t0, t1, a, b in self.moves:
            if n <= t0:
                return a
            if n < t1:
                return Keyframes([t0, t1], [a, b])(n)
        return self.here.copy()


class Tyres:
    """Tyre grip: Coulomb friction at the contacts of the wheels with the floor, as impulses.

    Emergent friction between a ring of atoms and a plane (bumps between the floor's atoms) is too
    weak and erratic for a driven robot: measured on the held floor, the wheels rolled 2 to 20
    times the distance the robot went, and on an uneven floor it turned up to 2.5 rad unsteered.
    So the robot wears tyres, a software component like any other: for each rim atom touching the
    floor it takes ``grip`` (0..1) of the pair's relative velocity across the contact normal away,
    at most ``mu`` times the collision force pressing them together (times ``every``), and gives the
    floor atom the opposite impulse (Newton's third law: an elastic floor is dragged along).
    Acts on ``["wheel_l", "wheel_r", "floor"]`` with :meth:`senses`.
    """

    def __init__(self, grip: float = 0.5, mu: float = 3.0) -> None:
        self.grip, self.mu = float(grip), float(mu)

    @staticmethod
    def senses() -> dict:
        return {"touch": Contacts(["wheel_l", "wheel_r"], "floor")}

    def reset(self, s: Senses) -> None:
        self.slot = np.full(s.sim.world.model.n_atoms, -1, np.int64)
        self.slot[s.atoms] = np.arange(len(s.atoms))

    def step(self, s: Senses) -> None:
        c = s.touch
        if not len(c):
            return
        p, v = s.frame.positions, s.frame.velocities
        d = p[c[:, 1]] - p[c[:, 0]]
        dist = np.linalg.norm(d, axis=1)
        n = d / dist[:, None]
        press = dist * np.maximum(0.0, 4.0 / dist**2 - 1.0)  # the collision force's size
        rel = v[c[:, 0]] - v[c[:, 1]]
        tang = rel - np.einsum("ij,ij->i", rel, n)[:, None] * n
        j = -self.grip * 0.5 * tang  # half to each atom: the pair's relative slip times grip
        size = np.linalg.norm(j, axis=1)
        cap = self.mu * press * s.every
        j *= np.minimum(1.0, cap / np.maximum(size, 1e-300))[:, None]
        np.add.at(s.impulse, self.slot[c[:, 0]], j)
        np.add.at(s.impulse, self.slot[c[:, 1]], -j)


def wheeled_simulation(floor: str = "held", *, tyre_every: int = 2, grip: float = 0.5, **kw: Any):
    """A :class:`~previs.Simulation` of :func:`wheeled_robot` (``kw`` passed on) with its
    :class:`Tyres` attached (every ``tyre_every`` rounds); add a motor or steering controller with
    :func:`attach_drive`."""
    sim = wheeled_scene(floor, **kw).simulation()
    sim.add_controller(Tyres(grip), ["wheel_l", "wheel_r", "floor"], every=tyre_every,
                       senses=Tyres.senses(), name="tyres")  # fmt: skip
    return sim


def attach_drive(sim, controller: WheelMotor, every: int = 10, name: str = "drive"):
    """Attach a :class:`WheelMotor` (or a steering subclass) to the robot's wheels."""
    return sim.add_controller(controller, ["wheel_l", "wheel_r"], every=every, senses=wheel_senses(),
                              name=name)  # fmt: skip


TYRE_MU = 1.0  # wheels-floor friction of scenes/robotics/wheeled-friction.toml


def robot_scenes() -> dict[str, S.Scene]:
    """The scenes of ``scenes/robotics``, by file name, with their ``[[controller]]`` tables
    (``examples/write_robot_scenes.py`` writes them; a test checks the files match)."""
    from dataclasses import replace

    from .scenetable import ControllerSpec

    wheels, every = ["wheel_l", "wheel_r"], 10
    tyres = ControllerSpec("previs.control.robots:Tyres", {}, [*wheels, "floor"], 2, "tyres")
    goal = [58.0, 14.0]
    out = {}
    sc = gripper_scene()
    sc.description = "Robot 1: two fingers close on a thread, grip it by bonding, lift, carry and lower it."
    sc.extras["controller"] = [
        ControllerSpec("previs.control.robots:GripperController", {}, None, 5, "gripper")
    ]
    out["gripper.toml"] = sc
    for floor in ("held", "elastic"):
        sc = wheeled_scene(floor, yaw=0.4)
        sc.description = f"Robot 2: steered from a wrong heading to the goal {goal}, on a {floor} floor."
        steer = ControllerSpec("previs.control.robots:GoalSteering", {"goal": goal}, wheels, every, "steer")
        # tyres every round here: on the rigid floor the wheels bounce, and grip sampled every 2
        # rounds misses contacts (it took 2820 rounds to arrive instead of 1960)
        sc.extras["controller"] = [replace(tyres, every=1), steer]
        out[f"wheeled-{floor}.toml"] = sc
    sc = wheeled_scene("held", yaw=0.4, friction=TYRE_MU)
    sc.description = (
        f"Robot 2b: steered from a wrong heading to the goal {goal} on a held floor, gripping by"
        f" Coulomb friction (mu {TYRE_MU}) between wheels and floor: no Tyres controller."
    )
    sc.extras["controller"] = [
        ControllerSpec("previs.control.robots:GoalSteering", {"goal": goal}, wheels, every, "steer")
    ]
    out["wheeled-friction.toml"] = sc
    sc = wheeled_scene("held", flat="wheel_l")
    sc.rounds = 2000
    sc.description = (
        "Robot 3: both wheels driven alike, open loop; the left tyre is flat and the robot veers."
    )
    motor = ControllerSpec("previs.control.robots:WheelMotor", {"left": 0.15, "right": 0.15}, wheels, every,
                           "motor")  # fmt: skip
    sc.extras["controller"] = [tyres, motor]
    out["flat-tyre.toml"] = sc
    sc = wheeled_scene("held", yaw=0.6)
    sc.rounds = 2400
    sc.description = "Robot 4: a neural net (weights in steer_mlp.json) steers the robot to the goal."
    net = {"weights": "scenes/robotics/steer_mlp.json", "goal": [58.0, 17.0]}
    sc.extras["controller"] = [
        tyres,
        ControllerSpec("previs.control.mlp:mlp_steering", net, wheels, every, "mlp"),
    ]
    out["mlp-robot.toml"] = sc
    from .arms import arm_scenes

    out.update(arm_scenes())  # robots with joints and bounded motors
    return out
