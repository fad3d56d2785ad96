"""The live view's parts that need no browser: the simulation thread, colours, the camera, sources."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from previs import Model, PrevisError, World
from previs.simulation import Simulation
from previs.view import colours
from previs.view.camera import Follow, camera_for, up_for, view_direction
from previs.view.runner import Poke, Runner
from previs.view.source import open_source, parse_rounds
from previs.view.testing import balls_on_surface

SCENES = Path(__file__).resolve().parent.parent / "scenes" / "paper"


def wait(cond, timeout=30.0):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.01)


def test_runner_plays_pauses_steps_and_resets():
    r = Runner(balls_on_surface(side=5), speed=3, playing=False).start()
    try:
        time.sleep(0.2)
        assert r.snapshot().round == 0, "a paused runner computed rounds"
        r.step(1)
        wait(lambda: r.snapshot().round == 1)
        r.step(4)
        wait(lambda: r.snapshot().round == 5)
        r.play()
        wait(lambda: r.snapshot().round > 30)
        r.pause()
        a = r.snapshot().round
        time.sleep(0.3)
        assert r.snapshot().round == a, "rounds went on after pause"
        assert a % 3 == 2, "playing runs whole frames of `speed` rounds"
        r.reset()
        assert r.snapshot().round == 0
        assert np.array_equal(r.snapshot().positions, r.world.model.positions)
    finally:
        r.stop()
    assert not r._thread.is_alive()


def test_runner_matches_the_engine_bit_for_bit():
    sim = balls_on_surface(side=7)
    r = Runner(sim, speed=7, max_speed=True, playing=True).start()
    wait(lambda: r.snapshot().round >= 70)
    r.pause()
    r.stop()
    n = r.snapshot().round
    ref = balls_on_surface(side=7)
    ref.run(n)
    assert np.array_equal(r.snapshot().positions, ref.world.positions)


def test_poke_pulls_an_atom_toward_the_target_and_stops_on_release():
    m = Model([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], tau=0.05)
    r = Runner(Simulation(World(m)), speed=5, playing=True, max_speed=True).start()
    try:
        r.poke(0, [0.0, 3.0, 0.0])
        wait(lambda: r.snapshot().positions[0, 1] > 1.0, timeout=20)
        r.poke(None)
        r.pause()
        p = r.snapshot()
        assert p.positions[1].tolist() == [10.0, 0.0, 0.0], "the other atom moved"
        v = p.velocities[0].copy()
        r.step(10)
        wait(lambda: r.snapshot().round == p.round + 10)
        assert np.allclose(r.snapshot().velocities[0], v), "the impulse went on after release"
    finally:
        r.stop()


def test_poke_impulse_is_capped():
    p = Poke(0, np.array([1000.0, 0, 0]), max_impulse=0.5)
    assert np.linalg.norm(p.impulse(np.zeros(3), np.zeros(3))) == pytest.approx(0.5)


def test_runner_stops_playing_on_a_runaway_and_keeps_the_last_round():
    # tau far beyond the bond's stability limit: the state explodes within rounds
    m = Model([[0.0, 0, 0], [1.5, 0, 0]], tau=50.0, bonds=[[0, 1]], desired=[1.0], check_stability=False)
    r = Runner(Simulation(World(m)), speed=50, playing=True, max_speed=True).start()
    try:
        wait(lambda: r.error is not None, timeout=20)
        assert not r.playing
        assert np.isfinite(r.snapshot().positions).all()
    finally:
        r.stop()


def test_colours():
    g = np.array([0, 1, 1, 2])
    c = colours.by_component(g)
    assert c.shape == (4, 3) and c.dtype == np.uint8 and (c[1] == c[2]).all() and (c[0] != c[1]).any()
    s = colours.by_speed(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [4, 0, 0.0]]))
    assert (s[0] == colours.ramp(np.array([0.0]))[0]).all() and (
        s[3] == colours.ramp(np.array([1.0]))[0]
    ).all()
    pos = np.array([[0, 0, 0], [1.1, 0, 0], [5, 0, 0.0]])
    strain = colours.bond_strain(pos, np.array([[0, 1]]), np.array([1.0]))
    assert strain == pytest.approx([0.1, 0.1, 0.0])
    c = colours.by_strain(pos, np.array([[0, 1]]), np.array([1.0]))
    assert (c[2] == 150).all(), "an atom without bonds is grey"
    g3 = g[:3]
    h = colours.by_height(g3, pos + [0, 0, 1], pos, np.array([0, 0, 1.0]), bonds=np.array([[0, 1]]))
    base = colours.by_component(g3)
    assert (h[0].astype(int) >= base[0]).all() and (h[0] != base[0]).any(), "risen atoms are lighter"
    assert (h[2] == base[2]).all(), "loose atoms keep their colour"


def test_camera_frames_the_atoms_and_looks_down():
    up = up_for(np.array([[0, -0.1, 0.0]] * 3))
    assert up.tolist() == [0.0, 1.0, 0.0]
    assert up_for(np.zeros(3)).tolist() == [0.0, 0.0, 1.0]
    d = view_direction(up)
    assert d @ up < 0, "the camera looks down"
    pos = np.random.default_rng(0).uniform(-5, 5, (50, 3))
    cam, look = camera_for(pos, up)
    assert np.linalg.norm(cam - look) > 10


def test_sources_from_scene_and_trajectory(tmp_path):
    from previs import scenefile
    from previs.trajectory import record

    src = open_source(SCENES / "balls-on-surface.toml")
    assert not src.recorded and src.n_atoms == 627 and set(src.names) >= {"surface"}
    a = src.at([0, 20])
    assert a[0].round == 0 and a[1].round == 20
    scene = scenefile.load(SCENES / "balls-on-surface.toml")
    sim = scene.simulation()
    w = record(sim, tmp_path / "b.gsd", every=10, scene_text=(SCENES / "balls-on-surface.toml").read_text())
    sim.run(40)
    w.close()
    t = open_source(tmp_path / "b.gsd")
    assert t.recorded and list(t.rounds) == [0, 10, 20, 30, 40][: len(t.rounds)]
    assert np.array_equal(t.at([20])[0].positions, a[1].positions), "trajectory frame != simulated round"
    assert t.gravity is not None and len(t.desired) == len(t.bonds)
    with pytest.raises(PrevisError, match="no frame of round 25"):
        t.at([25])
    assert parse_rounds("0, 250,350") == [0, 250, 350]
    with pytest.raises(PrevisError):
        parse_rounds("a,b")


def test_previs_view_command_serves_loopback_and_stops_on_ctrl_c():
    import os
    import signal
    import socket
    import subprocess
    import sys
    import urllib.request

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [
        sys.executable,
        "-m",
        "previs.cli",
        "view",
        str(SCENES / "ring-inelastic.toml"),
        "--port",
        str(port),
    ]
    # the with block closes the pipes (a ResourceWarning otherwise)
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ)
    ) as p:
        try:
            lines = [p.stdout.readline(), p.stdout.readline()]
            assert "309 atoms drawn as spheres" in lines[0], lines
            assert f"http://127.0.0.1:{port}/" in lines[1], lines
            assert p.stdout.readline().startswith("it stops at round 6,000, showing it is done")  # its rounds
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=20) as r:
                assert r.status == 200 and b"<html" in r.read(2000).lower()
            with socket.socket() as s:  # not reachable on other addresses of this machine
                s.settimeout(2)
                addr = socket.gethostbyname(socket.gethostname())
                if not addr.startswith("127."):
                    assert s.connect_ex((addr, port)) != 0, "the view listens beyond loopback"
            p.send_signal(signal.SIGINT)
            assert p.wait(20) == 130
        finally:
            if p.poll() is None:
                p.kill()
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0, "still listening after Ctrl-C"


def test_pick_atom_takes_the_first_atom_along_the_ray():
    from previs.view.camera import pick_atom

    pos = np.array([[0.0, 0, 0], [0, 0, -5], [3, 0, 0]])
    assert pick_atom(pos, np.array([0, 0, 10.0]), np.array([0, 0, -1.0])) == 0
    assert pick_atom(pos, np.array([0, 0, -10.0]), np.array([0, 0, 1.0])) == 1
    assert pick_atom(pos, np.array([3.5, 0, 10.0]), np.array([0, 0, -1.0])) == 2
    assert pick_atom(pos, np.array([10.0, 10, 10]), np.array([0, 0, -1.0])) is None


def test_runner_stops_at_the_scenes_rounds_and_play_runs_on():
    r = Runner(balls_on_surface(side=5), speed=7, playing=True, rounds=50).start()
    try:
        wait(lambda: r.done)
        assert r.snapshot().round == 50 and not r.playing  # 7 does not divide 50: the last frame is short
        time.sleep(0.3)
        assert r.snapshot().round == 50, "it ran on past its rounds"
        r.play()  # runs on past them
        wait(lambda: r.snapshot().round > 80)
        assert not r.done
        r.reset()  # and stops at them again
        wait(lambda: r.done)
        assert r.snapshot().round == 50
    finally:
        r.stop()
    free = Runner(balls_on_surface(side=5), speed=50, playing=True).start()  # no rounds: no end
    try:
        wait(lambda: free.snapshot().round > 200)
        assert not free.done
    finally:
        free.stop()


def test_follow_moves_the_camera_with_the_model_and_backs_away_as_it_spreads():
    p0 = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [30, 30, 0]])  # atom 3: held, not followed
    f = Follow(p0, atoms=np.array([0, 1, 2]))
    cam, look = np.array([1.0, -3, 2]), np.array([1.0, 1, 0])  # closer than camera_for's: zoomed in
    assert f.update(p0, cam, look) is None  # nothing moved: the camera stays
    moved = f.update(p0 + [[5, 0, 0], [5, 0, 0], [5, 0, 0], [0, 0, 0]], cam, look)
    assert np.allclose(moved[1], look + [5, 0, 0]) and np.allclose(moved[0], cam + [5, 0, 0])
    cam, look = moved
    spread = p0.copy()
    spread[:3] = (p0[:3] - [1, 1, 0]) * 3 + [1, 1, 0] + [5, 0, 0]  # about the centre of their box
    far, look2 = f.update(spread, cam, look)
    assert np.allclose(look2, look) and np.linalg.norm(far - look2) > 1.5 * np.linalg.norm(cam - look)
    back = spread.copy()
    back[:3] = p0[:3] + [5, 0, 0]  # drawn together again: it does not close in by itself
    assert f.update(back, far, look2) is None
    roomy = Follow(p0, atoms=np.array([0, 1, 2]))  # a camera far enough for the spread model
    cam, look = np.array([1.0, -30, 10]), np.array([1.0, 1, 0])
    assert roomy.update(spread - [5, 0, 0], cam, look) is None, "it backed away with room to spare"
