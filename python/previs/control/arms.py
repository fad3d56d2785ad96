"""Robots with joints (``scenes/robotics``): a two-finger gripper with a wrist, a friction gripper,
a two-link arm.

The wrist gripper and the arm are made of rigid blocks of atoms (every atom bonded to every
other) joined by the hinges and sliders of :mod:`.joints`, driven by the bounded motors of
:mod:`.motors`, as ``[[joint]]`` and ``[[motor]]`` tables, so their scene files say everything;
the friction gripper's palm is held and its pads are free atoms kept flat by their sliders. The
robots feel no gravity (their motors carry them, as a real arm's servos do); what they handle
does.

- :func:`wrist_gripper_scene`: a carriage (a PD motor with force and torque limits) holds a palm
  by a vertical wrist hinge; two fingers slide on the palm (sliders with a force limit). The
  fingers close on a soft ball with at most ``squeeze`` each and stop at it; the grip is then
  made by bonds (:class:`~.grasp.GripEvents`), the ball lifted, turned a quarter turn by the wrist,
  carried and put down. The grip force of each finger is logged (:class:`~.contacts.ContactLog`).
- :func:`friction_gripper_scene`: two pads on force-limited sliders pick up a soft ball or a
  thread by Coulomb friction alone, no bonds: it holds when ``2 mu F >= m g``.
- :func:`arm_scene`: a held base, a shoulder hinge, an upper arm, an elbow hinge, a forearm; the
  forearm's tip grips one end of a thread lying on the floor (bonds), the arm lifts it, swings it
  up over the base to the other side and lays it down there.

The wrist gripper and the arm grip by bonds; the friction gripper by friction alone (see
docs/grasping.md).
"""

from __future__ import annotations

import numpy as np

from .. import scene as S
from ..errors import ModelError
from ..units import Units
from . import scenekeys
from .scenetable import ControllerSpec

__all__ = ["soft_ball", "wrist_gripper_scene", "friction_gripper_scene", "arm_scene", "arm_scenes"]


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
    out = {"wrist-gripper.toml": g, "two-link-arm.toml": a}
    for obj, name, robot, what in (
        ("ball", "friction-gripper.toml", "7", "a soft ball"),
        ("thread", "friction-gripper-thread.toml", "7b", "a thread"),
    ):
        f = friction_gripper_scene(obj)
        f.description = (
            f"Robot {robot}: two pads on force-limited sliders pick up {what} by Coulomb friction alone"
            " (mu 0.6, grip force 1.5 times m g / 2 mu), lift it, hold it and put it down."
        )
        out[name] = f
    return out


FACE = round(3.2 / np.sqrt(2), 9)  # the soft ball's flat face from its centre, turned 45 degrees


def friction_gripper_scene(
    obj: str = "ball",
    *,
    squeeze: float | None = None,
    mu: float = 0.6,
    gravity: float = 0.00245,
    tau: float = 0.02,
) -> S.Scene:
    """A two-finger gripper that picks up ``obj`` by friction alone: ``"ball"``, the 33-atom soft
    ball on the floor (turned 45 degrees, so that each pad meets a flat face), lifted 3 radii;
    ``"thread"``, a 6-atom thread lying on a beam one atom wide (the pads straddle the beam),
    lifted 4 radii so that it hangs clear of the beam.

    A held palm (the arm's end, on a ``law = "path"`` motor) carries two pads of 9 x 9 free atoms
    0.5 radii apart on sliders across it. Each slider's motor pushes its pad toward the object with
    at most ``squeeze`` (the grip force: impulse a round; default 1.5 times ``m g / (2 mu)``), its
    target 4 radii beyond the object so that it pushes at its limit; the slider's own constraint
    keeps the pad flat and carries it with the palm. The pads start touching the object (no
    impact) and are damped (0.05: they settle on it instead of bouncing). Coulomb friction ``mu``
    between pads and object; no bonds are made. The palm lifts over rounds 900-2900 (smooth: its
    acceleration peaks at 9 % of g for the ball, 12 % for the thread), holds to 3500 and puts the
    object down by 4300; the fingers open over 4400-4600. ``tau`` 0.02 keeps static friction's
    creep small (docs/grasping.md); units 5 mm, 0.158 ms and 1 g make ``gravity`` 9.81 m/s^2."""
    if obj not in ("ball", "thread"):
        raise ModelError(f"the friction gripper picks up 'ball' or 'thread', got {obj!r}")
    atoms = 33 if obj == "ball" else 6
    if squeeze is None:
        squeeze = round(1.5 * atoms * gravity / (2 * mu), 4)
    sc = S.Scene(tau=tau, rounds=4700, name=f"two-finger friction gripper lifting a {obj}")
    sc.units = Units(length="5 mm", time="0.158 ms", mass="1 g", tau=tau)
    g = (0, 0, -gravity)
    if obj == "ball":
        z, touch = 5.2, FACE + 2.0
        sc.add(S.plane("floor", (16, 16), 1.0, (0.0, 0.0, 0.0), bonds="none", held=True))
        sc.add(soft_ball("ball", (0.0, 0.0, z), gravity=g, damping=0.002, rotate=((0, 0, 1), 45.0)))
        sc.collide("ball", "floor")
    else:
        z, touch = 2.0, 2.0
        # a beam one atom wide under the thread: the pads straddle it as they close on the thread
        sc.add(S.string("beam", 11, (-5.0, 0.0, 0.0), (1.0, 0.0, 0.0), bonds="none", held=True))
        sc.add(S.plane("floor", (12, 12), 1.0, (0.0, 0.0, -6.0), bonds="none", held=True))
        sc.add(S.string("thread", 6, (-4.0, 0.0, z), (1.6, 0.0, 0.0), bonds=S.chain(1), gravity=g,
                        damping=0.002))  # fmt: skip
        sc.collide("thread", "beam")
        sc.collide("thread", "floor")
    sc.add(S.block("palm", (3, 9, 1), (1.0, 1.8, 1.0), (0.0, 0.0, z + 4.0), bonds="none", held=True))
    for side, y in (("finger_l", touch), ("finger_r", -touch)):
        sc.add(S.block(side, (9, 1, 9), 0.5, (0.0, y, z), bonds="none", damping=0.05))
        sc.collide(side, obj, friction=mu)
    scenekeys.tables(sc)
    close = [0, 100, 4400, 4600]
    sc.extras["joint"] = [
        {
            "type": "slider",
            "name": f"close_{side[-1]}",
            "parent": "palm",
            "child": side,
            "rail": [1, 25],
            "position": _keys(close, [0.0, -4.0 * s, -4.0 * s, 0.0]),
            "max_force": squeeze,
            "travel": [-4.5, 0.5] if s > 0 else [-0.5, 4.5],
            "every": 1,
        }
        for side, s in (("finger_l", 1.0), ("finger_r", -1.0))
    ]
    up = [0.0, 0.0, 3.0 if obj == "ball" else 4.0]
    sc.extras["motor"] = [
        {
            "name": "arm",
            "atoms": "palm",
            "law": "path",
            "position": _keys(
                [0, 900, 2900, 3500, 4300], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], up, up, [0.0, 0.0, 0.0]]
            ),  # fmt: skip
            "every": 1,
            "relative": True,
        }
    ]
    sc.extras["controller"] = [
        ControllerSpec(
            "previs.control.contacts:ContactLog",
            {"pairs": [["finger_l", obj], ["finger_r", obj]]},
            None,
            1,
            "contacts",
        )
    ]
    return sc
