"""Small models for the view and render tests, built from previs.World alone."""

from __future__ import annotations

import numpy as np

from previs import Model, World
from previs.simulation import Simulation


def balls_on_surface(side: int = 25, tau: float = 0.05, gravity: float = 0.002) -> Simulation:
    """The paper's section 4: a side x side plane bound within 0 < d < 2, two balls above it."""
    xy = np.array([(x - (side - 1) / 2, y - (side - 1) / 2, 0.0) for y in range(side) for x in range(side)])
    balls = np.array([[3.0, 2.0, 4.0], [-4.0, -3.0, 7.0]])
    pos = np.vstack([xy, balls])
    n = len(pos)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    i, k = np.where(np.triu((d > 0) & (d < 2), 1))
    grav = np.zeros((n, 3))
    grav[side * side :, 2] = -gravity
    groups = np.zeros(n, np.int64)
    groups[side * side :] = 1
    m = Model(pos, tau=tau, bonds=np.stack([i, k], 1), groups=groups, collide=[(0, 1), (1, 1)], gravity=grav)
    names = {"surface": np.arange(side * side), "balls": np.arange(side * side, n)}
    return Simulation(World(m), names)


def gas(n: int, spacing: float = 1.9, seed: int = 42) -> Simulation:
    """n unbonded atoms on a cubic lattice with random velocities (the benchmarks' fluid)."""
    s = int(np.ceil(n ** (1 / 3)))
    c, b, a = np.meshgrid(np.arange(s), np.arange(s), np.arange(s), indexing="ij")
    pos = spacing * np.stack([a.ravel(), b.ravel(), c.ravel()], axis=1)[:n].astype(float)
    rng = np.random.default_rng(seed)
    pos += rng.uniform(-0.05, 0.05, size=pos.shape)
    vel = rng.normal(0.0, 0.1, size=pos.shape)
    m = Model(pos, tau=0.05, velocities=vel, collide=[(0, 0)])
    return Simulation(World(m), {"gas": np.arange(n)})
