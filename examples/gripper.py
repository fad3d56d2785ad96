"""Robot 1: a two-finger gripper closes on a thread, lifts it, carries it 20 radii and lets go.

    python examples/gripper.py

The fingers are held atoms driven along smooth paths; the controller closes them until both touch
the thread (contact sensors), grips it by bonding, and moves on. Nothing tells the thread how to
hang: it sags from the grip and swings when the carry stops (the paper's section 3 robot).
"""

import time
from pathlib import Path

from previs import scenefile

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "robotics" / "gripper.toml"


def main() -> dict:
    sim = scenefile.load(SCENE).simulation()  # the scene file attaches its [[controller]]
    names = sim.names
    grip = next(h.fn.target for h in sim.hooks if h.name == "gripper")
    th, fl = names["thread"], names["finger_l"]
    out = {"sag": [], "swing": []}
    t0 = time.perf_counter()
    while sim.world.round < 4200:
        sim.run(50)
        p = sim.world.positions
        t, f = p[th], p[fl].mean(axis=0)
        if grip.phase == "lift":
            out["sag"].append(t[len(th) // 2, 2] - t[[0, -1], 2].mean())
            out["swing"].append((sim.world.round, t[:, 0].mean() - f[0]))
        if sim.world.round % 600 == 0:
            print(f"round {sim.world.round:5d} {grip.phase:5s}: thread centre {t.mean(axis=0).round(1)}, "
                  f"ends at height {t[0, 2]:.1f} and {t[-1, 2]:.1f}, fingers at {f.round(1)}")  # fmt: skip
    dt = time.perf_counter() - t0
    out["log"], out["centre"] = grip.log, sim.world.positions[th].mean(axis=0)
    print("events:", grip.log)
    sag, at = max(out["sag"]), out["centre"].round(1)
    print(f"the thread sagged up to {sag:.1f} radii below the grip; carried to {at}")
    print(f"{sim.world.round} rounds in {dt:.2f} s; time in Python hooks {sim.timing['hooks']:.2f} s")
    return out


if __name__ == "__main__":
    main()
