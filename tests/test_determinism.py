"""Bit-identical results for any thread count; a saved and restored state continues identically;
Ctrl-C stops a long step cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import previs
from previs import workloads


def workload(name: str) -> previs.Model:
    """A benchmark workload (docs/benchmarks.md) as a model: a block of bonded, damped atoms
    falling on a held floor (bonds, collisions, held atoms, gravity), or a hot fluid that rebuilds
    its neighbour lists every few rounds."""
    return workloads.build(name).model()


@pytest.mark.parametrize("name", ["block-10648", "fluid-10648"])
def test_bit_identical_for_1_2_and_8_threads(name):
    m = workload(name)
    states = []
    for threads in (1, 2, 8):
        w = previs.World(m, threads=threads)
        assert w.threads == threads
        w.step(60)
        assert len(w.contacts()) > 0
        states.append((w.positions, w.velocities))
    for p, v in states[1:]:
        assert np.array_equal(p, states[0][0]) and np.array_equal(v, states[0][1])


def test_default_threads_give_the_same_bits_and_a_given_count_is_kept():
    # With no count given, a world of 1,024 atoms or more may run rounds on one thread alone where
    # that measures faster; the results cannot tell. A given count runs every round on the pool.
    m = workload("block-10648")
    chosen, fixed = previs.World(m), previs.World(m, threads=2)
    chosen.step(600)
    fixed.step(600)
    assert np.array_equal(chosen.positions, fixed.positions)
    assert np.array_equal(chosen.velocities, fixed.velocities)
    assert fixed.serial_rounds == 0
    if chosen.threads > 1:
        # 600 rounds (0.1 ms or more each) take more than the 20 ms before the first probe: at
        # least one ran alone.
        assert 1 <= chosen.serial_rounds <= 600
    else:
        assert chosen.serial_rounds == 0
    # A caller stepping one round at a time (a controller each round): the world enters its pool
    # only for the rounds it runs there; the same bits.
    small = workload("block-1000")
    one_by_one, whole = previs.World(small), previs.World(small, threads=1)
    for _ in range(400):
        one_by_one.step(1)
    whole.step(400)
    assert np.array_equal(one_by_one.positions, whole.positions)
    assert np.array_equal(one_by_one.velocities, whole.velocities)


def test_saved_and_restored_state_continues_identically():
    m = workload("block-1000")
    a = previs.World(m)
    a.step(40)
    saved = a.state()
    a.step(50)
    b = previs.World(m)
    b.set_state(*saved)
    assert b.round == 40
    b.step(50)
    assert b.round == a.round == 90
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
    a.reset()
    assert a.round == 0 and np.array_equal(a.positions, m.positions)


def test_ctrl_c_stops_a_long_step_cleanly(tmp_path: Path):
    script = tmp_path / "long.py"
    script.write_text(
        "import numpy as np, previs, sys\n"
        "rng = np.random.default_rng(0)\n"
        "m = previs.Model(rng.uniform(0, 60, (20000, 3)), tau=0.01, collide=[(0, 0)])\n"
        "w = previs.World(m)\n"
        "print('ready', flush=True)\n"
        "try:\n"
        "    w.step(10**9)\n"
        "except KeyboardInterrupt:\n"
        "    ok = np.isfinite(w.positions).all() and 0 < w.round < 10**9\n"
        "    print('interrupted', w.round, ok, flush=True)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(Path(previs.__file__).parents[1]))
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    finally:
        p.kill()
    words = out.split()
    assert words[0] == "interrupted" and words[2] == "True", out
