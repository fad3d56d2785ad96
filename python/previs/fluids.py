"""Fluids and granular matter from the same atoms (the paper's section 6).

"Fluid as material is modelled as a collection of individual atoms. The denseness of the fluid
depends on the number of atoms, whereas the stiffness of the fluid depends on the damping forces on
the atoms. The granularity of the fluid is controlled by introducing pairs, or triples, of atoms
with bond forces in to the fluid." This module makes those words into components:

- :func:`fluid`: unbonded atoms filling a region (a box, cylinder, sphere or mesh) at a denseness
  (atoms per radius^3) or a count, each colliding with every other (``self_collide = 1``), with the
  damping that sets the fluid's stiffness.
- :func:`grains`: single atoms, bonded pairs or bonded triples (equilateral, side 2: touching
  without overlapping), in random orientations, filling a region the same way.
- Containers of held atoms: :func:`open_box`, :func:`cup` and :func:`funnel` (surfaces sampled at
  ``spacing``, 1 by default, so that no atom of radius 1 slips between two of theirs).
- :class:`Nozzle`: releases the atoms of a fluid component over time at a rate. The atoms wait
  *parked* in a reservoir behind the nozzle, each resting on a held peg atom (the collision force
  of a peg 2 - g/2 below balances gravity g exactly), and a release moves the next ones to the
  nozzle's exit with its speed. Parking, not adding atoms to the world: the model stays immutable
  (its bonds, rules and stability bound are checked once), rounds stay allocation-free, and the
  state stays a trajectory of fixed atoms that resumes bit for bit.

Denseness has a ceiling: two fluid atoms closer than the collision distance 2 push each other
apart from the first round (the collision force is 3 per round at distance 1), so a fluid fills a
cubic lattice of spacing ``denseness^(-1/3) >= 2`` (at most 1/8 atom per radius^3) and grains
keep their atoms 2 apart. Asking for more is an error that says how much fits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import geometry as G
from . import scene as S
from .errors import SceneError

__all__ = [
    "DENSEST",
    "REGIONS",
    "GRAINS",
    "region_lattice",
    "fluid_positions",
    "grain_positions",
    "fluid",
    "grains",
    "open_box",
    "cup",
    "funnel",
    "Nozzle",
    "add_nozzle",
    "attach_nozzles",
]

CONTACT = 2.0
DENSEST = 1 / CONTACT**3  # atoms per radius^3: a cubic lattice at the contact distance
REGIONS = ("box", "cylinder", "sphere", "mesh")
GRAINS = {"single": 1, "pair": 2, "triple": 3}
REACH = 1e9  # radii: far inside the engine's runaway bound (1e12), so a run can move from there
# a grain's atoms about its centre (pair: a rod of length 2; triple: an equilateral triangle of
# side 2); their farthest reach sets how far apart two grains' centres must be
_GRAIN_SHAPES = {
    1: np.zeros((1, 3)),
    2: np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
    3: np.array(
        [[0.0, 2 / math.sqrt(3), 0.0], [-1.0, -1 / math.sqrt(3), 0.0], [1.0, -1 / math.sqrt(3), 0.0]]
    ),
}


def _num(what: str, x: Any, *, least: float | None = None, above: float | None = None) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be a number, got {x!r}") from None
    if not math.isfinite(v):
        raise SceneError(f"{what} must be finite, got {x!r}")
    if above is not None and not v > above:
        raise SceneError(f"{what} must be > {above:g}, got {x!r}")
    if least is not None and v < least:
        raise SceneError(f"{what} must be >= {least:g}, got {x!r}")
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
        raise SceneError(f"{where}: region must be one of {', '.join(map(repr, REGIONS))}, got {region!r}")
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
        raise SceneError(f"{where}: give denseness (atoms per radius^3) or count, exactly one of them")
    if denseness is not None:
        rho = _num(f"{where}: denseness", denseness, above=0.0)
        s = rho ** (-1 / 3)
        if s < least * (1 - 1e-12):
            raise SceneError(
                f"{where}: denseness {rho:g} puts neighbours {s:.3g} apart, closer than the collision "
                f"distance allows ({least:.3g}): at most {least**-3:.4g} per radius^3"
            )
        return s, -1
    n = int(_num(f"{where}: count", count, least=1))
    if n != count:
        raise SceneError(f"{where}: count must be a whole number, got {count!r}")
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
        f"(the collision distance allows): at most {fit}"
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
        raise SceneError(f"{where}: the region holds no atom at spacing {s:.3g}: it is too small")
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
                    denseness: float | None = None, seed: int = 0,
                    where: str = "grains") -> np.ndarray:  # fmt: skip
    """Positions of grains (``count`` or ``denseness`` in grains): each grain's atoms consecutive,
    a pair 2 apart, a triple an equilateral triangle of side 2, turned at random (seeded) about
    its lattice site; sites far enough apart that atoms of two grains are at least 2 apart."""
    if kind not in GRAINS:
        raise SceneError(f"{where}: grain must be one of {', '.join(map(repr, GRAINS))}, got {kind!r}")
    k = GRAINS[kind]
    shape = _GRAIN_SHAPES[k]
    reach = float(np.linalg.norm(shape, axis=1).max())
    s, n = _spacing_for(region, p, count, denseness, CONTACT + 2 * reach, where)
    sites = region_lattice(region, p, s, where)
    if n > 0:
        sites = sites[:n]
    if len(sites) == 0:
        raise SceneError(f"{where}: the region holds no grain at spacing {s:.3g}: it is too small")
    rng = np.random.default_rng(seed)
    rot = _rotations(len(sites), rng)
    atoms = sites[:, None, :] + np.einsum("gij,aj->gai", rot, shape)
    return np.ascontiguousarray(atoms.reshape(-1, 3))


def _component(name: str, shape: str, params: dict[str, Any], **kw: Any) -> S.Component:
    return S._component(name, shape, params, kw.pop("bonds", None), **kw)


def fluid(name: str, region: str = "box", *, count: int | None = None, denseness: float | None = None,
          damping: float = 0.0, jitter: float = 0.1, seed: int = 0,
          **region_and_kw: Any) -> S.Component:  # fmt: skip
    """A fluid filling a region: ``fluid("water", "box", size=(20, 10, 10), center=(0, 0, 6),
    count=1000, damping=0.02, gravity=(0, 0, -0.001))``. Its atoms collide with each other."""
    params, kw = _split(region, region_and_kw)
    params.update(region=region, count=count, denseness=denseness, jitter=jitter, seed=seed)
    kw.setdefault("self_collide", 1)
    return _component(name, "fluid", params, damping=damping, **kw)


def grains(name: str, region: str = "box", *, grain: str = "single", count: int | None = None,
           denseness: float | None = None, seed: int = 0, **region_and_kw: Any) -> S.Component:  # fmt: skip
    """Granular matter: ``grain`` = ``"single"``, ``"pair"`` or ``"triple"``, ``count`` grains
    (or a ``denseness`` of grains per radius^3) filling a region; each grain bonded within."""
    params, kw = _split(region, region_and_kw)
    params.update(region=region, grain=grain, count=count, denseness=denseness, seed=seed)
    kw.setdefault("self_collide", 1)
    return _component(name, "grains", params, **kw)


_REGION_KEYS = ("size", "radius", "length", "file", "scale", "center")


def _split(region: str, kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    params = {k: kw.pop(k) for k in _REGION_KEYS if k in kw}
    return params, kw


# --------------------------------------------------------------------------------------------
# Containers: surfaces of held atoms
# --------------------------------------------------------------------------------------------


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
            raise SceneError(f"{where}: size must be 3 numbers (inner x, y and wall height)") from None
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
            raise SceneError(f"{where}: outlet ({r_bot:g}) must be smaller than radius ({r_top:g})")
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


def open_box(
    name: str, size: Any, *, center: Any = (0, 0, 0), spacing: float = 1.0, **kw: Any
) -> S.Component:
    """An open box of held atoms: a floor and four walls (``size``: inner x, y and wall height)."""
    kw.setdefault("held", True)
    return _component(name, "open_box", {"size": size, "center": center, "spacing": spacing}, **kw)


def cup(name: str, radius: float, height: float, *, center: Any = (0, 0, 0), spacing: float = 1.0,
        **kw: Any) -> S.Component:  # fmt: skip
    """A cup of held atoms: a round floor and a cylindrical wall."""
    kw.setdefault("held", True)
    params = {"radius": radius, "height": height, "center": center, "spacing": spacing}
    return _component(name, "cup", params, **kw)


def funnel(name: str, radius: float, outlet: float, height: float, *, center: Any = (0, 0, 0),
           spacing: float = 1.0, **kw: Any) -> S.Component:  # fmt: skip
    """A funnel of held atoms: a cone from ``outlet`` (the hole, at ``center``) up to ``radius``."""
    kw.setdefault("held", True)
    params = {"radius": radius, "outlet": outlet, "height": height, "center": center, "spacing": spacing}
    return _component(name, "funnel", params, **kw)


# --------------------------------------------------------------------------------------------
# Nozzles: parked atoms released on a schedule
# --------------------------------------------------------------------------------------------


@dataclass
class Nozzle:
    """Releases the atoms of ``fluid`` (a component of the scene) through a round exit.

    ``at`` (3,): the exit's centre; ``direction`` (3,): where the jet goes; ``radius``: the exit's
    radius; ``speed``: the jet's speed (radii per unit time: an atom moves ``tau speed`` a round);
    ``rate``: atoms per round; ``start``: the first round that releases.

    The fluid's atoms start parked in a reservoir behind the exit (see the module's docstring),
    in the order of the fluid's atoms. A release every ``period`` rounds moves the next atoms to
    the exit's sites (a hexagonal pattern 2 apart within ``radius``), so that each layer has moved
    2 radii on before the next arrives: ``period = ceil(2 / (tau speed))``. At most ``sites``
    atoms leave per release, so the greatest rate is ``sites / period``; a rate above it is an
    error that says so.
    """

    fluid: str
    at: tuple[float, float, float]
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    radius: float = 3.0
    speed: float = 1.0
    rate: float = 1.0
    start: int = 0
    count: int = 0
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    damping: float = 0.0

    def table(self) -> dict[str, Any]:
        """The ``[[nozzle]]`` table that makes it again (its components are not written)."""
        return {"name": self.fluid, "count": int(self.count), "at": list(self.at),
                "direction": list(self.direction), "radius": self.radius, "speed": self.speed,
                "rate": self.rate, "start": int(self.start), "gravity": list(self.gravity),
                "damping": self.damping}  # fmt: skip

    def sites(self) -> np.ndarray:
        """The exit's release sites ``(k, 3)``: a hexagonal pattern 2 apart within ``radius``."""
        d, u, v = self._frame()
        pts = []
        rows = int(self.radius // math.sqrt(3)) + 1
        for j in range(-rows, rows + 1):
            y = j * math.sqrt(3)
            off = (j % 2) * 1.0
            for i in range(-int(self.radius) - 2, int(self.radius) + 3):
                x = 2.0 * i + off
                if x * x + y * y <= self.radius**2 + 1e-9:
                    pts.append(x * u + y * v)
        return np.asarray(self.at, float) + np.asarray(pts).reshape(-1, 3)

    def _frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(self.direction, float)
        d = d / np.linalg.norm(d)
        a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(d, a)
        u /= np.linalg.norm(u)
        return d, u, np.cross(d, u)

    def check(self, tau: float, n_atoms: int, where: str = "nozzle") -> None:
        """Refuse what cannot be done, in one sentence each."""
        at = np.asarray(self.at, float)
        if at.shape != (3,) or not np.isfinite(at).all():
            raise SceneError(f"{where}: at must be 3 finite numbers, got {self.at!r}")
        if np.abs(at).max() > REACH:
            raise SceneError(
                f"{where}: at {self.at!r} is outside the world's reach (|x| <= {REACH:.0e} radii)"
            )
        d = np.asarray(self.direction, float)
        if d.shape != (3,) or not np.isfinite(d).all() or not np.linalg.norm(d) > 0:
            raise SceneError(
                f"{where}: direction must be 3 finite numbers, not all zero, got {self.direction!r}"
            )
        _num(f"{where}: radius", self.radius, above=0.0)
        _num(f"{where}: speed", self.speed, above=0.0)
        _num(f"{where}: rate", self.rate, above=0.0)
        k, period = len(self.sites()), self.period(tau)
        most = k / period
        if self.rate > most * (1 + 1e-12):
            raise SceneError(
                f"{where}: rate {self.rate:g} atoms a round cannot be met: an exit of radius {self.radius:g} "
                f"holds {k} atoms 2 apart, and at speed {self.speed:g} (tau {tau:g}) a layer takes "
                f"{period} rounds to clear it, so at most {most:.4g} atoms a round"
            )
        if n_atoms < 1:
            raise SceneError(f"{where}: fluid {self.fluid!r} has no atoms to release")

    def period(self, tau: float) -> int:
        """Rounds between releases: a layer moves 2 radii on before the next one arrives."""
        return max(int(math.ceil(CONTACT / (tau * self.speed) - 1e-9)), 1)

    def schedule(self, tau: float, n_atoms: int) -> list[tuple[int, int, int]]:
        """``(round, first, last)``: at that round atoms ``first..last`` (of the fluid's, in order)
        leave, until all have."""
        period = self.period(tau)
        out, done, r = [], 0, int(self.start)
        while done < n_atoms:
            due = min(int(math.floor(self.rate * (r - self.start + period) + 1e-9)), n_atoms)
            if due > done:
                out.append((r, done, due))
                done = due
            r += period
        return out

    def parking(self, n: int, gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the fluid's ``n`` atoms wait, and their pegs: a reservoir behind the exit (against
        ``direction``), atoms 2.2 apart across and layers 4.2 apart along it, each atom resting a
        little under 2 from its held peg along ``gravity``: the distance at which the collision
        force balances gravity. Pegs of a layer stay more than 2 from the atoms of the next."""
        d, u, v = self._frame()
        across, along = 2.2, 4.2  # parked atoms 2.2 apart; a layer's pegs 2.2 from the next layer's atoms
        side = max(int(math.ceil((n * along / across) ** (1 / 3))), 1)  # about as deep as it is wide
        i = np.arange(n)
        a, b, c = i % side, (i // side) % side, i // (side * side)
        back = np.asarray(self.at, float) - d * (6.0 + along * c[:, None])
        pos = back + (a[:, None] - (side - 1) / 2) * across * u + (b[:, None] - (side - 1) / 2) * across * v
        g = float(np.linalg.norm(gravity))
        down = gravity / g if g > 0 else -d
        # the collision force at distance s from a peg is s (4 / s^2 - 1) = 4/s - s; it equals g at
        # s = (sqrt(g^2 + 16) - g) / 2, a little under 2
        s = (math.sqrt(g * g + 16.0) - g) / 2
        return pos, pos + s * down


def add_nozzle(scene: S.Scene, name: str, count: int, at: Any, *, gravity: Any = (0.0, 0.0, 0.0),
               damping: Any = 0.0, **nozzle: Any) -> list[str]:  # fmt: skip
    """Add a nozzle to ``scene``: a component ``name`` of ``count`` atoms parked behind the exit,
    colliding with each other and with their held pegs (component ``name-pegs``), released by the
    :class:`Nozzle` (its keywords). Returns the two component names. Add the collide rules with
    what the jet should hit (a cup, a floor) as for any component."""
    where = f"nozzle {name!r}"
    n = int(_num(f"{where}: count", count, least=1))
    g = np.asarray(gravity, float)
    at3 = tuple(float(x) for x in np.broadcast_to(np.asarray(at, float), 3))
    nz = Nozzle(name, at3, **nozzle, count=n, gravity=tuple(float(x) for x in g), damping=float(damping))
    nz.check(scene.tau, n, where)
    parked, pegs = nz.parking(n, g)
    for p in (parked, pegs):
        if np.abs(p).max() > REACH:
            raise SceneError(
                f"{where}: at: its reservoir reaches beyond the world's reach (|x| <= {REACH:.0e} radii)"
            )
    pegs_name = f"{name}-pegs"
    scene.add(
        S.points(name, parked, gravity=tuple(g), damping=damping, self_collide=1),
        S.points(pegs_name, pegs, held=True),
    )
    scene.collide(name, pegs_name)
    scene.nozzles.append(nz)
    return [name, pegs_name]


def attach_nozzles(sim: Any, nozzles: list[Nozzle], tau: float) -> None:
    """Give a :class:`previs.Simulation` the release hooks of the scene's nozzles."""
    for nz in nozzles:
        atoms = sim.atoms(nz.fluid)
        sites = nz.sites()
        plan = nz.schedule(tau, len(atoms))
        d = np.asarray(nz.direction, float)
        vel = nz.speed * d / np.linalg.norm(d)

        due = {r: (a, b) for r, a, b in plan}

        def release(s: Any, atoms: np.ndarray = atoms, due: dict = due, sites: np.ndarray = sites,
                    vel: np.ndarray = vel) -> None:  # fmt: skip
            step = due.get(s.world.round)
            if step is None:
                return
            a, b = step
            idx = atoms[a:b]
            pos, v = s.world.positions, s.world.velocities
            pos[idx] = sites[: len(idx)]
            v[idx] = vel
            s.world.positions, s.world.velocities = pos, v
            s.invalidate()

        if plan:
            sim.add_hook(release, acts=True, name=f"nozzle {nz.fluid}", rounds=[r for r, _, _ in plan])
