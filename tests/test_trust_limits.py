"""Limits instead of bombs: hostile sizes are refused before anything is allocated, in one sentence."""

import resource
import subprocess
import sys
import textwrap

import pytest

import previs
from previs import Model, World, scenefile
from previs.model import MAX_COMPONENTS, MAX_THREADS

P = [[0, 0, 0], [3, 0, 0]]


def scene(body: str) -> str:
    return 'tau = 0.01\n[[component]]\nname = "a"\n' + textwrap.dedent(body)


@pytest.mark.parametrize(
    "body, message",
    [
        ('shape = "block"\nn = 1000\n', r"1,000,000,000 atoms is more than previs takes"),
        ('shape = "string"\nn = 1e20\n', r"n: must be an integer, got a number \(1e\+20\)"),
        ('shape = "string"\nn = 1000000\nbonds = "all"\n', r"499,999,500,000 bonds would need about"),
        ('shape = "block"\nn = 100\nspacing = 0.001\n', r"500,000,000,000 bonds would need about"),
        ('shape = "block"\nn = 3\nspacing = 0\n', r"spacing must be > 0"),
        ('shape = "block"\nn = 3\nspacing = -1.5\n', r"spacing must be > 0"),
        ('shape = "ball"\nat = [1e308, 0, 0]\n', r"previs takes coordinates within \+-1e\+12"),
    ],
)
def test_a_bomb_of_a_scene_is_refused_before_allocating(body, message):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(previs.SceneFileError, match=message) as e:
        scenefile.loads(scene(body), "bomb.toml")
    assert "bomb.toml:" in str(e.value)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 500_000  # kB: nothing big made


def test_deep_nesting_is_one_sentence():
    with pytest.raises(previs.SceneFileError, match="nested too deeply"):
        scenefile.loads("rounds = " + "[" * 50_000 + "]" * 50_000)


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(groups=[0, 2**40]), r"atom 1 is in component 1,099,511,627,776; previs takes components"),
        (dict(groups=[0, 2**70]), r"groups must hold integer .* indices \(below 2\*\*63\)"),
        (dict(n_groups=2**40), r"n_groups must be <= 1,048,576"),
        (dict(collide=[(0, 2**70)]), r"collide entry 0 must be <="),
        (dict(self_collide={0: 2**70}), r"self_collide 0: .* must be <="),
        (dict(bonds=[[0, 2**70]]), r"bonds must hold integer"),
        (dict(positions=[[1e308, 0, 0], [0, 0, 0]]), r"positions of atom 0 is .*within \+-1e\+12"),
    ],
)
def test_hostile_model_arguments_raise_a_previs_error(kw, message):
    kw = dict(kw)
    pos = kw.pop("positions", P)
    with pytest.raises(previs.ModelError, match=message):
        Model(pos, tau=0.01, **kw)


def test_groups_past_the_limit_no_longer_abort_the_interpreter():
    code = "import previs; previs.Model([[0,0,0],[3,0,0]], tau=0.01, groups=[0, 2**40])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "ModelError: atom 1 is in component" in r.stderr  # not SIGABRT (-6)
    assert MAX_COMPONENTS == 2**20


@pytest.mark.parametrize("threads, message", [(100_000, "threads must be <= "), (0, "threads must be >= 1")])
def test_threads_are_bounded(threads, message):
    with pytest.raises(previs.ModelError, match=message):
        World(Model(P, tau=0.01), threads=threads)
    World(Model(P, tau=0.01), threads=MAX_THREADS // 64 or 1)


def test_a_small_trajectory_embedding_a_bomb_of_a_scene_is_read_safely(tmp_path):
    from previs.trajectory import TrajectoryWriter

    bomb = scene('shape = "block"\nn = 1000\n')
    w = World(Model(P, tau=0.01))
    path = tmp_path / "bomb.gsd"
    with TrajectoryWriter(path, w, {"a": [0, 1]}, scene_text=bomb) as t:
        t.write()
    assert path.stat().st_size < 20_000
    code = f"import sys; from previs import cli; sys.exit(cli.main(['info', {str(path)!r}]))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "(its scene no longer loads)" in r.stdout and "frames      1" in r.stdout
