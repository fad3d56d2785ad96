"""The engine matches the independent numpy reference (tests/reference.py) to rounding: on random
models drawn by hypothesis (atoms, bonds, components, rules, damping, held, gravity) and on the
three paper geometries of docs/model.md."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import previs
from tests import reference as ref

REL = 1e-12


def engine(m: ref.RefModel, threads: int | None = None, check_stability: bool = False,
           friction: dict | None = None) -> previs.World:  # fmt: skip
    """The engine's world of a reference model; ``friction`` ({(g, h): mu}) in place of its own."""
    rules = m.friction if friction is None else friction
    model = previs.Model(
        m.pos,
        tau=m.tau,
        velocities=m.vel,
        bonds=m.bonds,
        desired=m.desired,
        groups=m.groups,
        n_groups=m.n_groups,
        collide=m.collide,
        self_collide=m.self_collide,
        damping=m.damping,
        gravity=m.gravity,
        held=m.held,
        check_stability=check_stability,
        friction=[(a, b, mu) for (a, b), mu in rules.items()],
    )
    return previs.World(model, threads=threads)


def assert_state_close(w: previs.World, pos: np.ndarray, vel: np.ndarray, what: str = "") -> None:
    """Positions equal to ``REL`` relative to the model's coordinates, and velocities as the
    displacement per round they cause (``tau v``): at coordinates of 1e4 a position is only
    resolved to about 1e-12, and forces (hence velocities) inherit that."""
    scale = max(1.0, float(np.abs(pos).max()))
    dp = float(np.abs(w.positions - pos).max())
    dv = w.model.tau * float(np.abs(w.velocities - vel).max())
    assert dp <= REL * scale, f"{what} positions: max difference {dp:.3e} > {REL:.0e} x {scale:.3g}"
    assert dv <= REL * scale, f"{what} tau * velocities: max difference {dv:.3e} > {REL:.0e} x {scale:.3g}"


@st.composite
def random_models(draw) -> ref.RefModel:
    """Random atoms on a jittered lattice (no pair closer than ~1), random bonds among near atoms,
    1-3 components with random collision rules, damping, held atoms and gravity."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, 24))
    side = int(np.ceil(n ** (1 / 3))) + 1
    cells = rng.choice(side**3, size=n, replace=False)
    lattice = np.stack(np.unravel_index(cells, (side,) * 3), axis=1).astype(float)
    pos = 1.6 * lattice + rng.uniform(-0.25, 0.25, (n, 3)) + draw(st.sampled_from([0.0, -50.0, 1e4]))
    vel = rng.normal(0, draw(st.sampled_from([0.0, 0.02, 0.1])), (n, 3))
    n_groups = draw(st.integers(1, 3))
    groups = rng.integers(0, n_groups, n)
    groups[:n_groups] = np.arange(n_groups)[: min(n, n_groups)]
    pairs = [(a, b) for a in range(n_groups) for b in range(a + 1, n_groups) if rng.random() < 0.7]
    self_collide = {g: int(rng.integers(1, 4)) for g in range(n_groups) if rng.random() < 0.6}
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    near = np.argwhere(np.triu(d < 3.0, 1))
    keep = rng.random(len(near)) < draw(st.sampled_from([0.0, 0.3, 1.0]))
    bonds = near[keep]
    desired = None
    if len(bonds) and draw(st.booleans()):
        desired = d[bonds[:, 0], bonds[:, 1]] * rng.uniform(0.8, 1.2, len(bonds))
    degree = np.bincount(bonds.ravel(), minlength=n).max() if len(bonds) else 0
    tau = draw(st.sampled_from([0.005, 0.01, 0.02])) / max(1.0, degree / 4)
    damping = rng.uniform(0, 0.1, n) * (rng.random(n) < 0.5)
    gravity = np.tile([0.0, 0.0, -draw(st.sampled_from([0.0, 0.001]))], (n, 1))
    held = rng.random(n) < draw(st.sampled_from([0.0, 0.2]))
    return ref.RefModel(
        pos, vel, tau, bonds, desired, groups, pairs, self_collide, damping, gravity, held, n_groups
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_models(), st.integers(50, 300))
def test_engine_matches_reference_on_random_models(m, rounds):
    w = engine(m)
    w.step(rounds)
    pos, vel = ref.run(m, rounds)
    assert_state_close(w, pos, vel)


@settings(max_examples=25, deadline=None)
@given(random_models())
def test_energy_matches_reference(m):
    w = engine(m)
    w.step(20)
    pos, vel = ref.run(m, 20)
    e = w.energy()
    assert abs(e["total"] - ref.energy(m, pos, vel)) <= 1e-9 * max(1.0, abs(e["total"]))
    assert abs(sum(e[k] for k in ("kinetic", "bond", "collision", "gravity")) - e["total"]) < 1e-9


def test_caller_impulses_apply_to_the_next_round_only():
    m = ref.RefModel(
        [[0, 0, 0], [1.0, 1.5, 0], [5, 5, 5]], np.zeros((3, 3)), 0.05, [[0, 1]], collide=[(0, 0)]
    )
    w = engine(m)
    kick = np.zeros((3, 3))
    kick[0] = [0.01, 0.0, 0.0]
    kick[2] = [0.0, -0.02, 0.0]
    w.step(3)
    w.add_impulse([0, 2], kick[[0, 2]])
    w.step(10)
    pos, vel = ref.run(m, 13, extra_at={3: kick})
    assert_state_close(w, pos, vel)


# The paper's three geometries (docs/model.md), built here from the paper's text alone.
def paper_rods(kind_a: str, kind_b: str) -> ref.RefModel:
    n = 70
    a = np.array([-3.0, -7.125, -8.625]) + np.arange(n)[:, None] * [0, 0.25, 0.25]
    b = np.array([3.0, -8.625, 8.125]) + np.arange(n)[:, None] * [0, 0.25, -0.25]
    vel = np.zeros((2 * n, 3))
    vel[:n, 0], vel[n:, 0] = 0.5, -0.5

    def string(kind, off):
        if kind == "rod":
            i, k = np.triu_indices(n, 1)
        else:
            i = np.arange(n - 1)
            k = i + 1
        return np.stack([i, k], 1) + off

    bonds = np.vstack([string(kind_a, 0), string(kind_b, n)])
    return ref.RefModel(
        np.vstack([a, b]),
        vel,
        0.01,
        bonds,
        groups=np.repeat([0, 1], n),
        collide=[(0, 1)],
        self_collide={0: 8, 1: 8},
    )


def paper_balls() -> ref.RefModel:
    xy = np.array([(x - 12.0, y - 12.0, 0.0) for y in range(25) for x in range(25)])
    pos = np.vstack([xy, [[3.0, 2.0, 4.0], [-4.0, -3.0, 7.0]]])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    bonds = np.argwhere(np.triu((d > 0) & (d < 2), 1))
    grav = np.zeros((627, 3))
    grav[625:, 2] = -0.002
    groups = np.r_[np.zeros(625, int), [1, 2]]
    return ref.RefModel(
        pos, np.zeros((627, 3)), 0.05, bonds, groups=groups, collide=[(0, 1), (0, 2), (1, 2)], gravity=grav
    )


def paper_ring(elastic: bool, soft: bool) -> ref.RefModel:
    th = np.arange(20) * np.pi / 10
    ring = np.stack([4 * np.cos(th) - 4.3, 6 + 4 * np.sin(th), 0 * th], 1)
    surf = np.array([(2.6 * (x - 8), 0.1 * (x - 8), 2.0 * (y - 8)) for y in range(17) for x in range(17)])
    reach = 4 if elastic else 9
    bonds = sorted({tuple(sorted((i, (i + j) % 20))) for i in range(20) for j in range(1, reach + 1)})
    grav = np.zeros((309, 3))
    grav[:20, 1] = -0.005
    held = np.r_[np.zeros(20, bool), np.full(289, not soft)]
    damping = np.r_[np.zeros(20), np.full(289, 0.04 if soft else 0.0)]
    groups = np.r_[np.zeros(20, int), np.ones(289, int)]
    return ref.RefModel(
        np.vstack([ring, surf]), np.zeros((309, 3)), 0.05, bonds, groups=groups, collide=[(0, 1)],
        damping=damping, gravity=grav, held=held,
    )  # fmt: skip


PAPER = {
    "rod-rod": (lambda: paper_rods("rod", "rod"), 700),
    "rod-thread": (lambda: paper_rods("rod", "thread"), 700),
    "thread-thread": (lambda: paper_rods("thread", "thread"), 700),
    "balls": (paper_balls, 250),
    "ring-inelastic": (lambda: paper_ring(False, False), 200),
    "ring-elastic": (lambda: paper_ring(True, False), 200),
    "ring-soft": (lambda: paper_ring(True, True), 200),
}


def test_engine_matches_reference_on_paper_geometries():
    for name, (build, rounds) in PAPER.items():
        m = build()
        w = engine(m, check_stability=True)
        touched = 0
        for _ in range(5):
            w.step(rounds // 5)
            touched = max(touched, len(w.contacts()))
        assert touched > 0, f"{name}: no collision within the rounds compared"
        pos, vel = ref.run(m, rounds)
        assert_state_close(w, pos, vel, name)


def test_engine_matches_reference_in_a_dense_cluster():
    """1,100 atoms overlapping in a ball of radius 2.5: every list holds about a thousand
    partners, and the AVX-512 list build's runs 256 candidates and more (where its lane masks
    once dropped candidates, so that those pairs felt no collision)."""
    rng = np.random.default_rng(7)
    d = rng.normal(size=(1100, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    m = ref.RefModel(
        pos=d * (2.5 * rng.random(1100) ** (1 / 3))[:, None],
        vel=np.zeros((1100, 3)),
        tau=0.002,
        collide=[(0, 0)],
    )
    pos, vel = ref.run(m, 3)
    for threads in (1, 2):
        w = engine(m, threads=threads)
        w.step(3)
        assert_state_close(w, pos, vel, f"{threads} threads")
