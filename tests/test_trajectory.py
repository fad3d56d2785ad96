"""Trajectories: what a run writes can be read back (by previs, by GSD/OVITO tools), resumed
bit-exactly, and survives a run that is killed."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gsd.hoomd
import numpy as np
import pytest

import previs
from previs import scene as S
from previs import scenefile
from previs.trajectory import Trajectory, TrajectoryError, TrajectoryWriter, export_xyz, record


def small_scene(rounds=300):
    sc = previs.Scene(tau=0.05, rounds=rounds, name="small", record_every=10)
    sc.add(
        S.thread("a", 12, (-2.5, -1.5, -1.5), velocity=(0.3, 0, 0), self_collide=3),
        S.rod("b", 8, (2.5, -1.0, 1.0), (0, 0.25, -0.25), velocity=(-0.3, 0, 0)),
    )
    return sc.collide("a", "b")


def test_frames_hold_rounds_names_groups_bonds_and_exact_state(tmp_path):
    sc = small_scene()
    sim = sc.simulation()
    w = record(sim, tmp_path / "t.gsd", every=25, scene_text=scenefile.dumps(sc))
    sim.run(100)
    w.write()  # round 100 (the hook wrote 0, 25, 50, 75)
    w.write()  # twice is allowed (an explicit write always writes)
    w.close()
    with Trajectory(tmp_path / "t.gsd") as t:
        assert t.frames == len(t) == 6 and t.rounds.tolist() == [0, 25, 50, 75, 100, 100]
        assert t.names == ["a", "b"] and t.groups.tolist() == [0] * 12 + [1] * 8
        assert t.names_map["b"].tolist() == list(range(12, 20))
        assert np.array_equal(t.bonds, sim.world.bonds) and t.tau == 0.05 and t.exact
        assert np.array_equal(t.positions(-1), sim.world.positions)  # float64, bit for bit
        assert np.array_equal(t.velocities(4), sim.world.velocities)
        assert scenefile.loads(t.scene_text).name == "small"
        with pytest.raises(TrajectoryError, match="frames 0..5, not 9"):
            t.positions(9)
    # the HOOMD schema, as OVITO reads it: float32 positions, types = component names
    with gsd.hoomd.open(tmp_path / "t.gsd") as f:
        fr = f[2]
        assert fr.particles.position.dtype == np.float32 and fr.particles.types == ["a", "b"]
        assert fr.configuration.step == 50 and fr.bonds.N == len(sim.world.bonds)
        assert np.allclose(fr.particles.position, Trajectory(tmp_path / "t.gsd").positions(2), atol=1e-5)


def test_a_run_resumed_from_any_frame_continues_bit_identically(tmp_path):
    sc = small_scene()
    sim = sc.simulation()
    w = record(sim, tmp_path / "t.gsd", every=50)
    sim.run(300)
    w.close()
    t = Trajectory(tmp_path / "t.gsd")
    again = sc.simulation()
    again.world.set_state(*t.state(2))  # round 100
    again.run(200)
    assert np.array_equal(again.world.positions, sim.world.positions)
    assert np.array_equal(again.world.velocities, sim.world.velocities)


def test_extended_xyz_export(tmp_path):
    sc = small_scene()
    sim = sc.simulation()
    with TrajectoryWriter(tmp_path / "t.gsd", sim.world, sim.names) as w:
        w.write()
        sim.run(30)
        w.write()
    n = export_xyz(tmp_path / "t.gsd", tmp_path / "t.xyz")
    lines = (tmp_path / "t.xyz").read_text().splitlines()
    assert n == 2 and len(lines) == 2 * (20 + 2)
    assert lines[0] == "20" and "Properties=species:S:1:pos:R:3:velo:R:3" in lines[1] and "Time=0" in lines[1]
    assert "Time=30" in lines[23]
    last = np.array([[float(x) for x in ln.split()[1:4]] for ln in lines[24:]])
    assert np.array_equal(last, sim.world.positions)  # 17 significant digits: exact
    assert lines[2].split()[0] == "a" and lines[21].split()[0] == "b"


def test_reading_what_is_not_a_trajectory_says_so(tmp_path):
    with pytest.raises(TrajectoryError, match="no trajectory file"):
        Trajectory(tmp_path / "none.gsd")
    (tmp_path / "x.gsd").write_text("hello")
    with pytest.raises(TrajectoryError, match="not a readable GSD trajectory"):
        Trajectory(tmp_path / "x.gsd")


def _run_cli(args, tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "previs.cli", *args],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_frames(path: Path, n: int, proc, timeout=30.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > 0:
            try:
                with Trajectory(path) as t:
                    if t.frames >= n:
                        return
            except TrajectoryError:
                pass
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no frames appeared")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill", "ctrl-c"])
def test_a_killed_or_interrupted_run_keeps_every_frame_written(tmp_path, sig):
    sc = small_scene(rounds=10_000_000)
    scenefile.save(sc, tmp_path / "s.toml")
    proc = _run_cli(["run", "s.toml", "--every", "1", "--out", "out"], tmp_path)
    traj = tmp_path / "out" / "s.gsd"
    _wait_for_frames(traj, 50, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "interrupted at round" in err and "Traceback" not in err
        assert "interrupted at round" in out
    else:
        assert proc.returncode == -signal.SIGKILL
    with Trajectory(traj) as t:
        assert t.frames >= 50
        assert np.array_equal(t.rounds[: t.frames - 1], np.arange(t.frames - 1))
        # every frame is whole and exact: the last one matches a fresh run to its round
        last = t.frames - 1
        sim = sc.simulation()
        sim.run(int(t.rounds[last]))
        assert np.array_equal(t.positions(last), sim.world.positions)
        assert np.array_equal(t.velocities(last), sim.world.velocities)


def test_flushing_less_often_still_keeps_every_frame_on_close(tmp_path):
    sim = small_scene().simulation()
    w = TrajectoryWriter(tmp_path / "t.gsd", sim.world, sim.names, flush_seconds=100.0)
    for _ in range(5):
        w.write()
        sim.run(3)
    w.close()
    w.close()  # twice is harmless
    with Trajectory(tmp_path / "t.gsd") as t:
        assert t.rounds.tolist() == [0, 3, 6, 9, 12]


def test_record_keeps_the_last_round_as_its_docstring_says(tmp_path):
    sc = small_scene()
    sim = sc.simulation()
    w = record(sim, tmp_path / "a.gsd", every=25)
    sim.run(100)  # the hooks ran at 0, 25, 50, 75: round 100 is written when the writer closes
    w.close()
    w.close()  # twice is harmless
    with Trajectory(tmp_path / "a.gsd") as t:
        assert t.rounds.tolist() == [0, 25, 50, 75, 100]
        assert np.array_equal(t.positions(-1), sim.world.positions)
    sim = sc.simulation()
    with record(sim, tmp_path / "b.gsd", every=30):  # a round that is not a multiple of every
        sim.run(70)
    with Trajectory(tmp_path / "b.gsd") as t:
        assert t.rounds.tolist() == [0, 30, 60, 70]
    sim = sc.simulation()
    w = record(sim, tmp_path / "c.gsd", every=10)
    sim.run(10)
    w.write()  # an explicit write of the last round is not doubled at close
    w.close()
    with Trajectory(tmp_path / "c.gsd") as t:
        assert t.rounds.tolist() == [0, 10]
