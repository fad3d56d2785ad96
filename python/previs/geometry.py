"""Atoms from geometry: meshes and primitives filled with atoms (the ``mesh``, ``box``, ``sphere``,
``cylinder`` and ``capsule`` shapes, and the parts a URDF robot is made of).

Two fills, at a ``spacing`` (in atom radii; default 1, the spacing of :func:`previs.scene.block`,
whose atoms overlap so that ``within(2)`` bonds each to its 26 nearest neighbours):

- ``"solid"``: the points of a simple cubic lattice of that spacing that lie inside the shape. The
  lattice is centred on the shape's bounding box. For a mesh, "inside" is decided by ray parity:
  for every column of the lattice one ray along +z, crossing counted triangle by triangle (the
  scanline voxelisation of graphics), exact for a watertight mesh and ``O(triangles + atoms)``.
  Each atom stands for one lattice cell, so the atoms' volume is ``n * spacing^3``; its error
  against the shape's volume is a surface effect, shrinking as ``spacing / size``
  (``docs/geometry.md`` has the measured table).
- ``"shell"``: the centres of the lattice cells that the surface passes through (trimesh's surface
  voxelisation), for thin parts and for meshes that are not watertight.

A mesh that is not watertight has no inside: a ``solid`` fill of it becomes a shell with a
:class:`GeometryWarning` that says so. A shape that holds no atom at the spacing is an error that
names the spacing and the shape's size, never a silent empty part.

Meshes are read by trimesh (STL, OBJ, PLY, glTF/GLB, OFF and the rest of its loaders); this
module only places, scales and fills them. It knows nothing of scenes, files of scenes or rounds.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SceneError

__all__ = [
    "FILLS",
    "GeometryWarning",
    "Fill",
    "load_mesh",
    "fill_mesh",
    "fill_primitive",
    "fill_elements",
    "Element",
    "primitive_mesh",
    "save_part",
    "load_part",
]

FILLS = ("solid", "shell")
PRIMITIVES = ("box", "sphere", "cylinder", "capsule")
# A ray slightly off the lattice's columns, so that it never passes exactly through a vertex or
# along an edge of a mesh whose vertices sit on round numbers (a box of size 10 at spacing 1).
_RAY_SHIFT = np.array([0.318309886183791e-6, 0.577215664901533e-6])


class GeometryWarning(UserWarning):
    """A fill that is not what was asked for (a solid fill of an open mesh became a shell)."""


@dataclass(frozen=True)
class Fill:
    """An atomized shape: ``positions`` ``(n, 3)`` float64, and what it is measured against.

    ``volume``: the shape's own volume (NaN for an open mesh); ``atoms_volume``: ``n spacing^3``
    for a solid fill (NaN for a shell); ``fill``: the fill used (``"shell"`` where a solid was asked
    of an open mesh).
    """

    positions: np.ndarray
    fill: str
    spacing: float
    volume: float
    atoms_volume: float

    @property
    def volume_error(self) -> float:
        """``atoms_volume / volume - 1`` (NaN for a shell)."""
        return self.atoms_volume / self.volume - 1 if self.volume > 0 else math.nan


def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh comes with the view and geometry extras
        raise SceneError("meshes need trimesh: pip install 'previs[geometry]'") from None
    return trimesh


def _spacing(spacing: Any, where: str) -> float:
    try:
        h = float(spacing)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: spacing must be a number, got {spacing!r}", key="spacing") from None
    if not (math.isfinite(h) and h > 0):
        raise SceneError(f"{where}: spacing must be a finite number > 0, got {spacing!r}", key="spacing")
    return h


def _fill_kind(fill: Any, where: str) -> str:
    if fill not in FILLS:
        raise SceneError(
            f"{where}: fill must be one of {', '.join(map(repr, FILLS))}, got {fill!r}", key="fill"
        )
    return str(fill)


def load_mesh(path: str | Path, where: str = "mesh") -> Any:
    """A mesh file as one ``trimesh.Trimesh`` (a file of several parts is concatenated)."""
    trimesh = _trimesh()
    p = Path(path)
    if not p.is_file():
        raise SceneError(f"{where}: file: {str(p)!r}: no such mesh file", key="file")
    ext = p.suffix.lower().lstrip(".")
    if ext not in trimesh.exchange.load.mesh_formats():
        known = ", ".join(sorted(x for x in ("stl", "obj", "ply", "glb", "gltf", "off", "dae") if x))
        raise SceneError(
            f"{where}: file: {p.name!r}: unsupported mesh format {ext!r} (formats: {known}, ...)", key="file"
        )
    try:
        loaded = trimesh.load(str(p), force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds on a corrupted file
        raise SceneError(
            f"{where}: file: {p.name!r}: cannot be read as a {ext.upper()} mesh ({e})", key="file"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise SceneError(f"{where}: file: {p.name!r}: holds no triangles", key="file")
    return loaded


def primitive_mesh(kind: str, size: Any) -> Any:
    """A triangle mesh of a primitive, for shells and for drawing (``size`` as in
    :func:`fill_primitive`)."""
    trimesh = _trimesh()
    if kind == "box":
        return trimesh.creation.box(extents=np.asarray(size, float))
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=4, radius=float(size))
    r, length = size
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=float(r), height=float(length), sections=64)
    return trimesh.creation.capsule(height=float(length), radius=float(r), count=[64, 32])


def _lattice(lo: np.ndarray, hi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Counts ``(3,)`` and first point ``(3,)`` of the cubic lattice of spacing ``h`` centred on the
    box ``lo..hi``: the centres of the fewest cells of edge ``h`` that cover it (at least one per
    axis), so that each atom stands for the cell around it."""
    n = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(np.int64), 1)
    first = (lo + hi) / 2 - (n - 1) / 2 * h
    return n, first


def _grid_points(mask: np.ndarray, first: np.ndarray, h: float) -> np.ndarray:
    """Positions of the ``True`` cells of ``mask`` ``(nx, ny, nz)``, x fastest (as blocks)."""
    z, y, x = np.nonzero(mask.transpose(2, 1, 0))
    return np.ascontiguousarray(first + np.stack([x, y, z], 1) * h)


def _cells_limit(n: np.ndarray, where: str, cap: int = 200_000_000) -> None:
    cells = int(np.prod(n.astype(object)))
    if cells > cap:
        raise SceneError(
            f"{where}: the lattice over its bounding box would have {cells:,} cells at this spacing "
            f"(at most {cap:,}): use a larger spacing or a smaller scale"
        )


def inside_mesh_lattice(vertices: np.ndarray, faces: np.ndarray, h: float, where: str = "mesh"):
    """The lattice of spacing ``h`` over a watertight mesh's bounding box, and which of its points
    are inside: ``(mask (nx, ny, nz) bool, first (3,))``, by ray parity along +z per column."""
    lo, hi = vertices.min(0), vertices.max(0)
    n, first = _lattice(lo, hi, h)
    _cells_limit(n, where)
    return _mesh_mask(vertices, faces, first, n, h), first


def _mesh_mask(
    vertices: np.ndarray, faces: np.ndarray, first: np.ndarray, n: np.ndarray, h: float
) -> np.ndarray:
    """Which points of the lattice ``first + (i, j, k) h``, ``(nx, ny, nz)``, are inside the
    watertight mesh, by ray parity along +z per column."""
    tri = vertices[faces]  # (T, 3, 3)
    nx, ny, nz = (int(x) for x in n)
    ray0 = first[:2] + _RAY_SHIFT * h  # column (i, j) has its ray at ray0 + (i, j) h
    # each triangle's range of columns
    txy = tri[:, :, :2]
    cmin = np.ceil((txy.min(1) - ray0) / h).astype(np.int64)
    cmax = np.floor((txy.max(1) - ray0) / h).astype(np.int64)
    cmin = np.maximum(cmin, 0)
    cmax = np.minimum(cmax, [nx - 1, ny - 1])
    span = np.maximum(cmax - cmin + 1, 0)
    counts = span[:, 0] * span[:, 1]
    keep = counts > 0
    t_idx = np.repeat(np.nonzero(keep)[0], counts[keep])
    # local column offset of each (triangle, column) pair
    start = np.repeat(np.cumsum(counts[keep]) - counts[keep], counts[keep])
    local = np.arange(len(t_idx)) - start
    w = span[t_idx, 0]
    ci = cmin[t_idx, 0] + local % w
    cj = cmin[t_idx, 1] + local // w
    px = ray0[0] + ci * h
    py = ray0[1] + cj * h
    a, b, c = tri[t_idx, 0], tri[t_idx, 1], tri[t_idx, 2]

    def edge(p, q):  # twice the signed area of (p, q, ray point) in the xy plane
        return (q[:, 0] - p[:, 0]) * (py - p[:, 1]) - (q[:, 1] - p[:, 1]) * (px - p[:, 0])

    e0, e1, e2 = edge(b, c), edge(c, a), edge(a, b)
    area = e0 + e1 + e2
    hit = (((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))) & (area != 0)
    e0, e1, e2, area = e0[hit], e1[hit], e2[hit], area[hit]
    z = (e0 * a[hit, 2] + e1 * b[hit, 2] + e2 * c[hit, 2]) / area
    # the first lattice point above each crossing flips inside/outside from there up
    k = np.clip(np.ceil((z - first[2]) / h - 1e-12).astype(np.int64), 0, nz)
    col = ci[hit] * ny + cj[hit]
    toggles = np.bincount(col * (nz + 1) + k, minlength=nx * ny * (nz + 1)).reshape(nx, ny, nz + 1)
    return (np.cumsum(toggles, axis=2) & 1).astype(bool)[:, :, :nz]


def _mesh_volume(mesh: Any) -> float:
    """A closed mesh's volume (trimesh's mass properties divide by it: quiet for a flat one)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return abs(float(mesh.volume))


def _shell_points(mesh: Any, h: float) -> np.ndarray:
    """The centres of the lattice cells (edge ``h``) that the surface of ``mesh`` passes through:
    trimesh's surface voxelisation (the mesh subdivided until its edges are shorter than ``h``),
    x fastest as in blocks. Works on open meshes: it needs no inside."""
    vox = mesh.voxelized(pitch=h)
    pts = np.asarray(vox.points, dtype=np.float64)
    order = np.lexsort((pts[:, 0], pts[:, 1], pts[:, 2]))
    return np.ascontiguousarray(pts[order])


def fill_mesh(
    mesh: Any,
    spacing: float = 1.0,
    fill: str = "solid",
    *,
    transform: np.ndarray | None = None,
    where: str = "mesh",
) -> Fill:
    """Atomize a trimesh mesh (already scaled into atom radii); ``transform`` (4, 4) places it."""
    h = _spacing(spacing, where)
    fill = _fill_kind(fill, where)
    if transform is not None:
        mesh = mesh.copy()
        mesh.apply_transform(np.asarray(transform, float))
    v = np.asarray(mesh.vertices, np.float64)
    if not np.isfinite(v).all():
        raise SceneError(f"{where}: the mesh has vertices that are not finite")
    watertight = bool(mesh.is_watertight)
    volume = _mesh_volume(mesh) if watertight else math.nan
    if fill == "solid" and not watertight:
        warnings.warn(
            f"{where}: the mesh is not watertight (it has holes or open edges), so it has no inside: "
            "filled as a shell over its surface instead of solid",
            GeometryWarning,
            stacklevel=2,
        )
        fill = "shell"
    if fill == "solid":
        if not volume > 0:
            raise SceneError(f"{where}: file: the mesh encloses no volume (it is flat or empty)", key="file")
        mask, first = inside_mesh_lattice(v, np.asarray(mesh.faces, np.int64), h, where)
        pos = _grid_points(mask, first, h)
        if len(pos) == 0:
            ext = v.max(0) - v.min(0)
            raise SceneError(
                f"{where}: no lattice point of spacing {h:g} lies inside the mesh (its extent is "
                f"{ext[0]:.3g} x {ext[1]:.3g} x {ext[2]:.3g} radii): use a smaller spacing or fill = 'shell'"
            )
        return Fill(pos, "solid", h, volume, len(pos) * h**3)
    pos = _shell_points(mesh, h)
    if len(pos) == 0:
        raise SceneError(f"{where}: the mesh has no surface to put atoms on")
    return Fill(pos, "shell", h, volume, math.nan)


def _primitive_size(kind: str, p: dict[str, Any], where: str) -> Any:
    def positive(key: str) -> float:
        try:
            x = float(p[key])
        except (TypeError, ValueError, KeyError):
            raise SceneError(f"{where}: {key} must be a number > 0, got {p.get(key)!r}", key=key) from None
        if not (math.isfinite(x) and x > 0):
            raise SceneError(f"{where}: {key} must be a finite number > 0, got {p[key]!r}", key=key)
        return x

    if kind == "box":
        try:
            s = np.asarray(p["size"], float).reshape(-1)
        except (TypeError, ValueError):
            raise SceneError(f"{where}: size must be 3 numbers > 0, got {p['size']!r}", key="size") from None
        if s.shape == (1,):
            s = np.repeat(s, 3)
        if s.shape != (3,) or not (np.isfinite(s).all() and (s > 0).all()):
            raise SceneError(f"{where}: size must be 3 finite numbers > 0, got {p['size']!r}", key="size")
        return s
    if kind == "sphere":
        return positive("radius")
    if kind in ("cylinder", "capsule"):
        return positive("radius"), positive("length")
    raise SceneError(f"{where}: unknown primitive {kind!r} (primitives: {', '.join(PRIMITIVES)})")


def primitive_inside(kind: str, size: Any, pts: np.ndarray, eps: float = 0.0) -> np.ndarray:
    """Which of ``pts`` ``(m, 3)`` (in the primitive's own frame: centred, axis z) are inside."""
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    if kind == "box":
        half = np.asarray(size, float) / 2 + eps
        return (np.abs(x) <= half[0]) & (np.abs(y) <= half[1]) & (np.abs(z) <= half[2])
    if kind == "sphere":
        return x * x + y * y + z * z <= size * size + eps
    r, length = size
    if kind == "cylinder":
        return (x * x + y * y <= r * r + eps) & (np.abs(z) <= length / 2 + eps)
    zc = np.clip(z, -length / 2, length / 2)
    return x * x + y * y + (z - zc) ** 2 <= r * r + eps


def fill_primitive(kind: str, params: dict[str, Any], spacing: float = 1.0, fill: str = "solid",
                   *, where: str = "shape") -> Fill:  # fmt: skip
    """Atomize a primitive centred on the origin, axis along z where it has one.

    ``box``: ``size`` (3,) edge lengths; ``sphere``: ``radius``; ``cylinder``: ``radius``, ``length``
    (of its flat-ended body); ``capsule``: ``radius``, ``length`` (of its cylinder, between the
    centres of its two hemispherical caps). A solid fill tests the lattice analytically.
    """
    h = _spacing(spacing, where)
    fill = _fill_kind(fill, where)
    size = _primitive_size(kind, params, where)
    if kind == "box":
        half = size / 2
        volume = float(np.prod(size))
    elif kind == "sphere":
        half = np.full(3, size)
        volume = 4 / 3 * math.pi * size**3
    else:
        r, length = size
        half = np.array([r, r, length / 2 + (r if kind == "capsule" else 0.0)])
        volume = math.pi * r * r * length + (4 / 3 * math.pi * r**3 if kind == "capsule" else 0.0)
    if fill == "shell":
        pos = _shell_points(primitive_mesh(kind, size), h)
        return Fill(pos, "shell", h, volume, math.nan)
    n, first = _lattice(-half, half, h)
    _cells_limit(n, where)
    axes = [first[d] + np.arange(n[d]) * h for d in range(3)]
    y, x = np.meshgrid(axes[1], axes[0], indexing="ij")
    layer = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    parts = []
    for z in axes[2]:  # a layer at a time: memory for the atoms, not for the whole lattice
        layer[:, 2] = z
        parts.append(layer[primitive_inside(kind, size, layer, 1e-9 * h)])
    pos = np.ascontiguousarray(np.vstack(parts))
    if len(pos) == 0:
        raise SceneError(
            f"{where}: no lattice point of spacing {h:g} lies inside the {kind}: use a smaller spacing"
        )
    return Fill(pos, "solid", h, volume, len(pos) * h**3)


def _scale(scale: Any, where: str) -> np.ndarray:
    try:
        a = np.asarray(scale, float).reshape(-1)
    except (TypeError, ValueError):
        raise SceneError(
            f"{where}: scale must be a number or 3 numbers, got {scale!r}", key="scale"
        ) from None
    if a.shape == (1,):
        a = np.repeat(a, 3)
    if a.shape != (3,) or not (np.isfinite(a).all() and (a > 0).all()):
        raise SceneError(
            f"{where}: scale must be a finite number > 0 or 3 of them, got {scale!r}", key="scale"
        )
    return a


def _file_key(path: str, where: str, what: str) -> tuple[str, int, int]:
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        raise SceneError(f"{where}: file: {path!r}: no such {what} file", key="file") from None
    return str(p.resolve()), st.st_mtime_ns, st.st_size


_CACHE: dict[tuple, Any] = {}
_CACHE_ATOMS = 20_000_000  # atoms kept across cached fills (about 0.5 GB of positions)


def _cached(key: tuple, make: Any) -> Any:
    if key not in _CACHE:
        value = make()
        held = sum(len(v[0]) if isinstance(v, tuple) else len(v.positions) for v in _CACHE.values())
        if held > _CACHE_ATOMS:
            _CACHE.clear()
        _CACHE[key] = value
    return _CACHE[key]


def cached_mesh_fill(path: str, scale: Any, spacing: Any, fill: Any, where: str = "mesh") -> Fill:
    """:func:`fill_mesh` of the mesh file at ``path`` times ``scale``, remembered for the file's
    path, size and modification time (a scene's components are rebuilt often; a mesh is not)."""
    sc, h, fill = _scale(scale, where), _spacing(spacing, where), _fill_kind(fill, where)
    key = ("mesh", _file_key(path, where, "mesh"), tuple(sc), h, fill)

    def make() -> Fill:
        mesh = load_mesh(path, where)
        mesh.apply_scale(sc)
        return fill_mesh(mesh, h, fill, where=where)

    f = _cached(key, make)
    return Fill(f.positions.copy(), f.fill, f.spacing, f.volume, f.atoms_volume)


def cached_part(path: str, where: str = "part") -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict]:
    """:func:`load_part`, remembered like :func:`cached_mesh_fill` (copies of its arrays)."""
    key = ("part", _file_key(path, where, "part"))
    pos, bonds, desired, info = _cached(key, lambda: load_part(path, where))
    return pos.copy(), bonds.copy(), None if desired is None else desired.copy(), dict(info)


@dataclass(frozen=True)
class Element:
    """One piece of a part: a ``mesh`` (a trimesh mesh, in atom radii, placed) or a primitive
    (``kind``, ``size`` as in :func:`fill_primitive`) placed by ``transform`` (4, 4)."""

    kind: str
    size: Any = None
    mesh: Any = None
    transform: Any = None


def _element_box(e: Element) -> tuple[np.ndarray, np.ndarray]:
    if e.kind == "mesh":
        v = np.asarray(e.mesh.vertices, float)
        return v.min(0), v.max(0)
    m = primitive_mesh(e.kind, e.size)
    v = np.asarray(m.vertices, float) @ np.asarray(e.transform)[:3, :3].T + np.asarray(e.transform)[:3, 3]
    return v.min(0), v.max(0)


def elements_mesh(elements: list[Element]) -> Any:
    """The pieces of a part as one triangle mesh, placed (for drawing over its atoms)."""
    trimesh = _trimesh()
    meshes = []
    for e in elements:
        if e.kind == "mesh":
            meshes.append(e.mesh)
        else:
            m = primitive_mesh(e.kind, e.size)
            m.apply_transform(np.asarray(e.transform, float))
            meshes.append(m)
    return trimesh.util.concatenate(meshes)


def fill_elements(elements: list[Element], spacing: float = 1.0, *, where: str = "part") -> Fill:
    """Atomize the union of several pieces on one lattice (a URDF link's collision geometry):
    a lattice point is an atom if it is inside any watertight piece, or in a cell that the surface
    of an open mesh passes through (with a :class:`GeometryWarning`)."""
    h = _spacing(spacing, where)
    if not elements:
        raise SceneError(f"{where}: no geometry to fill")
    boxes = [_element_box(e) for e in elements]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    n, first = _lattice(lo, hi, h)
    _cells_limit(n, where)
    mask = np.zeros(tuple(int(x) for x in n), bool)
    volume, solid = 0.0, True
    for e in elements:
        if e.kind == "mesh":
            if e.mesh.is_watertight and _mesh_volume(e.mesh) > 0:
                mask |= _mesh_mask(
                    np.asarray(e.mesh.vertices, float), np.asarray(e.mesh.faces, np.int64), first, n, h
                )
                volume += _mesh_volume(e.mesh)
            else:
                warnings.warn(
                    f"{where}: a mesh of it is not watertight, so it has no inside: its surface is "
                    "filled as a shell",
                    GeometryWarning,
                    stacklevel=2,
                )
                solid = False
                pts = _shell_points(e.mesh, h)
                idx = np.clip(np.rint((pts - first) / h).astype(np.int64), 0, n - 1)
                mask[idx[:, 0], idx[:, 1], idx[:, 2]] = True
            continue
        T = np.asarray(e.transform, float)
        if e.kind == "box":
            size: Any = np.asarray(e.size, float)
        elif e.kind == "sphere":
            size = float(e.size)
        else:
            size = (float(e.size[0]), float(e.size[1]))
        elo, ehi = _element_box(e)
        i0 = np.clip(np.floor((elo - first) / h).astype(np.int64), 0, n - 1)
        i1 = np.clip(np.ceil((ehi - first) / h).astype(np.int64), 0, n - 1)
        ax = [np.arange(i0[d], i1[d] + 1) for d in range(3)]
        gi, gj, gk = np.meshgrid(*ax, indexing="ij")
        pts = first + np.stack([gi.ravel(), gj.ravel(), gk.ravel()], 1) * h
        local = (pts - T[:3, 3]) @ T[:3, :3]  # into the primitive's frame (rotation inverse = transpose)
        ins = primitive_inside(e.kind, size, local, 1e-9 * h)
        mask[gi.ravel()[ins], gj.ravel()[ins], gk.ravel()[ins]] = True
        if e.kind == "box":
            volume += float(np.prod(size))
        elif e.kind == "sphere":
            volume += 4 / 3 * math.pi * size**3
        else:
            r, length = size
            volume += math.pi * r * r * length + (4 / 3 * math.pi * r**3 if e.kind == "capsule" else 0.0)
    pos = _grid_points(mask, first, h)
    if len(pos) == 0:
        raise SceneError(
            f"{where}: no lattice point of spacing {h:g} lies in its geometry: use a smaller spacing"
        )
    if not solid:
        return Fill(pos, "shell", h, math.nan, math.nan)
    # pieces may overlap: their volumes add, so the error is only an upper estimate there
    return Fill(pos, "solid", h, volume if len(elements) == 1 else math.nan, len(pos) * h**3)


# --------------------------------------------------------------------------------------------
# Parts kept on disk: an atomization saved once, loaded by the "atoms" shape
# --------------------------------------------------------------------------------------------

PART_FORMAT = "previs-part-1"


def save_part(path: str | Path, positions: Any, bonds: Any = None, desired: Any = None,
              **info: Any) -> Path:  # fmt: skip
    """Write an atomized part: ``positions`` (n, 3), ``bonds`` (B, 2) local pairs and optional
    ``desired`` (B,) distances, with ``info`` (source, spacing, fill, volume: numbers and strings)
    as metadata, into a NumPy ``.npz`` file (read back without pickle: data, never code)."""
    p = Path(path)
    pos = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    b = np.zeros((0, 2), np.int64) if bonds is None else np.ascontiguousarray(bonds, np.int64).reshape(-1, 2)
    arrays: dict[str, np.ndarray] = {"format": np.array(PART_FORMAT), "positions": pos, "bonds": b}
    if desired is not None:
        arrays["desired"] = np.ascontiguousarray(desired, np.float64).reshape(-1)
    for k, v in info.items():
        arrays[f"info_{k}"] = np.array(v)
    tmp = p.with_name(p.name + ".part-tmp")
    with open(tmp, "wb") as f:
        # allow_pickle named (numpy's default) so that no key of arrays is taken for it
        np.savez_compressed(f, allow_pickle=True, **arrays)
    tmp.replace(p)  # never a half-written part under the real name
    return p


def load_part(
    path: str | Path, where: str = "part"
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict]:
    """Read a part written by :func:`save_part`: ``(positions, bonds, desired or None, info)``."""
    p = Path(path)
    if not p.is_file():
        raise SceneError(f"{where}: file: {str(p)!r}: no such part file", key="file")
    try:
        with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # our handle: closed on a bad file
            if "format" not in z or str(z["format"]) != PART_FORMAT:
                raise SceneError(
                    f"{where}: file: {p.name!r}: not a previs part file ({PART_FORMAT})", key="file"
                )
            pos = np.ascontiguousarray(z["positions"], np.float64)
            bonds = np.ascontiguousarray(z["bonds"], np.int64)
            desired = np.ascontiguousarray(z["desired"], np.float64) if "desired" in z else None
            info = {k[5:]: z[k].item() for k in z.files if k.startswith("info_")}
    except SceneError:
        raise
    except Exception as e:  # a truncated or corrupted archive
        raise SceneError(
            f"{where}: file: {p.name!r}: cannot be read as a previs part file ({e})", key="file"
        ) from None
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0 or not np.isfinite(pos).all():
        raise SceneError(
            f"{where}: file: {p.name!r}: positions must be a non-empty finite (n, 3) array", key="file"
        )
    if (
        bonds.ndim != 2
        or bonds.shape[1] != 2
        or (len(bonds) and (bonds.min() < 0 or bonds.max() >= len(pos)))
    ):
        raise SceneError(
            f"{where}: file: {p.name!r}: bonds must be (B, 2) atom indices below {len(pos)}", key="file"
        )
    if desired is not None and (desired.shape != (len(bonds),) or not np.isfinite(desired).all()):
        raise SceneError(
            f"{where}: file: {p.name!r}: desired must hold one finite number per bond", key="file"
        )
    return pos, bonds, desired, info
