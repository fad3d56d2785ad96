"""Robot 2: a wheeled robot steered to a goal, on a held (rigid) floor and on an elastic one.

    python examples/wheeled_robot.py

The elastic floor is held only at its border; gravity acts on the robot alone, so the floor caves
in under it (the paper's section 4). The same controller (GoalSteering, every 10 rounds) drives
both (with the tyres, every 2 rounds: see ``previs.control.robots.Tyres``); compare the rounds to
arrive. The scenes are ``scenes/robotics/wheeled-held.toml`` and ``wheeled-elastic.toml``.
"""

import time
from pathlib import Path

from previs import scenefile

SCENES = Path(__file__).resolve().parent.parent / "scenes" / "robotics"


def drive_to_goal(floor: str, rounds: int = 4000) -> dict:
    sim = scenefile.load(SCENES / f"wheeled-{floor}.toml").simulation()  # with its [[controller]]s
    ctl = next(h.fn.target for h in sim.hooks if h.name == "steer")
    floor_atoms = sim.atoms("floor")
    dip = 0.0
    t0 = time.perf_counter()
    while sim.world.round < rounds and ctl.arrived is None:
        sim.run(100)
        dip = max(dip, -float(sim.world.positions[floor_atoms, 2].min()))
    return {"floor": floor, "arrived": ctl.arrived, "dip": dip, "seconds": time.perf_counter() - t0}


def main() -> list[dict]:
    res = [drive_to_goal("held"), drive_to_goal("elastic")]
    for r in res:
        print(f"{r['floor']:8s} floor: arrived at round {r['arrived']}, floor caved in by {r['dip']:.2f} "
              f"radii ({r['seconds']:.1f} s)")  # fmt: skip
    return res


if __name__ == "__main__":
    main()
