"""The ``previs`` command as a user runs it: output, files, exit codes and error messages."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from previs import scenefile
from previs.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
RODS = ROOT / "scenes" / "paper" / "rod-thread.toml"


def previs(*args, cwd, env=None):
    return subprocess.run(
        [sys.executable, "-m", "previs.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_run_writes_the_trajectory_and_prints_a_summary(tmp_path):
    r = previs("run", RODS, "--rounds", 200, "--every", 50, "--out", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "atoms       140 in 2 components (a, b), 2484 bonds" in out
    assert "rounds      200 (done; now at round 200)" in out
    assert "rounds/s" in out and "energy" in out and "momentum" in out
    assert "trajectory  out/rod-thread.gsd: 5 frames, every 50 rounds" in out
    with Trajectory(tmp_path / "out" / "rod-thread.gsd") as t:
        assert t.rounds.tolist() == [0, 50, 100, 150, 200] and t.names == ["a", "b"]
    # and continues from its last frame
    r = previs("run", RODS, "--rounds", 300, "--every", 50, "--out", "out", "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "rounds      100 (done; now at round 300)" in r.stdout
    with Trajectory(tmp_path / "out" / "rod-thread.gsd") as t:
        assert t.rounds.tolist() == [0, 50, 100, 150, 200, 250, 300]
    # a changed scene does not continue an old trajectory
    sc = scenefile.load(RODS)
    sc.tau = 0.005
    scenefile.save(sc, tmp_path / "rod-thread.toml")
    r = previs("run", "rod-thread.toml", "--out", "out", "--resume", cwd=tmp_path)
    assert r.returncode == 1 and "was made by a different version of rod-thread.toml" in r.stderr
    r = previs("info", "out/rod-thread.gsd", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "frames      7, rounds 0..300, every 50" in r.stdout and "scene       rod-thread" in r.stdout
    assert "component   a                70 atoms" in r.stdout and "can resume" in r.stdout
    r = previs("export-xyz", "out/rod-thread.gsd", "r.xyz", "--every", 3, cwd=tmp_path)
    assert r.returncode == 0 and "r.xyz: 3 frames" in r.stdout
    assert (tmp_path / "r.xyz").read_text().count("Properties=") == 3


def test_run_without_trajectory(tmp_path):
    r = previs("run", RODS, "--rounds", 50, "--no-trajectory", "--threads", 2, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "trajectory" not in r.stdout and "2 thread(s)" in r.stdout
    assert not (tmp_path / "runs").exists()


def test_check_reports_the_stability_bound(tmp_path):
    r = previs("check", RODS, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "largest stable tau about 0.0285714" in r.stdout and "ok: tau is 35%" in r.stdout
    sc = scenefile.load(RODS)
    sc.tau = 0.05
    scenefile.save(sc, tmp_path / "fast.toml")
    r = previs("check", "fast.toml", cwd=tmp_path)
    assert r.returncode == 1 and "too large: use tau <= 0.0285714" in r.stderr
    r = previs("run", "fast.toml", cwd=tmp_path)
    assert r.returncode == 1 and "largest stable tau is about 0.028571" in r.stderr


def test_errors_are_one_sentence_without_traceback(tmp_path):
    r = previs("run", "missing.toml", cwd=tmp_path)
    assert r.returncode == 1 and r.stderr == "previs: error: no scene file 'missing.toml'\n"
    r = previs("info", "missing.gsd", cwd=tmp_path)
    assert r.returncode == 1 and r.stderr == "previs: error: no trajectory file 'missing.gsd'\n"
    (tmp_path / "bad.toml").write_text(
        'tau = 0.01\n[[component]]\nname = "a"\nshape = "bal"\nat = [0, 0, 0]\n'
    )
    r = previs("run", "bad.toml", cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("previs: error: bad.toml:4: component 'a' shape: unknown shape 'bal'")
    assert "did you mean 'ball'?" in r.stderr
    r = previs("run", "bad.toml", "--traceback", cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" in r.stderr
    r = previs("run", RODS, "--rounds", -3, cwd=tmp_path)
    assert r.returncode == 1 and "--rounds must be >= 0" in r.stderr


def test_every_shipped_scene_checks(tmp_path):
    scenes = sorted((ROOT / "scenes").rglob("*.toml"))
    r = previs("check", *scenes, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("ok: tau is") == len(scenes) >= 7


def test_a_run_that_blows_up_says_where_and_keeps_its_frames(tmp_path):
    from previs import Scene
    from previs import scene as S

    kick = [[0.0, 0.0, 0.3 if i == 1 else 0.0] for i in range(20)]
    sc = Scene(tau=0.9, check_stability=False).add(S.rod("stiff", 20, velocity=kick))
    scenefile.save(sc, tmp_path / "boom.toml")
    r = previs("run", "boom.toml", "--every", 1, "-q", cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "ran away" in r.stderr and "(that is 'stiff' atom 1" in r.stderr
    keeps = r.stderr.splitlines()[0]
    assert keeps.startswith("previs: runs/boom.gsd keeps ")
    with Trajectory(tmp_path / "runs" / "boom.gsd") as t:
        assert t.frames >= 2 and t.rounds[-1] == t.frames - 1


def test_the_summary_shows_the_energy_change_since_round_0(tmp_path):
    r = previs("run", RODS, "--rounds", 200, "--no-trajectory", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("energy      H "))
    h0 = float(lines[i].split()[2].replace(",", ""))
    assert h0 < -1e5 and "the bonds' potential at rest, a constant" in lines[i]  # the rods' large H
    m = re.fullmatch(
        r" +change since round 0 (\S+): (\S+) of \|H\|, (\S+) % of the kinetic energy then", lines[i + 1]
    )
    assert m, lines[i + 1]
    change, of_h, of_kinetic = map(float, m.groups())
    assert of_h == float(f"{change / abs(h0):.3g}") and abs(of_kinetic) < 5  # energy is kept


DOC = ROOT / "docs" / "scene-format.md"


def controller_example() -> tuple[str, str]:
    """The scene and the controller module of the format's [[controller]] section."""
    section = DOC.read_text().split("## `[[controller]]`", 1)[1].split("\n## ", 1)[0]
    (toml,) = re.findall(r"```toml\n(.*?)```", section, re.S)
    (py,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return toml, py


def test_a_controller_module_beside_its_scene_is_found_from_any_folder(tmp_path):
    toml, py = controller_example()  # the docs' example, as a user copies it
    (tmp_path / "cell").mkdir()
    (tmp_path / "cell" / "push.toml").write_text(toml)
    (tmp_path / "cell" / "steer.py").write_text(py)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = previs("run", "cell/push.toml", "--out", "out", "-q", cwd=tmp_path, env=env)
    assert r.returncode == 1 and "'steer:Towards' is not part of previs and is not trusted" in r.stderr
    r = previs("run", "cell/push.toml", "--out", "out", "-q", "--trust", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    with Trajectory(tmp_path / "out" / "push.gsd") as t:
        assert np.allclose(t.positions(-1).mean(axis=0), [20, 0, 0], atol=0.1)  # pushed to the goal
    # a module beside the scene may not take the name of one already imported
    (tmp_path / "cell" / "numpy.py").write_text(py)
    (tmp_path / "cell" / "clash.toml").write_text(toml.replace('"steer:Towards"', '"numpy:Towards"'))
    r = previs("check", "cell/clash.toml", "--trust", cwd=tmp_path, env=env)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "module 'numpy' beside the scene" in r.stderr and "rename it" in r.stderr
    # a module that is nowhere: the message says where it looked
    (tmp_path / "cell" / "lost.toml").write_text(toml.replace('"steer:Towards"', '"nowhere:Towards"'))
    r = previs("check", "cell/lost.toml", "--trust", cwd=tmp_path, env=env)
    assert r.returncode == 1 and "cannot import module 'nowhere' (nor beside the scene, in cell)" in r.stderr
