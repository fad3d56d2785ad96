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

__all__ = ["RobotJoint", "Robot", "load_robot", "locate", "JOINT_TYPES"]

PKG = "pkg://"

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
    start: float = 0.0  # its position in the configuration built (radians, or radii for a slider)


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
    meshes: dict[str, Any] = field(default_factory=dict)  # component -> its collision geometry (trimesh)
    scale: float = 500.0  # atom radii per metre of the URDF

    def add_to(self, scene: S.Scene) -> S.Scene:
        """Add the robot's components and glue to ``scene``; its simulations then get the
        robot's joints (:meth:`attach`)."""
        scene.add(*self.components)
        for a, b, pairs in self.glue:
            scene.glue(a, b, pairs)
        scene.robots.append(self)
        return scene

    def attach(self, sim: Any, scene: Any = None) -> JointSpace:
        """Its moving joints in ``sim`` (:func:`attach_joints`, with its table's ``max_force``,
        ``max_torque`` and ``spacing`` and the scene's ``units``)."""
        t, units = self.table, getattr(scene, "units", None)
        limits = {"max_force": t.get("max_force"), "max_torque": t.get("max_torque")}
        return attach_joints(sim, self, units=units, spacing=float(t.get("spacing", 1.0)), **limits)


def locate(name: str | Path, beside: str | Path | None = None, where: str = "robot") -> Path:
    """The URDF file a scene names. ``pkg://DIST/rest``: the file of the installed Python
    distribution DIST (a robot description package on PyPI) whose path ends with ``rest``, found
    through :mod:`importlib.metadata` (so a shipped scene names no folder of one machine); other
    names as given if absolute, else relative to the folder ``beside`` (the scene file's)."""
    text = str(name)
    if text.startswith(PKG):
        from importlib import metadata

        dist_name, _, rest = text[len(PKG) :].partition("/")
        try:
            dist = metadata.distribution(dist_name)
        except metadata.PackageNotFoundError:
            raise SceneError(
                f"{where}: urdf: {text!r}: the Python package {dist_name!r} is not installed", key="urdf"
            ) from None
        tail = "/" + rest.strip("/")
        for f in dist.files or []:
            if ("/" + str(f.as_posix() if hasattr(f, "as_posix") else f)).endswith(tail):
                return Path(str(dist.locate_file(f)))
        raise SceneError(f"{where}: urdf: {text!r}: {dist_name!r} has no file {rest!r}", key="urdf")
    p = Path(text).expanduser()
    if p.is_absolute() or beside is None:
        return p
    return Path(beside) / p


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
    links: list[str] | None = None,
    joints: dict[str, float] | None = None,
) -> Robot:
    """Read a URDF into a :class:`Robot` (see the module's table). ``scale``: atom radii per
    metre; ``at``: where the robot's root link's origin goes; ``rotate``: ``(axis, degrees)`` about
    it; ``held``: hold every link (True) or the named links (a mounted base). ``table``: the
    ``[[robot]]`` table it came from, written back when the scene is saved. ``links``: make atoms
    of these links only (an end effector out of a whole arm); ``at`` then places the first of them.
    ``joints``: the configuration to build in, by joint name (radians, or metres for a slider;
    mimic joints follow their leader); the rest are at 0."""
    path = locate(urdf, where=where)
    if not path.is_file():
        raise SceneError(f"{where}: urdf: {str(path)!r}: no such URDF file", key="urdf")
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise SceneError(
            f"{where}: scale must be a number (atom radii per metre), got {scale!r}", key="scale"
        ) from None
    if not (math.isfinite(scale) and scale > 0):
        raise SceneError(
            f"{where}: scale must be a finite number > 0 (atom radii per metre), got {scale!r}", key="scale"
        )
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
        raise SceneError(f"{where}: urdf: {path.name}: cannot be read as a URDF ({e})", key="urdf") from None
    lines = _lines(path)
    robot = u.robot
    fname = path.name

    def at_line(tag: str, name: str) -> str:
        ln = lines.get((tag, name))
        return f"{fname}:{ln}" if ln else fname

    links_map = {link.name: link for link in robot.links}
    keep = set(links) if links else None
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
            if link not in links_map:
                raise SceneError(
                    f"{where}: {at_line('joint', j.name)}: joint {j.name!r} names {role} link {link!r}, "
                    f"which the URDF does not define"
                )
        children.setdefault(j.parent, []).append(j)
        has_parent.add(j.child)
    roots = [name for name in links_map if name not in has_parent]
    if len(roots) != 1:
        raise SceneError(f"{where}: {fname}: the links must form one tree, found roots {roots}")
    # the configuration: given joints, then mimic joints from their leaders
    by_name = {str(j.name): j for j in robot.joints}
    q: dict[str, float] = {}
    for name, value in (joints or {}).items():
        if name not in by_name:
            raise SceneError(
                f"{where}: joints: {fname} has no joint {name!r} (joints: {', '.join(by_name)})", key="joints"
            )
        q[name] = float(value)
    for j in robot.joints:
        if j.mimic is not None and str(j.mimic.joint) in q and str(j.name) not in q:
            q[str(j.name)] = float(j.mimic.multiplier or 1.0) * q[str(j.mimic.joint)] + float(
                j.mimic.offset or 0.0
            )
    # the scene's frame: the robot's root (or the first of ``links``) at ``at``, turned by ``rotate``
    R0 = np.eye(3) if rotate is None else S._rotation(rotate[0], float(rotate[1]))
    base = _transform(R0, np.asarray(at, float))
    poses: dict[str, np.ndarray] = {roots[0]: np.eye(4)}
    order = [roots[0]]
    joints_in: dict[str, Any] = {}
    for name in order:
        for j in children.get(name, []):
            T = np.asarray(j.origin if j.origin is not None else np.eye(4), float).copy()
            T[:3, 3] *= scale
            qj = q.get(str(j.name), 0.0)
            if qj and str(j.type) in ("revolute", "continuous", "prismatic"):
                ax = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
                ax = ax / np.linalg.norm(ax)
                M = np.eye(4)
                if str(j.type) == "prismatic":
                    M[:3, 3] = ax * qj * scale
                else:
                    M[:3, :3] = S._rotation(ax, math.degrees(qj))
                T = T @ M
            poses[j.child] = poses[name] @ T
            joints_in[j.child] = j
            order.append(j.child)
    if links:
        unknown = [x for x in links if x not in links_by_name(robot)]
        if unknown:
            raise SceneError(f"{where}: links: {fname} has no link {unknown[0]!r}", key="links")
    top = links[0] if links else roots[0]
    inv = np.linalg.inv(poses[top])
    poses = {k: base @ inv @ v for k, v in poses.items()}
    out = Robot(
        name=str(robot.name), urdf=path, poses=poses, table=dict(table or {"urdf": str(path)}), scale=scale
    )
    comp_of: dict[str, str] = {}
    held_links = set(links_map) if held is True else set(held or [])
    for name in order:
        link = links_map[name]
        elements = []
        if keep is not None and name not in keep:
            out.frames_only.append(name)
            continue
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
        out.meshes[prefix + name] = G.elements_mesh(elements)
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
                origin=(float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                lower=lower,
                upper=upper,
                effort=None if lim is None or lim.effort is None else float(lim.effort),
                velocity=None if lim is None or lim.velocity is None else float(lim.velocity),
                mimic=mimic,
                line=lines.get(("joint", j.name)),
                start=q.get(str(j.name), 0.0) * lin,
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


def links_by_name(robot: Any) -> set[str]:
    return {link.name for link in robot.links}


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


# --------------------------------------------------------------------------------------------
# Joint space: the moving joints as hinges and sliders of atoms, set and read by name
# --------------------------------------------------------------------------------------------


def _ends(p: np.ndarray, origin: np.ndarray, axis: np.ndarray, h: float, hinge: bool) -> list[int]:
    """Two atoms of a parent (local indices) that give a joint's axis: for a hinge the two nearest
    the axis line around the origin, as far apart along it as the parent allows (up to 6
    spacings); for a slider the pair near the origin most nearly along the axis."""
    rel = p - origin
    along = rel @ axis
    perp = np.linalg.norm(rel - np.outer(along, axis), axis=1)
    if hinge:
        near = np.flatnonzero((perp < 0.75 * h) & (np.abs(along) <= 6 * h))
        if len(near) >= 2:
            a, b = near[np.argmin(along[near])], near[np.argmax(along[near])]
            if along[b] - along[a] >= 0.9 * h:
                return [int(a), int(b)]
        # the parent does not reach the axis: its atoms nearest two points of it
        a = int(np.argmin(np.linalg.norm(p - (origin - 2 * h * axis), axis=1)))
        b = int(np.argmin(np.linalg.norm(p - (origin + 2 * h * axis), axis=1)))
        return [a, b] if a != b else [a, int(np.argsort(np.linalg.norm(p - origin, axis=1))[1])]
    a = int(np.argmin(np.linalg.norm(rel, axis=1)))
    d = p - p[a]
    dist = np.linalg.norm(d, axis=1)
    ok = (dist >= 1.9 * h) & (dist <= 8.1 * h)
    cos = np.where(ok, (d @ axis) / np.maximum(dist, 1e-12), -np.inf)
    return [a, int(np.argmax(cos))]


class JointSpace:
    """A robot's moving joints in a simulation, by their URDF names: ``set(name, value)`` gives a
    joint's motor a target (radians, or radii for a slider, in the URDF's sense: from its zero,
    not from where it was built); ``position(name)``, ``rate(name)``, ``effort(name)`` read its
    sensors; ``positions()`` all of them. A mimic joint's target follows its leader's
    (``multiplier * leader + offset``); setting it directly is an error."""

    def __init__(self, robot: Robot, joints: dict[str, Any]) -> None:
        self.robot, self.joints = robot, joints
        self.spec = {j.name: j for j in robot.joints}
        self._target: dict[str, float | None] = {}

    def names(self) -> list[str]:
        return list(self.joints)

    def _need(self, name: str) -> None:
        if name not in self.joints:
            raise SceneError(
                f"robot {self.robot.name!r} has no moving joint {name!r} (joints: {', '.join(self.joints)})"
            )

    def set(self, name: str, value: float) -> None:
        self._need(name)
        m = self.spec[name].mimic
        if m is not None and m[0] in self.joints:
            raise SceneError(f"joint {name!r} mimics {m[0]!r}: set {m[0]!r} instead")
        self._target[name] = float(value)

    def target(self, name: str) -> float | None:
        """The target in the URDF's sense (a mimic joint's from its leader's)."""
        m = self.spec[name].mimic
        if m is not None and m[0] in self.joints:
            lead = self.target(m[0])
            return None if lead is None else m[1] * lead + m[2]
        return self._target.get(name)

    def position(self, name: str) -> float:
        self._need(name)
        return self.spec[name].start + float(self.joints[name].position)

    def rate(self, name: str) -> float:
        self._need(name)
        return float(self.joints[name].rate)

    def effort(self, name: str) -> float:
        self._need(name)
        return float(self.joints[name].effort)

    def positions(self) -> dict[str, float]:
        return {n: self.position(n) for n in self.joints}


def attach_joints(sim: Any, robot: Robot, *, units: Any = None, max_force: float | None = None,
                  max_torque: float | None = None, spacing: float = 1.0) -> JointSpace:  # fmt: skip
    """Realise ``robot``'s moving joints in ``sim`` as :class:`previs.control.joints.Hinge` and
    ``Slider`` objects whose motors hold their built configuration until given a target, with the
    URDF's limits as stops and its effort limits on the motors: converted by ``units`` (the scene's
    ``[units]``) where it has them, and at most ``max_force`` / ``max_torque`` (atom units) where
    given. Returns the :class:`JointSpace`, also kept as ``sim.robot_joints[robot.name]``."""
    from .control.joints import Hinge, Slider

    made: dict[str, Any] = {}
    space = JointSpace(robot, made)
    pos = sim.world.positions
    for j in robot.joints:
        if j.parent is None or j.child is None:
            continue  # a link without atoms: nothing to join
        hinge = j.type in ("revolute", "continuous")
        pa = sim.atoms(j.parent)
        ends = _ends(pos[pa], np.asarray(j.origin), np.asarray(j.axis), spacing, hinge)
        limit = max_torque if hinge else max_force
        if units is not None and j.effort:
            urdf_limit = units.value(f"{j.effort} {'N*m' if hinge else 'N'}", "torque" if hinge else "force")
            limit = urdf_limit if limit is None else min(limit, urdf_limit)
        stops = None
        if j.lower is not None and j.upper is not None and j.upper > j.lower:
            stops = [j.lower - j.start, j.upper - j.start]

        def target(n: int, name: str = j.name, start: float = j.start) -> float:
            t = space.target(name)
            return 0.0 if t is None else t - start  # None: hold the built configuration

        label = f"{robot.name}/{j.name}"
        joint: Hinge | Slider
        if hinge:
            joint = Hinge(j.parent, j.child, ends, angle=target, max_torque=limit,
                          angles=None if j.type == "continuous" else stops, name=label)  # fmt: skip
        else:
            joint = Slider(
                j.parent, j.child, ends, position=target, max_force=limit, travel=stops, name=label
            )
        joint.attach(sim)
        made[j.name] = joint
    if not hasattr(sim, "robot_joints"):
        sim.robot_joints = {}
    sim.robot_joints[robot.name] = space
    return space


class JointKeyframes:
    """A controller that sets a robot's joint targets by name along keyframes (joint-space
    control from a scene file): ``[[controller]] object = "previs.urdf:JointKeyframes"``,
    ``params = { robot = "NAME", joints = { panda_finger_joint1 = [[0, 0.04], [600, 0.0]] } }``:
    per joint, ``[round, value]`` pairs, values eased between them, in the URDF's units (radians,
    or metres for a prismatic joint: times the robot's ``scale`` they are the radii of
    :meth:`JointSpace.set`)."""

    def __init__(self, robot: str, joints: dict[str, Any]) -> None:
        from .control.drivers import Keyframes

        self.robot = robot
        self.paths = {}
        for name, pts in joints.items():
            a = np.asarray(pts, float)
            if a.ndim != 2 or a.shape[1] != 2:
                raise SceneError(f"JointKeyframes: joint {name!r} needs [[round, value], ...], got {pts!r}")
            self.paths[name] = Keyframes(a[:, 0], np.repeat(a[:, 1:2], 3, axis=1))

    def step(self, s: Any) -> None:
        space = getattr(s.sim, "robot_joints", {}).get(self.robot)
        if space is None:
            raise SceneError(f"JointKeyframes: no robot {self.robot!r} with joints in this simulation")
        for name, path in self.paths.items():
            spec = space.spec.get(name)
            per = space.robot.scale if spec is not None and spec.type == "prismatic" else 1.0
            space.set(name, float(path(s.round)[0]) * per)
