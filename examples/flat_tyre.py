"""Robot 3: the wheeled robot with a flat tyre veers off course (the paper's section 5).

    python examples/flat_tyre.py [--rounds 2000]

Both wheels are driven at the same spin, open loop; the left wheel's ring is elastic (bound to 2
neighbours each side, to the hubs by every fourth atom) and flattens under the load.
"""

import argparse

import numpy as np

from previs.control import robots


def drive_straight(flat: str | None, rounds: int = 2000) -> dict:
    sim = robots.wheeled_simulation("held", flat=flat)
    motor = robots.WheelMotor(0.15, 0.15)
    c = robots.attach_drive(sim, motor)
    ch = sim.atoms("chassis")
    start = sim.world.positions[ch].mean(axis=0)
    sim.run(rounds)
    end = sim.world.positions[ch].mean(axis=0)
    yaw = robots.heading(c.sensors["R"].read(sim.frame()))
    return {"flat": flat, "travel": end - start, "yaw": yaw}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2000)
    rounds = ap.parse_args(argv).rounds
    res = [drive_straight(None, rounds), drive_straight("wheel_l", rounds)]
    for r in res:
        d = r["travel"]
        what = "flat left tyre" if r["flat"] else "good tyres"
        print(f"{what:15s}: went {np.hypot(d[0], d[1]):5.1f} radii, sideways {d[1]:+5.1f}, "
              f"heading now {np.degrees(r['yaw']):+6.1f} degrees")  # fmt: skip
    return res


if __name__ == "__main__":
    main()
