"""A real gripper from its URDF picks up a thread lying on a floor and lifts it.

    python examples/panda_hand_thread.py

The Franka Panda hand of the ``example-robot-data`` package (``pip install example-robot-data``)
is read from its URDF by ``scenes/robotics/panda-hand-thread.toml``: the hand's collision mesh and
the two fingers' boxes become atoms, the two prismatic finger joints (one mimics the other)
become sliders with a bounded force. The held hand comes down, a joint-space controller closes
``panda_finger_joint1`` from 2 cm to 0, the fingers stop on the thread, and friction between the
fingertips and the thread lifts it when the hand goes up. Nothing bonds the thread to the fingers.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from previs import scenefile

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "robotics" / "panda-hand-thread.toml"


def main(rounds: int | None = None) -> dict:
    scene = scenefile.load(SCENE)
    sim = scene.simulation()
    n = scene.rounds if rounds is None else rounds
    names = sim.names
    th, left, right = names["thread"], names["panda_leftfinger"], names["panda_rightfinger"]
    joints = sim.robot_joints["panda"]
    print(f"hand {len(names['panda_hand'])} atoms (held), fingers {len(left)} and {len(right)} atoms, "
          f"thread {len(th)} atoms; joints {', '.join(joints.names())}")  # fmt: skip
    rest = float(sim.world.positions[th, 2].min())
    t0 = time.perf_counter()
    while sim.world.round < n:
        sim.run(min(100, n - sim.world.round))
        p = sim.world.positions
        if sim.world.round % 300 == 0 or sim.world.round == n:
            print(f"round {sim.world.round:5d}: finger opening {joints.position('panda_finger_joint1'):5.2f} "
                  f"radii, fingertips at height {p[left, 2].min():5.2f}, thread lowest atom "
                  f"{p[th, 2].min():5.2f}")  # fmt: skip
    dt = time.perf_counter() - t0
    p = sim.world.positions
    t, yl, yr = p[th], p[left, 1].max(), p[right, 1].min()
    tips = p[np.concatenate([left, right])]
    inside = (t[:, 1] > yl) & (t[:, 1] < yr)  # between the two fingers' inner faces
    inside &= (t[:, 0] >= tips[:, 0].min()) & (t[:, 0] <= tips[:, 0].max())  # under the fingertips
    inside &= (t[:, 2] >= tips[:, 2].min() - 1) & (t[:, 2] <= tips[:, 2].max())
    between = int(inside.sum())
    low = float(t[:, 2].min())
    print(f"the thread rested at height {rest:.2f}; its lowest atom is now at {low:.2f} "
          f"({low - rest:.2f} above where it lay), {between} atoms between the fingers "
          f"(y {yl:.2f} .. {yr:.2f}), finger force {joints.effort('panda_finger_joint1'):.3f}")  # fmt: skip
    print(f"{sim.world.round} rounds in {dt:.1f} s; time in Python hooks {sim.timing['hooks']:.1f} s")
    return {"low": low, "rest": rest, "between": between, "centre": np.asarray(t.mean(axis=0))}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=None, help="rounds to run (default: the scene's)")
    main(ap.parse_args().rounds)
