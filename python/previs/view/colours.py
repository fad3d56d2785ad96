"""Colours of atoms for the view and the figures: by component, by speed, by bond strain.

Every function returns ``(N, 3)`` uint8 RGB. No drawing here.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PALETTE",
    "STRAIN_FULL",
    "by_component",
    "by_speed",
    "by_strain",
    "bond_strain",
    "ramp",
    "ramp_stops",
    "top_speed",
]

# Components in the order of their index: distinct, readable on white and on the dark theme.
PALETTE = np.array(
    [
        (66, 133, 244),  # blue
        (234, 67, 53),  # red
        (251, 188, 5),  # amber
        (52, 168, 83),  # green
        (171, 71, 188),  # purple
        (0, 172, 193),  # cyan
        (255, 112, 67),  # orange
        (121, 85, 72),  # brown
        (158, 157, 36),  # olive
        (236, 64, 122),  # pink
    ],
    np.uint8,
)

# A perceptually ordered ramp (viridis at five stops), low -> high.
_RAMP = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)


# by_strain's top of the ramp: bonds 5 % off their desired distance (or more) get its last colour.
STRAIN_FULL = 0.05


def ramp_stops() -> np.ndarray:
    """(5, 3) uint8: the ramp's colours at 0, 1/4, 1/2, 3/4 and 1 (for colour bars)."""
    return _RAMP.round().astype(np.uint8)


def top_speed(velocities: np.ndarray) -> float:
    """The largest |v|: the top of :func:`by_speed`'s ramp by default."""
    return float(np.linalg.norm(np.asarray(velocities, float).reshape(-1, 3), axis=1).max(initial=0.0))


def ramp(t: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] (clipped) -> (N, 3) uint8 along the viridis ramp."""
    t = np.clip(np.nan_to_num(np.asarray(t, float)), 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(t.astype(int), len(_RAMP) - 2)
    f = (t - i)[:, None]
    return (_RAMP[i] * (1 - f) + _RAMP[i + 1] * f).round().astype(np.uint8)


def by_component(groups: np.ndarray) -> np.ndarray:
    """(N,) component index of each atom -> (N, 3) uint8, one palette colour per component."""
    return PALETTE[np.asarray(groups, np.int64) % len(PALETTE)]


def by_speed(velocities: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """|v| of each atom on the ramp, 0 -> ``vmax`` (default: the largest speed now)."""
    s = np.linalg.norm(velocities, axis=1)
    top = float(vmax) if vmax else float(s.max(initial=0.0))
    return ramp(s / top if top > 0 else s * 0)


def bond_strain(positions: np.ndarray, bonds: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """(N,) the largest relative strain ``| |d| - r | / max(r, 1)`` over each atom's bonds (0 if none)."""
    n = len(positions)
    out = np.zeros(n)
    if len(bonds) == 0:
        return out
    d = np.linalg.norm(positions[bonds[:, 1]] - positions[bonds[:, 0]], axis=1)
    e = np.abs(d - desired) / np.maximum(desired, 1.0)
    np.maximum.at(out, bonds[:, 0], e)
    np.maximum.at(out, bonds[:, 1], e)
    return out


def by_strain(
    positions: np.ndarray, bonds: np.ndarray, desired: np.ndarray, smax: float = STRAIN_FULL
) -> np.ndarray:
    """Bond strain on the ramp, 0 -> ``smax`` (5 % by default); atoms without bonds in grey."""
    s = bond_strain(positions, bonds, desired)
    c = ramp(s / smax)
    if len(bonds):
        has = np.zeros(len(positions), bool)
        has[bonds.ravel()] = True
        c[~has] = (150, 150, 150)
    else:
        c[:] = (150, 150, 150)
    return c


def by_height(
    groups: np.ndarray,
    positions: np.ndarray,
    initial: np.ndarray,
    up: np.ndarray,
    scale: float = 0.2,
    bonds: np.ndarray | None = None,
) -> np.ndarray:
    """Component colours, darkened where an atom sank below its place at round 0 and lightened
    where it rose (full effect at ``scale`` radii): ripples and caving in show even when small.
    With ``bonds`` (B, 2), only bonded atoms are shaded: loose atoms (balls) keep their colour."""
    base = by_component(groups).astype(float)
    dz = (np.asarray(positions) - np.asarray(initial)) @ (np.asarray(up, float) / np.linalg.norm(up))
    t = np.clip(dz / scale, -1.0, 1.0)[:, None]
    dark, light = base * 0.25, base + (255 - base) * 0.75
    out = np.where(t < 0, base + (dark - base) * -t, base + (light - base) * t)
    if bonds is not None:
        loose = np.ones(len(out), bool)
        loose[np.asarray(bonds, np.int64).ravel()] = False
        out[loose] = base[loose]
    return out.round().astype(np.uint8)
