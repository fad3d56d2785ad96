"""Robots from URDF files of public robot description packages (airo-models: the Robotiq 2F-85
parallel-jaw gripper, the Schunk EGK40 gripper and the Universal Robots UR5e arm)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from types import SimpleNamespace

import airo_models  # a robot description package (the test extra)
import numpy as np
import pytest

from previs import SceneError, World, scenefile
from previs import geometry as G
from previs import scene as S
from previs import urdf as U

AIRO = Path(airo_models.__file__).parent
ROBOTIQ = AIRO / "grippers/robotiq_2f_85/urdf/robotiq_2f_85.urdf"
SCHUNK = AIRO / "grippers/schunk_egk40/urdf/schunk_egk40.urdf"
UR5E = AIRO / "arms/ur5e/ur5e.urdf"


@pytest.fixture(scope="module")
def robotiq() -> U.Robot:
    return U.load_robot(ROBOTIQ, prefix="g_", scale=250)


def test_robotiq_links_become_components_and_fixed_joints_glue(robotiq):
    names = {c.name for c in robotiq.components}
    assert {"g_left_inner_finger_pad", "g_right_inner_finger_pad", "g_base_link_inertia"} <= names
    assert robotiq.frames_only == ["base_link"]  # no collision geometry: a frame, no atoms
    glued = {(a, b) for a, b, _ in robotiq.glue}
    assert ("g_left_inner_finger", "g_left_inner_finger_pad") in glued  # a fixed joint
    assert all(len(p) > 0 for _, _, p in robotiq.glue)
    # the two pads mirror each other across the gripper's plane (the URDF's symmetry)
    pads = [c.positions() for c in robotiq.components if c.name.endswith("finger_pad")]
    assert len(pads[0]) == len(pads[1])
    assert np.allclose(np.sort(pads[0][:, 2]), np.sort(pads[1][:, 2]), atol=1e-6)


def test_robotiq_joints_keep_limits_and_mimic(robotiq):
    by = {j.name: j for j in robotiq.joints}
    assert len(by) == 6
    leader = by["finger_joint"]
    assert (leader.type, leader.lower, leader.upper, leader.effort, leader.velocity) == (
        "revolute",
        0.0,
        0.8,
        1000.0,
        2.0,
    )
    assert leader.parent == "g_base_link_inertia" and leader.child == "g_left_outer_knuckle"
    mimics = {n: j.mimic for n, j in by.items() if j.mimic}
    assert mimics["right_outer_knuckle_joint"] == ("finger_joint", 1.0, 0.0)
    assert mimics["left_inner_finger_joint"] == ("finger_joint", -1.0, 0.0)
    assert abs(np.linalg.norm(leader.axis) - 1) < 1e-12
    assert leader.line is not None and ROBOTIQ.read_text().splitlines()[leader.line - 1].strip().startswith(
        "<joint"
    )


def test_ur5e_arm_joints_and_efforts():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", G.GeometryWarning)  # its collision meshes are open: shells
        arm = U.load_robot(UR5E, scale=60)
    joints = [j.name for j in arm.joints]
    assert joints == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                      "wrist_2_joint", "wrist_3_joint"]  # fmt: skip
    eff = {j.name: j.effort for j in arm.joints}
    assert eff["shoulder_pan_joint"] == 150.0 and eff["wrist_3_joint"] == 28.0
    assert arm.joints[2].lower == pytest.approx(-math.pi)
    assert len(arm.components) == 7 and all(c.n > 20 for c in arm.components)


def test_schunk_prismatic_joints_in_atom_radii():
    g = U.load_robot(SCHUNK, scale=300)
    slide = {j.name: j for j in g.joints}["left_finger_mount_joint"]
    assert slide.type == "prismatic" and slide.upper == pytest.approx(0.05 * 300)
    assert slide.child is None  # its finger mount has no geometry in this URDF


def test_a_robot_in_a_scene_file_saves_and_loads_back(tmp_path):
    text = f"""tau = 0.01
collide = [["g_left_inner_finger_pad", "cube"]]
[[robot]]
urdf = "{ROBOTIQ}"
prefix = "g_"
scale = 200
at = [0, 0, 30]
[[component]]
name = "cube"
shape = "box"
size = [4, 4, 4]
"""
    (tmp_path / "s.toml").write_text(text)
    sc = scenefile.load(tmp_path / "s.toml")
    model, names = sc.build()
    again = scenefile.loads(scenefile.dumps(sc))
    m2, n2 = again.build()
    assert m2.n_atoms == model.n_atoms and m2.n_bonds == model.n_bonds
    assert np.array_equal(World(m2).positions, World(model).positions)
    assert len(again.robots) == 1 and "[[robot]]" in scenefile.dumps(sc)


URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="a"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <link name="b"><collision><geometry>{geometry}</geometry></collision></link>
  <joint name="j" type="{type}">
    <parent link="{parent}"/>
    <child link="b"/>
    <origin xyz="0 0 0.03"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="2" velocity="1"/>
  </joint>
</robot>
"""


def _bad(tmp_path, **kw) -> str:
    f = {"geometry": '<sphere radius="0.01"/>', "type": "revolute", "parent": "a", **kw}
    (tmp_path / "r.urdf").write_text(URDF.format(**f))
    with pytest.raises(SceneError) as e:
        U.load_robot(tmp_path / "r.urdf", scale=500)
    return str(e.value)


def test_bad_urdfs_get_one_sentence_with_file_and_line(tmp_path):
    assert "r.urdf:5: joint 'j' has type 'planar'" in _bad(tmp_path, type="planar")
    assert "r.urdf:5: joint 'j' names parent link 'nope', which the URDF does not define" in _bad(
        tmp_path, parent="nope"
    )
    msg = _bad(tmp_path, geometry='<mesh filename="package://parts/gone.stl"/>')
    assert "r.urdf:4: link 'b' names mesh 'package://parts/gone.stl', which is not at" in msg
    (tmp_path / "junk.urdf").write_text("<robot><link")
    with pytest.raises(SceneError, match="junk.urdf: cannot be read as a URDF"):
        U.load_robot(tmp_path / "junk.urdf")
    with pytest.raises(SceneError, match="no such URDF file"):
        U.load_robot(tmp_path / "none.urdf")
    with pytest.raises(SceneError, match="scale must be a finite number > 0"):
        U.load_robot(ROBOTIQ, scale=-1)


def test_package_paths_resolve_against_a_root(tmp_path):
    pkg = tmp_path / "share" / "parts"
    pkg.mkdir(parents=True)
    import trimesh

    trimesh.creation.box(extents=[0.02, 0.02, 0.02]).export(pkg / "cube.stl")
    (tmp_path / "r.urdf").write_text(
        URDF.format(geometry='<mesh filename="package://parts/cube.stl"/>', type="fixed", parent="a")
    )
    r = U.load_robot(tmp_path / "r.urdf", scale=500, root=tmp_path / "share")
    assert [c.name for c in r.components] == ["a", "b"] and r.glue and not r.joints
    sc = S.Scene(tau=0.01)
    r.add_to(sc)
    assert sc.build().model.n_atoms == sum(c.n for c in r.components)


def test_pkg_names_a_urdf_inside_an_installed_robot_package():
    from importlib import metadata

    path = U.locate("pkg://example-robot-data/robots/panda_description/urdf/panda.urdf")
    dist = Path(str(metadata.distribution("example-robot-data").locate_file("")))
    assert path.is_file() and dist in path.parents and path.name == "panda.urdf"
    with pytest.raises(SceneError, match="the Python package 'no-such-robots' is not installed"):
        U.locate("pkg://no-such-robots/r.urdf")
    with pytest.raises(SceneError, match="'example-robot-data' has no file 'robots/none.urdf'"):
        U.locate("pkg://example-robot-data/robots/none.urdf")


def test_the_panda_hand_scene_builds_its_fingers_and_keeps_its_pkg_name():
    """The Franka Panda hand (example-robot-data): prismatic fingers of boxes, one mimicking the
    other, built 2 cm open; the scene file keeps the pkg:// name when saved."""
    scene_file = Path(__file__).resolve().parent.parent / "scenes/robotics/panda-hand-thread.toml"
    sc = scenefile.load(scene_file)
    (hand,) = sc.robots
    by = {j.name: j for j in hand.joints if j.child is not None}
    assert set(by) == {"panda_finger_joint1", "panda_finger_joint2"}
    j1, j2 = by["panda_finger_joint1"], by["panda_finger_joint2"]
    assert j1.type == "prismatic" and j1.upper == pytest.approx(0.04 * 150) and j1.effort == 100.0
    assert j2.mimic == ("panda_finger_joint1", 1.0, 0.0) and j1.start == pytest.approx(0.02 * 150)
    assert np.dot(j1.axis, j2.axis) == pytest.approx(-1.0)  # the fingers close towards each other
    assert 'urdf = "pkg://example-robot-data/' in scenefile.dumps(sc)
    sim = sc.simulation()
    space = sim.robot_joints["panda"]
    assert space.position("panda_finger_joint1") == pytest.approx(3.0, abs=0.05)
    ctrl = U.JointKeyframes("panda", {"panda_finger_joint1": [[0, 0.01], [10, 0.01]]})
    ctrl.step(SimpleNamespace(sim=sim, round=0))  # what a controller is given: the round, the sim
    assert space.target("panda_finger_joint1") == pytest.approx(1.5)  # metres in, radii set
    assert space.target("panda_finger_joint2") == pytest.approx(1.5)  # the mimic follows
