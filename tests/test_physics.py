"""Physical properties of the model a user relies on: Newton's third law, momentum, held atoms,
the energy of docs/model.md, and the broad phase finding exactly the pairs brute force finds."""

from __future__ import annotations

import numpy as np
import pytest

import previs


def cube(spacing: float, side: int = 3) -> tuple[np.ndarray, np.ndarray]:
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3) * spacing
    d = np.linalg.norm(g[:, None] - g[None], axis=2)
    return g.astype(float), np.argwhere(np.triu(np.isclose(d, spacing), 1))


def test_pair_impulses_are_equal_and_opposite():
    # A stretched bond plus an overlap: after one round from rest, velocities are exact opposites.
    m = previs.Model(
        [[0.1, -0.2, 0.3], [1.0, 0.4, -0.5]], tau=0.01, bonds=[[0, 1]], desired=[1.7], collide=[(0, 0)]
    )
    w = previs.World(m)
    w.step(1)
    v = w.velocities
    assert np.all(v[0] == -v[1]) and np.any(v[0] != 0)


def test_momentum_is_conserved_to_rounding():
    rng = np.random.default_rng(3)
    pos, bonds = cube(1.8, 4)
    vel = rng.normal(0, 0.2, pos.shape)
    groups = rng.integers(0, 3, len(pos))
    m = previs.Model(
        pos, tau=0.01, velocities=vel, bonds=bonds, groups=groups, collide=[(0, 1), (1, 2), (2, 2)]
    )
    w = previs.World(m)
    p0 = w.momentum()
    w.step(3000)
    assert len(w.contacts()) > 0
    assert np.abs(w.momentum() - p0).max() < 1e-12 * len(pos)


def test_held_atoms_never_move_and_keep_their_velocity():
    floor = np.array([(x, y, 0.0) for x in range(-4, 5) for y in range(-4, 5)], float) * 1.5
    ball = np.array([[0.2, 0.1, 3.0], [1.0, -0.5, 5.0]])
    pos = np.vstack([floor, ball])
    n = len(floor)
    groups = np.r_[np.zeros(n, int), [1, 1]]
    vel = np.zeros_like(pos)
    vel[1] = [0.3, 0.0, 0.0]  # a held atom that moves keeps this velocity, whatever hits it
    g = np.zeros_like(pos)
    g[:, 2] = -0.01  # gravity on every atom, held ones included: it is cancelled for them
    m = previs.Model(
        pos, tau=0.05, velocities=vel, groups=groups, collide=[(0, 1)], gravity=g, held=np.arange(n)
    )
    w = previs.World(m)
    w.add_impulse(np.arange(n), [0.0, 0.0, 5.0])  # a caller's impulse on held atoms is cancelled too
    w.step(400)
    p, v = w.positions, w.velocities
    assert len(m.contacts(p)) > 0 or p[n:, 2].max() > 2.5  # the balls reached the floor
    still = np.r_[0, np.arange(2, n)]
    assert np.array_equal(p[still], floor[still])
    assert np.array_equal(v[:n], vel[:n])
    assert np.allclose(p[1], floor[1] + 400 * 0.05 * vel[1], rtol=0, atol=1e-12)


def energy_series(model: previs.Model, rounds: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    w = previs.World(model)
    h, k = [], []
    for _ in range(rounds // every):
        w.step(every)
        e = w.energy()
        h.append(e["total"])
        k.append(e["kinetic"])
    return np.array(h), np.array(k)


def test_energy_stays_in_a_narrow_band_without_drift_on_a_bonded_colliding_model():
    """10^5 rounds of a bonded cube whose atoms collide with one another.

    Symplectic Euler conserves a shadow energy H + O(tau v.j), so H itself oscillates in a band
    whose width, relative to the kinetic swing, is about the phase a mode advances per round
    (sqrt(tau k)): measured 0.14 at tau = 0.0025 and 0.31 at tau = 0.01 here. The collision force's
    derivative jumps at contact (|d| = 2), so each contact also moves the shadow energy a little,
    at random: the first and last tenths of the run still agree within a fraction of the band.
    """
    rng = np.random.default_rng(1)
    pos, bonds = cube(2.0)
    vel = rng.normal(0, 0.1, pos.shape)
    vel -= vel.mean(0)
    m = previs.Model(pos, tau=0.0025, velocities=vel, bonds=bonds, collide=[(0, 0)])
    h, k = energy_series(m, 100_000, 50)
    band, swing = np.ptp(h), np.ptp(k)
    tenth = len(h) // 10
    drift = abs(h[-tenth:].mean() - h[:tenth].mean())
    assert band < 0.25 * swing, f"band {band:.3g} vs kinetic swing {swing:.3g}"
    assert drift < 0.3 * band, f"drift {drift:.3g} vs band {band:.3g}"


def test_energy_of_bonds_alone_does_not_drift_at_all():
    rng = np.random.default_rng(2)
    pos, bonds = cube(1.5)
    vel = rng.normal(0, 0.1, pos.shape)
    m = previs.Model(pos, tau=0.01, velocities=vel, bonds=bonds)
    h, k = energy_series(m, 100_000, 100)
    tenth = len(h) // 10
    assert np.ptp(h) < 0.5 * np.ptp(k)
    assert abs(h[-tenth:].mean() - h[:tenth].mean()) < 0.02 * np.ptp(h)


def test_damping_makes_energy_decay():
    rng = np.random.default_rng(4)
    pos, bonds = cube(1.5)
    m = previs.Model(pos, tau=0.01, velocities=rng.normal(0, 0.1, pos.shape), bonds=bonds, damping=0.01)
    h, k = energy_series(m, 5000, 500)
    assert h[0] > h[-1] and np.all(np.diff(h) < 1e-12)  # decays, up to rounding once at rest
    assert k[-1] < 1e-15


def brute_contacts(model: previs.Model, pos: np.ndarray) -> np.ndarray:
    n = len(pos)
    d2 = ((pos[:, None] - pos[None]) ** 2).sum(-1)
    out = [(i, k) for i in range(n) for k in range(i + 1, n) if d2[i, k] < 4 and model.may_collide(i, k)]
    return np.array(out, int).reshape(-1, 2)


@pytest.mark.parametrize(
    "where",
    ["cloud", "negative", "far-apart", "huge", "one-cell"],
)
def test_grid_pairs_equal_brute_force_pairs(where):
    rng = np.random.default_rng(7)
    n = 400
    pos = rng.uniform(-12, 12, (n, 3))
    if where == "negative":
        pos -= 1e6
    elif where == "far-apart":
        pos[::2] += 1e8  # two clusters 1e8 apart
    elif where == "huge":
        pos = rng.uniform(-3, 3, (n, 3)) + 1e11
    elif where == "one-cell":
        pos = rng.uniform(0.0, 1.9, (n, 3))
    groups = rng.integers(0, 3, n)
    m = previs.Model(pos, tau=0.01, groups=groups, collide=[(0, 1), (2, 2)], self_collide={0: 5})
    got = m.contacts()
    want = brute_contacts(m, pos)
    assert len(want) > 0
    assert np.array_equal(got, want)


def test_bonds_change_while_running_add_and_remove_in_either_order():
    # A designer's grip and release: bonds added, then removed by pairs given in either order;
    # pairs that are not bonded, or name no atom, are left alone and not counted.
    pos, bonds = cube(1.0, 3)
    m = previs.Model(pos, tau=0.01, bonds=bonds[:10])
    w = previs.World(m)
    w.add_bonds(bonds[10:14])
    assert len(w.bonds) == 14
    assert w.remove_bonds(np.vstack([bonds[[3, 11]][:, ::-1], [[0, 26], [-1, 4], [2, 999]]])) == 2
    left = {tuple(b) for b in w.bonds.tolist()}
    assert len(left) == 12 and tuple(bonds[3]) not in left and tuple(bonds[11]) not in left
    assert w.model.n_bonds == 10  # the model as built is unchanged
    w.step(5)
