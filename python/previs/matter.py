"""Where the atoms of fluids, grains and containers go (previs.fluids builds the components).

Below :mod:`previs.scene` (which calls these for the ``fluid``, ``grains``, ``open_box``, ``cup``
and ``funnel`` shapes); the rules are in :mod:`previs.fluids`'s docstring and docs/fluids.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import geometry as G
from .errors import SceneError

CONTACT = 2.0
DENSEST = 1 / CONTACT**3  # atoms per radius^3: a cubic lattice at the contact distance
REGIONS = ("box", "cylinder", "sphere", "mesh")
GRAINS = {"single": 1, "pair": 2, "triple": 3}
REACH = 1e9  # radii: far inside the engine's runaway bound (1e12), so a run can move from there
# a grain's atoms about its centre (pair: a rod of length 2; triple: a straight rod of three, 2
# apart, bonded all three ways so it stays straight); their farthest reach sets how far apart two
# grains' centres must be. The triple is a rod, not a triangle of side 2, because a pile's angle
# of repose comes from how grains interlock: the triangle is nearly round (as long as it is wide)
# and piled no steeper than pairs over four seeded pours (37.3 +- 2.2 deg against 37.9 +- 1.2,
# friction 0.8), the rod of three (aspect 3, against the pair's 2) at 40.0 +- 3.0 (docs/fluids.md).
_GRAIN_SHAPES = {
    1: np.zeros((1, 3)),
    2: np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
    3: np.array([[-2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
}


def _num(what: str, x: Any, *, least: float | None = None, above: float | None = None) -> float:
    """``x`` as a finite float; ``what`` is "WHERE: KEY", and the error names KEY."""
    key = what.rsplit(": ", 1)[-1]
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be a number, got {x!r}", key=key) from None
    if not math.isfinite(v):
        raise SceneError(f"{what} must be finite, got {x!r}", key=key)
    if above is not None and not v > above:
        raise SceneError(f"{what} must be > {above:g}, got {x!r}", key=key)
    if least is not None and v < least:
        raise SceneError(f"{what} must be >= {least:g}, got {x!r}", key=key)
    return v


def _region_volume(region: str, p: Mapping[str, Any], where: str) -> float:
    if region == "mesh":
        m = G.load_mesh(str(p["file"]), where)
        m.apply_scale(G._scale(p.get("scale", 1.0), where))
        return G._mesh_volume(m)
    return G.fill_primitive(region, dict(p), 1e9, "solid", where=where).volume


MOST_SITES = 100_000_000  # as many as a model holds atoms


def _sites_limit(region: str, p: Mapping[str, Any], spacing: float, where: str) -> None:
    """Refuse, before allocating, a region that would hold more lattice sites than a model atoms."""
    volume = _region_volume(region, p, where)
    sites = volume / spacing**3
    if not sites <= MOST_SITES:
        raise SceneError(
            f"{where}: the region holds about {sites:.3g} sites at spacing {spacing:.3g}, more than a model "
            f"takes ({MOST_SITES:,} atoms): use a smaller region or a lower denseness"
        )


def region_lattice(region: str, p: Mapping[str, Any], spacing: float, where: str) -> np.ndarray:
    """Lattice points of ``spacing`` inside a region (``box``: ``size``; ``cylinder``: ``radius``,
    ``length``; ``sphere``: ``radius``; ``mesh``: ``file``, ``scale``), centred on ``center``,
    lowest first (z, then y, then x): the order a fluid fills a container in."""
    if region not in REGIONS:
        raise SceneError(
            f"{where}: region must be one of {', '.join(map(repr, REGIONS))}, got {region!r}", key="region"
        )
    _sites_limit(region, p, spacing, where)
    if region == "mesh":
        f = G.cached_mesh_fill(str(p["file"]), p.get("scale", 1.0), spacing, "solid", where)
        pos = f.positions
        lo, hi = pos.min(0), pos.max(0)
        pos = pos - (lo + hi) / 2
    else:
        pos = G.fill_primitive(region, dict(p), spacing, "solid", where=where).positions
    center = np.asarray(p.get("center", (0.0, 0.0, 0.0)), float)
    return pos + center  # fill_primitive's order is x fastest, then y, then z: lowest first


def _spacing_for(region: str, p: Mapping[str, Any], count: int | None, denseness: float | None,
                 least: float, where: str) -> tuple[float, int]:  # fmt: skip
    """The lattice spacing and the number of sites for a count or a denseness."""
    if (count is None) == (denseness is None):
        raise SceneError(
            f"{where}: give denseness (atoms per radius^3) or count, exactly one of them", key="count"
        )
    if denseness is not None:
        rho = _num(f"{where}: denseness", denseness, above=0.0)
        s = rho ** (-1 / 3)
        if s < least * (1 - 1e-12):
            raise SceneError(
                f"{where}: denseness {rho:g} puts neighbours {s:.3g} apart, closer than the collision "
                f"distance allows ({least:.3g}): at most {least**-3:.4g} per radius^3",
                key="denseness",
            )
        return s, -1
    n = int(_num(f"{where}: count", count, least=1))
    if n != count:
        raise SceneError(f"{where}: count must be a whole number, got {count!r}", key="count")
    volume = _region_volume(region, p, where)
    s = max((volume / n) ** (1 / 3), least)
    for _ in range(60):  # shrink the spacing until the region holds the count
        if len(region_lattice(region, p, s, where)) >= n:
            return s, n
        if s <= least:
            break
        s = max(s * 0.98, least)
    fit = len(region_lattice(region, p, least, where))
    raise SceneError(
        f"{where}: count {n} does not fit the region with neighbours {least:.3g} apart "
        f"(the collision distance allows): at most {fit}",
        key="count",
    )


def _jitter(n: int, amount: float, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-amount, amount, (n, 3)) if amount > 0 else np.zeros((n, 3))


def fluid_positions(region: str, p: Mapping[str, Any], *, count: int | None = None,
                    denseness: float | None = None, jitter: float = 0.1, seed: int = 0,
                    where: str = "fluid") -> np.ndarray:  # fmt: skip
    """Positions of a fluid's atoms: a cubic lattice at the spacing of ``denseness`` (or the
    largest that holds ``count``), lowest sites first, each atom moved by up to ``jitter`` radii
    at random (seeded) along each axis, never closer than 2 to another."""
    s, n = _spacing_for(region, p, count, denseness, CONTACT, where)
    pos = region_lattice(region, p, s, where)
    if n > 0:
        pos = pos[:n]
    if len(pos) == 0:
        raise SceneError(f"{where}: the region holds no atom at spacing {s:.3g}: it is too small", key="size")
    room = (s - CONTACT) / (2 * math.sqrt(3))  # each atom may move this far and stay >= 2 apart
    amount = min(_num(f"{where}: jitter", jitter, least=0.0), room)
    return pos + _jitter(len(pos), amount, np.random.default_rng(seed))


def _rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n, 3, 3)`` uniformly random rotations (from random unit quaternions)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], 1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], 1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], 1),
        ],
        1,
    )


def grain_positions(region: str, p: Mapping[str, Any], kind: str = "single", *, count: int | None = None,
                    denseness: float | None = None, jitter: float = 0.0, seed: int = 0,
                    where: str = "grains") -> np.ndarray:  # fmt: skip
    """Positions of grains (``count`` or ``denseness`` in grains): each grain's atoms consecutive,
    a pair 2 apart, a triple a straight rod of three 2 apart, turned at random (seeded) about
    its lattice site and moved off it by up to ``jitter`` radii along each axis (as far as keeps
    atoms of two grains at least 2 apart); the sites far enough apart that they are."""
    if kind not in GRAINS:
        raise SceneError(
            f"{where}: grain must be one of {', '.join(map(repr, GRAINS))}, got {kind!r}", key="grain"
        )
    k = GRAINS[kind]
    shape = _GRAIN_SHAPES[k]
    reach = float(np.linalg.norm(shape, axis=1).max())
    s, n = _spacing_for(region, p, count, denseness, CONTACT + 2 * reach, where)
    sites = region_lattice(region, p, s, where)
    if n > 0:
        sites = sites[:n]
    if len(sites) == 0:
        raise SceneError(
            f"{where}: the region holds no grain at spacing {s:.3g}: it is too small", key="size"
        )
    rng = np.random.default_rng(seed)
    rot = _rotations(len(sites), rng)
    room = (s - CONTACT - 2 * reach) / (2 * math.sqrt(3))  # how far a grain may move and stay apart
    amount = min(_num(f"{where}: jitter", jitter, least=0.0), room)
    if amount > 0:
        sites = sites + _jitter(len(sites), amount, rng)
    atoms = sites[:, None, :] + np.einsum("gij,aj->gai", rot, shape)
    return np.ascontiguousarray(atoms.reshape(-1, 3))


def _grid(lo_u: float, hi_u: float, lo_v: float, hi_v: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    nu = max(int(math.floor((hi_u - lo_u) / h + 1e-9)) + 1, 1)
    nv = max(int(math.floor((hi_v - lo_v) / h + 1e-9)) + 1, 1)
    u, v = np.meshgrid(np.linspace(lo_u, hi_u, nu), np.linspace(lo_v, hi_v, nv))
    return u.ravel(), v.ravel()


def container_positions(shape: str, p: Mapping[str, Any], where: str) -> np.ndarray:
    """Atoms of a container's surface, ``spacing`` apart (1 by default), centred on ``center`` with
    its floor at ``center``'s z. ``open_box``: ``size`` (inner x, y and wall height); ``cup``:
    ``radius``, ``height``; ``funnel``: ``radius`` (top), ``outlet`` (radius of the hole at the
    bottom), ``height``."""
    h = _num(f"{where}: spacing", p.get("spacing", 1.0), above=0.0)
    c = np.asarray(p.get("center", (0.0, 0.0, 0.0)), float)
    parts = []
    if shape == "open_box":
        try:
            sx, sy, sz = (float(x) for x in p["size"])
        except (TypeError, ValueError):
            raise SceneError(
                f"{where}: size must be 3 numbers (inner x, y and wall height)", key="size"
            ) from None
        for what, x in (("size", sx), ("size", sy), ("size", sz)):
            _num(f"{where}: {what}", x, above=0.0)
        a, b = sx / 2, sy / 2
        u, v = _grid(-a, a, -b, b, h)
        parts.append(np.stack([u, v, np.zeros_like(u)], 1))  # floor
        for x0 in (-a, a):
            u, v = _grid(-b, b, h, sz, h)
            parts.append(np.stack([np.full_like(u, x0), u, v], 1))
        for y0 in (-b, b):
            u, v = _grid(-a + h, a - h, h, sz, h)
            parts.append(np.stack([u, np.full_like(u, y0), v], 1))
    elif shape in ("cup", "funnel"):
        r_top = _num(f"{where}: radius", p["radius"], above=0.0)
        height = _num(f"{where}: height", p["height"], above=0.0)
        r_bot = r_top if shape == "cup" else _num(f"{where}: outlet", p.get("outlet"), above=0.0)
        if shape == "funnel" and r_bot >= r_top:
            raise SceneError(
                f"{where}: outlet ({r_bot:g}) must be smaller than radius ({r_top:g})", key="outlet"
            )
        slant = math.hypot(height, r_top - r_bot)
        rings = max(int(math.floor(slant / h + 1e-9)) + 1, 2)
        for t in np.linspace(0.0, 1.0, rings):
            r = r_bot + (r_top - r_bot) * t
            m = max(int(round(2 * math.pi * r / h)), 6)
            th = np.arange(m) * (2 * math.pi / m)
            parts.append(np.stack([r * np.cos(th), r * np.sin(th), np.full(m, height * t)], 1))
        if shape == "cup":  # its floor: rings inward to the centre
            r = r_top - h
            while r > h / 2:
                m = max(int(round(2 * math.pi * r / h)), 6)
                th = np.arange(m) * (2 * math.pi / m) + 0.5
                parts.append(np.stack([r * np.cos(th), r * np.sin(th), np.zeros(m)], 1))
                r -= h
            parts.append(np.zeros((1, 3)))
    else:
        raise SceneError(f"{where}: unknown container {shape!r}")
    return np.ascontiguousarray(np.vstack(parts) + c)
