"""The [[controller]] table of scene files, and controllers under `previs run`."""

import sys
import textwrap

import numpy as np
import pytest

import previs
from previs import cli, scenefile
from previs.trajectory import Trajectory

SCENE = """
tau = 0.1
rounds = 50

[[component]]
name = "probe"
shape = "ball"
at = [0.0, 0.0, 0.0]

[[controller]]
object = "{module}:{obj}"
atoms = "probe"
every = 5
name = "pusher"
{extra}
"""

USER = """
import numpy as np


def push(s):
    return (0.01 * s["c"][0] + 0.1, 0.0, 0.0)


class Brittle:
    def __init__(self, at=20):
        self.at = at

    def step(self, s):
        if s.round >= self.at:
            raise RuntimeError("my controller broke")
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    name = f"user_ctl_{abs(hash(str(tmp_path))) % 10**8}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(USER))
    monkeypatch.syspath_prepend(str(tmp_path))
    # the user's trust list names it: a scene's code outside previs runs only when trusted
    (tmp_path / "trust.toml").write_text(f'modules = ["{name}"]\n')
    monkeypatch.setenv("PREVIS_TRUST_FILE", str(tmp_path / "trust.toml"))
    yield name
    sys.modules.pop(name, None)


def test_a_scene_file_names_a_controller_with_its_senses(tmp_path, user_module):
    text = SCENE.format(module=user_module, obj="push", extra='senses = { c = ["CentreOfMass", "probe"] }')
    scene = scenefile.loads(text)
    sim = scene.simulation()
    sim.run(10)
    assert sim.world.velocities[0, 0] == pytest.approx(0.2 + 0.01 * 0.1 * 5 * 0.1)
    back = scenefile.loads(scenefile.dumps(scene))
    assert back.extras["controller"] == scene.extras["controller"]


def test_bad_controller_entries_are_reported_with_their_line(user_module):
    text = SCENE.format(module=user_module, obj="nothing", extra='speed = 3\nsenses = { c = ["Compass", 1] }')
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.loads(text, "robot.toml")
    msg = str(e.value)
    assert (
        "has no 'nothing'" in msg and "unknown key 'speed'" in msg and "Compass" not in msg.split("one of")[0]
    )
    assert "robot.toml:15" in msg  # the object line


def test_previs_run_reports_the_controller_and_round_and_keeps_the_frames(tmp_path, user_module, capsys):
    path = tmp_path / "brittle.toml"
    path.write_text(SCENE.format(module=user_module, obj="Brittle", extra="params = { at = 20 }"))
    code = cli.main(["run", str(path), "--out", str(tmp_path), "--every", "5", "-q"])
    err = capsys.readouterr().err
    assert code == 1
    assert "controller 'pusher' raised RuntimeError at round 20: my controller broke" in err
    assert 'raise RuntimeError("my controller broke")' in err  # the user's own traceback line
    with Trajectory(tmp_path / "brittle.gsd") as t:
        rounds = [t.state(i)[2] for i in range(len(t))]
    assert rounds == [0, 5, 10, 15, 20]  # every frame written, and the round it stopped at


def test_the_shipped_robot_scenes_match_their_builders_and_load():
    from pathlib import Path

    from previs.control import robots

    here = Path(__file__).resolve().parent.parent / "scenes" / "robotics"
    for name, scene in robots.robot_scenes().items():
        text = (here / name).read_text()
        assert text == scenefile.dumps(scene), f"{name} is stale: run examples/write_robot_scenes.py"
        m = scenefile.loads(text, name).build().model
        assert np.array_equal(m.positions, scene.build().model.positions)


GRIP = """
tau = 0.1
rounds = 300

[[component]]
name = "hand"
shape = "ball"
at = [0.0, 0.0, 0.0]
held = true

[[component]]
name = "load"
shape = "ball"
at = [1.9, 0.0, 0.0]
gravity = [0.0, 0.0, -0.001]

[[controller]]
object = "previs.control.grasp:GripEvents"
params = { gripper = "hand", obj = "load", at = 10, release = 200 }
"""


def test_scene_events_grip_and_release_by_bonds():
    sim = scenefile.loads(GRIP).simulation()
    sim.run(150)
    assert len(sim.world.bonds) == 1  # gripped at round 10: the load swings from the hand
    p = sim.world.positions
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(1.9, abs=0.1) and p[1, 2] < -0.5
    sim.run(150)
    assert len(sim.world.bonds) == 0 and sim.world.velocities[1, 2] < -0.05  # let go at 200: it falls


def test_an_observer_that_raises_is_a_hook_error_not_a_controller_error():
    sim = scenefile.loads(GRIP).simulation()

    def look(sim):
        raise KeyError("gone")

    sim.add_hook(look, every=7)
    with pytest.raises(previs.HookError) as e:
        sim.run(20)
    assert not isinstance(e.value, previs.ControllerError) and "hook 'look'" in str(e.value)
    assert e.value.round == 0
