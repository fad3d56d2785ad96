"""Software components that act on a model: controllers, sensors, drivers, grasping, events.

The paper's second promise: a software component ("for instance a neural net") attaches to a
model and acts by setting forces on chosen atoms. Here a controller is plain Python attached to a
:class:`~previs.Simulation`::

    sim = previs.Simulation(world, names)
    def steer(s):                                   # s: the round, read-only readings, s.impulse
        heading = s["R"][:, 0]
        return 0.01 * np.cross([0, 0, 1], heading)  # (3,): the same impulse on every atom
    sim.add_controller(steer, "chassis", every=10,
                       senses={"R": Orientation("chassis"), "com": CentreOfMass("chassis")})
    sim.run(5000)

Modules: :mod:`.sensors` (what a controller reads), :mod:`.controller` (how it is called),
:mod:`.drivers` (atoms following a path), :mod:`.grasp` (bonds while running; events),
:mod:`.mlp` (a small neural net and a search that improves it), :mod:`.robots` (robots made of
atoms, used by ``scenes/robotics`` and the examples), :mod:`.scenetable` (the ``[[controller]]``
table of scene files), :mod:`.motors` (bounded actuators: PD motors with force and torque
limits), :mod:`.joints` (hinges and sliders made of atoms), :mod:`.contacts` (contact forces as
sensors, tactile arrays, their logs), :mod:`.arms` (a gripper with a wrist, a two-link arm),
:mod:`.scenekeys` (the ``[[motor]]`` and ``[[joint]]`` tables).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .contacts import ContactForce, ContactLog, Tactile
from .controller import Controller, Senses
from .drivers import Driver, Keyframes
from .grasp import At, Grip, GripEvents, Tear, When, pairs_within, weld
from .joints import Hinge, JointState, Slider
from .motors import Motor, motor
from .sensors import (
    BondStrain,
    CentreOfMass,
    CentreVelocity,
    Contacts,
    Custom,
    Frame,
    Orientation,
    Positions,
    Sensor,
    Touching,
    Velocities,
)

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = [
    "Controller",
    "Senses",
    "Sensor",
    "Frame",
    "Positions",
    "Velocities",
    "CentreOfMass",
    "CentreVelocity",
    "Orientation",
    "Contacts",
    "Touching",
    "BondStrain",
    "Custom",
    "ContactForce",
    "Tactile",
    "ContactLog",
    "Motor",
    "motor",
    "Hinge",
    "Slider",
    "JointState",
    "Keyframes",
    "Driver",
    "Grip",
    "GripEvents",
    "Tear",
    "At",
    "When",
    "pairs_within",
    "weld",
    "drive",
    "tear",
    "at",
    "when",
]


def drive(sim: Simulation, atoms: Any, path: Any, *, every: int = 1, relative: bool = True,
          mode: str = "auto", name: str = "driver",
          max_force: float | None = None) -> Controller:  # fmt: skip
    """Make ``atoms`` follow ``path`` (a function of the round, e.g. :class:`Keyframes`), checked
    every ``every`` rounds, pushing with at most ``max_force`` if given; see :class:`Driver`.
    Returns the controller (``.target.error``, ``.target.force``)."""
    d = Driver(path, relative=relative, mode=mode, max_force=max_force)
    return sim.add_controller(d, atoms, every=every, name=name)


def tear(sim: Simulation, limit: float = 1.5, between: Any = None, *, every: int = 10) -> Tear:
    """Break bonds stretched past ``limit`` x their desired distance, checked every ``every``
    rounds; returns the :class:`Tear` (``.torn``)."""
    t = Tear(limit, between)
    sim.add_hook(t, every, acts=True, name="tear")
    return t


def at(sim: Simulation, round: int, action: Any, name: str = "") -> At:
    """Run ``action(sim)`` before round ``round`` is computed (a scene event)."""
    a = At(round, action)
    sim.add_hook(a, acts=True, rounds=[round], name=name or f"at {round}")
    return a


def when(sim: Simulation, condition: Any, action: Any, *, every: int = 10, once: bool = True,
         name: str = "") -> When:  # fmt: skip
    """Run ``action(sim)`` when ``condition(sim)`` becomes true, checked every ``every`` rounds."""
    w = When(condition, action, once)
    sim.add_hook(w, every, acts=True, name=name or "when")
    return w
