"""The shapes of components: the parameters each takes (:data:`SHAPES`), where their atoms are
(:func:`shape_positions`), their default bond rules, and the geometry of the mesh, primitive and
part shapes (:mod:`previs.geometry`; fluids and containers: :mod:`previs.matter`).
:mod:`previs.scene` makes components of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import geometry as G
from .bonds import _int, _Key, _key_of, _num, _vec, clusters, none, within
from .errors import SceneError
from .model import check_atoms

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


def source_mesh(c: Any) -> Any:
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


def fill_summary(c: Any) -> str:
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
