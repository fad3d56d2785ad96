"""The fluids' speed and scale (docs/fluids.md): a settled pour of 10^5 atoms in a cup and a dam
break of 10^6 atoms, rounds a second on a given number of threads, and the peak memory.

    python bench/fluids.py                 # both, 2 threads
    python bench/fluids.py --threads 1 --only pour-1e5

Targets (issue 28): the settled pour at 150 rounds a second or more on 2 threads, the dam break of
10^6 atoms at 20 or more. Each case runs in a fresh process; its first rounds (the fluid settling
into the cup or starting to fall, the lists' first builds) are run before the timed ones. The pour
is the cup as a pour leaves it: filled at the fluid's settled denseness, damped, at rest.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

CASES = ("pour-1e5", "dam-1e6")


def build(case: str):
    from previs import fluids as F
    from previs import scene as S

    sc = S.Scene(tau=0.02)
    g = (0.0, 0.0, -0.002)
    if case == "pour-1e5":  # 10^5 atoms at denseness 0.1 filling a cup of radius 60 about 88 high
        sc.add(F.cup("cup", 60, 100))
        sc.add(F.fluid("water", "cylinder", radius=58.5, length=92, center=(0, 0, 2 + 46), count=100_000,
                       gravity=g, damping=0.01))  # fmt: skip
        sc.collide("water", "cup")
    else:  # a column 250 x 100 x 400 at denseness 0.1 (10^6 atoms) in a channel 1000 long
        sc.add(F.open_box("tank", (1000, 102.5, 420), spacing=2.0))
        sc.add(F.fluid("water", "box", size=(250, 100, 400), center=(-373.4, 0, 201.6), denseness=0.1,
                       gravity=g, damping=0.0005))  # fmt: skip
        sc.collide("water", "tank")
    return sc


def one(case: str, threads: int, warm: int, rounds: int) -> dict:
    t0 = time.perf_counter()
    sc = build(case)
    sim = sc.simulation(threads=threads)
    t1 = time.perf_counter()
    sim.run(warm)
    t2 = time.perf_counter()
    sim.run(rounds)
    t3 = time.perf_counter()
    n = sim.world.positions.shape[0]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return {"case": case, "atoms": n, "threads": threads, "build_s": t1 - t0, "warm_s": t2 - t1,
            "rounds": rounds, "rounds_per_s": rounds / (t3 - t2), "peak_rss_gib": rss}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--only", choices=CASES)
    p.add_argument("--rounds", type=int, default=200)
    p.add_argument("--warm", type=int, default=100)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        print(json.dumps(one(a.only, a.threads, a.warm, a.rounds)))
        return
    print(f"{'case':<9} {'atoms':>9} {'thr':>3} {'build s':>7} {'rounds/s':>9} {'peak GiB':>8}")
    for case in [a.only] if a.only else CASES:
        args = [sys.executable, __file__, "--child", "--only", case, "--threads", str(a.threads),
                "--rounds", str(a.rounds), "--warm", str(a.warm)]  # fmt: skip
        out = subprocess.run(args, capture_output=True, text=True)
        if out.returncode:
            print(f"{case}: failed\n{out.stderr[-2000:]}")
            continue
        r = json.loads(out.stdout)
        print(f"{case:<9} {r['atoms']:>9} {r['threads']:>3} {r['build_s']:>7.1f} {r['rounds_per_s']:>9.1f} "
              f"{r['peak_rss_gib']:>8.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
