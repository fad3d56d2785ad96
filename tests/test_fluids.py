"""Fluids and granular matter from the same atoms: the paper's section 6, measured."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from previs import SceneError, scenefile
from previs import fluids as F
from previs import scene as S

ROBOT_ON_GRAINS = Path(__file__).resolve().parent.parent / "scenes" / "fluids" / "robot-on-grains.toml"
G, TAU = 0.002, 0.02  # gravity per round and the step: an acceleration of G / TAU = 0.1 radii/time^2


def settled_height(count: int, damping: float = 0.02, rounds: int = 3000) -> float:
    """A column of ``count`` fluid atoms (denseness 0.1) settled in a 14 x 14 open box: the height
    below which 95 % of its atoms lie."""
    h = count / (0.1 * 12 * 12) + 2
    sc = S.Scene(tau=TAU)
    sc.add(F.open_box("box", (14, 14, h + 10)))
    sc.add(F.fluid("water", "box", size=(12, 12, h), center=(0, 0, h / 2 + 1.2), count=count, damping=damping,
                   gravity=(0, 0, -G)))  # fmt: skip
    sc.collide("water", "box")
    sim = sc.simulation()
    idx = sim.atoms("water")
    sim.run(rounds)
    z = np.sort(sim.world.positions[idx][:, 2])
    return float(z[-int(0.05 * count) - 1])


def test_denseness_follows_the_number_of_atoms():
    """The paper: 'the denseness of the fluid depends on the number of atoms'. In one container the
    settled height grows linearly with the count: the fluid barely compresses under its weight."""
    counts = np.array([300, 450, 600, 750])
    heights = np.array([settled_height(int(n)) for n in counts])
    slope, icpt = np.polyfit(counts, heights, 1)
    fit = slope * counts + icpt
    r2 = 1 - ((heights - fit) ** 2).sum() / ((heights - heights.mean()) ** 2).sum()
    assert np.all(np.diff(heights) > 0) and r2 > 0.97, (heights, r2)
    settled = counts / (14 * 14 * heights)  # atoms per radius^3 over the box's floor
    assert settled.max() / settled.min() < 1.25, settled


def dam_break(damping: float = 0.0, rounds: int = 1500, every: int = 100, a: float = 12.0, h: float = 24.0,
              length: float = 80.0) -> tuple[int, list[tuple[int, float]]]:  # fmt: skip
    """A column ``a`` wide and ``h`` high released at one end of a channel: the front's distance
    from the column's face (the third-farthest atom, robust to a lone splash) every ``every``."""
    sc = S.Scene(tau=TAU)
    sc.add(F.open_box("tank", (length, 10.5, h + 10)))
    x0 = -length / 2 + a + 1.6
    sc.add(F.fluid("water", "box", size=(a, 8, h), center=(x0 - a / 2, 0, h / 2 + 1.6), denseness=0.1,
                   damping=damping, gravity=(0, 0, -G)))  # fmt: skip
    sc.collide("water", "tank")
    sim = sc.simulation()
    idx = sim.atoms("water")
    out = []
    for r in range(0, rounds + 1, every):
        if r:
            sim.run(every)
        out.append((r, float(np.sort(sim.world.positions[idx][:, 0])[-3] - x0)))
    return len(idx), out


def test_stiffness_follows_damping():
    """The paper: 'the stiffness of the fluid depends on the damping forces on the atoms'. The dam
    break's front after 1500 rounds falls monotonically with damping."""
    fronts = [dam_break(m, every=1500)[1][-1][1] for m in (0.0, 0.002, 0.005, 0.01, 0.02)]
    assert all(b < a for a, b in zip(fronts, fronts[1:])), fronts
    assert fronts[0] > 5 * fronts[-1]


def test_dam_break_front_against_ritter():
    """Ritter's inviscid dam break: the front runs at 2 sqrt(g h0). The atomic fluid's front, once
    the column has collapsed (front between 10 and 50 radii out), runs at 0.7-1.0 of it: slower,
    as the published experiments on collapsing columns are, for the bumps of the floor's atoms
    and the collisions' dissipation-free but lumpy pressure."""
    _, out = dam_break(0.0, rounds=2000, every=50)
    r = np.array([x for x, _ in out], float)
    x = np.array([f for _, f in out])
    window = (x > 10) & (x < 50)
    speed = np.polyfit(r[window] * TAU, x[window], 1)[0]  # radii per unit time
    ritter = 2 * math.sqrt(G / TAU * 24.0)
    assert 0.7 < speed / ritter < 1.0, (speed, ritter)


def repose_angle(grain: str, seed: int, atoms: int = 300, mu: float = 0.8, rounds: int = 10000) -> float:
    """The angle of repose (degrees) of ``atoms`` atoms of grains poured from a narrow column
    (radius 6, 250 high, each grain jittered off its site) onto a rough floor (held atoms 1.5
    apart at random heights 0-1), grain-grain and grain-floor friction ``mu``, damping 0.001 (a
    terminal speed of 2 radii a time unit, so they land gently): the pile taken as a cone, its
    height (the 99th percentile of z over the floor) over its base's radius (the 95th percentile
    of the atoms' distance from the column's axis)."""
    k = F.GRAINS[grain]
    rng = np.random.default_rng(1000 + seed)
    u = np.arange(-40, 40.01, 1.5)
    fx, fy = np.meshgrid(u, u)
    floor = np.stack([fx.ravel(), fy.ravel(), rng.uniform(0, 1.0, fx.size)], 1)
    sc = S.Scene(tau=TAU)
    sc.add(S.points("floor", floor, held=True))
    column = {"radius": 6, "length": 250, "center": (0, 0, 128), "jitter": 5.0, "seed": seed}
    sc.add(
        F.grains(
            "sand", "cylinder", grain=grain, count=atoms // k, gravity=(0, 0, -G), damping=0.001, **column
        )
    )
    sc.collide("sand", "sand", friction=mu)
    sc.collide("sand", "floor", friction=mu)
    sim = sc.simulation()
    idx = sim.atoms("sand")
    sim.run(rounds)
    p = sim.world.positions[idx]
    r = np.hypot(p[:, 0], p[:, 1])
    return math.degrees(math.atan(np.percentile(p[:, 2] - 0.5, 99) / np.percentile(r, 95)))


def test_granularity_follows_pairs_and_triples():
    """The paper: 'the granularity of the fluid is controlled by introducing pairs, or triples, of
    atoms with bond forces'. With friction, the same 300 atoms poured as singles, pairs and
    triples pile steeper the longer the grain: mean angles over four seeded pours in order, the
    triples' at least 4 degrees above the singles'."""
    angles = {g: [repose_angle(g, s) for s in range(3)] for g in ("single", "pair", "triple")}
    means = [float(np.mean(a)) for a in angles.values()]
    assert means[0] < means[1] < means[2] and means[2] - means[0] > 4, angles


def tops(p: np.ndarray, lo: np.ndarray, cells: tuple[int, int], size: float = 2.0) -> np.ndarray:
    """(nx, ny) the height of the highest of the atoms ``p`` in each ``size`` x ``size`` column of a
    grid from ``lo`` (x, y); nan where a column holds none."""
    ij = np.floor((p[:, :2] - lo) / size).astype(int)
    ok = (ij >= 0).all(axis=1) & (ij < cells).all(axis=1)
    top = np.full(cells, -np.inf)
    np.maximum.at(top, (ij[ok, 0], ij[ok, 1]), p[ok, 2])
    return np.where(np.isinf(top), np.nan, top)


def cross_section(p: np.ndarray, path: np.ndarray, x: tuple[float, float] = (20, 50), half: int = 14):
    """The ground across the robot's ``path`` (its chassis' x-y, one point a sample): ``(d, height)``
    for 1-wide lanes at signed distance ``d`` from the path (left positive), each the median over
    2-long stretches with their feet at ``x`` of the highest atom in the stretch and lane."""
    a, seg = path[:-1], np.diff(path, axis=0)
    keep = np.hypot(*seg.T) > 1e-9
    a, seg = a[keep], seg[keep]
    rel = p[:, None, :2] - a[None]
    t = np.clip((rel * seg).sum(-1) / (seg * seg).sum(-1), 0, 1)
    foot = a + t[..., None] * seg
    k = np.hypot(*(p[:, None, :2] - foot).transpose(2, 0, 1)).argmin(axis=1)
    i = np.arange(len(p))
    d = np.sign(seg[k, 0] * rel[i, k, 1] - seg[k, 1] * rel[i, k, 0]) * np.hypot(*(p[:, :2] - foot[i, k]).T)
    along = foot[i, k, 0]
    ok = (along > x[0]) & (along < x[1]) & (np.abs(d) < half)
    stretch_lane = np.c_[(along[ok] - x[0]) / 2, d[ok] + half, p[ok, 2]]  # 2-long stretches, 1-wide lanes
    top = tops(stretch_lane, np.zeros(2), (int(x[1] - x[0]) // 2, 2 * half), size=1.0)
    return np.arange(-half, half) + 0.5, np.nanmedian(top, axis=0)


def robot_on_grains(seed: int | None = None, settle: int = 500, edits: tuple = ()) -> dict[str, Any]:
    """Run ``scenes/fluids/robot-on-grains.toml`` (its sand re-dealt by ``seed``; ``edits``: pairs
    ``(old, new)`` replaced in its text first) until the robot arrives, then ``settle`` rounds
    more. Every 50 rounds from round 1500 (the sand has landed) the *sinkage* of each wheel: the
    bed's level (the median height of the highest grain atom in the 2 x 2 columns more than 12 from
    the chassis and 4 from the walls) minus the wheel's lowest atom (atom centres: a wheel resting
    on the top grains reads -1.4 to -2). At the end the *rut*: in the cross-section of the ground
    along the path (x 20-50), the lanes beside the path (more than 10 from it) minus the lanes the
    wheels ran in (4.5 to 7.5 from it, either side); ``section``: that cross-section,
    ``(d, height)``; ``bed``: the bed's level at round 1500 and at the last sample."""
    text = ROBOT_ON_GRAINS.read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    sc = scenefile.loads(text, ROBOT_ON_GRAINS.name)
    if seed is not None:
        sand = sc["sand"]
        sc.replace(dataclasses.replace(sand, params={**sand.params, "seed": seed}))
    sim = sc.simulation()
    steer = next(h.fn.target for h in sim.hooks if h.name == "steer")
    sand_atoms, chassis = sim.atoms("sand"), sim.atoms("chassis")
    wheels = [sim.atoms("wheel_l"), sim.atoms("wheel_r")]
    lo, cells = np.array([3.0, 3.0]), (32, 14)  # the box's inside, 4 from its walls
    centres = lo + 2 * (np.stack(np.meshgrid(*map(np.arange, cells), indexing="ij"), -1) + 0.5)
    path, sink, beds, lowest = [], [], [], np.inf
    while sim.world.round < sc.rounds and steer.arrived is None:
        sim.run(50)
        p = sim.world.positions
        com = p[chassis].mean(axis=0)
        path.append(com[:2])
        if sim.world.round >= 1500:
            far = np.hypot(*(centres - com[:2]).transpose(2, 0, 1)) > 12
            bed = np.nanmedian(tops(p[sand_atoms], lo, cells)[far])
            sink += [bed - p[w, 2].min() for w in wheels]
            beds.append(float(bed))
            lowest = min(lowest, *(p[w, 2].min() for w in wheels))
    sim.run(settle)
    d, height = cross_section(sim.world.positions[sand_atoms], np.array(path))
    rut = np.median(height[np.abs(d) > 10]) - np.median(height[(np.abs(d) > 4.5) & (np.abs(d) < 7.5)])
    return {
        "arrived": np.nan if steer.arrived is None else float(steer.arrived),
        "closest": float(steer.closest),
        "sinkage": float(np.median(sink)),
        "sinkage_90": float(np.percentile(sink, 90)),
        "lowest": float(lowest),
        "rut": float(rut),
        "section": (d, height),
        "bed": (beds[0], beds[-1]),
    }


def test_robot_drives_across_grains_that_cave_in_under_it():
    """The paper's robot "moving on an elastic surface ... when the landscape caves in underneath
    the robot", on sand: it crosses 46 radii of grains to its goal, its wheels press into the bed
    (at their deepest tenth below the bed's top atoms) and leave ruts, while the sand carries it
    (its wheels never reach the box's floor, whose atoms they would touch at height 2)."""
    m = robot_on_grains()
    assert m["arrived"] < 6000 and m["closest"] < 5.0, m  # 3560, 0.44: in the controller's reach
    assert m["sinkage_90"] > 0.5 and m["rut"] > 0.8, m  # 1.49 and 1.62 (docs/fluids.md: 8 beds)
    assert m["lowest"] > 3.0, m  # 5.55


def test_grains_are_bonded_pairs_and_triples_in_random_orientations():
    for grain, k in (("single", 1), ("pair", 2), ("triple", 3)):
        c = F.grains("g", "box", grain=grain, size=(30, 30, 30), count=40, seed=3)
        p = c.positions()
        assert len(p) == 40 * k
        bonds, _ = c.local_bonds()
        assert len(bonds) == 40 * k * (k - 1) // 2
        if k > 1:
            d = np.linalg.norm(p[bonds[:, 0]] - p[bonds[:, 1]], axis=1)
            assert d.min() >= 2 - 1e-9
            axes = p[1::k] - p[0::k]
            assert np.std(axes / np.linalg.norm(axes, axis=1, keepdims=True), axis=0).min() > 0.3  # turned
        diff = np.linalg.norm(p[:, None] - p[None], axis=2)
        same = np.arange(len(p))[:, None] // k == np.arange(len(p))[None] // k
        assert diff[~same].min() >= 2 - 1e-9  # grains start apart


def test_fluid_atoms_start_at_least_the_collision_distance_apart():
    p = F.fluid("w", "cylinder", radius=6, length=10, denseness=0.12, jitter=0.5, seed=1).positions()
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2 - 1e-9
    assert len(p) == pytest.approx(0.12 * math.pi * 36 * 10, rel=0.25)


def test_nozzle_parks_then_releases_at_its_rate_and_saves():
    sc = S.Scene(tau=TAU)
    sc.add(F.cup("cup", 8, 14))
    F.add_nozzle(
        sc, "jet", 120, (0, 0, 12), radius=3, speed=3, rate=0.2, start=50, gravity=(0, 0, -G), damping=0.01
    )
    sc.collide("jet", "cup")
    nz = sc.nozzles[0]
    plan = nz.schedule(TAU, 120)
    assert plan[0][0] == 50 and plan[-1][2] == 120
    assert all(b - a <= len(nz.sites()) for _, a, b in plan)  # never more than the exit holds
    sim = sc.simulation()
    idx = sim.atoms("jet")
    p0 = sim.world.positions[idx]
    sim.run(50)
    assert np.abs(sim.world.positions[idx] - p0).max() < 1e-3  # parked: resting on their pegs
    sim.run(200)
    moved = np.linalg.norm(sim.world.positions[idx] - p0, axis=1) > 1
    due = max(b for r, _, b in plan if r <= 250)
    assert moved.sum() == due and due == pytest.approx(0.2 * 200, abs=10)  # the rate
    sim.run(2750)
    p = sim.world.positions[idx]
    assert ((np.hypot(p[:, 0], p[:, 1]) < 8) & (p[:, 2] < 14)).sum() >= 115  # in the cup
    again = scenefile.loads(scenefile.dumps(sc))
    assert again.build().model.n_atoms == sc.build().model.n_atoms and len(again.nozzles) == 1


SCENE = """tau = 0.02
collide = [["w", "w"]]
[[component]]
name = "w"
shape = "fluid"
{body}
"""


def _problem(text: str) -> str:
    with pytest.raises(SceneError) as e:
        scenefile.loads(text, "s.toml")
    return str(e.value)


def test_bad_fluids_and_nozzles_get_one_sentence_with_line_and_key():
    m = _problem(SCENE.format(body="size = [10, 10, 10]\ndenseness = 0.3"))
    assert "s.toml" in m and "closer than the collision distance allows" in m and "0.125" in m
    assert "s.toml:6" in _problem(SCENE.format(body="size = [10, 10, 0]\ncount = 10"))
    m = _problem(SCENE.format(body="size = [4, 4, 4]\ncount = 100"))
    assert "count 100 does not fit" in m
    nozzle = (
        'tau = 0.02\n[[component]]\nname = "c"\nshape = "cup"\nradius = 5\nheight = 5\n'
        '[[nozzle]]\nname = "j"\ncount = 10\n'
    )
    m = _problem(nozzle + "at = [0, 0, 1e12]\n")
    assert "s.toml:10" in m and "outside the world's reach" in m
    m = _problem(nozzle + "at = [0, 0, 20]\nradius = 2\nspeed = 1\nrate = 5\n")
    assert "rate 5 atoms a round cannot be met" in m and "at most" in m and "s.toml:13" in m
