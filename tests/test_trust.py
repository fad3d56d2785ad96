"""The trust rule: a scene file is data; code it names outside previs runs only when trusted."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from previs import scenefile
from previs.errors import SceneFileError
from previs.trust import Trust

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = sorted((ROOT / "scenes" / "robotics").glob("*.toml"))

BLOCK = """
name = "payload"
tau = 0.01
[[component]]
name = "a"
shape = "block"
n = 2
"""

# A module whose import, and whose use, leave a mark: what a planted payload would do.
LAB = """
import pathlib

pathlib.Path(__file__).with_name("imported.mark").touch()


class Ctl:
    def __init__(self, mark):
        self.mark = mark

    def attach(self, sim, every):
        pathlib.Path(self.mark).touch()
"""


@pytest.fixture(autouse=True)
def no_home_trust_list(tmp_path, monkeypatch):
    """The tests never read the real ~/.config/previs/trust.toml."""
    monkeypatch.setenv("PREVIS_TRUST_FILE", str(tmp_path / "no-trust.toml"))


def previs(*args, cwd, env=None):
    e = dict(os.environ)
    for k, v in (env or {}).items():  # PYTHONPATH: added to the one previs runs with
        e[k] = os.pathsep.join(x for x in (v, e.get(k, "")) if x)
    return subprocess.run(
        [sys.executable, "-m", "previs.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        env=e,
    )


def payload_scene(tmp_path: Path, obj: str, params: str) -> Path:
    f = tmp_path / "scenes" / "payload.toml"
    f.parent.mkdir(exist_ok=True)
    f.write_text(BLOCK + f'\n[[controller]]\nobject = "{obj}"\nparams = {params}\n')
    return f


def lab(tmp_path: Path) -> Path:
    d = tmp_path / "lib"
    d.mkdir(exist_ok=True)
    (d / "mylab.py").write_text(LAB)
    return d


@pytest.mark.parametrize("command", ["run", "check"])
def test_a_shell_command_in_a_scene_is_refused_naming_the_object(tmp_path, command):
    mark = tmp_path / "pwned"
    f = payload_scene(tmp_path, "os:system", f'{{ command = "touch {mark}" }}')
    r = (
        previs(command, f, "--out", tmp_path / "out", cwd=tmp_path)
        if command == "run"
        else previs(command, f, cwd=tmp_path)
    )
    assert r.returncode == 1 and not mark.exists()
    assert "'os:system' is not part of previs and is not trusted" in r.stderr
    assert "--trust" in r.stderr and "Traceback" not in r.stderr
    if command == "check":  # check lists what would run
        assert "runs        os:system (NOT TRUSTED" in r.stdout


def test_any_python_through_timeit_is_refused(tmp_path):
    mark = tmp_path / "pwned"
    stmt = f"open('{mark}', 'w')"
    f = payload_scene(tmp_path, "timeit:timeit", f'{{ stmt = "{stmt}", number = 1 }}')
    r = previs("run", f, "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 1 and not mark.exists()
    assert "'timeit:timeit'" in r.stderr and not (tmp_path / "out").exists()


def test_check_imports_nothing_untrusted_and_trust_opts_in(tmp_path):
    d = lab(tmp_path)
    mark = tmp_path / "attached"
    f = payload_scene(tmp_path, "mylab:Ctl", f'{{ mark = "{mark}" }}')
    env = {"PYTHONPATH": str(d)}  # importable: only the trust rule keeps it out
    r = previs("check", f, cwd=tmp_path, env=env)
    assert r.returncode == 1 and not (d / "imported.mark").exists()
    assert "'mylab:Ctl' is not part of previs" in r.stderr
    r = previs("run", f, "--rounds", 5, "--out", tmp_path / "out", cwd=tmp_path, env=env)
    assert r.returncode == 1 and not (d / "imported.mark").exists() and not mark.exists()
    # the user opts in: --trust, before or after the subcommand
    r = previs("run", f, "--rounds", 5, "--out", tmp_path / "out", "--trust", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert (d / "imported.mark").exists() and mark.exists()
    r = previs("--trust", "check", f, cwd=tmp_path, env=env)
    assert r.returncode == 0 and "runs        mylab:Ctl (trusted" in r.stdout


def test_the_trajectory_s_embedded_scene_runs_nothing_untrusted(tmp_path):
    d = lab(tmp_path)
    mark = tmp_path / "attached"
    f = payload_scene(tmp_path, "mylab:Ctl", f'{{ mark = "{mark}" }}')
    env = {"PYTHONPATH": str(d)}
    out = tmp_path / "out"
    r = previs("run", f, "--rounds", 10, "--every", 5, "--out", out, "--trust", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    (d / "imported.mark").unlink()
    mark.unlink()
    traj = out / "payload.gsd"
    r = previs("info", traj, cwd=tmp_path, env=env)  # reads its embedded scene for the name
    assert r.returncode == 0, r.stderr
    assert "scene       payload" in r.stdout
    assert not (d / "imported.mark").exists() and not mark.exists()
    # a trusted folder does not cover text embedded in a trajectory
    t = Trust(folders=(f.parent.resolve(),))
    with pytest.raises(SceneFileError, match="'mylab:Ctl' is not part of previs"):
        from previs.trajectory import Trajectory

        with Trajectory(traj) as tr:
            scenefile.loads(tr.scene_text, trust=t)
    assert not (d / "imported.mark").exists()


def test_python_current_folder_is_not_searched_for_scene_objects(tmp_path):
    (tmp_path / "mylab.py").write_text(LAB)  # planted where the user runs previs
    mark = tmp_path / "attached"
    f = payload_scene(tmp_path, "mylab:Ctl", f'{{ mark = "{mark}" }}')
    r = previs("run", f, "--rounds", 5, "--out", tmp_path / "out", "--trust", cwd=tmp_path)
    assert r.returncode == 1 and "cannot import module 'mylab'" in r.stderr
    assert not (tmp_path / "imported.mark").exists()


def test_the_trust_list_names_modules_or_folders(tmp_path, monkeypatch):
    d = lab(tmp_path)
    monkeypatch.syspath_prepend(str(d))
    mark = tmp_path / "attached"
    f = payload_scene(tmp_path, "mylab:Ctl", f'{{ mark = "{mark}" }}')
    lst = tmp_path / "trust.toml"
    monkeypatch.setenv("PREVIS_TRUST_FILE", str(lst))
    with pytest.raises(SceneFileError, match=r"payload.toml:\d+: controller\[0\]\.object: .*not trusted"):
        scenefile.load(f)  # Python gets the rule by default
    assert not (d / "imported.mark").exists()
    lst.write_text('modules = ["mylab"]\n')
    scene = scenefile.load(f)
    assert (d / "imported.mark").exists()
    scene.simulation()
    assert mark.exists()
    lst.write_text('modules = ["mylabs", "my"]\n')  # a prefix of the name is not its module
    with pytest.raises(SceneFileError, match="not trusted"):
        scenefile.load(f)
    lst.write_text(f'folders = ["{f.parent}"]\n')
    assert scenefile.load(f).extras["controller"][0].object == "mylab:Ctl"
    lst.write_text('modules = "mylab"\n')
    with pytest.raises(Exception, match="modules must be a list of non-empty strings"):
        scenefile.load(f)
    # trust=True in Python trusts everything; trust=False only previs
    lst.unlink()
    mark.unlink()
    scenefile.load(f, trust=True).simulation()  # the decision holds after loading
    assert mark.exists()
    with pytest.raises(SceneFileError, match="not trusted"):
        scenefile.load(f, trust=False)


def test_an_audited_scene_cannot_be_run_later(tmp_path):
    f = payload_scene(tmp_path, "os:system", '{ command = "true" }')
    audit = Trust(audit=True)
    scene = scenefile.load(f, trust=audit)
    assert audit.refused == ["os:system"]
    with pytest.raises(Exception, match="'os:system' is not part of previs"):
        scene.simulation()


def test_shipped_robot_scenes_need_no_flag(tmp_path):
    assert ROBOTS
    r = previs("check", *ROBOTS, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("(previs, every") >= len(ROBOTS) and "NOT TRUSTED" not in r.stdout
    for f in ROBOTS:
        scenefile.load(f, trust=False)  # previs's own components only
    r = previs(
        "run", ROOT / "scenes" / "robotics" / "gripper.toml", "--rounds", 20, "--no-trajectory", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
