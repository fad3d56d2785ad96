"""Two rods of 70 atoms collide (the paper's Figure 1, top row) and bounce apart.

Run with ``make demo``. Prints what happened: the rods' centres of mass approach, touch and part.
"""

import time

import numpy as np

import previs

n = 70
step = np.array([0.0, 0.25, 0.25])  # neighbours sqrt(0.125) apart: five of them overlap
a = np.array([-3.0, -7.125, -8.625]) + np.arange(n)[:, None] * step
b = np.array([3.0, -8.625, 8.125]) + np.arange(n)[:, None] * (step * [1, 1, -1])
pos = np.vstack([a, b])
vel = np.zeros_like(pos)
vel[:n, 0], vel[n:, 0] = 0.5, -0.5
i, k = np.triu_indices(n, 1)
rod = np.stack([i, k], 1)
model = previs.Model(
    pos,
    velocities=vel,
    tau=0.01,
    bonds=np.vstack([rod, rod + n]),
    groups=np.repeat([0, 1], n),
    collide=[(0, 1)],
    self_collide={0: 8, 1: 8},
)
world = previs.World(model)
print(model)
e0, t0 = world.energy()["total"], time.perf_counter()
while world.round < 4000:
    world.step(500)
    p, v = world.positions, world.velocities
    gap = p[n:, 0].mean() - p[:n, 0].mean()
    print(
        f"round {world.round:5d}: x-gap of the rods {gap:6.2f}, rod velocities "
        f"{v[:n, 0].mean():+.3f} {v[n:, 0].mean():+.3f}, contacts {len(world.contacts())}"
    )
dt = time.perf_counter() - t0
print(
    f"4000 rounds in {dt:.3f} s ({4000 / dt:.0f} rounds/s; the paper's G3: 3.2 s); energy "
    f"{e0:.6f} -> {world.energy()['total']:.6f}; momentum {world.momentum().round(12)}"
)
