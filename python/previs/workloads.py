"""The benchmark workloads of ``docs/benchmarks.md``, as plain arrays and as previs models.

One definition for everything that times or checks the engine on them: ``bench/run.py``, the
tests, and anyone comparing previs with another engine. The arrays are those of the peers'
``workloads.py`` bit for bit (the same atoms in the same order, the same bonds, the same random
draws), so that previs and the peers run the same work::

    from previs import workloads
    w = workloads.build("fluid-10648")      # a Workload of numpy arrays
    world = previs.World(w.model())          # the same work as a previs Model

A :class:`Workload` holds the state at round 0 and the rules, each array over atoms in index
order:

    pos, vel   (N, 3) float64   positions and velocities
    damping    (N,) float64     m per atom (0: none)
    gravity    (N, 3) float64   constant impulse per atom and round
    held       (N,) bool        the atom's impulse is cancelled every round
    bonds      (B, 2) int64     bond pairs (i < k), each once
    rest       (B,) float64     desired distance per bond (the initial distance)
    group      (N,) int32       collision group per atom
    allow      (G, G) bool      may atoms of groups g and h collide
    min_gap    (G,) int64       within group g, (i, k) may collide only if |i - k| >= min_gap[g]

Random draws (the fluid): one ``numpy.random.default_rng(42)``, first the offsets (N x 3,
uniform in [-0.05, 0.05]), then the velocities (N x 3, normal, standard deviation 0.1), both in
atom index order, x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import Model

__all__ = ["ALL", "CHECKS", "CHECK_ROUNDS", "PAPER", "SCALE", "SIZES", "Workload", "build"]

# Atoms of a scale workload's cube -> the cube's side n (N = n^3).
SIZES = {1000: 10, 10648: 22, 97336: 46, 1000000: 100}


@dataclass
class Workload:
    """One workload's state at round 0, its rules, its time step and the rounds it times."""

    name: str
    pos: np.ndarray
    vel: np.ndarray
    tau: float
    rounds: int
    damping: np.ndarray
    gravity: np.ndarray
    held: np.ndarray
    bonds: np.ndarray
    rest: np.ndarray
    group: np.ndarray
    allow: np.ndarray
    min_gap: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        """The number of atoms."""
        return len(self.pos)

    def collide_matrix(self) -> np.ndarray:
        """(N, N) bool: may atoms i and k collide (dense: for brute-force checks of small N)."""
        g = self.group
        idx = np.arange(self.n)
        m = self.allow[g[:, None], g[None, :]].copy()
        same = g[:, None] == g[None, :]
        m &= ~same | (np.abs(idx[:, None] - idx[None, :]) >= self.min_gap[g][:, None])
        np.fill_diagonal(m, False)
        return m

    def model(self, check_stability: bool = False, friction: float = 0.0) -> Model:
        """The previs :class:`~previs.Model` of this workload: the same arrays and rules (groups
        become components; a group's ``min_gap`` above 1 its self-collision gap), and with
        ``friction`` that coefficient on every pair of components that may collide."""
        g = len(self.allow)
        collide, self_collide = [], {}
        for a in range(g):
            for b in range(a, g):
                if not self.allow[a, b]:
                    continue
                if a != b:
                    collide.append((a, b))
                elif int(self.min_gap[a]) <= 1:
                    collide.append((a, a))
                else:
                    self_collide[a] = int(self.min_gap[a])
        return Model(
            self.pos,
            tau=self.tau,
            velocities=self.vel,
            bonds=self.bonds,
            desired=self.rest,
            groups=self.group.astype(np.int64),
            n_groups=g,
            collide=collide,
            self_collide=self_collide,
            damping=self.damping,
            gravity=self.gravity,
            held=self.held,
            check_stability=check_stability,
            friction=[(a, b, friction) for a, b in [*collide, *((h, h) for h in self_collide)]]
            if friction
            else (),
        )


def _finish(name, pos, vel, tau, rounds, *, damping=None, gravity=None, held=None, bonds=None,
            group=None, allow=None, min_gap=None, meta=None) -> Workload:  # fmt: skip
    """Defaults for what a workload leaves out; desired distances from the initial positions."""
    n = len(pos)
    bonds = np.zeros((0, 2), np.int64) if bonds is None else np.asarray(bonds, np.int64)
    if len(bonds) and not np.all(bonds[:, 0] < bonds[:, 1]):
        raise ValueError(f"{name}: every bond must be listed as (i, k) with i < k")
    rest = np.linalg.norm(pos[bonds[:, 1]] - pos[bonds[:, 0]], axis=1) if len(bonds) else np.zeros(0)
    allow = np.ones((1, 1), bool) if allow is None else np.asarray(allow, bool)
    return Workload(
        name=name,
        pos=np.ascontiguousarray(pos, float),
        vel=np.ascontiguousarray(vel, float),
        tau=float(tau),
        rounds=int(rounds),
        damping=np.zeros(n) if damping is None else np.asarray(damping, float),
        gravity=np.zeros((n, 3)) if gravity is None else np.asarray(gravity, float),
        held=np.zeros(n, bool) if held is None else np.asarray(held, bool),
        bonds=bonds,
        rest=rest,
        group=np.zeros(n, np.int32) if group is None else np.asarray(group, np.int32),
        allow=allow,
        min_gap=np.ones(len(allow), np.int64) if min_gap is None else np.asarray(min_gap, np.int64),
        meta=meta or {},
    )


def _lattice(n: int, spacing: float) -> np.ndarray:
    """An n^3 cube of atoms, atom (a, b, c) at index (c n + b) n + a (a fastest)."""
    c, b, a = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    return spacing * np.stack([a.ravel(), b.ravel(), c.ravel()], axis=1).astype(float)


def _side(kind: str, atoms: int) -> int:
    if atoms not in SIZES:
        raise ValueError(f"{kind}-{atoms}: no such size; the sizes are {sorted(SIZES)}")
    return SIZES[atoms]


def fluid(atoms: int, rounds: int = 100) -> Workload:
    """``fluid-N``: unbonded atoms 1.9 apart with a small random offset and random velocities,
    every pair may collide; no damping, no gravity; tau 0.05."""
    n = _side("fluid", atoms)
    rng = np.random.default_rng(42)
    pos = _lattice(n, 1.9) + rng.uniform(-0.05, 0.05, size=(atoms, 3))
    vel = rng.normal(0.0, 0.1, size=(atoms, 3))
    return _finish(f"fluid-{atoms}", pos, vel, 0.05, rounds)


def _lattice_bonds(n: int) -> np.ndarray:
    """Every pair of an n^3 unit lattice within 0 < d < 2: the 13 forward offsets (distances 1,
    sqrt 2 and sqrt 3), offset by offset in (dz, dy, dx) order, each pair as (lower, higher)."""
    idx = np.arange(n**3).reshape(n, n, n)  # [c, b, a]
    pairs = []
    for dz in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if (dz, dy, dx) <= (0, 0, 0):
                    continue
                sa = slice(max(0, -dx), n - max(0, dx))
                sb = slice(max(0, -dy), n - max(0, dy))
                sc = slice(max(0, -dz), n - max(0, dz))
                i = idx[sc, sb, sa]
                k = i + dx + dy * n + dz * n * n
                pairs.append(np.stack([i.ravel(), k.ravel()], axis=1))
    return np.sort(np.vstack(pairs), axis=1)


def block(atoms: int, rounds: int = 100) -> Workload:
    """``block-N``: a soft solid cube (spacing 1, bonded within 0 < d < 2, damping 0.01, gravity
    -0.001 along z) at rest over a held floor of (n + 4)^2 atoms at z = -2; the block collides with
    the floor only; tau 0.02."""
    n = _side("block", atoms)
    m = n + 4
    q, p = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    floor = np.stack([p.ravel() - 2.0, q.ravel() - 2.0, np.full(m * m, -2.0)], axis=1)
    pos = np.vstack([_lattice(n, 1.0), floor])
    total = len(pos)
    damping = np.zeros(total)
    damping[:atoms] = 0.01
    gravity = np.zeros((total, 3))
    gravity[:atoms, 2] = -0.001
    held = np.zeros(total, bool)
    held[atoms:] = True
    group = np.zeros(total, np.int32)
    group[atoms:] = 1
    return _finish(f"block-{atoms}", pos, np.zeros_like(pos), 0.02, rounds, damping=damping,
                   gravity=gravity, held=held, bonds=_lattice_bonds(n), group=group,
                   allow=np.array([[False, True], [True, False]]),
                   meta={"block_atoms": atoms})  # fmt: skip


def _string(n: int, start, step) -> np.ndarray:
    return np.asarray(start, float) + np.arange(n)[:, None] * np.asarray(step, float)


def paper_rods(rounds: int = 4000) -> Workload:
    """``paper-rods``: two rods of 70 atoms on crossing y-z diagonals, string a shifted by 1.5
    along y, flying at each other at +-0.5 along x; collisions across, and within a rod for
    |i - k| >= 8; tau 0.01."""
    n = 70
    a = _string(n, (-3.0, -8.625 + 1.5, -8.625), (0, 0.25, 0.25))
    b = _string(n, (3.0, -8.625, 8.625 - 0.5), (0, 0.25, -0.25))
    pos = np.vstack([a, b])
    vel = np.zeros_like(pos)
    vel[:n, 0] = 0.5
    vel[n:, 0] = -0.5
    ia, ib = np.triu_indices(n, 1)
    bonds = np.vstack([np.stack([ia, ib], 1), np.stack([ia + n, ib + n], 1)])
    return _finish("paper-rods", pos, vel, 0.01, rounds, bonds=bonds, group=np.repeat([0, 1], n),
                   allow=np.ones((2, 2), bool), min_gap=[8, 8])  # fmt: skip


def paper_balls(rounds: int = 4000) -> Workload:
    """``paper-balls``: a 25 x 25 surface (spacing 1, each atom bound to its 8 neighbours) and two
    balls at (3, 2, 4) and (-4, -3, 7) under gravity 0.002; collisions ball-ball and ball-surface;
    tau 0.05."""
    s = 25
    surface = np.array([(x - 12.0, y - 12.0, 0.0) for y in range(s) for x in range(s)])
    balls = np.array([[3.0, 2.0, 4.0], [-4.0, -3.0, 7.0]])
    pos = np.vstack([surface, balls])
    total = len(pos)
    d = np.linalg.norm(surface[:, None] - surface[None], axis=2)
    i, k = np.where(np.triu((d > 0) & (d < 2), 1))
    gravity = np.zeros((total, 3))
    gravity[s * s :, 2] = -0.002
    group = np.zeros(total, np.int32)
    group[s * s :] = 1
    return _finish("paper-balls", pos, np.zeros_like(pos), 0.05, rounds, gravity=gravity,
                   bonds=np.stack([i, k], 1), group=group,
                   allow=np.array([[False, True], [True, True]]))  # fmt: skip


def paper_ring(rounds: int = 4000) -> Workload:
    """``paper-ring``: the inelastic ring of 20 atoms (each bound to i-9 .. i+9) centred at
    (-4.3, 6, 0), falling under gravity 0.005 along -y on the paper's held 17 x 17 surface
    (which has no bonds at its spacing); collisions ring-surface only; tau 0.05."""
    th = np.arange(20) * np.pi / 10
    ring = np.stack([4 * np.cos(th) - 4.3, 6 + 4 * np.sin(th), 0 * th], 1)
    surface = np.array([(2.6 * (x - 8), 0.1 * (x - 8), 2.0 * (y - 8)) for y in range(17) for x in range(17)])
    pos = np.vstack([ring, surface])
    total = len(pos)
    bonds = sorted({(min(i, (i + j) % 20), max(i, (i + j) % 20)) for i in range(20) for j in range(1, 10)})
    gravity = np.zeros((total, 3))
    gravity[:20, 1] = -0.005
    held = np.zeros(total, bool)
    held[20:] = True
    group = np.zeros(total, np.int32)
    group[20:] = 1
    return _finish("paper-ring", pos, np.zeros_like(pos), 0.05, rounds, gravity=gravity, held=held,
                   bonds=np.array(bonds), group=group,
                   allow=np.array([[False, True], [True, False]]))  # fmt: skip


PAPER = ["paper-rods", "paper-balls", "paper-ring"]
SCALE = [f"{kind}-{atoms}" for kind in ("fluid", "block") for atoms in SIZES]
ALL = PAPER + SCALE
# The workloads of the benchmark's correctness gate, and the rounds it runs of each.
CHECKS = ["paper-rods", "paper-balls", "paper-ring", "fluid-1000", "block-1000"]
CHECK_ROUNDS = 50

_PAPER = {"paper-rods": paper_rods, "paper-balls": paper_balls, "paper-ring": paper_ring}


def build(name: str, rounds: int | None = None) -> Workload:
    """The workload ``name`` (one of :data:`ALL`), timing ``rounds`` rounds (default: its own)."""
    kw = {} if rounds is None else {"rounds": rounds}
    if name in _PAPER:
        return _PAPER[name](**kw)
    kind, _, atoms = name.rpartition("-")
    if kind not in ("fluid", "block") or not atoms.isdigit() or int(atoms) not in SIZES:
        raise ValueError(f"unknown workload {name!r}; the workloads are {', '.join(ALL)}")
    return (fluid if kind == "fluid" else block)(int(atoms), **kw)
