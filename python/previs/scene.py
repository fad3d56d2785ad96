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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import geometry as G
from .bonds import (  # re-exported: scene's users name the rules through it
    _NAME,
    BOND_RULES,
    BondRule,
    _int,
    _Key,
    _key_of,
    _num,
    _rules,
    _vec3,
    all_pairs,
    chain,
    chain_pairs,
    clusters,
    none,
    pairs,
    pairs_within,
    stored,
    within,
)
from .errors import ModelError, SceneError
from .model import Model, World
from .shapes import (  # re-exported: scene's users name shapes through it
    _OPTIONAL,
    CONTAINER_SHAPES,
    FLUID_SHAPES,
    GEOMETRY_SHAPES,
    SHAPES,
    _rotation,
    _shape_positions,
    _unit,
    default_bonds,
    fill_summary,
    geometry_fill,
    source_mesh,
)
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
    "FLUID_SHAPES",
    "CONTAINER_SHAPES",
    "geometry_fill",
    "source_mesh",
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
