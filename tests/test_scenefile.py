"""Scene files: what a user writes loads to the model they meant, and every mistake is reported
with its file, line and key."""

import re
from pathlib import Path

import numpy as np
import pytest

import previs
from previs import scene as S
from previs import scenefile

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenes").rglob("*.toml"))
FIELDS = ("positions", "velocities", "bonds", "desired", "groups", "damping", "gravity", "held")


def same_model(a: previs.Model, b: previs.Model) -> bool:
    if (a.tau, a.n_groups) != (b.tau, b.n_groups):
        return False
    if not all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS):
        return False
    n = a.n_atoms
    pairs = np.random.default_rng(0).integers(0, n, size=(300, 2))
    return all(a.may_collide(i, k) == b.may_collide(i, k) for i, k in pairs)


def test_the_seven_paper_scenes_are_shipped():
    names = {p.stem for p in (ROOT / "scenes" / "paper").glob("*.toml")}
    assert {"rod-rod", "rod-thread", "thread-thread", "balls-on-surface"} <= names
    assert {"ring-inelastic", "ring-elastic", "ring-soft"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scene_saves_and_loads_back_to_an_identical_model(path, tmp_path):
    scene = scenefile.load(path)
    model = scene.build().model
    out = tmp_path / "again.toml"
    scenefile.save(scene, out)
    again = scenefile.load(out)
    assert same_model(model, again.build().model)
    assert scenefile.dumps(again) == out.read_text()  # saving is stable
    assert (again.name, again.rounds, again.record_every) == (scene.name, scene.rounds, scene.record_every)


def test_a_scene_built_in_python_with_every_feature_round_trips():
    sc = previs.Scene(tau=0.02, rounds=77, name="all", description='quotes " and \\ kept', record_every=3)
    sc.add(
        S.rod(
            "rod", 6, (0, 0, 10), (0.5, 0, 0), velocity=[[0.1 * i, 0, 0] for i in range(6)], self_collide=3
        ),
        S.plane("floor", (4, 3), (2.1, 1.9), (0, 0, -4), u=(0, 1, 0), v=(1, 0, 0), tilt=1.5, held=[0, 2]),
        S.ring("ring", 12, 3.0, (0, 8, 0), bonds=S.chain(3, cyclic=True), rotate=((0, 1, 0), 0.2)),
        S.ball("ball", (5, 5, 5), gravity=(0, 0, -0.001), damping=0.25),
        S.block(
            "box", (2, 3, 2), (1.0, 1.1, 1.2), (9, 9, 9), bonds=[S.within(1.5), S.pairs([[0, 11]], [4.0])]
        ),
        S.points(
            "pts", [[20, 0, 0], [21, 0, 0], [22.5, 0, 0]], bonds=S.all_pairs(desired=1.0), offset=(0, 1, 0)
        ),
        S.string("limp", 5, (30, 0, 0), damping=[0, 0.1, 0.2, 0.3, 0.4]),
    )
    sc.collide("rod", "floor").collide("ball", "floor").collide("ring")
    sc.glue("ball", "box", within=8.0).glue("pts", "limp", [[0, 0], [2, 4]], desired=[1.0, 2.0])
    text = scenefile.dumps(sc)
    again = scenefile.loads(text)
    assert same_model(sc.build().model, again.build().model)
    assert again.description == sc.description and again.collisions == sc.collisions


def test_every_problem_is_reported_with_line_and_key(tmp_path):
    text = """\
name = "bad"
tau = "fast"
collide = [["a", "ghost"]]
colide = 3

[record]
evry = 5

[[component]]
name = "a"
shape = "string"
n = 10
bond = "all"
velocity = [1, 2]

[[component]]
name = "b"
shape = "plane"
radius = 3
bonds = { rule = "chian" }

[[component]]
name = "c"
shape = "rign"
n = 5
"""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.load(f)
    probs = {(line, key): msg for file, line, key, msg in e.value.problems}
    assert all(file == str(f) for file, *_ in e.value.problems)
    assert "must be a number" in probs[(2, "tau")]
    assert "'ghost', which does not exist" in probs[(3, "collide")]
    assert "did you mean 'collide'?" in probs[(4, "colide")]
    assert "did you mean 'every'?" in probs[(7, "record.evry")]
    assert "did you mean 'bonds'?" in probs[(13, "component 'a' bond")]
    assert "[vx, vy, vz]" in probs[(14, "component 'a' velocity")]
    assert "takes no key 'radius'" in probs[(19, "component 'b' radius")]
    assert "missing the required key 'n'" in probs[(16, "component 'b'")]
    assert "did you mean 'chain'?" in probs[(20, "component 'b' bonds")]
    assert "did you mean 'ring'?" in probs[(24, "component 'c' shape")]
    assert len(e.value.problems) == 10
    # the message a user sees lists them all, one per line, in file order
    lines = str(e.value).splitlines()
    assert lines[0] == f"10 problems in {f}:"
    nums = [int(re.search(r":(\d+):", ln).group(1)) for ln in lines[1:]]
    assert nums == sorted(nums)


def test_engine_errors_are_reported_on_the_components_line(tmp_path):
    f = tmp_path / "engine.toml"
    f.write_text(
        'tau = 0.5\n\n[[component]]\nname = "stiff"\nshape = "string"\nn = 10\nbonds = "all"\n\n'
        '[[component]]\nname = "twins"\nshape = "points"\npositions = [[0, 0, 0], [0, 0, 0]]\nbonds = "all"\n'
    )
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.load(f)
    (f1, l1, k1, m1), (f2, l2, k2, m2) = e.value.problems
    assert (l1, k1) == (3, "component 'stiff'") and "largest stable tau is about 0.2" in m1
    assert (l2, k2) == (9, "component 'twins'") and "start at the same point" in m2
    # check_stability=False leaves only the other problem
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.load(f, check_stability=False)
    assert len(e.value.problems) == 1


def test_toml_syntax_errors_give_the_line():
    with pytest.raises(previs.SceneFileError, match=r"x\.toml:3: not valid TOML"):
        scenefile.loads('tau = 0.1\n[[component]]\nname = "a\n', "x.toml")


def test_missing_values_and_unknown_bond_keys():
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.loads(
            '[[component]]\nshape = "ball"\nat = [0, 0, 0]\nbonds = {rule = "chain", reach = 2}\n'
        )
    msgs = " | ".join(m for *_, m in e.value.problems)
    assert "missing the required key 'tau'" in msgs
    assert "missing the required key 'name'" in msgs
    assert "unknown key 'reach' in bond rule 'chain'" in msgs


def test_line_locator_skips_multiline_values_and_strings():
    text = 'a = [\n  1,\n  2,\n]\nb = """\nc = 1\n"""\n[t]\nd = 1 # e = 2\n[[arr]]\nf = 1\n[[arr]]\nf = 2\n'
    lines = scenefile.locate(text)
    assert lines[("a",)] == 1 and lines[("b",)] == 5 and ("c",) not in lines
    assert lines[("t", "d")] == 9 and lines[("arr", 0, "f")] == 11 and lines[("arr", 1, "f")] == 13


def test_the_controller_table_is_read_and_written_with_its_lines():
    text = 'tau = 0.1\n[[component]]\nname = "a"\nshape = "ball"\nat = [0, 0, 0]\n'
    sc = scenefile.loads(text + '[[controller]]\nobject = "previs.control.grasp:GripEvents"\nevery = 5\n')
    (spec,) = sc.extras["controller"]
    assert (spec.object, spec.every) == ("previs.control.grasp:GripEvents", 5)
    assert scenefile.loads(scenefile.dumps(sc)).extras == sc.extras
    with pytest.raises(previs.SceneFileError, match=r":6: controller\[0\]\.object: \[\[controller\]\] needs"):
        scenefile.loads(text + "[[controller]]\nevery = 2\n")
    with pytest.raises(previs.SceneFileError, match="unknown key 'controllers'.*did you mean 'controller'"):
        scenefile.loads(text + '[[controllers]]\nobject = "m:obj"\n')


def test_every_example_in_the_format_docs_loads():
    doc = (ROOT / "docs" / "scene-format.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", doc, re.S)
    assert blocks
    # the [[controller]] example needs its module beside it: test_cli.py runs it so
    full = [b for b in blocks if "[[component]]" in b and "tau" in b and "[[controller]]" not in b]
    assert full, "the docs hold at least one complete scene"
    for b in full:
        assert scenefile.loads(b, "docs").build().model.n_atoms > 0


def test_a_components_own_check_is_reported_at_its_key():
    text = 'tau = 0.1\n[[component]]\nname = "a"\nshape = "plane"\nn = 3\nu = [1, 0, 0]\nv = [1, 1, 0]\n'
    with pytest.raises(previs.SceneFileError) as e:
        scenefile.loads(text)
    ((_, line, key, msg),) = e.value.problems
    assert (line, key) == (6, "component 'a' u") and msg.startswith("u and v must be perpendicular")
