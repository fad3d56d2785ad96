"""Where to look from: the up direction of a model and a camera that frames its atoms.

Shared by the live view and the figures; no drawing library here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["up_for", "camera_for", "view_direction", "pick_atom", "extent", "Follow"]


def up_for(gravity: np.ndarray) -> np.ndarray:
    """The view's up direction: against the mean gravity, else +z. (3,) unit vector."""
    g = np.asarray(gravity, float).reshape(-1, 3).sum(axis=0)
    n = np.linalg.norm(g)
    return -g / n if n > 0 else np.array([0.0, 0.0, 1.0])


def camera_for(positions: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A camera (position, look_at) that frames every atom, looking down at about 30 degrees."""
    lo, hi = positions.min(axis=0) - 1, positions.max(axis=0) + 1
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 2.0)
    return centre - view_direction(up) * radius * 2.4, centre


def view_direction(up: np.ndarray, elevation: float = 30.0, turn: float = 20.0) -> np.ndarray:
    """(3,) unit vector the camera looks along: down at ``elevation`` degrees, turned ``turn``
    degrees about ``up`` so that no axis of the model lies along the line of sight."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    side = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    fwd = np.cross(side, up)
    e, t = np.radians(elevation), np.radians(turn)
    horiz = fwd * np.cos(t) + side * np.sin(t)
    d = horiz * np.cos(e) + up * np.sin(e)
    return -d / np.linalg.norm(d)


def pick_atom(
    positions: np.ndarray, origin: np.ndarray, direction: np.ndarray, radius: float = 1.0
) -> int | None:
    """The atom a click's ray hits first: among atoms whose centre lies within ``radius`` of the
    ray (in front of its origin), the nearest along it. None if the ray misses every atom."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    rel = np.asarray(positions, float) - np.asarray(origin, float)
    t = rel @ d
    perp2 = (rel * rel).sum(axis=1) - t * t
    hit = np.nonzero((t > 0) & (perp2 <= radius * radius))[0]
    if not len(hit):
        return None
    return int(hit[np.argmin(t[hit])])


def extent(positions: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (3,), radius) of the box holding the atoms between each axis's 2nd and 98th
    percentile: what a camera keeps in the picture (one atom flung far off does not count)."""
    p = np.asarray(positions, float)
    if len(p) == 0:
        return np.zeros(3), 2.0
    lo, hi = np.percentile(p, [2, 98], axis=0) if len(p) > 50 else (p.min(axis=0), p.max(axis=0))
    return (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2 + 1, 2.0)


class Follow:
    """Keeps a moving model framed: a camera (position, look_at) moves with the centre of the
    followed atoms and, where they spread beyond their largest extent so far and no longer fit (a
    camera ``fit`` times their radius away holds them: :func:`camera_for`'s 2.4), backs away in
    proportion; it never closes in by itself, so a viewer's own orbit and zoom are kept.

    ``atoms``: the atoms to follow (default all; the live view leaves out held atoms: a held floor
    does not move). ``update(positions, position, look_at)`` -> the new (position, look_at), or None
    where the camera need not move."""

    def __init__(
        self,
        positions: np.ndarray,
        atoms: np.ndarray | None = None,
        tolerance: float = 0.01,
        fit: float = 2.4,
    ) -> None:
        self.atoms = None if atoms is None or len(atoms) == 0 else np.asarray(atoms, np.int64)
        self.tolerance = float(tolerance)
        self.fit = float(fit)
        self.centre, self.radius = extent(self._of(positions))

    def _of(self, positions: np.ndarray) -> np.ndarray:
        p = np.asarray(positions, float)
        return p if self.atoms is None else p[self.atoms]

    def update(
        self, positions: np.ndarray, position: np.ndarray, look_at: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        c, r = extent(self._of(positions))
        shift = c - self.centre
        off = np.asarray(position, float) - np.asarray(look_at, float)
        dist = float(np.linalg.norm(off))
        grow = max(1.0, r / self.radius)
        scale = max(dist, min(dist * grow, self.fit * r)) / dist if dist > 0 else 1.0
        if float(np.linalg.norm(shift)) < self.tolerance * self.radius and scale < 1 + self.tolerance:
            return None
        self.centre, self.radius = c, max(r, self.radius)
        look = np.asarray(look_at, float) + shift
        return look + off * scale, look
