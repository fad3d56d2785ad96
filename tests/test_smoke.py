"""The README's Python example runs as written."""

import numpy as np

import previs


def test_two_atoms_collide_and_part_with_momentum_kept():
    m = previs.Model(
        [[0, 0, 0], [1.5, 0, 0]], tau=0.1, velocities=[[0.1, 0, 0], [-0.1, 0, 0]], collide=[(0, 0)]
    )
    w = previs.World(m)
    w.step(100)
    p = w.positions
    assert p[1, 0] - p[0, 0] > 2.0  # pushed apart past contact
    assert np.allclose(w.momentum(), 0.0, atol=1e-15)
