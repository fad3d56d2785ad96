"""The three analytic oracles of friction (docs/grasping.md), as small models and measurements
shared by tests/test_friction_oracles.py and docs/figures/make_grasping.py.

Units are the engine's: atom radii, rounds, unit masses. Gravity ``g`` is the impulse a round on
each atom; a block resting on a surface then presses with ``g`` an atom, and Coulomb friction can
stop ``mu g`` of tangential impulse an atom a round.

- **ramp**: a block of bonded atoms on a held floor, gravity tilted by theta (the same as a floor
  tilted by theta: the model is invariant under rotation). It stays when tan(theta) < mu, slides
  when above. "Stays" means it creeps at a constant speed (static friction is approached
  geometrically: docs/grasping.md); "slides" means it accelerates.
- **slide**: the block given a speed v0 on the flat floor stops after ``tau v0^2 / (2 mu g)``
  radii (it loses ``mu g`` of speed a round, and moves ``tau v`` a round).
- **squeeze**: two fingers of free atoms, each pushed toward a block with a total force F (an
  impulse ``F / n`` a round on each of its ``n`` atoms, with their other two axes servoed home),
  hold the block against its weight ``m g`` when ``2 mu F >= m g``, and let it slip below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import previs

TAU = 0.05
G = 1e-3  # gravity, impulse a round an atom
FLOOR_SPACING = 0.25  # the held floor's lattice
BLOCK = (5, 5, 2)  # atoms of the sliding block along x, y, z
BLOCK_SPACING = 1.1  # incommensurate with the floor's, so the bottom atoms sit at every phase


def _lattice(n: tuple[int, int, int], spacing: float) -> np.ndarray:
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1).reshape(-1, 3)
    return spacing * (idx - (np.array(n) - 1) / 2)


def _bonds_within(p: np.ndarray, r: float) -> np.ndarray:
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return np.argwhere(np.triu((d > 0) & (d < r), 1))


@dataclass
class Bench:
    """A block on a held floor: the model's pieces, the block's atoms and its settled state."""

    pos: np.ndarray
    bonds: np.ndarray
    groups: np.ndarray
    held: np.ndarray
    block: np.ndarray  # indices of the block's atoms
    mu: float

    def model(self, gravity: np.ndarray, damping: float = 0.0) -> previs.Model:
        n = len(self.pos)
        grav = np.zeros((n, 3))
        grav[self.block] = gravity
        damp = np.zeros(n)
        damp[self.block] = damping
        return previs.Model(
            self.pos, tau=TAU, bonds=self.bonds, groups=self.groups, collide=[(0, 1)], gravity=grav,
            damping=damp, held=self.held, friction=[(0, 1, self.mu)] if self.mu > 0 else [],
        )  # fmt: skip


def bench(
    mu: float, x_range: tuple[float, float] = (-5.0, 5.0), settle: int = 1500, shape: tuple = BLOCK
) -> tuple[Bench, np.ndarray]:
    """A block of ``shape`` atoms settled (damped, gravity straight down) on a floor spanning
    ``x_range`` (and the block's width along y), and its settled positions."""
    block = _lattice(shape, BLOCK_SPACING)
    block[:, 2] += 2.0 - block[:, 2].min()
    half_y = (shape[1] - 1) * BLOCK_SPACING / 2 + 1.5
    xs = np.arange(x_range[0], x_range[1] + 1e-9, FLOOR_SPACING)
    ys = np.arange(-half_y, half_y + 1e-9, FLOOR_SPACING)
    floor = np.stack(np.meshgrid(xs, ys, [0.0], indexing="ij"), axis=-1).reshape(-1, 3)
    pos = np.vstack([block, floor])
    nb = len(block)
    b = Bench(
        pos, _bonds_within(block, 1.8 * BLOCK_SPACING), np.r_[np.zeros(nb, int), np.ones(len(floor), int)],
        np.r_[np.zeros(nb, bool), np.ones(len(floor), bool)], np.arange(nb), mu,
    )  # fmt: skip
    w = previs.World(b.model(np.array([0.0, 0.0, -G]), damping=0.05), threads=1)
    w.step(settle)
    return b, w.positions


def ramp(mu: float, theta: float, rounds: int = 3000, settled=None) -> dict:
    """The settled block under gravity tilted by ``theta`` (radians, down the ramp along +x) for
    ``rounds`` rounds: its speed along the ramp at the half and at the end, and whether it slid
    (accelerated: the end speed over 1.5 times the half's; a creeping block keeps its speed)."""
    b, pos = settled or bench(mu)
    w = previs.World(b.model(G * np.array([np.sin(theta), 0.0, -np.cos(theta)])), threads=1)
    w.positions = pos
    w.step(rounds // 2)
    v_half = float(w.velocities[b.block, 0].mean())
    w.step(rounds - rounds // 2)
    v_end = float(w.velocities[b.block, 0].mean())
    return {"v_half": v_half, "v_end": v_end, "slid": v_end > 1.5 * v_half and v_end > 0}


def critical_angle(mu: float, steps: int = 8, rounds: int = 3000, shape: tuple = BLOCK) -> float:
    """The angle (degrees) above which a block of ``shape`` atoms slides, by bisection between
    atan(mu) -/+ 15 degrees (to ``30 / 2^steps`` degrees)."""
    settled = bench(mu, shape=shape)
    lo, hi = max(0.0, np.degrees(np.arctan(mu)) - 15), np.degrees(np.arctan(mu)) + 15
    assert ramp(mu, np.radians(hi), rounds, settled)["slid"], f"mu {mu}: no slide at {hi:.1f} degrees"
    for _ in range(steps):
        mid = (lo + hi) / 2
        if ramp(mu, np.radians(mid), rounds, settled)["slid"]:
            hi = mid
        else:
            lo = mid
    return (lo + hi) / 2


def slide(mu: float, v0: float, settled=None) -> dict:
    """The settled block given speed ``v0`` along +x on the flat floor: how far its centre moved
    until it stopped, and the prediction ``tau v0^2 / (2 mu g)``; and its path (round, x)."""
    predicted = TAU * v0 * v0 / (2 * mu * G)
    b, pos = settled or bench(mu, x_range=(-5.0, predicted * 1.3 + 6.0))
    w = previs.World(b.model(np.array([0.0, 0.0, -G])), threads=1)
    vel = np.zeros_like(pos)
    vel[b.block, 0] = v0
    w.positions, w.velocities = pos, vel
    x0 = pos[b.block, 0].mean()
    path = [(0, 0.0)]
    stop_rounds = v0 / (mu * G)
    every = max(1, int(stop_rounds / 100))
    while w.round < 2 * stop_rounds:
        w.step(every)
        x = float(w.positions[b.block, 0].mean() - x0)
        path.append((w.round, x))
        if abs(w.velocities[b.block, 0].mean()) < 1e-3 * v0 and w.round > stop_rounds / 2:
            break
    return {"distance": path[-1][1], "predicted": predicted, "path": np.array(path)}


# The squeeze: a bonded cube of atoms between two fingers of free atoms.
CUBE = 4  # atoms along each axis
CUBE_SPACING = 1.0
FINGER_SPACING = 0.7  # incommensurate with the cube's face
SERVO = 0.5 / TAU  # the fingers' atoms are servoed home across the squeeze (y, z) at this gain
PRELOAD = 300  # rounds of squeeze before the weight comes, and rounds over which it rises


@dataclass
class Grip:
    model: previs.Model
    cube: np.ndarray
    left: np.ndarray
    right: np.ndarray
    home: np.ndarray  # (N, 3) the fingers' home positions

    @property
    def weight(self) -> float:
        return len(self.cube) * G


def grip(mu: float) -> Grip:
    """The cube with a finger of free atoms touching each of its x faces (its weight comes as
    an impulse a round: :func:`squeeze`)."""
    cube = _lattice((CUBE,) * 3, CUBE_SPACING)
    half = (CUBE - 1) * CUBE_SPACING / 2
    span = half + 0.5
    ys = np.arange(-span, span + 1e-9, FINGER_SPACING)
    face = np.stack(np.meshgrid([0.0], ys, ys, indexing="ij"), axis=-1).reshape(-1, 3)
    left, right = face + [-half - 2.0, 0, 0], face + [half + 2.0, 0, 0]
    pos = np.vstack([cube, left, right])
    nc, nf = len(cube), len(face)
    groups = np.r_[np.zeros(nc, int), np.ones(nf, int), np.full(nf, 2)]
    friction = [(0, 1, mu), (0, 2, mu)] if mu > 0 else []
    model = previs.Model(
        pos, tau=TAU, bonds=_bonds_within(cube, 1.8 * CUBE_SPACING), groups=groups,
        collide=[(0, 1), (0, 2)], friction=friction,
    )  # fmt: skip
    return Grip(model, np.arange(nc), np.arange(nc, nc + nf), np.arange(nc + nf, nc + 2 * nf), pos.copy())


def squeeze(mu: float, force: float, rounds: int = 3000, g: Grip | None = None) -> dict:
    """The fingers each pushed toward the cube with total ``force`` a round: for ``PRELOAD``
    rounds without weight, then the cube's weight rising to ``m g`` over ``PRELOAD`` rounds (a
    quasi-static lift), then held to ``rounds``. The cube's drop (radii), its downward speed
    half-way through the hold and at the end, and whether it slipped (accelerating, as
    :func:`ramp` judges sliding)."""
    g = g or grip(mu)
    w = previs.World(g.model, threads=1)
    fingers = np.r_[g.left, g.right]
    atoms = np.r_[fingers, g.cube]
    push = np.zeros((len(atoms), 3))
    push[: len(g.left), 0] = force / len(g.left)
    push[len(g.left) : len(fingers), 0] = -force / len(g.right)
    z0 = float(g.home[g.cube, 2].mean())
    half = (2 * PRELOAD + rounds) // 2
    out = {}
    for n in range(rounds):
        p, v = w.positions[fingers], w.velocities[fingers]
        j = push.copy()
        # Home across the squeeze (y, z): cancel the speed, pull back by the servo gain; damp
        # the squeeze axis a little so the fingers settle on the cube.
        j[: len(fingers), 1:] -= v[:, 1:] + SERVO * TAU * (p[:, 1:] - g.home[fingers, 1:])
        j[: len(fingers), 0] -= 0.2 * v[:, 0]
        j[len(fingers) :, 2] = -G * min(1.0, max(0.0, n / PRELOAD - 1.0))
        w.add_impulse(atoms, j)
        w.step(1)
        if n + 1 == half:
            out["v_half"] = -float(w.velocities[g.cube, 2].mean())
    out["v_end"] = -float(w.velocities[g.cube, 2].mean())
    out["drop"] = z0 - float(w.positions[g.cube, 2].mean())
    out["slipped"] = out["v_end"] > 1.5 * out["v_half"] and out["v_end"] > 0
    return out


def critical_force(mu: float, steps: int = 7, rounds: int = 3000) -> float:
    """The squeeze force below which the cube slips, by bisection between a quarter and four
    times the prediction ``m g / (2 mu)`` (geometrically)."""
    g = grip(mu)
    predicted = g.weight / (2 * mu)
    lo, hi = predicted / 4, predicted * 4
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        if squeeze(mu, mid, rounds, g)["slipped"]:
            lo = mid
        else:
            hi = mid
    return float(np.sqrt(lo * hi))
