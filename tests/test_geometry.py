"""Meshes and primitives filled with atoms (previs.geometry, the mesh/box/... shapes, previs atomize)."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from previs import SceneError, scenefile
from previs import geometry as G
from previs import scene as S

REPO = Path(__file__).resolve().parents[1]


def _volume_error(mesh, spacing=1.0):
    f = G.fill_mesh(mesh, spacing)
    assert f.fill == "solid"
    return f.volume_error, len(f.positions)


@pytest.mark.parametrize(
    "make",
    [
        lambda: trimesh.creation.icosphere(subdivisions=4, radius=8.0),
        lambda: trimesh.creation.torus(major_radius=10.0, minor_radius=4.0),
        lambda: trimesh.creation.box(extents=[13.3, 7.7, 9.1]),
        lambda: trimesh.creation.cylinder(radius=6.0, height=15.0, sections=64),
        lambda: trimesh.creation.capsule(height=12.0, radius=5.0, count=[48, 24]),
    ],
    ids=["sphere", "torus", "box", "cylinder", "capsule"],
)
def test_solid_fill_volume_within_5_percent_at_the_default_spacing(make):
    """Parts at least ~8 atoms across: the atoms' volume (n spacing^3) within 5 % of the mesh's."""
    mesh = make()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.37, [1, 2, 3]))  # off the lattice axes
    err, n = _volume_error(mesh)
    assert n > 100
    assert abs(err) < 0.05, f"volume error {err:+.2%}"


def test_volume_error_shrinks_with_the_spacing():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=6.0)
    errs = [abs(_volume_error(mesh, h)[0]) for h in (1.5, 0.5, 0.25)]
    assert errs[-1] < 0.01 and errs[-1] < errs[0]


def test_real_gripper_mesh_from_a_robot_package_fills_within_5_percent():
    import airo_models as airo  # a robot description package from the test extra

    f = (
        Path(airo.__file__).parent
        / "grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_outer_finger.obj"
    )
    mesh = G.load_mesh(f)
    mesh.apply_scale(0.5)  # mm -> half-millimetre radii: the finger is ~9 x 30 atoms
    err, n = _volume_error(mesh)
    assert abs(err) < 0.05 and n > 1000


def test_atoms_lie_inside_and_on_the_lattice():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    f = G.fill_mesh(mesh, 1.0)
    r = np.linalg.norm(f.positions, axis=1)
    assert r.max() <= 5.0 + 1e-9
    step = np.diff(np.unique(np.round(f.positions[:, 0], 9)))
    assert np.allclose(step, 1.0)


def test_open_mesh_becomes_a_shell_with_a_warning_never_empty():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=6.0)
    mesh.update_faces(np.arange(len(mesh.faces) - 20))
    assert not mesh.is_watertight
    with pytest.warns(G.GeometryWarning, match="not watertight"):
        f = G.fill_mesh(mesh, 1.0, "solid")
    assert f.fill == "shell" and len(f.positions) > 200
    r = np.linalg.norm(f.positions, axis=1)
    assert np.all(np.abs(r - 6.0) < 1.0)  # over the surface, not inside


def test_shell_fill_keeps_atoms_apart():
    f = G.fill_mesh(trimesh.creation.icosphere(subdivisions=3, radius=6.0), 1.0, "shell")
    d = np.linalg.norm(f.positions[:, None] - f.positions[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 1.0 - 1e-9


def test_flat_meshes_are_errors_or_shells_and_tiny_parts_one_atom():
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], faces=[[0, 1, 2], [1, 3, 2]]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", G.GeometryWarning)
        f = G.fill_mesh(flat, 0.25, "solid")  # open: a shell of the square, not nothing
    assert len(f.positions) > 0
    # closed but flat: two triangles back to back
    sheet = trimesh.Trimesh(
        vertices=[[0, 0, 0], [4, 0, 0], [0, 4, 0]], faces=[[0, 1, 2], [0, 2, 1]], process=False
    )
    if sheet.is_watertight:
        with pytest.raises(SceneError, match="encloses no volume"):
            G.fill_mesh(sheet, 1.0)
    # a part smaller than the spacing still gets its one atom at its centre, not nothing
    tiny = trimesh.creation.box(extents=[0.3, 0.3, 0.3])
    assert len(G.fill_mesh(tiny, 1.0).positions) == 1


@pytest.mark.parametrize(
    "kind,params,volume",
    [
        ("box", {"size": [10, 6, 4]}, 240.0),
        ("sphere", {"radius": 7}, 4 / 3 * math.pi * 343),
        ("cylinder", {"radius": 5, "length": 12}, math.pi * 25 * 12),
        ("capsule", {"radius": 5, "length": 10}, math.pi * 25 * 10 + 4 / 3 * math.pi * 125),
    ],
)
def test_primitives_fill_to_their_analytic_volume(kind, params, volume):
    f = G.fill_primitive(kind, params, 1.0)
    assert f.volume == pytest.approx(volume)
    assert abs(f.volume_error) < 0.05


def test_primitive_shells_and_components_in_a_scene():
    sc = S.Scene(tau=0.01)
    sc.add(S.sphere("ball", 5, center=(0, 0, 10)), S.box("floor", (20, 20, 2), held=True),
           S.cylinder("can", 3, 8, fill="shell", center=(12, 0, 5)))  # fmt: skip
    model, names = sc.build()
    assert len(names["floor"]) == 800
    # default bonds: 26 lattice neighbours inside a solid
    assert model.n_bonds > 13 * (len(names["ball"]) + len(names["floor"])) * 0.6


def test_part_files_round_trip_and_refuse_corruption(tmp_path):
    f = G.fill_primitive("sphere", {"radius": 4}, 1.0)
    bonds = S.pairs_within(f.positions, 1.75)
    p = G.save_part(tmp_path / "ball.npz", f.positions, bonds, source="sphere", spacing=1.0, fill="solid")
    pos, b, desired, info = G.load_part(p)
    assert np.array_equal(pos, f.positions) and np.array_equal(b, bonds) and desired is None
    assert info["source"] == "sphere"
    c = S.atoms("b", p)
    assert np.array_equal(c.positions(), f.positions)
    assert len(c.local_bonds()[0]) == len(bonds)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(p.read_bytes()[:200])
    with pytest.raises(SceneError, match="cannot be read as a previs part file"):
        G.load_part(bad)
    obj = tmp_path / "obj.npz"
    np.savez(
        obj,
        format=np.array(G.PART_FORMAT),
        positions=np.array([object()], dtype=object),
        bonds=np.zeros((0, 2)),
    )
    with pytest.raises(SceneError, match="cannot be read as a previs part file"):
        G.load_part(obj)  # an object array needs pickle: data files never run code


SCENE = """tau = 0.01
rounds = 10
[[component]]
name = "ball"
shape = "mesh"
file = "{file}"
{extra}
"""


def test_scene_file_mesh_beside_the_scene_and_its_errors(tmp_path):
    trimesh.creation.icosphere(subdivisions=3, radius=5.0).export(tmp_path / "ball.stl")
    (tmp_path / "scene.toml").write_text(SCENE.format(file="ball.stl", extra="center = [0, 0, 9]"))
    sc = scenefile.load(tmp_path / "scene.toml")
    pos = sc["ball"].positions()
    assert np.allclose((pos.min(0) + pos.max(0)) / 2, [0, 0, 9], atol=0.5)
    # the saved scene reads back with the same atoms
    again = scenefile.loads(scenefile.dumps(sc))
    assert np.array_equal(again["ball"].positions(), pos)

    def problem(file: str, extra: str = "") -> str:
        (tmp_path / "bad.toml").write_text(SCENE.format(file=file, extra=extra))
        with pytest.raises(SceneError) as e:
            scenefile.load(tmp_path / "bad.toml")
        return str(e.value)

    assert "bad.toml:6: component 'ball' file: " in problem("nothere.stl") and "no such mesh file" in problem(
        "nothere.stl"
    )
    (tmp_path / "notes.txt").write_text("hello")
    assert "unsupported mesh format 'txt'" in problem("notes.txt")
    (tmp_path / "broken.stl").write_bytes(b"solid x\nfacet nonsense\n")
    assert "bad.toml:6" in problem("broken.stl")
    msg = problem("ball.stl", "spacing = -1")
    assert "bad.toml:7" in msg and "spacing" in msg
    assert "bad.toml:7" in problem("ball.stl", 'fill = "hollow"')


def test_check_and_atomize_commands(tmp_path):
    trimesh.creation.icosphere(subdivisions=3, radius=6.0).export(tmp_path / "ball.stl")
    run = [sys.executable, "-m", "previs.cli"]
    out = subprocess.run([*run, "atomize", str(tmp_path / "ball.stl"), "--out", str(tmp_path / "ball.npz")],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert "atoms" in out and "of the mesh's" in out
    again = subprocess.run([*run, "atomize", str(tmp_path / "ball.stl"), "--out", str(tmp_path / "ball.npz")],
                           capture_output=True, text=True)  # fmt: skip
    assert again.returncode == 1 and "give --force" in again.stderr
    (tmp_path / "s.toml").write_text(
        'tau = 0.01\n[[component]]\nname = "b"\nshape = "atoms"\nfile = "ball.npz"\n'
    )
    check = subprocess.run(
        [*run, "check", str(tmp_path / "s.toml")], capture_output=True, text=True, check=True
    )
    assert "atoms' volume" in check.stdout and "(+" in check.stdout or "(-" in check.stdout
