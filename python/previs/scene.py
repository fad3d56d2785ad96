"""Components and scenes: how a designer says what a model is made of.

A :class:`Component` is a named set of atoms (a shape) with its own bond rules and forces: initial
velocity, damping, gravity, held atoms and the minimum index gap at which its own atoms collide.
The builders make the shapes of the paper and the ones a designer needs next:
:func:`string` (with :func:`rod` and :func:`thread`), :func:`plane`, :func:`ring`, :func:`ball`,
:func:`block` and :func:`points` (any point set).

A :class:`Scene` holds components by name, the collision rules between them (by name), glue
(bonds between two components), ``tau``, the number of rounds and the record settings.
:meth:`Scene.build` turns it into a :class:`previs.Model` and the name -> atom-index mapping;
:meth:`Scene.simulation` into a :class:`previs.Simulation`. Replacing a component by another of
the same name keeps every rule that names it: that is the paper's "swap a component, nothing else
changes".

Bond rules (:class:`BondRule`; in index order within the component):

- ``"none"``; ``"all"`` (every atom bound to every other: a rod);
- ``chain(k)``: atoms up to ``k`` apart in index (a thread is ``chain(1)``; ``cyclic=True`` wraps
  around, as in a ring);
- ``within(d)``: atoms closer than ``d`` at round 0 (the paper's ``0 < d < 2``);
- ``pairs([[i, k], ...])``: an explicit list.

Every rule takes ``desired``: the desired distance of its bonds (one number, or one per pair for
``pairs``); by default each bond's initial distance.

This module knows nothing of files (see :mod:`previs.scenefile`) or of how rounds are computed.
Every error is a :class:`previs.SceneError` naming the component or rule.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import geometry as G
from .errors import ModelError, SceneError
from .model import MAX_BONDS, Model, World, available_memory, check_atoms
from .simulation import Simulation

__all__ = [
    "BondRule",
    "Component",
    "Glue",
    "Scene",
    "Built",
    "BOND_RULES",
    "SHAPES",
    "none",
    "all_pairs",
    "chain_pairs",
    "pairs_within",
    "chain",
    "within",
    "pairs",
    "stored",
    "clusters",
    "mesh",
    "box",
    "sphere",
    "cylinder",
    "capsule",
    "atoms",
    "GEOMETRY_SHAPES",
    "default_bonds",
    "fill_summary",
    "string",
    "rod",
    "thread",
    "plane",
    "ring",
    "ball",
    "block",
    "points",
]

BOND_RULES = ("none", "all", "chain", "within", "pairs", "stored", "clusters")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


class _Key(str):
    """A label such as "component 'a': n" that knows the key it names, for ``SceneError.key``."""

    key: str

    def __new__(cls, where: str, key: str, label: str = "") -> _Key:
        out = super().__new__(cls, f"{where}: {label or key}")
        out.key = key
        return out


def _key_of(what: str) -> str | None:
    return what.key if isinstance(what, _Key) else None


def _vec(what: str, value: Any, length: int = 3) -> tuple[float, ...]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be {length} numbers, got {value!r}", key=_key_of(what)) from None
    if a.shape != (length,) or not np.isfinite(a).all():
        raise SceneError(f"{what} must be {length} finite numbers, got {value!r}", key=_key_of(what))
    return tuple(float(x) for x in a)


def _vec3(what: str, value: Any) -> tuple[float, float, float]:
    x, y, z = _vec(what, value)
    return x, y, z


def _num(what: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SceneError(f"{what} must be a number, got {value!r}", key=_key_of(what))
    if not math.isfinite(float(value)):
        raise SceneError(f"{what} must be finite, got {value!r}", key=_key_of(what))
    return float(value)


def _int(what: str, value: Any, least: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SceneError(f"{what} must be an integer, got {value!r}", key=_key_of(what))
    if int(value) < least:
        raise SceneError(f"{what} must be >= {least}, got {value}", key=_key_of(what))
    return int(value)


# --------------------------------------------------------------------------------------------
# Bond rules
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BondRule:
    """Which atoms of a component are bound, and at what desired distance.

    ``rule``: one of :data:`BOND_RULES`. ``k``: index reach of ``chain``; ``cyclic``: ``chain``
    wraps around (index distance ``min(|i-k|, n-|i-k|)``). ``distance``: the open bound of
    ``within`` (``0 < d < distance`` at round 0). ``pairs``: ``(B, 2)`` local indices of ``pairs``.
    ``desired``: ``None`` (initial distances), one number, or ``(B,)`` numbers for ``pairs``.
    ``stored``: the bonds saved with an ``atoms`` part (its file's bonds and desired distances).
    ``clusters``: every pair within each run of ``k`` consecutive atoms (grains: pairs, triples).
    """

    rule: str = "none"
    k: int = 1
    cyclic: bool = False
    distance: float = 2.0
    pairs: tuple[tuple[int, int], ...] = ()
    desired: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.rule not in BOND_RULES:
            raise SceneError(f"bond rule {self.rule!r} is not one of {', '.join(BOND_RULES)}")

    def local_pairs(self, pos: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray | None]:
        """``(B, 2)`` int64 local pairs ``i < k`` and ``(B,)`` desired distances (``None`` = initial)."""
        n = len(pos)
        if self.rule == "stored":
            raise SceneError(f"{where}: the 'stored' rule belongs to an 'atoms' part (its file's bonds)")
        if self.rule == "none":
            p = np.zeros((0, 2), np.int64)
        elif self.rule == "all":
            check_bonds(where, n * (n - 1) // 2)
            i, k = np.triu_indices(n, 1)
            p = np.stack([i, k], 1)
        elif self.rule == "chain":
            if self.k < 1:
                raise SceneError(f"{where}: chain reach k must be >= 1, got {self.k}", key="bonds")
            check_bonds(where, n * min(self.k, max(n - 1, 0)))
            p = chain_pairs(n, self.k, self.cyclic)
        elif self.rule == "clusters":
            if self.k < 1:
                raise SceneError(f"{where}: clusters size k must be >= 1, got {self.k}")
            if n % self.k:
                raise SceneError(f"{where}: {n} atoms do not make clusters of {self.k}")
            i, k = np.triu_indices(self.k, 1)
            base = np.arange(0, n, self.k)[:, None]
            p = np.stack([(base + i).ravel(), (base + k).ravel()], 1)
        elif self.rule == "within":
            if not self.distance > 0:
                raise SceneError(f"{where}: within distance must be > 0, got {self.distance}", key="bonds")
            p = pairs_within(pos, self.distance, where)
        else:
            try:
                p = np.asarray(self.pairs, dtype=np.int64).reshape(-1, 2)
            except (TypeError, ValueError, OverflowError):
                raise SceneError(f"{where}: pairs must be [i, k] pairs of atom indices below 2**63") from None
            bad = (p < 0) | (p >= n)
            if bad.any():
                row = int(np.argmax(bad.any(axis=1)))
                raise SceneError(
                    f"{where}: pair {row} {p[row].tolist()} names atom {int(p[bad][0])}, "
                    f"but the component has {n} atoms (0..{n - 1})",
                    key="bonds",
                )
            same = p[:, 0] == p[:, 1]
            if same.any():
                raise SceneError(
                    f"{where}: pair {int(np.argmax(same))} binds atom {int(p[same][0, 0])} to itself",
                    key="bonds",
                )
        p = p.astype(np.int64).reshape(-1, 2)
        if self.desired is None:
            return p, None
        r = np.asarray(self.desired, dtype=float)
        if r.ndim == 0:
            return p, np.full(len(p), float(r))
        if self.rule != "pairs" or r.shape != (len(p),):
            raise SceneError(
                f"{where}: desired must be one number, or one per pair of a 'pairs' rule "
                f"({len(p)}), got {len(r)} numbers",
                key="bonds",
            )
        return p, r


def _lex(p: np.ndarray) -> np.ndarray:
    """Pairs ``(B, 2)`` with i < k, unique, in lexicographic order (as ``np.triu_indices``)."""
    if len(p) == 0:
        return np.zeros((0, 2), np.int64)
    p = np.sort(p, axis=1).astype(np.int64)
    n = int(p.max()) + 1
    key = np.sort(p[:, 0] * n + p[:, 1])
    key = key[np.r_[True, key[1:] != key[:-1]]]
    return np.stack([key // n, key % n], 1)


def chain_pairs(n: int, k: int, cyclic: bool = False) -> np.ndarray:
    """``(B, 2)`` pairs ``i < j`` at most ``k`` apart in index (``cyclic``: around a ring of n)."""
    idx = np.arange(n, dtype=np.int64)
    parts = []
    for d in range(1, min(k, n - 1) + 1):
        if cyclic:
            parts.append(np.stack([idx, (idx + d) % n], 1))
        else:
            parts.append(np.stack([idx[: n - d], idx[d:]], 1))
    return _lex(np.vstack(parts)) if parts else np.zeros((0, 2), np.int64)


_HALF = [
    (dx, dy, dz) for dz in (-1, 0, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dz, dy, dx) >= (0, 0, 0)
]


def check_bonds(where: str, b: int) -> None:
    """Refuse ``b`` bonds (24 bytes each, a few times over while built) past the memory available."""
    mem = available_memory()
    if b > MAX_BONDS or (mem is not None and b * 96 > mem):
        raise SceneError(
            f"{where}: {b:,} bonds would need about {b * 96 / 1e9:.3g} GB of memory; previs takes at most "
            f"{MAX_BONDS:,} bonds" + (f" and {mem / 1e9:.3g} GB are available" if mem is not None else "")
        )


def pairs_within(pos: np.ndarray, distance: float, where: str = "within") -> np.ndarray:
    """``(B, 2)`` pairs ``i < k`` with ``0 < |c_k - c_i| < distance``, in lexicographic order.

    A cell list (cells of side ``distance``), so large lattices build in O(N) memory and time; the
    same distance formula as a brute-force check, so both give the same pairs."""
    pos = np.asarray(pos, float)
    n = len(pos)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    c = np.floor((pos - pos.min(axis=0)) / distance).astype(np.int64) + 1
    dims = c.max(axis=0) + 2
    key = (c[:, 2] * dims[1] + c[:, 1]) * dims[0] + c[:, 0]
    order = np.argsort(key, kind="stable")
    cells, starts, counts = np.unique(key[order], return_index=True, return_counts=True)
    candidates = 0
    for dx, dy, dz in _HALF:  # the candidate pairs, counted before any is made
        nk = cells + (dz * dims[1] + dy) * dims[0] + dx
        j = np.minimum(np.searchsorted(cells, nk), len(cells) - 1)
        ok = cells[j] == nk
        candidates += int((counts[ok] * counts[j[ok]]).sum())
    check_bonds(where, candidates // 2)
    out = []
    for dx, dy, dz in _HALF:
        nk = cells + (dz * dims[1] + dy) * dims[0] + dx
        j = np.minimum(np.searchsorted(cells, nk), len(cells) - 1)
        ok = cells[j] == nk
        a, b = np.nonzero(ok)[0], j[ok]
        tot = counts[a] * counts[b]
        if tot.sum() == 0:
            continue
        rep = np.repeat(np.arange(len(a)), tot)
        within_cell = np.arange(int(tot.sum())) - np.repeat(np.cumsum(tot) - tot, tot)
        cb = counts[b][rep]
        i = order[starts[a][rep] + within_cell // cb]
        k = order[starts[b][rep] + within_cell % cb]
        if (dx, dy, dz) == (0, 0, 0):
            keep = i < k
            i, k = i[keep], k[keep]
        i, k = np.minimum(i, k), np.maximum(i, k)
        d = np.linalg.norm(pos[k] - pos[i], axis=1)
        sel = (d > 0) & (d < distance)
        out.append(np.stack([i[sel], k[sel]], 1))
    return _lex(np.vstack(out)) if out else np.zeros((0, 2), np.int64)


def none() -> BondRule:
    """No bonds."""
    return BondRule("none")


def all_pairs(desired: float | None = None) -> BondRule:
    """Every atom bound to every other atom of the component (a rod)."""
    return BondRule("all", desired=desired)


def chain(k: int = 1, *, cyclic: bool = False, desired: float | None = None) -> BondRule:
    """Atoms up to ``k`` apart in index (``cyclic``: around a ring)."""
    return BondRule("chain", k=int(k), cyclic=bool(cyclic), desired=desired)


def within(distance: float = 2.0, *, desired: float | None = None) -> BondRule:
    """Atoms ``0 < d < distance`` apart at round 0 (the paper's planes: ``distance = 2``)."""
    return BondRule("within", distance=float(distance), desired=desired)


def clusters(k: int, *, desired: float | None = None) -> BondRule:
    """Every pair within each run of ``k`` consecutive atoms: the bonds of grains of ``k`` atoms."""
    return BondRule("clusters", k=k, desired=desired)


def stored() -> BondRule:
    """The bonds saved with an ``atoms`` part, with their desired distances (its default)."""
    return BondRule("stored")


def pairs(pairs: Any, desired: Any = None) -> BondRule:
    """An explicit list of local index pairs ``(B, 2)``; ``desired``: one number or ``(B,)``."""
    p = tuple((int(a), int(b)) for a, b in np.asarray(pairs, dtype=np.int64).reshape(-1, 2).tolist())
    if desired is not None and np.ndim(desired) > 0:
        desired = tuple(float(x) for x in np.asarray(desired, dtype=float).ravel())
    elif desired is not None:
        desired = float(desired)
    return BondRule("pairs", pairs=p, desired=desired)


def _rules(bonds: Any) -> tuple[BondRule, ...]:
    """``bonds`` as given by a user: a rule, a rule name, or a list of rules."""
    if bonds is None:
        return ()
    if isinstance(bonds, BondRule):
        return (bonds,)
    if isinstance(bonds, str):
        makers = {"none": none, "all": all_pairs, "chain": chain, "within": within, "stored": stored}
        if bonds not in makers:
            raise SceneError(f"bond rule {bonds!r} is not one of {', '.join(makers)} (or a BondRule)")
        return (makers[bonds](),)
    if isinstance(bonds, Iterable):
        out: list[BondRule] = []
        for b in bonds:
            out.extend(_rules(b))
        return tuple(out)
    raise SceneError(f"bonds must be a rule name, a BondRule or a list of them, got {bonds!r}")


# --------------------------------------------------------------------------------------------
# Components
# --------------------------------------------------------------------------------------------

# The parameters each shape takes, with their defaults (None = required). Kept here so that the
# scene file format and its docs speak the same keys as the builders.
_REGION: dict[str, Any] = {
    "region": "box",
    "size": None,
    "radius": None,
    "length": None,
    "file": None,
    "scale": 1.0,
    "center": (0.0, 0.0, 0.0),
}
SHAPES: dict[str, dict[str, Any]] = {
    "string": {"n": None, "start": (0.0, 0.0, 0.0), "step": (0.0, 0.25, 0.25)},
    "plane": {
        "n": None,
        "spacing": 1.0,
        "center": (0.0, 0.0, 0.0),
        "u": (1.0, 0.0, 0.0),
        "v": (0.0, 1.0, 0.0),
        "up": None,
        "tilt": 0.0,
        "rise": 0.0,
    },
    "ring": {
        "n": None,
        "radius": None,
        "center": (0.0, 0.0, 0.0),
        "u": (1.0, 0.0, 0.0),
        "v": (0.0, 1.0, 0.0),
        "phase": 0.0,
    },
    "ball": {"at": (0.0, 0.0, 0.0)},
    "block": {"n": None, "spacing": 1.0, "center": (0.0, 0.0, 0.0)},
    "points": {"positions": None},
    # Geometry (previs.geometry): filled "solid" (lattice points inside) or as a "shell".
    "mesh": {"file": None, "scale": 1.0, "fill": "solid", "spacing": 1.0, "center": None},
    "box": {"size": None, "fill": "solid", "spacing": 1.0, "center": (0.0, 0.0, 0.0)},
    "sphere": {"radius": None, "fill": "solid", "spacing": 1.0, "center": (0.0, 0.0, 0.0)},
    "cylinder": {"radius": None, "length": None, "fill": "solid", "spacing": 1.0, "center": (0.0, 0.0, 0.0)},
    "capsule": {"radius": None, "length": None, "fill": "solid", "spacing": 1.0, "center": (0.0, 0.0, 0.0)},
    "atoms": {"file": None},  # a part saved by previs.geometry.save_part (previs atomize)
    # Fluids and grains (previs.fluids): a region filled at a denseness or a count.
    "fluid": {**_REGION, "count": None, "denseness": None, "jitter": 0.1, "seed": 0},
    "grains": {**_REGION, "grain": "single", "count": None, "denseness": None, "jitter": 0.0, "seed": 0},
    # Containers of held atoms (previs.fluids).
    "open_box": {"size": None, "center": (0.0, 0.0, 0.0), "spacing": 1.0},
    "cup": {"radius": None, "height": None, "center": (0.0, 0.0, 0.0), "spacing": 1.0},
    "funnel": {"radius": None, "outlet": None, "height": None, "center": (0.0, 0.0, 0.0), "spacing": 1.0},
}
FLUID_SHAPES = ("fluid", "grains")
CONTAINER_SHAPES = ("open_box", "cup", "funnel")
GEOMETRY_SHAPES = ("mesh", "box", "sphere", "cylinder", "capsule")
_REGION_OPTIONAL = ("size", "radius", "length", "file", "count", "denseness")
_OPTIONAL = {
    "plane": ("up",),
    "mesh": ("center",),
    "fluid": _REGION_OPTIONAL,
    "grains": _REGION_OPTIONAL,
}  # parameters whose None is a value, not "required"

_DEFAULT_BONDS = {
    "string": "chain",
    "plane": "within",
    "ring": "chain",
    "ball": "none",
    "block": "within",
    "points": "none",
    "atoms": "stored",
}


def default_bonds(shape: str, params: Mapping[str, Any]) -> Any:
    """A shape's default bond rule. Geometry fills bind each atom to its 26 nearest lattice
    neighbours at any spacing (``within(1.75 spacing)``: face, edge and corner neighbours are 1,
    1.41 and 1.73 spacings away); the others are in ``_DEFAULT_BONDS``."""
    if shape in GEOMETRY_SHAPES:
        return within(1.75 * float(params.get("spacing") or SHAPES[shape]["spacing"]))
    if shape == "grains":
        from .matter import GRAINS

        k = GRAINS.get(str(params.get("grain", "single")), 1)
        return clusters(k) if k > 1 else none()
    if shape in FLUID_SHAPES or shape in CONTAINER_SHAPES:
        return none()
    return _DEFAULT_BONDS[shape]


def _unit(what: str, v: Sequence[float]) -> np.ndarray:
    a = np.asarray(v, float)
    n = float(np.linalg.norm(a))
    if n == 0:
        raise SceneError(f"{what} must not be the zero vector", key=_key_of(what))
    return a / n


def _shape_positions(shape: str, p: Mapping[str, Any], where: str) -> np.ndarray:
    """``(n, 3)`` float64 positions of a shape from its parameters."""
    if shape == "string":
        n = _int(_Key(where, "n"), p["n"], 1)
        check_atoms(where, n, SceneError)  # before allocating
        start = np.array(_vec(_Key(where, "start"), p["start"]))
        step = np.array(_vec(_Key(where, "step"), p["step"]))
        return start + np.arange(n)[:, None] * step
    if shape == "plane":
        nn = p["n"]
        if isinstance(nn, (int, np.integer)) and not isinstance(nn, bool):
            nu = nv = _int(_Key(where, "n"), nn, 1)
        else:
            nu, nv = _pair_int(where, nn)
        check_atoms(where, nu * nv, SceneError)
        su, sv = _pair_num(_Key(where, "spacing"), p["spacing"])
        if su <= 0 or sv <= 0:
            raise SceneError(f"{where}: spacing must be > 0, got {p['spacing']!r}", key="spacing")
        u = _unit(_Key(where, "u"), _vec(_Key(where, "u"), p["u"]))
        v = _unit(_Key(where, "v"), _vec(_Key(where, "v"), p["v"]))
        if abs(float(u @ v)) > 1e-12:
            raise SceneError(f"{where}: u and v must be perpendicular, got u.v = {float(u @ v):.3g}", key="u")
        up = (
            np.cross(u, v)
            if p.get("up") is None
            else _unit(_Key(where, "up"), _vec(_Key(where, "up"), p["up"]))
        )
        tilt, rise = _num(_Key(where, "tilt"), p["tilt"]), _num(_Key(where, "rise"), p["rise"])
        if tilt and rise:
            raise SceneError(f"{where}: give tilt (degrees) or rise (per step along u), not both", key="tilt")
        if tilt:
            rise = su * math.tan(math.radians(tilt))
        center = np.array(_vec(_Key(where, "center"), p["center"]))
        iu = np.arange(nu) - (nu - 1) / 2
        iv = np.arange(nv) - (nv - 1) / 2
        a, b = np.meshgrid(iu, iv)  # index = nu * j + i: u fastest, the paper's 25 y + x
        step_u = su * u + rise * up
        return center + a.ravel()[:, None] * step_u + b.ravel()[:, None] * (sv * v)
    if shape == "ring":
        n = _int(_Key(where, "n"), p["n"], 1)
        check_atoms(where, n, SceneError)
        r = _num(_Key(where, "radius"), p["radius"])
        u = _unit(_Key(where, "u"), _vec(_Key(where, "u"), p["u"]))
        v = _unit(_Key(where, "v"), _vec(_Key(where, "v"), p["v"]))
        center = np.array(_vec(_Key(where, "center"), p["center"]))
        th = math.radians(_num(_Key(where, "phase"), p["phase"])) + np.arange(n) * (2 * math.pi / n)
        return center + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    if shape == "ball":
        return np.array([_vec(_Key(where, "at"), p["at"])])
    if shape == "block":
        nn = p["n"]
        if isinstance(nn, (int, np.integer)) and not isinstance(nn, bool):
            nn = (nn, nn, nn)
        try:
            nx, ny, nz = (_int(_Key(where, "n"), x, 1) for x in nn)
        except (TypeError, ValueError):
            raise SceneError(
                f"{where}: n must be an integer or 3 integers, got {p['n']!r}", key="n"
            ) from None
        check_atoms(where, nx * ny * nz, SceneError)
        sp = p["spacing"]
        s = np.array(
            _vec(_Key(where, "spacing"), sp) if np.ndim(sp) else (_num(_Key(where, "spacing"), sp),) * 3
        )
        if (s <= 0).any():  # 0 would put every atom at one point; a negative spacing only mirrors
            raise SceneError(f"{where}: spacing must be > 0, got {sp!r}", key="spacing")
        center = np.array(_vec(_Key(where, "center"), p["center"]))
        z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        grid = np.stack([x.ravel(), y.ravel(), z.ravel()], 1).astype(float)  # x fastest
        return center + (grid - (np.array([nx, ny, nz]) - 1) / 2) * s
    if shape == "points":
        try:
            a = np.asarray(p["positions"], dtype=float)
        except (TypeError, ValueError):
            raise SceneError(f"{where}: positions must be a list of [x, y, z]", key="positions") from None
        if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
            raise SceneError(
                f"{where}: positions must be a non-empty list of [x, y, z], got shape {a.shape}",
                key="positions",
            )
        if not np.isfinite(a).all():
            raise SceneError(f"{where}: positions must be finite", key="positions")
        return np.ascontiguousarray(a)
    if shape in GEOMETRY_SHAPES or shape == "atoms":
        return geometry_fill(shape, p, where).positions
    if shape in FLUID_SHAPES or shape in CONTAINER_SHAPES:
        from . import matter as fluids  # the fills of previs.fluids's shapes

        region = {
            k: p[k] for k in ("size", "radius", "length", "file", "scale", "center") if p.get(k) is not None
        }
        if shape == "fluid":
            return fluids.fluid_positions(str(p["region"]), region, count=p["count"],
                                          denseness=p["denseness"], jitter=p["jitter"],
                                          seed=int(p["seed"]), where=where)  # fmt: skip
        if shape == "grains":
            return fluids.grain_positions(str(p["region"]), region, str(p["grain"]),
                                          count=p["count"], denseness=p["denseness"], jitter=p["jitter"],
                                          seed=int(p["seed"]), where=where)  # fmt: skip
        return fluids.container_positions(shape, p, where)
    raise SceneError(f"{where}: unknown shape {shape!r} (shapes: {', '.join(SHAPES)})")


def geometry_fill(shape: str, p: Mapping[str, Any], where: str) -> G.Fill:
    """The atomized geometry of a ``mesh``, primitive or ``atoms`` component, placed at its
    ``center`` (a mesh without one keeps its own coordinates, times ``scale``)."""
    if shape == "atoms":
        pos, _, _, info = G.cached_part(str(p["file"]), where)
        num = {k: float(info.get(k, math.nan)) for k in ("spacing", "volume", "atoms_volume")}
        return G.Fill(pos, str(info.get("fill", "solid")), num["spacing"], num["volume"], num["atoms_volume"])
    if shape == "mesh":
        f = G.cached_mesh_fill(str(p["file"]), p["scale"], p["spacing"], p["fill"], where)
    else:
        f = G.fill_primitive(shape, dict(p), p["spacing"], p["fill"], where=where)
    center = p.get("center")
    if center is None:
        return f
    c = np.array(_vec(f"{where}: center", center))
    if shape == "mesh":  # the mesh's bounding-box centre goes to ``center``
        lo, hi = f.positions.min(0), f.positions.max(0)
        c = c - (lo + hi) / 2
    return G.Fill(f.positions + c, f.fill, f.spacing, f.volume, f.atoms_volume)


def source_mesh(c: Component) -> Any:
    """A geometry component's source shape as a trimesh mesh where its atoms are (its file's mesh
    scaled, centred, turned and moved as the atoms were; a primitive's mesh), or None."""
    if c.shape not in GEOMETRY_SHAPES:
        return None
    p = c.params
    if c.shape == "mesh":
        m = G.load_mesh(str(p["file"]), c.where)
        m.apply_scale(G._scale(p["scale"], c.where))
    else:
        size = G._primitive_size(c.shape, dict(p), c.where)
        m = G.primitive_mesh(c.shape, size)
    raw = geometry_fill(
        c.shape, {**p, "center": None} if c.shape == "mesh" else {**p, "center": (0, 0, 0)}, c.where
    )
    placed = geometry_fill(c.shape, p, c.where)
    m.apply_translation(placed.positions[0] - raw.positions[0])  # the fill's own shift (center)
    if c.rotate is not None:
        cen = placed.positions.mean(axis=0)
        R = np.eye(4)
        R[:3, :3] = _rotation(*c.rotate)
        m.apply_translation(-cen)
        m.apply_transform(R)
        m.apply_translation(cen)
    m.apply_translation(np.asarray(c.offset, float))
    return m


def fill_summary(c: Component) -> str:
    """One line on a geometry component's fill: fill, spacing, the atoms' volume against the
    shape's (``""`` for the other shapes)."""
    if c.shape not in GEOMETRY_SHAPES and c.shape != "atoms":
        return ""
    f = geometry_fill(c.shape, c.params, c.where)
    out = f"{f.fill}, spacing {f.spacing:g}"
    if f.fill == "solid" and f.volume > 0:
        out += f"; atoms' volume {f.atoms_volume:.4g} vs the shape's {f.volume:.4g} ({f.volume_error:+.1%})"
    elif f.fill == "shell":
        out += "; a shell: no volume"
    return out


def _pair_int(where: str, v: Any) -> tuple[int, int]:
    try:
        a, b = v
    except (TypeError, ValueError):
        raise SceneError(f"{where}: n must be an integer or 2 integers, got {v!r}", key="n") from None
    return _int(_Key(where, "n"), a, 1), _int(_Key(where, "n"), b, 1)


def _pair_num(what: str, v: Any) -> tuple[float, float]:
    if np.ndim(v) == 0:
        s = _num(what, v)
        return s, s
    a = _vec(what, v, 2)
    return a[0], a[1]


def _rotation(axis: Sequence[float], degrees: float) -> np.ndarray:
    """(3, 3) rotation by ``degrees`` about ``axis`` (right hand)."""
    k = _unit("rotate axis", axis)
    t = math.radians(degrees)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * (K @ K)


@dataclass
class Component:
    """A named set of atoms with its bond rules and forces.

    ``shape`` and ``params`` say where its atoms are (see :data:`SHAPES`); ``rotate`` =
    ``(axis (3,), degrees)`` turns the shape about its centroid, then ``offset`` (3,) moves it.

    Forces and rules, all per component: ``bonds`` (rules, their union), ``velocity`` ((3,) for
    every atom or (n, 3)), ``damping`` (m in [0, 1], one or (n,)), ``gravity`` ((3,) impulse per
    round on every atom), ``held`` (True: every atom; or local indices), ``self_collide`` (atoms of
    this component collide iff their indices differ by at least this gap; None: never).
    """

    name: str
    shape: str
    params: dict[str, Any]
    bonds: tuple[BondRule, ...] = ()
    velocity: Any = (0.0, 0.0, 0.0)
    damping: Any = 0.0
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    held: bool | tuple[int, ...] = False
    self_collide: int | None = None
    rotate: tuple[tuple[float, float, float], float] | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise SceneError(
                f"component name {self.name!r} must start with an ASCII letter or _ and hold only ASCII "
                "letters, digits, _ and -"
            )
        where = f"component {self.name!r}"
        if self.shape not in SHAPES:
            raise SceneError(f"{where}: unknown shape {self.shape!r} (shapes: {', '.join(SHAPES)})")
        unknown = set(self.params) - set(SHAPES[self.shape])
        if unknown:
            bad = sorted(unknown)[0]
            raise SceneError(f"{where}: shape {self.shape!r} takes no parameter {bad!r}", key=bad)
        full = dict(SHAPES[self.shape])
        full.update(self.params)
        missing = [k for k, v in full.items() if v is None and k not in _OPTIONAL.get(self.shape, ("up",))]
        if missing:
            raise SceneError(f"{where}: shape {self.shape!r} needs {missing[0]!r}")
        self.params = full
        self.bonds = _rules(self.bonds)
        self.gravity = _vec3(_Key(where, "gravity"), self.gravity)
        self.offset = _vec3(_Key(where, "offset"), self.offset)
        if self.rotate is not None:
            try:
                axis, deg = self.rotate
            except (TypeError, ValueError):
                raise SceneError(
                    f"{where}: rotate must be (axis, degrees), got {self.rotate!r}", key="rotate"
                ) from None
            self.rotate = (
                _vec3(_Key(where, "rotate", "rotate axis"), axis),
                _num(_Key(where, "rotate", "rotate degrees"), deg),
            )
            _unit(_Key(where, "rotate", "rotate axis"), self.rotate[0])
        if self.self_collide is not None:
            self.self_collide = _int(_Key(where, "self_collide"), self.self_collide, 1)
        if not isinstance(self.held, bool):
            try:
                held = np.asarray(self.held).ravel().tolist()
            except (TypeError, ValueError, OverflowError):
                raise SceneError(
                    f"{where}: held must be true, false or a list of atom indices", key="held"
                ) from None
            self.held = tuple(_int(_Key(where, "held", "held atom"), i) for i in held)
        self._pos: np.ndarray | None = None
        self._pos_key = ""
        self._bonds_cache: tuple[str, tuple[np.ndarray, np.ndarray | None]] | None = None
        self.positions()  # a bad shape fails here, naming the component

    @property
    def where(self) -> str:
        return f"component {self.name!r}"

    def positions(self) -> np.ndarray:
        """``(n, 3)`` float64 positions of its atoms at round 0 (a copy)."""
        key = repr((self.shape, self.params, self.rotate, self.offset))
        if self._pos is None or key != self._pos_key:  # fields may be edited after construction
            self._pos_key = key
            p = _shape_positions(self.shape, self.params, self.where)
            if self.rotate is not None:
                c = p.mean(axis=0)
                p = c + (p - c) @ _rotation(*self.rotate).T
            self._pos = p + np.asarray(self.offset)
        return self._pos.copy()

    @property
    def n(self) -> int:
        """Number of atoms."""
        return len(self.positions())

    def local_bonds(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Union of its bond rules: ``(B, 2)`` local pairs ``i < k`` and ``(B,)`` desired distances
        (NaN where the initial distance applies), or None when every bond uses its initial distance.
        A pair named by two rules is kept once, with the first rule's desired distance. Kept for
        the same shape, placement and rules (a scene's components are built several times)."""
        key = repr((self.shape, self.params, self.rotate, self.offset, self.bonds))
        cached = self._bonds_cache
        if cached is None or cached[0] != key:
            cached = self._bonds_cache = (key, self._local_bonds())
        p, r = cached[1]
        return p.copy(), None if r is None else r.copy()

    def _local_bonds(self) -> tuple[np.ndarray, np.ndarray | None]:
        pos = self.positions()
        ps, rs, any_r = [], [], False
        for j, rule in enumerate(self.bonds):
            if rule.rule == "stored" and self.shape == "atoms":
                _, p, r, _ = G.cached_part(str(self.params["file"]), self.where)
                d = rule.desired
                if d is not None:  # one number sets every stored bond; a tuple (ndim 1) gives None
                    r = np.full(len(p), float(d)) if not isinstance(d, tuple) and np.ndim(d) == 0 else None
            else:
                p, r = rule.local_pairs(pos, f"{self.where} bond rule {j} ({rule.rule})")
            p = np.sort(p, axis=1)
            ps.append(p)
            any_r |= r is not None
            rs.append(np.full(len(p), np.nan) if r is None else r)
        if not ps:
            return np.zeros((0, 2), np.int64), None
        p = np.vstack(ps)
        r = np.concatenate(rs)
        if len(ps) > 1:  # one rule gives unique pairs; a union keeps each pair's first
            key = p[:, 0] * (len(pos) + 1) + p[:, 1]
            order = np.argsort(key, kind="stable")
            ks = key[order]
            first = np.sort(order[np.r_[True, ks[1:] != ks[:-1]]])
            p, r = p[first], r[first]
        return p, (r if any_r else None)

    def copy(self, **changes: Any) -> Component:
        """A copy with some fields changed (``name=``, ``velocity=``, ...)."""
        c = copy.copy(self)
        c.params = dict(self.params)
        for k, v in changes.items():
            if not hasattr(c, k) or k.startswith("_"):
                raise SceneError(f"{self.where}: no field {k!r} to change")
            setattr(c, k, v)
        c.__post_init__()
        return c


def _component(
    name: str,
    shape: str,
    params: dict[str, Any],
    bonds: Any,
    **kw: Any,
) -> Component:
    if bonds is None:
        bonds = default_bonds(shape, params)
    return Component(name, shape, params, bonds=bonds, **kw)


def string(name: str, n: int, start: Any = (0, 0, 0), step: Any = (0, 0.25, 0.25), *, bonds: Any = "chain",
           **kw: Any) -> Component:  # fmt: skip
    """A string of ``n`` atoms: atom i at ``start + i * step`` (the paper's strings: 70 atoms,
    step (0, 0.25, 0.25), so five neighbours overlap). ``bonds``: ``"all"`` makes a rod,
    ``"chain"`` (``chain(1)``) a thread. Other keywords: see :class:`Component`."""
    return _component(name, "string", {"n": n, "start": start, "step": step}, bonds, **kw)


def rod(name: str, n: int, start: Any = (0, 0, 0), step: Any = (0, 0.25, 0.25), **kw: Any) -> Component:
    """A rigid string: every atom bound to every other (the paper's rod)."""
    return string(name, n, start, step, bonds="all", **kw)


def thread(name: str, n: int, start: Any = (0, 0, 0), step: Any = (0, 0.25, 0.25), **kw: Any) -> Component:
    """A limp string: each atom bound to its index neighbours (the paper's thread)."""
    return string(name, n, start, step, bonds="chain", **kw)


def plane(
    name: str,
    n: int | tuple[int, int],
    spacing: float | tuple[float, float] = 1.0,
    center: Any = (0, 0, 0),
    *,
    u: Any = (1, 0, 0),
    v: Any = (0, 1, 0),
    up: Any = None,
    tilt: float = 0.0,
    rise: float = 0.0,
    bonds: Any = "within",
    **kw: Any,
) -> Component:
    """A grid of ``nu x nv`` atoms centred on ``center``, atom ``(i, j)`` at index ``nu * j + i``.

    Rows run along the unit vector ``u`` with step ``spacing[0]`` and columns along ``v`` (which
    must be perpendicular to u) with step ``spacing[1]``. The plane tilts about ``v``: each step along
    u rises ``rise`` along ``up`` (default ``u x v``), or give ``tilt`` in degrees (rise = spacing
    x tan(tilt)). Default bonds: ``within(2)``, the paper's elastic surface.
    """
    params = {
        "n": n,
        "spacing": spacing,
        "center": center,
        "u": u,
        "v": v,
        "up": up,
        "tilt": tilt,
        "rise": rise,
    }
    return _component(name, "plane", params, bonds, **kw)


def ring(name: str, n: int, radius: float, center: Any = (0, 0, 0), *, u: Any = (1, 0, 0), v: Any = (0, 1, 0),
         phase: float = 0.0, bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """``n`` atoms on a circle: atom i at ``center + radius (cos t u + sin t v)``,
    ``t = phase + 2 pi i / n`` (phase in degrees). Default bonds: ``chain(1, cyclic=True)``; the
    paper's inelastic ring is ``chain(9, cyclic=True)``, its elastic ring ``chain(4, cyclic=True)``."""
    if bonds is None:
        bonds = chain(1, cyclic=True)
    params = {"n": n, "radius": radius, "center": center, "u": u, "v": v, "phase": phase}
    return _component(name, "ring", params, bonds, **kw)


def ball(name: str, at: Any = (0, 0, 0), **kw: Any) -> Component:
    """A single atom at ``at`` (the paper's balls)."""
    kw.setdefault("bonds", "none")
    return _component(name, "ball", {"at": at}, kw.pop("bonds"), **kw)


def block(name: str, n: int | tuple[int, int, int], spacing: float | tuple[float, float, float] = 1.0,
          center: Any = (0, 0, 0), *, bonds: Any = "within", **kw: Any) -> Component:  # fmt: skip
    """A 3-D lattice of ``nx x ny x nz`` atoms centred on ``center``, index ``(z ny + y) nx + x``.
    Default bonds: ``within(2)`` (with spacing 1: the 26 nearest neighbours)."""
    return _component(name, "block", {"n": n, "spacing": spacing, "center": center}, bonds, **kw)


def points(name: str, positions: Any, *, bonds: Any = "none", **kw: Any) -> Component:
    """Any point set: ``positions`` (n, 3), in the order given."""
    a = np.asarray(positions, dtype=float)
    return _component(name, "points", {"positions": a.tolist() if a.ndim == 2 else positions}, bonds, **kw)


def mesh(name: str, file: str, *, scale: Any = 1.0, fill: str = "solid", spacing: float = 1.0,
         center: Any = None, bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """A mesh file (STL, OBJ, PLY, glTF/GLB, ...) filled with atoms: its coordinates times
    ``scale`` (atom radii per mesh unit), its bounding box centred on ``center`` if given.
    ``fill``: ``"solid"`` (lattice points of ``spacing`` inside) or ``"shell"``. Default bonds:
    the 26 nearest lattice neighbours. See :mod:`previs.geometry`."""
    params = {"file": str(file), "scale": scale, "fill": fill, "spacing": spacing, "center": center}
    return _component(name, "mesh", params, bonds, **kw)


def box(name: str, size: Any, *, center: Any = (0, 0, 0), fill: str = "solid", spacing: float = 1.0,
        bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """A box of edge lengths ``size`` (3,) filled with atoms at ``spacing`` (see :func:`mesh`)."""
    return _component(
        name, "box", {"size": size, "center": center, "fill": fill, "spacing": spacing}, bonds, **kw
    )


def sphere(name: str, radius: float, *, center: Any = (0, 0, 0), fill: str = "solid", spacing: float = 1.0,
           bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """A sphere of ``radius`` filled with atoms (a soft ball; see :func:`mesh`)."""
    params = {"radius": radius, "center": center, "fill": fill, "spacing": spacing}
    return _component(name, "sphere", params, bonds, **kw)


def cylinder(name: str, radius: float, length: float, *, center: Any = (0, 0, 0), fill: str = "solid",
             spacing: float = 1.0, bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """A cylinder along z (turn it with ``rotate``) filled with atoms (see :func:`mesh`)."""
    params = {"radius": radius, "length": length, "center": center, "fill": fill, "spacing": spacing}
    return _component(name, "cylinder", params, bonds, **kw)


def capsule(name: str, radius: float, length: float, *, center: Any = (0, 0, 0), fill: str = "solid",
            spacing: float = 1.0, bonds: Any = None, **kw: Any) -> Component:  # fmt: skip
    """A capsule along z: a cylinder of ``length`` with hemispherical caps (see :func:`mesh`)."""
    params = {"radius": radius, "length": length, "center": center, "fill": fill, "spacing": spacing}
    return _component(name, "capsule", params, bonds, **kw)


def atoms(name: str, file: str, *, bonds: Any = None, **kw: Any) -> Component:
    """A part saved by :func:`previs.geometry.save_part` (``previs atomize``): its atoms and, by
    default, its stored bonds."""
    return _component(name, "atoms", {"file": str(file)}, bonds, **kw)


# --------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Glue:
    """Bonds between two components ``a`` and ``b``: explicit ``pairs`` ``(B, 2)`` of (atom of a,
    atom of b), or every pair closer than ``within`` at round 0. ``desired``: None (initial
    distances), one number, or one per pair."""

    a: str
    b: str
    pairs: tuple[tuple[int, int], ...] = ()
    within: float | None = None
    desired: float | tuple[float, ...] | None = None

    @property
    def where(self) -> str:
        return f"glue {self.a!r}-{self.b!r}"


@dataclass
class Built:
    """What :meth:`Scene.build` returns: the model and the names of its atoms.

    ``names`` maps each component's name to its atoms' indices ``(k,)`` int64 (contiguous, in the
    order the components were added). Unpacks as ``model, names = scene.build()``.
    """

    model: Model
    names: dict[str, np.ndarray]

    def __iter__(self):
        return iter((self.model, self.names))

    def component_of(self, atom: int) -> tuple[str, int]:
        """``(component name, local index)`` of a global atom index."""
        for name, idx in self.names.items():
            if len(idx) and idx[0] <= atom <= idx[-1]:
                return name, int(atom - idx[0])
        raise SceneError(f"atom {atom} is in no component")


@dataclass
class Scene:
    """Named components, the rules between them, ``tau`` and how long to run.

    ``record_every``: rounds between trajectory frames (``previs run``). ``extras``: tables of a
    scene file that other parts of previs own: ``extras["controller"]`` is a list of
    :class:`previs.control.scenetable.ControllerSpec`, each attached by :meth:`simulation`.
    """

    tau: float = 0.01
    rounds: int = 1000
    name: str = ""
    description: str = ""
    record_every: int = 10
    components: dict[str, Component] = field(default_factory=dict)
    collisions: list[tuple[str, str]] = field(default_factory=list)
    friction: dict[tuple[str, str], float] = field(default_factory=dict)
    glue_rules: list[Glue] = field(default_factory=list)
    check_stability: bool = True
    extras: dict[str, Any] = field(default_factory=dict)
    robots: list[Any] = field(default_factory=list)  # previs.urdf.Robot: made the components they name
    nozzles: list[Any] = field(default_factory=list)  # previs.fluids.Nozzle: release hooks
    # what else joins a simulation of it: objects with ``attach(sim)`` (the [[joint]] and
    # [[motor]] tables' previs.control.scenekeys.Tables), attached first
    attachments: list[Any] = field(default_factory=list)
    units: Any = None  # previs.units.Units: what atom units stand for (a scene file's [units])

    # ---- editing ---------------------------------------------------------------------------

    def copy(self) -> Scene:
        """A deep copy, to vary a parameter without touching this scene."""
        return copy.deepcopy(self)

    def add(self, *components: Component) -> Scene:
        """Add components (names must be new). Returns the scene, for chaining."""
        for c in components:
            if not isinstance(c, Component):
                raise SceneError(f"add takes components, got {type(c).__name__}")
            if c.name in self.components:
                raise SceneError(f"component {c.name!r} is already in the scene; use replace() to swap it")
            self.components[c.name] = c
        return self

    def replace(self, component: Component) -> Scene:
        """Put ``component`` in the place of the one of the same name; every rule naming it stays."""
        if component.name not in self.components:
            known = ", ".join(self.components) or "none"
            raise SceneError(f"no component named {component.name!r} to replace (components: {known})")
        self.components[component.name] = component
        return self

    def remove(self, name: str) -> Scene:
        """Remove a component and every rule that names it."""
        self._need(name, "remove")
        del self.components[name]
        self.collisions = [p for p in self.collisions if name not in p]
        self.friction = {p: mu for p, mu in self.friction.items() if name not in p}
        self.glue_rules = [g for g in self.glue_rules if name not in (g.a, g.b)]
        return self

    def __getitem__(self, name: str) -> Component:
        self._need(name, "look up")
        return self.components[name]

    def __contains__(self, name: object) -> bool:
        return name in self.components

    def collide(self, a: str, b: str | None = None, *, friction: float | None = None) -> Scene:
        """Atoms of ``a`` may collide with atoms of ``b``; ``collide(a)`` or ``collide(a, a)``: all
        atoms of ``a`` with each other (a component's ``self_collide`` gap is the finer rule).
        ``friction``: Coulomb's coefficient ``mu >= 0`` between them (docs/grasping.md; default
        none, the paper's model)."""
        b = a if b is None else b
        for x in (a, b):
            if not isinstance(x, str):
                raise SceneError(f"collide takes component names, got {x!r}")
        pair = (a, b)
        if pair[::-1] in self.collisions:
            pair = pair[::-1]
        elif pair not in self.collisions:
            self.collisions.append(pair)
        if friction is not None:
            try:
                mu = float(friction)
            except (TypeError, ValueError):
                mu = math.nan
            if not (math.isfinite(mu) and mu >= 0):
                raise SceneError(
                    f"collide {a!r}-{b!r}: friction must be a finite number >= 0, got {friction!r}"
                )
            self.friction[pair] = mu
        return self

    def collide_all(self) -> Scene:
        """Every pair of distinct components may collide."""
        names = list(self.components)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                self.collide(a, b)
        return self

    def glue(
        self, a: str, b: str, pairs: Any = None, *, within: float | None = None, desired: Any = None
    ) -> Scene:
        """Bind atoms of ``a`` to atoms of ``b``: ``pairs`` ``(B, 2)`` of (local atom of a, local
        atom of b), or every pair closer than ``within`` at round 0."""
        if (pairs is None) == (within is None):
            raise SceneError(f"glue {a!r}-{b!r} needs pairs or within, exactly one of them")
        p: tuple[tuple[int, int], ...] = ()
        if pairs is not None:
            try:
                arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            except (TypeError, ValueError):
                raise SceneError(f"glue {a!r}-{b!r}: pairs must be a list of [i, k]") from None
            p = tuple((int(x), int(y)) for x, y in arr.tolist())
        if desired is not None:
            desired = float(desired) if np.ndim(desired) == 0 else tuple(float(x) for x in np.ravel(desired))
        self.glue_rules.append(Glue(a, b, p, None if within is None else float(within), desired))
        return self

    def _need(self, name: str, what: str) -> None:
        if name not in self.components:
            known = ", ".join(self.components) or "none"
            raise SceneError(f"{what}: no component named {name!r} (components: {known})")

    # ---- building --------------------------------------------------------------------------

    def problems(self) -> list[tuple[str, str]]:
        """Rule-level problems found without building: ``[(where, message)]``."""
        out = []
        if not self.components:
            out.append(("scene", "the scene has no components"))
        for a, b in self.collisions:
            for x in (a, b):
                if x not in self.components:
                    known = ", ".join(self.components) or "none"
                    out.append((f"collide {a!r}-{b!r}", f"no component named {x!r} (components: {known})"))
        for g in self.glue_rules:
            for x in (g.a, g.b):
                if x not in self.components:
                    known = ", ".join(self.components) or "none"
                    out.append((g.where, f"no component named {x!r} (components: {known})"))
        return out

    def build(self, *, check_stability: bool | None = None) -> Built:
        """The :class:`previs.Model` of this scene and the name -> atom-indices mapping.

        Raises :class:`SceneError` naming the component or rule, or the engine's
        :class:`ModelError` / :class:`StabilityError` with its atoms named by component.
        """
        probs = self.problems()
        if probs:
            where, msg = probs[0]
            raise SceneError(f"{where}: {msg}")
        tau = _num("tau", self.tau)
        names: dict[str, np.ndarray] = {}
        pos, vel, damping, gravity, held, groups = [], [], [], [], [], []
        bonds, desired = [], []
        gaps: dict[int, int] = {}
        start = 0
        for g, c in enumerate(self.components.values()):
            p = c.positions()
            n = len(p)
            names[c.name] = np.arange(start, start + n, dtype=np.int64)
            pos.append(p)
            vel.append(_per_atom_vec(_Key(c.where, "velocity"), c.velocity, n))
            damping.append(_per_atom_num(_Key(c.where, "damping"), c.damping, n))
            gravity.append(np.tile(np.asarray(c.gravity, float), (n, 1)))
            h = np.zeros(n, bool)
            if c.held is True:
                h[:] = True
            elif c.held:
                far = [i for i in c.held if i >= n]  # Python ints: past 64 bits too
                if far:
                    raise SceneError(
                        f"{c.where}: held names atom {far[0]}, but it has {n} atoms (0..{n - 1})",
                        components=[c.name],
                        key="held",
                    )
                idx = np.asarray(c.held, np.int64)
                h[idx] = True
            held.append(h)
            groups.append(np.full(n, g, np.int64))
            b, r = c.local_bonds()
            bonds.append(b + start)
            desired.append(np.full(len(b), np.nan) if r is None else r)
            if c.self_collide is not None:
                gaps[g] = c.self_collide
            start += n
        index = {name: g for g, name in enumerate(self.components)}
        allp = np.vstack(pos)
        for gl in self.glue_rules:
            b, r = self._glue_pairs(gl, names, allp)
            bonds.append(b)
            desired.append(r)
        collide = []
        friction = [(index[a], index[b], mu) for (a, b), mu in self.friction.items()]
        for ca, cb in self.collisions:
            ga, gb = index[ca], index[cb]
            if ga == gb:
                if gaps.get(ga, 1) != 1:  # self_collide = 1 is the same rule (a fluid's default)
                    raise SceneError(
                        f"component {ca!r} has self_collide = {gaps[ga]} and a collide rule naming it twice; "
                        "give one of them",
                        components=[ca],
                        key="self_collide",
                    )
                gaps[ga] = 1
            else:
                collide.append((ga, gb))
        b = np.vstack(bonds) if bonds else np.zeros((0, 2), np.int64)
        r = np.concatenate(desired) if desired else np.zeros(0)
        if len(b):
            nan = np.isnan(r)
            if nan.any():
                d = np.linalg.norm(allp[b[nan, 1]] - allp[b[nan, 0]], axis=1)
                r = r.copy()
                r[nan] = d
        stab = self.check_stability if check_stability is None else check_stability
        built_names = names
        try:
            model = Model(
                allp,
                tau=tau,
                velocities=np.vstack(vel),
                bonds=b,
                desired=r,
                groups=np.concatenate(groups),
                n_groups=len(self.components),
                collide=collide,
                self_collide=gaps,
                damping=np.concatenate(damping),
                gravity=np.vstack(gravity),
                held=np.concatenate(held),
                check_stability=bool(stab),
                friction=friction,
            )
        except ModelError as e:
            raise _name_atoms(e, built_names, list(self.components)) from None
        return Built(model, names)

    def _glue_pairs(
        self, gl: Glue, names: Mapping[str, np.ndarray], pos: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        ia, ib = names[gl.a], names[gl.b]
        if gl.within is not None:
            if gl.a == gl.b:
                p = pairs_within(pos[ia], gl.within)
            else:  # pairs of the two together that join one atom of a to one of b
                q = pairs_within(np.vstack([pos[ia], pos[ib]]), gl.within)
                q = q[(q[:, 0] < len(ia)) & (q[:, 1] >= len(ia))]
                p = np.stack([q[:, 0], q[:, 1] - len(ia)], 1)
        else:
            p = np.asarray(gl.pairs, np.int64).reshape(-1, 2)
            for col, (name, idx) in enumerate(((gl.a, ia), (gl.b, ib))):
                bad = (p[:, col] < 0) | (p[:, col] >= len(idx))
                if bad.any():
                    row = int(np.argmax(bad))
                    raise SceneError(
                        f"{gl.where}: pair {row} names atom {int(p[row, col])} of {name!r}, "
                        f"which has {len(idx)} atoms (0..{len(idx) - 1})",
                        components=[gl.a, gl.b],
                    )
        g = np.stack([ia[p[:, 0]], ib[p[:, 1]]], 1) if len(p) else np.zeros((0, 2), np.int64)
        g = np.sort(g, axis=1)
        if gl.desired is None:
            r = np.full(len(g), np.nan)
        elif (d := np.asarray(gl.desired, float)).ndim == 0:
            r = np.full(len(g), float(d))
        else:
            r = d
            if r.shape != (len(g),):
                raise SceneError(
                    f"{gl.where}: desired has {len(r)} numbers for {len(g)} pairs", components=[gl.a, gl.b]
                )
        return g, r

    def simulation(self, threads: int | None = None) -> Simulation:
        """A :class:`previs.Simulation` of this scene at round 0, its component names set."""
        built = self.build()
        sim = Simulation(World(built.model, threads=threads), built.names)
        self.attach(sim)
        return sim

    def attach(self, sim: Simulation) -> None:
        """Attach what acts in this scene to ``sim``: its attachments (joints and motors), its
        robots' joints, its ``[[controller]]`` entries, then its nozzles. Each attaches itself,
        so this module imports none of them (they sit above it)."""
        for a in self.attachments:
            a.attach(sim)
        for rb in self.robots:
            rb.attach(sim, self)
        for spec in self.extras.get("controller") or []:  # [[controller]]: previs.control.scenetable
            spec.attach(sim)
        for nz in self.nozzles:
            nz.attach(sim, self.tau)

    def __repr__(self) -> str:
        comps = ", ".join(f"{n}:{c.shape}" for n, c in self.components.items())
        return f"Scene({self.name or 'unnamed'}: {comps}; tau={self.tau}, rounds={self.rounds})"


def _per_atom_vec(what: str, value: Any, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape == (3,):
        return np.tile(a, (n, 1))
    if a.shape == (n, 3):
        return a.copy()
    raise SceneError(
        f"{what} must be [x, y, z] or one [x, y, z] per atom ({n}), got shape {a.shape}", key=_key_of(what)
    )


def _per_atom_num(what: str, value: Any, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape == (n,):
        return a.copy()
    raise SceneError(f"{what} must be a number or one per atom ({n}), got shape {a.shape}", key=_key_of(what))


def _name_atoms(e: ModelError, names: Mapping[str, np.ndarray], order: list[str]) -> ModelError:
    """The engine's error with its atoms and component named by the scene (from the error's
    ``atoms`` and ``component``): "(that is 'rod' atom 3)" ends the message, and ``components``
    lists the components concerned."""
    said: list[str] = []
    comps: list[str] = []
    for i in e.atoms:
        for name, idx in names.items():
            if len(idx) and idx[0] <= i <= idx[-1]:
                said.append(f"{name!r} atom {i - int(idx[0])}")
                comps += [] if name in comps else [name]
    for c in (e.component, getattr(e, "other_component", None)):  # a friction rule names two
        if c is not None and 0 <= c < len(order):
            said.append(f"component {order[c]!r}")
            comps += [] if order[c] in comps else [order[c]]
    new = type(e)(f"{e} (that is {', '.join(said)})" if said else str(e))
    new.__dict__.update(vars(e))
    new.components = comps
    return new
