"""Every build of the round and the list (AVX-512, AVX2 where the CPU has them, and the portable
one) and every thread count give the same bits, on random models that are often extreme: dense
clusters of overlapping atoms (lists of thousands, the wide scan's runs of hundreds), tight and
loose lattices, components a million radii apart, long lines, coordinates far from the origin,
atoms in shuffled order, gap rules, held atoms, bonds, damping and gravity. The engine's own
tests check each build against a brute force; this one looks for models where they part."""

from __future__ import annotations

import numpy as np
import pytest

import previs
from previs import _core
from previs.model import ModelError

ROUNDS = 12

# Each build by the World's switches (set_simd, set_wide); a CPU runs the builds up to its best.
BUILDS = {"portable": (False, False), "avx2": (True, False), "avx512": (True, True)}
NEEDS = {"avx2": "AVX2 and FMA", "avx512": "AVX-512 F and VL, BMI2 and POPCNT"}
HERE = list(BUILDS)[: list(BUILDS).index(_core.SIMD_BUILD) + 1]


def extreme_model(seed: int) -> previs.Model | None:
    rng = np.random.default_rng(seed)
    n = int(rng.choice([40, 300, 1100, 2600]))
    kind = seed % 5
    if kind == 0:  # a dense ball
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        pos = d * (rng.choice([1.5, 3.0, 6.0]) * rng.random(n) ** (1 / 3))[:, None]
    elif kind == 1:  # a jittered lattice, from overlapping to loose
        side = int(np.ceil(n ** (1 / 3)))
        grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
        pos = rng.choice([0.7, 1.0, 1.9, 2.5]) * grid + 0.1 * rng.normal(size=(n, 3))
    elif kind == 2:  # two clusters far apart
        pos = 3 * rng.normal(size=(n, 3))
        pos[n // 2 :] += rng.choice([1e3, 1e6])
    elif kind == 3:  # a line: long runs of cells
        pos = np.zeros((n, 3))
        pos[:, 0] = np.arange(n) * rng.choice([0.3, 1.0])
        pos[:, 1:] = 0.05 * rng.normal(size=(n, 2))
    else:  # far from the origin
        pos = 5 * rng.normal(size=(n, 3)) + rng.choice([3e3, -2e4])
    if rng.random() < 0.5:
        pos = pos[rng.permutation(n)]
    n_groups = int(rng.integers(1, 4))
    collide = [(a, b) for a in range(n_groups) for b in range(a, n_groups) if rng.random() < 0.6] or [(0, 0)]
    bonds = rng.integers(0, n, (int(rng.integers(0, 3 * n)), 2))
    bonds = np.unique(np.sort(bonds[bonds[:, 0] != bonds[:, 1]], axis=1), axis=0)
    try:
        return previs.Model(
            pos,
            tau=float(rng.choice([0.001, 0.01, 0.05])),
            velocities=rng.normal(size=(n, 3)) * rng.choice([0.0, 0.1, 2.0]),
            bonds=bonds,
            groups=rng.integers(0, n_groups, n),
            n_groups=n_groups,
            collide=collide,
            self_collide={
                a: int(rng.integers(2, 10))
                for a in range(n_groups)
                if (a, a) not in collide and rng.random() < 0.4
            },
            held=rng.random(n) < rng.choice([0.0, 0.1, 0.5]),
            damping=rng.random(n) * 0.1 if rng.random() < 0.5 else None,
            gravity=np.tile([0.0, 0.0, -0.01], (n, 1)) if rng.random() < 0.5 else None,
            check_stability=False,
        )
    except ModelError:  # two atoms drawn at one point
        return None


def after(m: previs.Model, build: str, threads: int) -> np.ndarray | str:
    w = previs.World(m, threads=threads)
    simd, wide = BUILDS[build]
    w._w.set_simd(simd)
    w._w.set_wide(wide)
    try:
        w.step(ROUNDS)
    except previs.RunawayError as e:  # a runaway must be the same in every build too
        return f"{type(e).__name__}: {e}"
    return w.positions


def same(got: np.ndarray | str, plain: np.ndarray | str, what: str) -> None:
    if isinstance(plain, str) or isinstance(got, str):
        assert got == plain, what
    else:
        assert np.array_equal(got, plain), f"{what}: max difference {np.abs(got - plain).max():.3e}"


@pytest.mark.parametrize("build", list(BUILDS))
def test_each_build_runs_here_or_is_named(build):
    """One line per build in the report: checked against the portable one, or the reason not."""
    if build not in HERE:
        pytest.skip(f"{build} not run: it needs {NEEDS[build]}; this CPU's best build is {_core.SIMD_BUILD}")
    for seed in (0, 1, 3):  # a dense ball, a lattice, a line
        m = extreme_model(seed)
        assert m is not None
        same(after(m, build, 1), after(m, "portable", 1), f"{build}, seed {seed}")


@pytest.mark.parametrize("seed", range(48))
def test_every_build_and_thread_count_gives_the_same_bits(seed):
    m = extreme_model(seed)
    if m is None:
        pytest.skip("the draw put two atoms at one point")
    plain = after(m, "portable", 1)
    for build in HERE:
        for threads in (1, 2):
            if (build, threads) != ("portable", 1):
                same(after(m, build, threads), plain, f"{build}, {threads} threads")
