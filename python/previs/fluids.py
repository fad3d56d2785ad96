"""Fluids and granular matter from the same atoms (the paper's section 6).

"Fluid as material is modelled as a collection of individual atoms. The denseness of the fluid
depends on the number of atoms, whereas the stiffness of the fluid depends on the damping forces on
the atoms. The granularity of the fluid is controlled by introducing pairs, or triples, of atoms
with bond forces in to the fluid." This module makes those words into components:

- :func:`fluid`: unbonded atoms filling a region (a box, cylinder, sphere or mesh) at a denseness
  (atoms per radius^3) or a count, each colliding with every other (``self_collide = 1``), with the
  damping that sets the fluid's stiffness.
- :func:`grains`: single atoms, bonded pairs or bonded triples (a straight rod of three, each 2
  from the next: touching without overlapping), in random orientations, filling a region the
  same way.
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
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import scene as S
from .errors import SceneError
from .matter import (  # noqa: F401  (the fills, re-exported: previs.fluids is their user's module)
    CONTACT,
    DENSEST,
    GRAINS,
    REACH,
    REGIONS,
    _num,
    container_positions,
    fluid_positions,
    grain_positions,
    region_lattice,
)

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
           denseness: float | None = None, jitter: float = 0.0, seed: int = 0,
           **region_and_kw: Any) -> S.Component:  # fmt: skip
    """Granular matter: ``grain`` = ``"single"``, ``"pair"`` or ``"triple"``, ``count`` grains
    (or a ``denseness`` of grains per radius^3) filling a region; each grain bonded within, moved
    off its lattice site by up to ``jitter`` radii at random (seeded; 0 by default)."""
    params, kw = _split(region, region_and_kw)
    params.update(region=region, grain=grain, count=count, denseness=denseness, jitter=jitter, seed=seed)
    kw.setdefault("self_collide", 1)
    return _component(name, "grains", params, **kw)


_REGION_KEYS = ("size", "radius", "length", "file", "scale", "center")


def _split(region: str, kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    params = {k: kw.pop(k) for k in _REGION_KEYS if k in kw}
    return params, kw


# --------------------------------------------------------------------------------------------
# Containers: surfaces of held atoms
# --------------------------------------------------------------------------------------------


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

    def attach(self, sim: Any, tau: float) -> None:
        """Its release hook in ``sim`` (:func:`attach_nozzles`)."""
        attach_nozzles(sim, [self], tau)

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
            raise SceneError(f"{where}: at must be 3 finite numbers, got {self.at!r}", key="at")
        if np.abs(at).max() > REACH:
            raise SceneError(
                f"{where}: at {self.at!r} is outside the world's reach (|x| <= {REACH:.0e} radii)", key="at"
            )
        d = np.asarray(self.direction, float)
        if d.shape != (3,) or not np.isfinite(d).all() or not np.linalg.norm(d) > 0:
            raise SceneError(
                f"{where}: direction must be 3 finite numbers, not all zero, got {self.direction!r}",
                key="direction",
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
                f"{period} rounds to clear it, so at most {most:.4g} atoms a round",
                key="rate",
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
    ax, ay, az = (float(x) for x in np.broadcast_to(np.asarray(at, float), 3))
    if g.shape != (3,):
        raise SceneError(f"{where}: gravity must be 3 numbers, got {gravity!r}", key="gravity")
    gx, gy, gz = (float(x) for x in g)
    nz = Nozzle(name, (ax, ay, az), **nozzle, count=n, gravity=(gx, gy, gz), damping=float(damping))
    nz.check(scene.tau, n, where)
    parked, pegs = nz.parking(n, g)
    for p in (parked, pegs):
        if np.abs(p).max() > REACH:
            raise SceneError(
                f"{where}: at: its reservoir reaches beyond the world's reach (|x| <= {REACH:.0e} radii)",
                key="at",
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
