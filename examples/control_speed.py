"""How much calling Python costs: rounds per second of robot 2 (the wheeled robot on the elastic
floor, 710 atoms) with no controller, and with a Python controller every round or every 10 rounds.

    python examples/control_speed.py [--rounds 3000] [--repeat 3]

Between controller calls ``Simulation.run`` steps the engine in one call (GIL released), so a
controller every k rounds costs one Python call per k rounds. Prints the best of ``--repeat``.
"""

import argparse
import time

from previs.control import robots


def rate(setup, rounds: int, repeat: int) -> tuple[float, float]:
    """Best rounds/s over ``repeat`` runs, and the seconds spent in hooks in that run."""
    best, hooks = 0.0, 0.0
    for _ in range(repeat):
        sim = robots.wheeled_scene("elastic", yaw=0.4).simulation()
        setup(sim)
        sim.run(10)  # warm up: first calls, caches
        t = time.perf_counter()
        sim.run(rounds)
        r = rounds / (time.perf_counter() - t)
        if r > best:
            best, hooks = r, sim.timing["hooks"]
    return best, hooks


def steer(every: int):
    def setup(sim):
        robots.attach_drive(sim, robots.GoalSteering((58.0, 14.0)), every=every)

    return setup


def trivial(every: int):
    def setup(sim):
        sim.add_controller(lambda s: None, every=every, name="nothing")

    return setup


def full(sim):  # the robot as shipped: tyres every 2 rounds, steering every 10
    sim.add_controller(robots.Tyres(), ["wheel_l", "wheel_r", "floor"], every=2, senses=robots.Tyres.senses())
    robots.attach_drive(sim, robots.GoalSteering((58.0, 14.0)), every=10)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    cases = {
        "no controller": lambda sim: None,
        "empty controller, every round": trivial(1),
        "steering controller (10 sensors), every round": steer(1),
        "steering controller (10 sensors), every 10 rounds": steer(10),
        "as shipped: tyres every 2 + steering every 10": full,
    }
    out = {}
    base = None
    for name, setup in cases.items():
        r, hooks = rate(setup, a.rounds, a.repeat)
        base = base or r
        per_call = (1 / r - 1 / base) * 1e6
        out[name] = r
        print(f"{name:52s} {r:9,.0f} rounds/s  ({r / base:5.1%} of none; +{per_call:6.1f} us per round)")
    return out


if __name__ == "__main__":
    main()
