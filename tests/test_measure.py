"""previs.measure on made-up trajectories whose answers are known."""

import numpy as np

from previs import measure as M


def ring(n=20, r=4.0):
    th = np.arange(n) * 2 * np.pi / n
    return np.stack([r * np.cos(th), r * np.sin(th), 0 * th], 1)


def roll(turn_per_travel, frames=200):
    """A ring of radius 4 moving along -x, turning counter-clockwise by travel / 4 x the factor."""
    t = np.arange(frames) * 10
    x = -0.01 * t
    P = []
    for xi in x:
        a = turn_per_travel * (-xi) / 4.0
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        P.append(ring() @ R.T + [xi, 6.0, 0.0])
    return t, np.array(P)


def test_rolling_tells_rolling_from_sliding_and_skidding():
    atoms = np.arange(20)
    for factor in (1.0, 0.0, 0.5):
        t, P = roll(factor)
        r = M.rolling(P, t, atoms, 4.0, (-1, 0, 0), stop=15.0)
        assert abs(r["ratio"] - factor) < 1e-9
        assert abs(r["travel"] - 14.0) < 0.2
    t, P = roll(1.0)
    wrong = M.rolling(P, t, atoms, 4.0, (1, 0, 0))  # the other way: it never travels
    assert wrong["travel"] <= 0 and np.isnan(wrong["ratio"])
    assert np.allclose(M.roundness(P, atoms), 0, atol=1e-12)
    assert np.allclose(M.normal_tilt(P, atoms), 0, atol=1e-6)


def test_spin_unwraps_past_a_full_turn():
    t, P = roll(1.0, frames=400)  # travel 39.9: 10 radians
    assert abs(M.spin(P, np.arange(20))[-1] - 39.9 / 4) < 1e-9


def test_bounces_of_a_ball_that_falls_and_rises_twice():
    t = np.arange(0, 600, 5.0)
    z = np.abs(np.sin(t * np.pi / 200)) * 3  # lowest at 200 and 400
    b = M.bounces(z, t)
    assert len(b) == 2 and np.allclose(b, [200, 400], atol=5)


def test_linking_of_crossing_and_of_wound_strings():
    s = np.linspace(-10, 10, 60)
    a = np.stack([s, 0 * s, 0 * s], 1)
    b = np.stack([0 * s + 1, s, 0 * s + 1], 1)  # crosses above a
    assert abs(M.linking(a, b)) < 0.5
    th = np.linspace(0, 2 * np.pi, 200)
    loop = np.stack([2 * np.cos(th), 2 * np.sin(th), 0 * th], 1)
    axis = np.stack([0 * s, 0 * s, s], 1)  # through the loop: linked once
    assert abs(abs(M.linking(loop, axis)) - 1) < 0.05


def test_strain_is_zero_for_rigid_motion_and_sees_stretching():
    X = ring()
    P = np.array([X, X + 5, X * 1.01])
    s = M.strain(P, np.arange(20))
    assert s[1] < 1e-12 and s[2] > 0.01


def test_wrap_angle_of_a_thread_around_a_rod():
    rod = np.stack([np.zeros(30), np.zeros(30), np.linspace(-10, 10, 30)], 1)
    th = np.linspace(-np.pi / 2, np.pi, 40)  # three quarters round the rod, at distance 2
    thread = np.stack([2 * np.cos(th), 2 * np.sin(th), np.zeros(40)], 1)
    w = M.wrap(np.vstack([rod, thread]), np.arange(30), np.arange(30, 70))
    assert w["near"] == 1.0 and abs(w["angle"] - 1.5 * np.pi) < 1e-9


def test_ripple_arrives_later_further_out():
    xy = np.array([(x, y) for y in range(-12, 13) for x in range(-12, 13)], float)
    r = np.hypot(*xy.T)
    t = np.arange(0, 400, 10)
    z = np.where(t[:, None] > 10 * r[None], -0.1, 0.0)  # a front at 0.1 atom radii a round
    P = np.stack([np.broadcast_to(xy[:, 0], z.shape), np.broadcast_to(xy[:, 1], z.shape), z], -1)
    rp = M.ripple(P, t, np.arange(len(xy)), (0, 0, 0), threshold=0.05)
    assert rp["far"] > rp["near"] and rp["correlation"] > 0.95 and abs(rp["speed"] - 0.1) < 0.01


def test_cave_in_tilt_footprint_dent():
    xy = np.array([(x, y, 0.0) for y in range(-5, 6) for x in range(-5, 6)])
    s = np.arange(len(xy))
    dented = xy.copy()
    dented[np.hypot(xy[:, 0], xy[:, 1]) < 1.5, 2] -= 0.4
    p = np.vstack([dented, [[0.0, 0.0, 1.6]]])
    assert abs(M.cave_in(p, s, [len(xy)]) - 0.4) < 1e-12
    assert M.footprint(p, s, len(xy))["inside"] == 5.0
    assert M.footprint(np.vstack([xy, [[7.0, 0.0, 0.0]]]), s, len(xy))["inside"] == -2.0
    a = np.radians(10)
    tilted = xy @ np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]).T
    assert abs(M.tilt(tilted, s) - 10) < 1e-9
    d = M.dent(np.array([xy, dented]), s)
    assert d["depth"][1] == 0.4 and d["count"][1] == 9


def test_rebound_of_two_balls_that_part_at_half_speed():
    t = np.arange(0, 200, 1.0)
    x = np.where(t < 100, 10 - 0.05 * t, 5 + 0.025 * (t - 100))
    P = np.stack([np.stack([-x / 2, 0 * t, 0 * t], 1), np.stack([x / 2, 0 * t, 0 * t], 1)], 1)
    r = M.rebound(P, t, [0], [1])
    assert abs(r["approach"] + 0.05) < 1e-9 and abs(r["restitution"] - 0.5) < 1e-9
