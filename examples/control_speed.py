"""How much calling Python costs: rounds per second of robot 2 (the wheeled robot on the elastic
floor, 710 atoms) with no controller, and with a Python controller every round or every 10 rounds.

    python examples/control_speed.py [--rounds 3000] [--repeat 3]

Between controller calls ``Simulation.run`` steps the engine in one call (GIL released), so a
controller every k rounds costs one Python call per k rounds. Prints the best of ``--repeat``, in
wall and CPU time, and the wall time per round spent in the engine and in Python hooks (the robot
driven moves and the floor deforms, so the engine's own share differs from the robot at rest).
"""

import argparse
import time

from previs.control import robots


def rate(setup, rounds: int) -> tuple[float, float, float, float]:
    """``(rounds per wall second, rounds per CPU second, engine us per round, hooks us per round)``
    of one run. CPU time (this process; the engine runs on one thread below 1,024 atoms) is steadier
    than wall time on a busy machine."""
    sim = robots.wheeled_scene("elastic", yaw=0.4).simulation()
    setup(sim)
    sim.run(10)  # warm up: first calls, caches
    sim.timing.update(engine=0.0, hooks=0.0)
    t, c = time.perf_counter(), time.process_time()
    sim.run(rounds)
    w, c = rounds / (time.perf_counter() - t), rounds / (time.process_time() - c)
    return w, c, sim.timing["engine"] / rounds * 1e6, sim.timing["hooks"] / rounds * 1e6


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
    best: dict[str, tuple] = {}
    for _ in range(a.repeat):  # interleaved, so that a busy spell hits every case alike
        for name, setup in cases.items():
            r = rate(setup, a.rounds)
            if name not in best or r[1] > best[name][1]:
                best[name] = r
    print(f"{'':50s} {'wall':>7s} {'CPU':>7s} rounds/s  engine  hooks us/round (best of {a.repeat} by CPU)")
    for name, (w, c, eng, hooks) in best.items():
        print(f"{name:50s} {w:7,.0f} {c:7,.0f}           {eng:6.0f} {hooks:6.0f}")
    out = best
    return out


if __name__ == "__main__":
    main()
