"""Robots from URDF files: each link's collision geometry becomes a component of atoms.

:func:`load_robot` reads a URDF (with yourdfpy, a maintained URDF parser; line numbers from the
XML itself) and maps it onto previs, in the robot's zero configuration:

=====================  ========================================================================
URDF                   previs
=====================  ========================================================================
``<link>``             a component named ``prefix + link name``: the union of its ``<collision>``
                       geometries (``mesh``, ``box``, ``cylinder``, ``sphere``) filled at the
                       spacing (:func:`previs.geometry.fill_elements`), bonded to its 26 nearest
                       lattice neighbours: a stiff body. A link with no collision geometry has no
                       atoms (a frame only).
``<joint type=fixed>`` glue: bonds between the two links' atoms closer than 1.75 spacings (the
                       nearest pairs if they do not touch), so the two move as one.
revolute, continuous,  a :class:`RobotJoint` record (origin and axis in the scene's frame, limits,
prismatic              effort and velocity limits, mimic), which :mod:`previs.control.joints` turns
                       into a hinge or a slider made of atoms with a bounded motor.
floating               nothing: the child is free.
planar, unknown        an error naming the file, line and joint.
``<mimic>``            kept on the record: the follower's target is ``multiplier * leader + offset``.
``<visual>``,          not used (the view can draw the collision meshes over the atoms).
``<inertial>``
=====================  ========================================================================

Lengths: URDF metres times ``scale`` (atom radii per metre; ``scale = 500`` makes an atom radius
2 mm). Mesh files: ``package://NAME/rest`` is looked up in ``root`` (a folder holding NAME, or
NAME's own folder), then in the folders above the URDF; other relative names against the URDF's
folder.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import geometry as G
from . import scene as S
from .errors import SceneError

__all__ = ["RobotJoint", "Robot", "load_robot", "JOINT_TYPES"]

JOINT_TYPES = ("fixed", "revolute", "continuous", "prismatic", "floating")


@dataclass(frozen=True)
class RobotJoint:
    """A moving joint of a URDF, in the scene's frame and units (angles in radians, lengths in
    atom radii). ``parent``/``child``: component names (None where that link has no atoms).
    ``lower``/``upper``: limits (None for a continuous joint); ``effort``: the URDF's effort limit
    (N or N m), ``velocity``: its velocity limit (rad/s or m/s), both as written in the file."""

    name: str
    type: str
    parent: str | None
    child: str | None
    parent_link: str
    child_link: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    mimic: tuple[str, float, float] | None = None
    line: int | None = None


@dataclass
class Robot:
    """What a URDF becomes: components (one per link with geometry), glue for its fixed joints,
    the moving joints, and each link's pose ``(4, 4)`` in the scene's frame."""

    name: str
    urdf: Path
    components: list[S.Component] = field(default_factory=list)
    glue: list[tuple[str, str, np.ndarray]] = field(default_factory=list)
    joints: list[RobotJoint] = field(default_factory=list)
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    frames_only: list[str] = field(default_factory=list)
    table: dict[str, Any] = field(default_factory=dict)

    def add_to(self, scene: S.Scene) -> S.Scene:
        """Add the robot's components and glue to ``scene``."""
        scene.add(*self.components)
        for a, b, pairs in self.glue:
            scene.glue(a, b, pairs)
        return scene


def _rpy(rpy: Any) -> np.ndarray:
    r, p, y = (float(x) for x in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _lines(path: Path) -> dict[tuple[str, str], int]:
    """``(tag, name) -> line`` of the URDF's links and joints, and ``("mesh", filename)``."""
    from lxml import etree

    out: dict[tuple[str, str], int] = {}
    try:
        tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True, recover=True))
    except Exception:
        return out
    for el in tree.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if tag in ("link", "joint") and el.get("name") is not None:
            out.setdefault((tag, el.get("name")), el.sourceline)
        elif tag == "mesh" and el.get("filename") is not None:
            out.setdefault(("mesh", el.get("filename")), el.sourceline)
    return out


def _resolve(name: str, urdf: Path, root: Path | None) -> Path:
    if name.startswith("file://"):
        return Path(name[7:])
    if name.startswith("package://"):
        pkg, _, rest = name[len("package://") :].partition("/")
        tries = []
        if root is not None:
            tries += [root / pkg / rest, root / rest]
        tries += [d / pkg / rest for d in urdf.resolve().parents]
        tries += [d / rest for d in urdf.resolve().parents if d.name == pkg]
        for t in tries:
            if t.is_file():
                return t
        return tries[0]
    p = Path(name)
    return p if p.is_absolute() else urdf.parent / p


def _transform(R: np.ndarray, t: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, float)
    return T


def load_robot(
    urdf: str | Path,
    *,
    prefix: str = "",
    scale: float = 500.0,
    spacing: float = 1.0,
    at: Any = (0.0, 0.0, 0.0),
    rotate: tuple[Any, float] | None = None,
    root: str | Path | None = None,
    held: bool | list[str] = False,
    where: str = "robot",
    table: dict[str, Any] | None = None,
) -> Robot:
    """Read a URDF into a :class:`Robot` (see the module's table). ``scale``: atom radii per
    metre; ``at``: where the robot's root link's origin goes; ``rotate``: ``(axis, degrees)`` about
    it; ``held``: hold every link (True) or the named links (a mounted base). ``table``: the
    ``[[robot]]`` table it came from, written back when the scene is saved."""
    path = Path(urdf)
    if not path.is_file():
        raise SceneError(f"{where}: urdf: {str(path)!r}: no such URDF file")
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: scale must be a number (atom radii per metre), got {scale!r}") from None
    if not (math.isfinite(scale) and scale > 0):
        raise SceneError(f"{where}: scale must be a finite number > 0 (atom radii per metre), got {scale!r}")
    h = G._spacing(spacing, where)
    import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)  # it logs lxml's complaints as errors
    try:
        u = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as e:
        raise SceneError(f"{where}: urdf: {path.name}: cannot be read as a URDF ({e})") from None
    lines = _lines(path)
    robot = u.robot
    fname = path.name

    def at_line(tag: str, name: str) -> str:
        ln = lines.get((tag, name))
        return f"{fname}:{ln}" if ln else fname

    links = {link.name: link for link in robot.links}
    children: dict[str, list[Any]] = {}
    has_parent: set[str] = set()
    for j in robot.joints:
        jt = str(j.type)
        if jt not in JOINT_TYPES:
            extra = " (a planar joint is not supported)" if jt == "planar" else ""
            raise SceneError(
                f"{where}: {at_line('joint', j.name)}: joint {j.name!r} has type {jt!r}; previs takes "
                f"{', '.join(JOINT_TYPES)}{extra}"
            )
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise SceneError(
                    f"{where}: {at_line('joint', j.name)}: joint {j.name!r} names {role} link {link!r}, "
                    f"which the URDF does not define"
                )
        children.setdefault(j.parent, []).append(j)
        has_parent.add(j.child)
    roots = [name for name in links if name not in has_parent]
    if len(roots) != 1:
        raise SceneError(f"{where}: {fname}: the links must form one tree, found roots {roots}")
    # the scene's frame: the robot's root at ``at``, turned by ``rotate``
    R0 = np.eye(3) if rotate is None else S._rotation(rotate[0], float(rotate[1]))
    base = _transform(R0, np.asarray(at, float))
    poses: dict[str, np.ndarray] = {roots[0]: base}
    order = [roots[0]]
    joints_in: dict[str, Any] = {}
    for name in order:
        for j in children.get(name, []):
            T = np.asarray(j.origin if j.origin is not None else np.eye(4), float).copy()
            T[:3, 3] *= scale
            poses[j.child] = poses[name] @ T
            joints_in[j.child] = j
            order.append(j.child)
    out = Robot(name=str(robot.name), urdf=path, poses=poses, table=dict(table or {"urdf": str(path)}))
    comp_of: dict[str, str] = {}
    held_links = set(links) if held is True else set(held or [])
    for name in order:
        link = links[name]
        elements = []
        for c in link.collisions or []:
            T = poses[name] @ _scaled(
                np.asarray(c.origin if c.origin is not None else np.eye(4), float), scale
            )
            g = c.geometry
            if g.mesh is not None:
                f = _resolve(g.mesh.filename, path, Path(root) if root else None)
                ln = lines.get(("mesh", g.mesh.filename))
                w = f"{where}: {fname}:{ln}" if ln else f"{where}: {fname}"
                if not f.is_file():
                    raise SceneError(
                        f"{w}: link {name!r} names mesh {g.mesh.filename!r}, which is not at {str(f)!r}"
                    )
                m = G.load_mesh(f, f"{w}: link {name!r}")
                ms = (
                    np.ones(3)
                    if g.mesh.scale is None
                    else np.broadcast_to(np.asarray(g.mesh.scale, float), 3)
                )
                m.apply_scale(ms * scale)  # mesh units -> metres -> atom radii
                m.apply_transform(T)
                elements.append(G.Element("mesh", mesh=m))
            elif g.box is not None:
                elements.append(G.Element("box", size=np.asarray(g.box.size, float) * scale, transform=T))
            elif g.cylinder is not None:
                elements.append(
                    G.Element(
                        "cylinder", size=(g.cylinder.radius * scale, g.cylinder.length * scale), transform=T
                    )
                )
            elif g.sphere is not None:
                elements.append(G.Element("sphere", size=g.sphere.radius * scale, transform=T))
        if not elements:
            out.frames_only.append(name)
            continue
        fill = G.fill_elements(elements, h, where=f"{where}: {at_line('link', name)}: link {name!r}")
        cname = prefix + name
        out.components.append(
            S.points(cname, fill.positions, bonds=S.within(1.75 * h), held=name in held_links)
        )
        comp_of[name] = cname

    # fixed joints become glue between the nearest bodies with atoms up the tree
    def body(link: str) -> str | None:
        while link not in comp_of:
            j = joints_in.get(link)
            if j is None or str(j.type) != "fixed":
                return None
            link = j.parent
        return comp_of[link]

    pos = {c.name: c.positions() for c in out.components}
    for name in order[1:]:
        j = joints_in[name]
        if str(j.type) == "fixed":
            a, b = body(j.parent), comp_of.get(name)
            if a is not None and b is not None and a != b:
                out.glue.append((a, b, _glue_pairs(pos[a], pos[b], h)))
            continue
        if str(j.type) == "floating":
            continue
        T = poses[name]
        axis = T[:3, :3] @ np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
        axis = axis / np.linalg.norm(axis)
        lim = j.limit
        kind = "revolute" if str(j.type) in ("revolute", "continuous") else "prismatic"
        lin = scale if kind == "prismatic" else 1.0
        lower = upper = None
        if (
            str(j.type) != "continuous"
            and lim is not None
            and lim.lower is not None
            and lim.upper is not None
        ):
            lower, upper = float(lim.lower) * lin, float(lim.upper) * lin
        mimic = None
        if j.mimic is not None:
            mimic = (str(j.mimic.joint), float(j.mimic.multiplier or 1.0), float(j.mimic.offset or 0.0) * lin)
        out.joints.append(
            RobotJoint(
                name=str(j.name),
                type=kind if str(j.type) != "continuous" else "continuous",
                parent=body(j.parent),
                child=body(name) if name in comp_of else None,
                parent_link=str(j.parent),
                child_link=str(name),
                origin=tuple(float(x) for x in T[:3, 3]),
                axis=tuple(float(x) for x in axis),
                lower=lower,
                upper=upper,
                effort=None if lim is None or lim.effort is None else float(lim.effort),
                velocity=None if lim is None or lim.velocity is None else float(lim.velocity),
                mimic=mimic,
                line=lines.get(("joint", j.name)),
            )
        )
    known = {j.name for j in out.joints}
    for j in out.joints:
        if j.mimic is not None and j.mimic[0] not in known:
            raise SceneError(
                f"{where}: {fname}:{j.line}: joint {j.name!r} mimics {j.mimic[0]!r}, "
                "which is not a moving joint"
            )
    if not out.components:
        raise SceneError(f"{where}: {fname}: no link has collision geometry: nothing to make atoms of")
    return out


def _scaled(T: np.ndarray, scale: float) -> np.ndarray:
    T = T.copy()
    T[:3, 3] *= scale
    return T


def _glue_pairs(a: np.ndarray, b: np.ndarray, h: float) -> np.ndarray:
    """Local pairs (atom of a, atom of b) to glue: all closer than 1.75 spacings, or, if the two do
    not touch, the 16 nearest pairs; never two atoms at one point (a bond needs a distance)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(b)
    pairs = tree.query_ball_point(a, 1.75 * h)
    ia = np.repeat(np.arange(len(a)), [len(p) for p in pairs])
    ib = np.fromiter((k for p in pairs for k in p), np.int64, len(ia))
    if len(ia) == 0:
        d, k = tree.query(a, k=1)
        near = np.argsort(d)[:16]
        ia, ib = near, k[near]
    d = np.linalg.norm(a[ia] - b[ib], axis=1)
    keep = d > 1e-6 * h
    return np.stack([ia[keep], ib[keep]], 1).astype(np.int64)
