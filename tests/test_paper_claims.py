"""The paper's seven scenes, run from the shipped scene files, and each claim measured.

Every test asserts a number against a threshold (the measured value at the time of writing is in
the comment beside it; docs/paper.md explains each). One run per scene is cached for the module,
using the fewest rounds that show the claims.

The ring drops on the held surface are chaotic (a 1e-9 shift of the ring changes the outcome), so
besides the shipped drop, each ring scene is also judged over 12 drops shifted by whole
millimetres (k x 0.001 atom radii): a claim about the scene that survives a change of the engine's
rounding (a 1-in-several-hundred chance of failing then), where the shipped drop's may not.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from previs import measure as M
from previs import scenefile

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper"
EVERY = 10
DOWNHILL = np.array([-2.6, -0.1, 0.0]) / np.hypot(2.6, 0.1)  # the tilted surface's way down
RECHOOSE = (
    "the shipped ring drop no longer rolls as it did. The drop is chaotic: if the shifted-drops test "
    "of the same scene passes, the engine's rounding changed (not its physics) and the scene's free "
    "values need choosing again (previs sweep sweeps/ring-tau.toml; docs/paper.md)"
)


def scene(name: str):
    return scenefile.load(PAPER / f"{name}.toml")


def run(sc, rounds: int):
    """``(t, P, names)`` of ``rounds`` rounds of scene ``sc``, a frame every 10 rounds."""
    sim = sc.simulation()
    t, P = M.record(sim.world, rounds, EVERY)
    return t, P, sim.names


@cache
def traj(name: str, rounds: int):
    return run(scene(name), rounds)


def at(t, rnd):
    """Index of the first frame at or after round ``rnd``."""
    return int(np.searchsorted(t, rnd))


def first_contact(P, a, b):
    con = M.contacts(P, a, b)
    assert con.any(), "the components never touch"
    return int(np.argmax(con > 0)), con


# ---- Figure 1: colliding strings ---------------------------------------------------------------


def test_rods_bounce_back_without_passing_through():
    t, P, n = traj("rod-rod", 2000)
    r = M.rebound(P, t, n["a"], n["b"])
    assert r["approach"] < 0 < r["separation"]  # closing at first, parting at the end
    assert r["restitution"] > 0.6  # 0.795: most of the approach speed comes back
    assert r["closest"] > 1.5  # 1.98: the centres never pass
    i0, con = first_contact(P, n["a"], n["b"])
    assert con[-1] == 0 and t[i0] < 600  # first contact at ~410, apart by the end


def test_rods_vibrate_minutely_after_the_impact():
    t, P, n = traj("rod-rod", 2000)
    i0, con = first_contact(P, n["a"], n["b"])
    after = t[np.nonzero(con)[0][-1]] + EVERY  # contact ends at ~670
    for c in ("a", "b"):
        s = M.strain(P, n[c])
        assert s[:i0].max() < 1e-9  # rigid flight before the impact
        v = M.vibration(P, t, n[c], after=after)
        assert 5e-4 < v["amplitude"] < 1e-2  # 0.0019 atom radii: minute, and it stays (no damping)
        assert v["crossings"] >= 8  # 12: the rod's length oscillates, period ~220 rounds


def test_thread_wraps_around_the_rod_and_the_hit_is_inelastic():
    t, P, n = traj("rod-thread", 4000)
    rod, thr = n["a"], n["b"]
    w = [M.wrap(p, rod, thr) for p in P]
    angle = np.array([x["angle"] for x in w])
    near = np.array([x["near"] for x in w])
    k = int(np.argmax(angle))
    assert angle[k] > np.pi  # 5.5 rad (~320 degrees) at 2050: more than half way round the rod
    assert near[k] > 0.3  # 0.49 of the thread within 3 of the rod's axis then
    ends = np.linalg.norm(P[:, thr[-1]] - P[:, thr[0]], axis=1)
    assert ends.min() < 0.25 * ends[0]  # 2.25 of 24.4: the thread folds round the rod
    assert M.strain(P, rod).max() < 0.01  # while the rod stays a rod (0.0026)
    r = M.rebound(P, t, rod, thr)
    assert r["restitution"] < 0.5  # 0.35, rods 0.80: the thread soaks up the impact


def test_two_threads_entangle_and_stay_together():
    t, P, n = traj("thread-thread", 4000)
    a, b = n["a"], n["b"]
    i0, _ = first_contact(P, a, b)
    e = M.entanglement(P, t, a, b, after=t[i0])
    assert e["max_linking"] > 0.8  # 0.99: wound round each other (straight crossing strings: < 0.5)
    assert e["touching"] > 0.4  # 0.71 of the frames after the first contact
    assert e["max_gap"] < 10  # 8.0: neither gets away (the rods are 28 apart by round 4000)
    tr, Pr, nr = traj("rod-rod", 2000)
    lk_rods = max(abs(M.linking(p[nr["a"]], p[nr["b"]])) for p in Pr[::10])
    assert lk_rods < 0.5  # 0.46: rods only cross


# ---- Figure 2: balls on an elastic surface ------------------------------------------------------


def balls():
    t, P, n = traj("balls-on-surface", 6500)
    return t, P, n["surface"], (n["ball_a"], n["ball_b"])


def test_balls_bounce_on_the_surface():
    t, P, s, bs = balls()
    for b in bs:
        i0, _ = first_contact(P, b, s)
        bo = M.bounces(P[:, b[0], 2], t)
        early = bo[(bo >= t[i0]) & (bo < 1000)]
        assert len(early) >= 3  # 8 and 5 bounces in the first 1000 rounds (first at 120 and 180)


def test_ripples_reach_far_atoms_later_than_near_ones():
    t, P, s, bs = balls()
    hits = [P[first_contact(P, b, s)[0], b[0]] for b in bs]
    r = M.ripple(P, t, s, np.array(hits), threshold=0.02)
    assert r["reached"] == 1.0  # the ripples cross the whole surface
    assert r["far"] > r["near"] + 60  # median arrival 190 within 4 of an impact, 300 beyond 12
    assert r["correlation"] > 0.4  # 0.62: later the further out


def test_surface_caves_in_under_resting_balls_and_tilts():
    t, P, s, bs = balls()
    for rnd in (450, 700):  # the paper's images of the caving in
        for b in bs:
            assert M.cave_in(P[at(t, rnd)], s, b) > 0.3  # 0.52 .. 0.57 atom radii
    tilt = [M.tilt(P[at(t, rnd)], s) for rnd in (1000, 2000, 3000)]
    assert tilt[0] < tilt[1] < tilt[2] and tilt[2] > 5  # 0.6, 3.7, 11 degrees


def test_balls_slide_and_fall_off_the_surface():
    t, P, s, bs = balls()
    for b in bs:
        inside = np.array([M.footprint(p, s, b)["inside"] for p in P])
        assert inside[at(t, 1000)] > 3  # on the surface for the bounces and caving in
        off = np.nonzero(inside < 0)[0]
        # off the edge at 3570 and 3220; when is chaotic: 11 drops of ball a shifted by 1e-12 .. 0.02
        # left at 3320 .. 4570 (docs/paper.md), so the bound is loose
        assert len(off) and t[off[0]] <= 6400
        slid = np.linalg.norm(P[off[0], b[0], :2] - P[at(t, 1000), b[0], :2])
        assert slid > 5  # 18 and 6.3: it slid there over the tilting surface


# ---- Figure 3: a ring dropped on a tilted surface -----------------------------------------------


def ring_roll(t, P, n):
    ring, s = n["ring"], n["surface"]
    c = M.centres(P, ring)
    edge = P[0][s][:, 0].min()  # the surface's low edge along x
    stop = (c[0, 0] - edge) / DOWNHILL[0] * -1
    return M.rolling(P, t, ring, 4.0, DOWNHILL, start=1.0, stop=stop)


def shifted_drops(name: str, rounds: int, k=range(1, 13)):
    out = []
    for i in k:
        sc = scene(name)
        sc.replace(sc["ring"].copy(offset=(0.001 * i, 0.0, 0.0)))
        out.append(ring_roll(*run(sc, rounds))["ratio"])
    return np.array(out)


def test_inelastic_ring_bounces_then_rolls_without_slip():
    t, P, n = traj("ring-inelastic", 5000)
    ring, s = n["ring"], n["surface"]
    i0, _ = first_contact(P, ring, s)
    c = M.centres(P, ring)
    bo = M.bounces(c[:, 1], t, eps=1e-4)
    assert len(bo) and bo[0] - t[i0] < 200  # it bounces at once (contact 100, up again at 120)
    r = ring_roll(t, P, n)
    assert 0.8 < r["ratio"] < 1.25, RECHOOSE  # turn / travel 0.99 from 1980 to the edge at 4800
    assert r["monotone"] > 0.9  # 1.0: it turns the rolling way throughout
    assert r["stop_round"] <= 5000
    trav = (c - c[0]) @ DOWNHILL
    v = M.rate(trav, t)
    i1, i2 = at(t, r["start_round"]), at(t, r["stop_round"])
    q = (i2 - i1) // 4
    assert v[i2 - q : i2].mean() > 1.3 * v[i1 : i1 + q].mean(), RECHOOSE  # gains momentum: 0.0078, 0.0045
    assert M.roundness(P, ring).max() < 0.002  # 0.0006: the inelastic ring keeps its shape


def test_inelastic_ring_turns_the_rolling_way_in_most_shifted_drops():
    ratio = shifted_drops("ring-inelastic", 6000)
    assert np.sum(ratio > 0.2) >= 7  # 9 of 12 (over 40 drops: 85 %); sliding without friction gives 0
    assert np.nanmedian(ratio) > 0.3  # 0.63 (over 40: 0.57)


def test_elastic_ring_rolls_and_deforms_and_recovers():
    t, P, n = traj("ring-elastic", 4500)
    ring, s = n["ring"], n["surface"]
    r = ring_roll(t, P, n)
    assert 0.3 < r["ratio"] < 1.3, RECHOOSE  # 0.58 from 1980 to the edge at 4000: rolls, with slip
    assert r["monotone"] > 0.8  # 0.95
    rd = M.roundness(P, ring)
    i0, _ = first_contact(P, ring, s)
    assert rd[:i0].max() < 1e-9  # a perfect circle until it lands
    k = int(np.argmax(rd))
    assert rd[k] > 0.01  # 0.029 at the first impact (the inelastic ring: 0.0006)
    assert rd[k : k + 30].min() < 0.3 * rd[k]  # 0.08 of it within 300 rounds: it springs back
    assert np.median(rd[t > 500]) < 0.4 * rd[k]  # 0.25: and stays near round
    assert rd.max() < 0.05  # preserves its elasticity: never collapses


def test_elastic_ring_turns_the_rolling_way_in_most_shifted_drops():
    ratio = shifted_drops("ring-elastic", 6000)
    assert np.sum(ratio > 0.2) >= 6  # 9 of 12 (over 24 drops: 88 %)
    assert np.nanmedian(ratio) > 0.3  # 0.47 (over 24: 0.53)


def test_soft_surface_caves_in_and_the_ring_falls_sideways():
    t, P, n = traj("ring-soft", 12000)
    ring, s = n["ring"], n["surface"]
    tilt = M.normal_tilt(P, ring)
    d = M.dent(P, s, up=(0, 1, 0))
    assert tilt[0] < 0.25  # 0.2 degrees: the symmetry break
    assert tilt[-1] > 75  # 88: it lies on the ground
    k = int(np.argmax(tilt > 10))  # round 5230
    assert d["depth"][k] > 0.5  # 1.08: the ground has caved in before the ring goes over
    assert d["depth"].max() > 1.0  # 1.52
    assert d["count"].max() < 30  # 12 of 289 atoms moved: a local dent
    c = M.centres(P, ring)
    assert 0 < c[-1, 1] < 2.5  # 1.3: lying on the ground, not fallen through it


@pytest.mark.parametrize("rounds", [3000])
def test_soft_surface_without_the_tilt_never_leaves_its_plane(rounds):
    sc = scene("ring-soft")
    sc.replace(sc["ring"].copy(rotate=None))
    t, P, n = run(sc, rounds)
    assert M.normal_tilt(P, n["ring"]).max() < 1e-6  # mirror-image impulses cancel exactly
    assert np.abs(P[:, n["ring"], 2]).max() < 1e-9
