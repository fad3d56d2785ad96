"""Robots with joints (``scenes/robotics``): a two-finger gripper with a wrist, a two-link arm.

Both are made of rigid blocks of atoms (every atom bonded to every other) joined by the hinges and
sliders of :mod:`.joints`, driven by the bounded motors of :mod:`.motors`, as ``[[joint]]`` and
``[[motor]]`` tables, so their scene files say everything. The robots feel no gravity (their
motors carry them, as a real arm's servos do); what they handle does.

- :func:`wrist_gripper_scene`: a carriage (a PD motor with force and torque limits) holds a palm
  by a vertical wrist hinge; two fingers slide on the palm (sliders with a force limit). The
  fingers close on a soft ball with at most ``squeeze`` each and stop at it; the grip is then
  made by bonds (:class:`~.grasp.GripEvents`), the ball lifted, turned a quarter turn by the wrist,
  carried and put down. The grip force of each finger is logged (:class:`~.contacts.ContactLog`).
- :func:`arm_scene`: a held base, a shoulder hinge, an upper arm, an elbow hinge, a forearm; the
  forearm's tip grips one end of a thread lying on the floor (bonds), the arm lifts it, swings it
  up over the base to the other side and lays it down there.

Neither needs friction; with friction between the fingers and the ball, the bonding grip can go
(see docs/grasping.md).
"""

from __future__ import annotations

import numpy as np

from .. import scene as S
from ..units import Units
from . import scenekeys
from .scenetable import ControllerSpec

__all__ = ["soft_ball", "wrist_gripper_scene", "arm_scene", "arm_scenes"]


def soft_ball(
    name: str, center=(0.0, 0.0, 0.0), radius: float = 3.2, spacing: float = 1.6, **kw
) -> S.Component:
    """A ball of atoms on a cubic lattice (``spacing``) within ``radius`` of ``center``, each bonded
    to its neighbours within 1.5 ``spacing`` (a soft solid: 33 atoms with the defaults)."""
    k = int(np.floor(radius / spacing))
    g = np.arange(-k, k + 1) * spacing
    p = np.array(
        [(x, y, z) for z in g for y in g for x in g if x * x + y * y + z * z <= radius * radius + 1e-9]
    )
    kw.setdefault("bonds", S.within(1.5 * spacing))
    return S.points(name, (p + np.asarray(center, float)).round(9).tolist(), **kw)


def _keys(rounds, values, interp="smooth") -> dict:
    return {"rounds": list(rounds), "values": values, "interp": interp}


def wrist_gripper_scene(*, squeeze: float = 0.02, gravity: float = 0.00245, tau: float = 0.05) -> S.Scene:
    """The gripper with a wrist picking up a soft ball (see the module's doc). ``squeeze``: each
    finger's force limit (impulse per round summed over its atoms); ``gravity``: on the ball
    (0.00245 = 9.81 m/s^2 in the scene's units: radius 5 mm, round 0.25 ms, atom 1 g)."""
    sc = S.Scene(tau=tau, rounds=5200, name="gripper with a wrist lifting a soft ball")
    sc.units = Units(length="5 mm", time="0.25 ms", mass="1 g", tau=tau)
    sc.add(S.plane("floor", (32, 24), 1.0, (6.0, 0.0, 0.0), bonds="none", held=True))
    sc.add(soft_ball("ball", (0.0, 0.0, 5.2), gravity=(0, 0, -gravity), damping=0.002))
    sc.add(S.block("carriage", (3, 3, 2), 1.6, (0.0, 0.0, 17.6), bonds="all"))
    sc.add(S.block("palm", (2, 7, 1), 1.6, (0.0, 0.0, 15.2), bonds="all"))
    for side, y in (("finger_l", 6.6), ("finger_r", -6.6)):
        sc.add(S.block(side, (2, 1, 4), 1.6, (0.0, y, 11.2), bonds="all"))
    for f in ("finger_l", "finger_r"):
        sc.collide(f, "ball")
        sc.collide(f, "floor")
    sc.collide("ball", "floor")
    sc.collide("palm", "ball")
    down, up = -4.6, 3.0
    scenekeys.tables(sc)  # the joints and motors below join its simulations
    sc.extras["joint"] = [
        {
            "type": "hinge",
            "name": "wrist",
            "parent": "carriage",
            "child": "palm",
            "axle": [4, 13],
            "angle": _keys([2100, 2900], [0.0, float(np.pi / 2)]),
            "max_torque": 0.5,
            "angles": [-2.0, 2.0],
            "every": 1,
        },
        {
            "type": "slider",
            "name": "close_l",
            "parent": "palm",
            "child": "finger_l",
            "rail": [0, 12],
            "position": _keys([700, 1100, 4500, 4800], [0.0, -3.0, -3.0, 0.0], "linear"),
            "max_force": squeeze,
            "travel": [-4.0, 0.5],
            "every": 1,
        },
        {
            "type": "slider",
            "name": "close_r",
            "parent": "palm",
            "child": "finger_r",
            "rail": [0, 12],
            "position": _keys([700, 1100, 4500, 4800], [0.0, 3.0, 3.0, 0.0], "linear"),
            "max_force": squeeze,
            "travel": [-0.5, 4.0],
            "every": 1,
        },
    ]
    path = [
        [0, 0, 0],
        [0, 0, down],
        [0, 0, down],
        [0, 0, up],
        [0, 0, up],
        [10, 0, up],
        [10, 0, round(down + 0.6, 9)],
    ]
    sc.extras["motor"] = [
        {
            "name": "carriage",
            "atoms": "carriage",
            "law": "pd",
            "position": _keys([0, 600, 1300, 2000, 2900, 3600, 4300], path),
            "turn": {"axis": [0, 0, 1], "degrees": 0.0},
            "max_force": 0.6,
            "max_torque": 2.0,
            "response": 60.0,
            "every": 1,
            "relative": True,
        },
    ]
    sc.extras["controller"] = [
        ControllerSpec(
            "previs.control.grasp:GripEvents",
            {"gripper": ["finger_l", "finger_r"], "obj": "ball", "at": 1250, "release": 4450, "reach": 2.3},
            None,
            10,
            "grip",
        ),
        ControllerSpec(
            "previs.control.contacts:ContactLog",
            {"pairs": [["finger_l", "ball"], ["finger_r", "ball"]]},
            None,
            1,
            "contacts",
        ),
    ]
    return sc


def arm_scene(*, gravity: float = 0.002, tau: float = 0.05, pick=(0.4, 1.0), place=(-3.54, -1.0)) -> S.Scene:
    """The two-link arm carrying a thread (see the module's doc): ``pick`` and ``place`` are the
    (shoulder, elbow) angles, radians, where it grips the thread's end and where it lets go."""
    sc = S.Scene(tau=tau, rounds=6500, name="two-link arm carrying a thread")
    sc.add(S.plane("floor", (44, 10), 1.0, (0.0, 0.0, 0.0), bonds="none", held=True))
    sc.add(S.block("base", (2, 2, 2), 1.6, (0.0, 0.0, 14.0), bonds="all", held=True))
    sc.add(S.block("upper", (5, 2, 2), 1.6, (5.6, 0.0, 14.0), bonds="all", damping=0.002))
    sc.add(S.block("fore", (5, 2, 2), 1.6, (13.6, 0.0, 14.0), bonds="all", damping=0.002))
    sc.add(
        S.string(
            "thread",
            8,
            (6.0, 0.0, 2.0),
            (1.6, 0.0, 0.0),
            bonds=S.chain(1),
            gravity=(0, 0, -gravity),
            damping=0.002,
        )
    )
    sc.collide("thread", "floor")
    sc.collide("fore", "floor")
    sc.collide("upper", "floor")
    sc.collide("fore", "thread")
    keys = [0, 900, 1700, 3000, 4300, 5100]  # reach down, grip, up over the top, down the far side
    shoulder = _keys(keys, [0.0, pick[0], pick[0], -np.pi / 2, place[0], place[0]])
    elbow = _keys(keys, [0.0, pick[1], pick[1], 0.0, place[1], place[1]])
    scenekeys.tables(sc)  # the joints and motors below join its simulations
    sc.extras["joint"] = [
        {
            "type": "hinge",
            "name": "shoulder",
            "parent": "base",
            "child": "upper",
            "axle": [5, 7],
            "angle": shoulder,
            "max_torque": 4.0,
            "response": 100.0,
            "every": 1,
        },
        {
            "type": "hinge",
            "name": "elbow",
            "parent": "upper",
            "child": "fore",
            "axle": [14, 19],
            "angle": elbow,
            "max_torque": 2.0,
            "response": 100.0,
            "angles": [-2.4, 2.4],
            "every": 1,
        },
    ]
    sc.extras["controller"] = [
        ControllerSpec(
            "previs.control.grasp:GripEvents",
            {"gripper": "fore", "obj": "thread", "at": 1500, "release": 5300, "reach": 2.3},
            None,
            10,
            "grip",
        ),
    ]
    return sc


def arm_scenes() -> dict[str, S.Scene]:
    """The jointed robots' scene files, by name (written by ``examples/write_robot_scenes.py``)."""
    g = wrist_gripper_scene()
    g.description = (
        "Robot 5: fingers on sliders close on a soft ball with a bounded force, a wrist hinge turns it,"
        " a PD carriage lifts and carries it."
    )
    a = arm_scene()
    a.description = (
        "Robot 6: a two-link arm with hinge joints picks up a thread's end and lays it down on the far side."
    )
    return {"wrist-gripper.toml": g, "two-link-arm.toml": a}
