"""Coulomb friction (docs/grasping.md): the engine matches the independent reference written from
the documented law, on random models drawn by hypothesis; threads do not change its bits;
friction conserves momentum and never adds kinetic energy; mu = 0 is the paper's model bit for
bit; bad coefficients are refused with one sentence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import previs
from previs.errors import ModelError
from tests import reference as ref
from tests.test_reference import assert_state_close, engine, random_models


@st.composite
def models_with_friction(draw) -> ref.RefModel:
    """A random model of tests/test_reference.py with friction on some of the pairs that may
    collide (mu from 0 to 2: sliding and sticking contacts both)."""
    m = draw(random_models())
    pairs = list(m.collide) + [(g, g) for g in m.self_collide]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    m.friction = {p: float(rng.choice([0.0, 0.05, 0.3, 1.0, 2.0])) for p in pairs if rng.random() < 0.8}
    return m


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(models_with_friction(), st.integers(20, 200))
def test_engine_matches_reference_with_friction(m, rounds):
    w = engine(m)
    w.step(rounds)
    pos, vel = ref.run(m, rounds)
    assert_state_close(w, pos, vel)


def cluster(n: int, seed: int, held_every: int = 0) -> ref.RefModel:
    """``n`` atoms overlapping in a jittered lattice at spacing 1.5, random velocities, two
    components colliding with each other and themselves, every ``held_every``-th atom held."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(n ** (1 / 3)))
    lattice = np.stack(np.unravel_index(np.arange(n), (side,) * 3), axis=1).astype(float)
    pos = 1.5 * lattice + rng.uniform(-0.3, 0.3, (n, 3))
    held = np.zeros(n, bool) if not held_every else np.arange(n) % held_every == 0
    vel = np.where(held[:, None], 0.0, rng.normal(0, 0.05, (n, 3)))
    return ref.RefModel(
        pos, vel, 0.02, groups=np.arange(n) % 2, collide=[(0, 1)], self_collide={0: 1, 1: 1},
        held=held, friction={(0, 1): 0.4, (0, 0): 0.8, (1, 1): 0.2},
    )  # fmt: skip


def test_threads_give_the_same_bits_with_friction():
    m = cluster(3000, 1, held_every=11)
    runs = []
    for threads in (1, 2, 8):
        w = engine(m, threads=threads)
        w.step(25)
        runs.append((w.positions.tobytes(), w.velocities.tobytes()))
    assert runs[0] == runs[1] == runs[2]


def test_friction_conserves_momentum():
    m = cluster(400, 2)
    w, off = engine(m), engine(m, friction={})
    assert len(w.contacts()) > 400
    p0 = w.momentum()
    w.step(50)
    off.step(50)
    assert np.abs(w.momentum() - p0).max() < 1e-12 * len(m.pos)
    assert np.abs(w.velocities - off.velocities).max() > 1e-3, "friction acted"


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_friction_alone_never_adds_kinetic_energy(seed):
    """One round from a state with many contacts (held atoms at rest among them), with and
    without friction: the difference is the friction impulse, and it only takes energy away."""
    m = cluster(500, seed, held_every=7)
    for mu in (0.05, 0.5, 50.0):
        rules = {p: mu for p in m.friction}
        off, on = engine(m, friction={}), engine(m, friction=rules)
        off.step(1)
        on.step(1)
        f = on.velocities - off.velocities
        free = ~m.held
        v = m.vel[free]
        assert np.abs(f).max() > 1e-4, "friction acted"
        before, after = (v * v).sum(), ((v + f[free]) ** 2).sum()
        assert after <= before * (1 + 1e-12), f"mu {mu}: {before} -> {after}"
        assert np.abs(f[m.held]).max() == 0.0


def test_zero_friction_is_the_papers_model_bit_for_bit():
    m = cluster(1200, 6, held_every=5)
    a, b = engine(m, friction={}), engine(m, friction={(0, 1): 0.0, (1, 1): 0.0})
    a.step(50)
    b.step(50)
    assert a.positions.tobytes() == b.positions.tobytes()
    assert a.velocities.tobytes() == b.velocities.tobytes()


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_a_held_conveyor_drags_an_atom_along(mu):
    """A moving held belt imparts friction: an atom resting in a groove of it (rows of atoms along
    the belt 0.1 apart, nearly smooth cylinders) is brought to the belt's speed with friction, and
    left behind without (settled first with damping on the belt at rest, then the belt starts)."""
    belt = np.array([(0.1 * x, 0.5 * y, 0.0) for x in range(-50, 150) for y in range(-2, 3)])
    pos = np.vstack([belt, [[0.0, 0.25, 1.98]]])
    n = len(pos)
    grav = np.zeros((n, 3))
    grav[-1, 2] = -1e-3

    def model(damping: float, speed: float) -> previs.Model:
        vel = np.zeros((n, 3))
        vel[:-1, 0] = speed
        return previs.Model(
            pos, tau=0.05, velocities=vel, groups=np.r_[np.zeros(n - 1, int), 1], collide=[(0, 1)],
            gravity=grav, damping=np.r_[np.zeros(n - 1), damping], held=np.r_[np.ones(n - 1, bool), False],
            friction=[(0, 1, mu)] if mu else [],
        )  # fmt: skip

    settle = previs.World(model(0.05, 0.0))
    settle.step(1500)
    w = previs.World(model(0.0, 0.01))
    w.positions = settle.positions
    w.step(200)
    x = w.positions[-1, 0]
    w.step(400)
    speed = (w.positions[-1, 0] - x) / (400 * 0.05)
    assert abs(speed - (0.01 if mu else 0.0)) < (1e-5 if mu else 1e-3), speed


@pytest.mark.parametrize(
    ("rule", "words"),
    [
        ((0, 1, -0.1), "friction rule 0 (components 0 and 1) has mu = -0.1; it must be a finite number >= 0"),
        ((0, 1, float("nan")), "has mu = NaN"),
        ((0, 1, float("inf")), "has mu = inf"),
        ((0, 0, 0.5), "friction rule 0 names components 0 and 0, whose atoms may not collide"),
        ((0, 2, 0.5), "a friction rule names component 2, but the model has 2 components"),
    ],
)
def test_bad_friction_is_one_sentence_naming_the_rule(rule, words):
    with pytest.raises(ModelError, match=words.replace("(", r"\(").replace(")", r"\)")):
        previs.Model([[0, 0, 0], [3, 0, 0]], tau=0.1, groups=[0, 1], collide=[(0, 1)], friction=[rule])


def test_scene_and_scene_file_friction(tmp_path):
    from previs import scenefile
    from previs.errors import SceneFileError

    text = """tau = 0.05
rounds = 10
collide = [["finger", "ball", {friction = 0.6}], ["ball", "ball"]]
[[component]]
name = "finger"
shape = "block"
n = [2, 2, 2]
[[component]]
name = "ball"
shape = "block"
n = [2, 2, 2]
offset = [3, 0, 0]
"""
    path = tmp_path / "grip.toml"
    path.write_text(text)
    scene = scenefile.load(path)
    assert scene.friction == {("finger", "ball"): 0.6}
    model = scene.build().model
    assert model.friction(0, 1) == model.friction(1, 0) == 0.6
    assert model.friction(1, 1) == 0.0
    assert scenefile.loads(scenefile.dumps(scene)).friction == scene.friction
    for bad, words in [
        ("{friction = -1.0}", "friction must be a finite number >= 0"),
        ("{friction = nan}", "friction must be a finite number >= 0"),
        ('{friction = "high"}', "friction must be a finite number >= 0"),
        ("{grip = 1.0}", "unknown option 'grip'"),
    ]:
        path.write_text(text.replace("{friction = 0.6}", bad))
        with pytest.raises(SceneFileError) as e:
            scenefile.load(path)
        assert "grip.toml" in str(e.value) and ":3" in str(e.value) and words in str(e.value), str(e.value)
    with pytest.raises(previs.errors.SceneError, match="friction must be a finite number >= 0"):
        previs.Scene().collide("a", "b", friction=-2)
