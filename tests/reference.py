"""An independent, plain implementation of docs/model.md for the tests: brute force over all pairs,
written from the paper's equations and nothing else of previs. Obviously right, slow, O(N^2).

    j(n)   = g + extra - m v + sum_bonds d (1 - r^2/|d|^2) + sum_allowed d min(0, 1 - 4/|d|^2)
    v(n+1) = v(n) + j(n)             (held atoms: v(n+1) = v(n))
    c(n+1) = c(n) + tau v(n+1)

With friction (docs/grasping.md), v(n+1) gains, for every pair (i, k) in contact whose
components have mu > 0: -min(mu N, h w) u_t / w, N = (4/s^2 - 1) s, u = v_i - v_k, u_t its part
across n = d/s, w = |u_t|, h = 1/(z_i + z_k) (k held: 1/(z_i + 1)), z = contacts with mu > 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RefModel:
    pos: np.ndarray  # (N, 3)
    vel: np.ndarray  # (N, 3)
    tau: float
    bonds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))  # (B, 2)
    desired: np.ndarray | None = None  # (B,), default: initial distance
    groups: np.ndarray | None = None  # (N,)
    collide: list = field(default_factory=list)  # [(g, h)]
    self_collide: dict = field(default_factory=dict)  # {g: gap}
    damping: np.ndarray | float = 0.0
    gravity: np.ndarray | None = None  # (N, 3)
    held: np.ndarray | None = None  # (N,) bool
    n_groups: int = 0  # number of components (0: one more than the largest in groups)
    friction: dict = field(default_factory=dict)  # {(g, h): mu}

    def __post_init__(self):
        n = len(self.pos)
        self.pos = np.array(self.pos, float)
        self.vel = np.array(self.vel, float)
        self.bonds = np.asarray(self.bonds, int).reshape(-1, 2)
        if self.desired is None:
            self.desired = np.linalg.norm(self.pos[self.bonds[:, 1]] - self.pos[self.bonds[:, 0]], axis=1)
        self.groups = np.zeros(n, int) if self.groups is None else np.asarray(self.groups, int)
        self.damping = np.broadcast_to(np.asarray(self.damping, float), (n,)).copy()
        self.gravity = np.zeros((n, 3)) if self.gravity is None else np.asarray(self.gravity, float)
        self.held = np.zeros(n, bool) if self.held is None else np.asarray(self.held, bool)
        self.n_groups = max(self.n_groups, int(self.groups.max()) + 1)

    def allowed(self) -> np.ndarray:
        """(N, N) bool: may atoms i and k collide."""
        n, g = len(self.pos), self.groups
        local = np.zeros(n, int)
        for grp in np.unique(g):
            members = np.flatnonzero(g == grp)
            local[members] = np.arange(len(members))
        a = np.zeros((n, n), bool)
        for i in range(n):
            for k in range(n):
                if i == k:
                    continue
                if g[i] == g[k]:
                    gap = self.self_collide.get(int(g[i]))
                    if (int(g[i]), int(g[i])) in self.collide:
                        gap = 1
                    a[i, k] = gap is not None and abs(local[i] - local[k]) >= gap
                else:
                    a[i, k] = (int(g[i]), int(g[k])) in self.collide or (int(g[k]), int(g[i])) in self.collide
        return a


def coefficients(m: RefModel, allowed: np.ndarray) -> np.ndarray:
    """(N, N): mu of every pair of atoms that may collide (0 elsewhere)."""
    table = np.zeros((m.n_groups, m.n_groups))
    for (a, b), mu in m.friction.items():
        table[a, b] = table[b, a] = mu
    return np.where(allowed, table[m.groups[:, None], m.groups[None, :]], 0.0)


def friction(m: RefModel, pos: np.ndarray, vel: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """(N, 3): the friction impulse on every atom at state (pos, vel), from the law alone."""
    mu = coefficients(m, allowed)
    d = pos[None, :, :] - pos[:, None, :]  # d[i, k] = c_k - c_i
    s2 = (d * d).sum(-1)
    contact = (mu > 0) & (s2 < 4.0)
    z = contact.sum(axis=1)
    out = np.zeros_like(pos)
    for i, k in zip(*np.nonzero(contact)):
        if m.held[i]:
            continue
        s = np.sqrt(s2[i, k])
        n = d[i, k] / s
        u = vel[i] - vel[k]
        ut = u - (u @ n) * n
        w = np.linalg.norm(ut)
        if w == 0:
            continue
        h = 1.0 / (z[i] + (1 if m.held[k] else z[k]))
        out[i] -= min(mu[i, k] * (4.0 / s2[i, k] - 1.0) * s, h * w) * ut / w
    return out


def impulses(m: RefModel, pos: np.ndarray, vel: np.ndarray, allowed: np.ndarray, extra=None) -> np.ndarray:
    """(N, 3): the impulse on every atom at state (pos, vel)."""
    j = m.gravity - m.damping[:, None] * vel
    if extra is not None:
        j = j + extra
    if m.friction:
        j = j + friction(m, pos, vel, allowed)
    i, k = m.bonds[:, 0], m.bonds[:, 1]
    d = pos[k] - pos[i]
    f = d * (1.0 - m.desired**2 / (d * d).sum(axis=1))[:, None]
    np.add.at(j, i, f)
    np.add.at(j, k, -f)
    d = pos[None, :, :] - pos[:, None, :]  # d[i, k] = c_k - c_i
    s2 = (d * d).sum(-1)
    touching = allowed & (s2 < 4.0)
    factor = np.zeros_like(s2)
    factor[touching] = 1.0 - 4.0 / s2[touching]
    j += (d * factor[:, :, None]).sum(axis=1)
    return j


def run(m: RefModel, rounds: int, extra_at: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """State after ``rounds`` rounds; ``extra_at[n]`` = (N, 3) impulse added in round n -> n+1."""
    pos, vel = m.pos.copy(), m.vel.copy()
    allowed = m.allowed()
    for n in range(rounds):
        j = impulses(m, pos, vel, allowed, (extra_at or {}).get(n))
        j[m.held] = 0.0  # the held atom's external force cancels its impulse exactly
        vel = vel + j
        pos = pos + m.tau * vel
    return pos, vel


def energy(m: RefModel, pos: np.ndarray, vel: np.ndarray) -> float:
    """H = tau/2 sum |v|^2 + sum U_b + sum U_c - sum g.c (docs/model.md)."""
    h = 0.5 * m.tau * (vel * vel).sum()
    for (i, k), r in zip(m.bonds, m.desired):
        s = np.linalg.norm(pos[k] - pos[i])
        h += s * s / 2 - r * r * np.log(s)
    allowed = m.allowed()
    n = len(pos)
    for i in range(n):
        for k in range(i + 1, n):
            s = np.linalg.norm(pos[k] - pos[i])
            if allowed[i, k] and s < 2:
                h += s * s / 2 - 4 * np.log(s) + 4 * np.log(2) - 2
    return h - (m.gravity * pos).sum()
