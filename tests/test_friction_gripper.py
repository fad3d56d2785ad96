"""The friction gripper of scenes/robotics (``friction-gripper.toml``, ``friction-gripper-thread.toml``):
two pads on force-limited sliders pick up a soft ball and a thread by Coulomb friction alone
(no bonds). The grip holds when 2 mu F >= m g and slips below (docs/grasping.md has the squeeze
sweep: ``python tests/test_friction_gripper.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from previs import scenefile
from previs.control.arms import friction_gripper_scene

ROBOTICS = Path(__file__).resolve().parent.parent / "scenes" / "robotics"
MU, G = 0.6, 0.00245
ATOMS = {"ball": 33, "thread": 6}
SUPPORT = {"ball": ("floor",), "thread": ("beam", "floor")}
LIFT = {"ball": 3.0, "thread": 4.0}
START, HOLD, END = 900, 2900, 3500  # the lift starts; the hold starts; the hold ends


def predicted(obj: str) -> float:
    """The grip force at which Coulomb's law just holds the object: 2 mu F = m g."""
    return ATOMS[obj] * G / (2 * MU)


def pick(obj: str, squeeze: float) -> dict:
    """Run the gripper with grip force ``squeeze`` to the end of the hold (600 rounds after the
    lift stops). It **holds** when the object hangs in the grip then, off its support (touching
    neither floor nor beam) and risen by more than a quarter of the lift; it **slips** otherwise
    (a slipping object is back on its support by then). ``rose``: how far the object rose, over
    the lift; ``slip``: how far its atoms in the grip slid down the fingers over the hold."""
    sim = friction_gripper_scene(obj, squeeze=squeeze, mu=MU).simulation()
    atoms, fingers = sim.atoms(obj), np.r_[sim.atoms("finger_l"), sim.atoms("finger_r")]
    support = np.concatenate([sim.atoms(s) for s in SUPPORT[obj]])

    def touching(other: np.ndarray) -> np.ndarray:  # the object's atoms that touch ``other``
        c = sim.world.contacts()
        a, b = np.isin(c, atoms), np.isin(c, other)
        return np.unique(np.r_[c[a[:, 0] & b[:, 1], 0], c[a[:, 1] & b[:, 0], 1]])

    def gap(gripped: np.ndarray) -> float:  # how far the fingers are above the gripped atoms
        p = sim.world.positions
        return float(p[fingers, 2].mean() - p[gripped, 2].mean()) if len(gripped) else 0.0

    sim.run(START)
    z0 = float(sim.world.positions[atoms, 2].mean())
    sim.run(HOLD - START)
    gripped = touching(fingers)
    before = gap(gripped)
    sim.run(END - HOLD)
    rose = (float(sim.world.positions[atoms, 2].mean()) - z0) / LIFT[obj]
    on_support = len(touching(support)) > 0
    held = not on_support and rose > 0.25
    return {
        "squeeze": squeeze,
        "rose": rose,
        "slip": gap(gripped) - before,
        "on_support": on_support,
        "held": held,
    }


@pytest.mark.parametrize("obj", ["ball", "thread"])
def test_the_friction_gripper_holds_at_15_percent_above_the_predicted_force_and_slips_below(obj):
    below, above = (pick(obj, f * predicted(obj)) for f in (0.85, 1.15))
    assert not below["held"] and above["held"], (below, above)
    assert above["rose"] > below["rose"] + 0.2, (below, above)


def test_the_shipped_friction_gripper_scenes_grip_by_friction_alone():
    for name, obj in (("friction-gripper.toml", "ball"), ("friction-gripper-thread.toml", "thread")):
        scene = scenefile.load(ROBOTICS / name)
        model = scene.build().model
        names = scene.build().names
        g = {n: int(model.groups[names[n][0]]) for n in ("finger_l", "finger_r", obj)}
        assert model.friction(g["finger_l"], g[obj]) == model.friction(g["finger_r"], g[obj]) == MU
        assert not any(c.object.endswith("GripEvents") for c in scene.extras.get("controller", []))
        limits = [j["max_force"] for j in scene.extras["joint"]]
        assert limits == [pytest.approx(1.5 * predicted(obj), rel=5e-3)] * 2  # the grip force (4 digits)


if __name__ == "__main__":
    import sys

    for obj in sys.argv[1:] or ["ball", "thread"]:
        row = []
        for f in (0.5, 0.7, 0.85, 0.95, 1.05, 1.15, 1.3, 1.5, 2.0, 3.0):
            r = pick(obj, f * predicted(obj))
            row.append(f"{'holds' if r['held'] else 'slips'} ({r['rose']:.2f})")
            print(obj, f, r, flush=True)
        print(
            f"| {obj} | {ATOMS[obj] * G:.4f} | {predicted(obj):.4f} | " + " | ".join(row) + " |", flush=True
        )
