"""The browser view (viser): atoms drawn as instanced spheres or points, the controls, the plot.

:class:`LiveView` shows a running :class:`~previs.simulation.Simulation` (through a
:class:`~previs.view.runner.Runner` in its own thread); :class:`TrajectoryView` plays recorded
frames with a timeline. Both push frames to the page from one thread of their own at up to
``fps`` (30) frames per second, whatever the round rate: the live view's frame thread wakes when
the simulation publishes a state, and a frame carries what changed (positions only of a state not
yet sent, colours only when they change). A page that falls behind gets the newest state, not a
backlog: viser keeps only the newest update of a node's property until the page's socket takes it.

How atoms are drawn: up to :data:`SPHERE_LIMIT` atoms as instanced unit spheres (shaded; a held
drag on one pokes it), above it as points with a sphere-like gradient (one vertex per atom, far
cheaper for the page; points cannot be dragged, so a click picks the atom under the pointer and a
translation gizmo on it pulls it while dragged). :attr:`AtomsNode.mode` says which. Points go
as float16 offsets from an origin near the atoms (:data:`POINTS_REACH` says the precision).

The view follows the model by default ("Follow the model"): the atoms are drawn shifted by how
far the centre of the moving (not held) atoms has gone (:attr:`_ViewBase.shift`), so the model
stays where each viewer's camera looks, whatever their own orbit and zoom, and a page's camera
backs away where the model spreads beyond what it holds. (Moving the cameras instead would race
with the pages' late reports of their own cameras.) Colouring by speed or bond strain shows a colour bar with
its scale. A live scene stops at its ``rounds`` and says it is done; Play runs on past them.

Not here: the simulation thread (``runner.py``), colours (``colours.py``), HTML export
(``export.py``).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections.abc import Mapping
from typing import Any
from urllib.parse import quote

import numpy as np
import viser

from ..simulation import Simulation
from . import colours, guard
from .camera import camera_for, extent, pick_atom, up_for
from .meshes import MeshOverlay
from .runner import Runner

__all__ = ["SPHERE_LIMIT", "AtomsNode", "LiveView", "TrajectoryView"]

# Above this many atoms the view draws points instead of spheres. Measured with
# `python -m previs.view.bench` in headless Chromium on software WebGL (SwiftShader, 2 busy cores):
# at 10^4 atoms spheres drew 0.3 frames/s and points 4.9 (16x cheaper); at 10^5 spheres took two
# minutes to appear. Spheres (80 triangles each above 2,000 atoms) are what makes atoms draggable,
# so they are kept up to 10^4, where a GPU (50-100x SwiftShader) still draws them smoothly;
# past that, points. `previs view --sphere-limit N` overrides it.
SPHERE_LIMIT = 10_000

# "Show bonds" draws at most this many (the first ones): a line per bond per frame.
MAX_BONDS_DRAWN = 50_000
MESH_COLOUR, MESH_OPACITY = (150, 170, 200), 0.35  # the source meshes over the atoms
MESH_ATOM_SCALE = 0.5  # with the meshes shown, atoms are drawn at half their radius: the mesh
# runs through the outer atoms' centres' shell, inside full-size spheres, which would hide it

COLOUR_MODES = ("component", "speed", "bond strain")
FOLLOW_SAMPLE = 16_384  # the follow camera frames at most this many of the moving atoms


def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: vertices (V, 3) float32, faces (F, 3) uint32."""
    t = (1 + 5**0.5) / 2
    v = [
        (-1, t, 0),
        (1, t, 0),
        (-1, -t, 0),
        (1, -t, 0),
        (0, -1, t),
        (0, 1, t),
        (0, -1, -t),
        (0, 1, -t),
        (t, 0, -1),
        (t, 0, 1),
        (-t, 0, -1),
        (-t, 0, 1),
    ]
    f = [
        (0, 11, 5),
        (0, 5, 1),
        (0, 1, 7),
        (0, 7, 10),
        (0, 10, 11),
        (1, 5, 9),
        (5, 11, 4),
        (11, 10, 2),
        (10, 7, 6),
        (7, 1, 8),
        (3, 9, 4),
        (3, 4, 2),
        (3, 2, 6),
        (3, 6, 8),
        (3, 8, 9),
        (4, 9, 5),
        (2, 4, 11),
        (6, 2, 10),
        (8, 6, 7),
        (9, 8, 1),
    ]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int, cache: dict = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts, np.float32), np.array(faces, np.uint32)


def quiet_server(host: str, port: int, label: str | None = None) -> viser.ViserServer:
    """A viser server that prints nothing (viser prints its address box; previs prints its own).

    Binds ``host``:``port`` (the next free port if taken: see :meth:`get_port`). The share button
    is hidden: it would open a tunnel to viser's public relay, and previs serves locally only."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False, label=label)
    server.gui.configure_theme(control_width="medium", show_share_button=False)
    return server


def frame_scene(server: viser.ViserServer, positions: np.ndarray, gravity: np.ndarray | None) -> np.ndarray:
    """Up direction (against gravity), a camera framing ``positions``, and lights that keep the
    component colours saturated (viser's default environment light washes them out). Returns up."""
    up = up_for(np.zeros(3) if gravity is None else gravity)
    server.scene.set_up_direction(tuple(up))
    cam, look = camera_for(positions, up)
    server.initial_camera.position = tuple(cam)
    server.initial_camera.look_at = tuple(look)
    server.initial_camera.up = tuple(up)
    server.scene.configure_environment_map("warehouse", environment_intensity=0.3)
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    return up


def _to_linear(colors: np.ndarray) -> np.ndarray:
    """sRGB uint8 -> the uint8 values viser's shaded meshes show as those colours (the page lights
    and tone-maps them again; without this, component colours come out pastel)."""
    c = np.asarray(colors, float) / 255.0
    return (np.clip(c, 0, 1) ** 2.2 * 255).round().astype(np.uint8)


def colour_bar_html(mode: str, top: float | None = None) -> str:
    """The colour bar of ``mode`` ("speed": 0 to ``top``; "bond strain": 0 to
    :data:`~previs.view.colours.STRAIN_FULL`), with data attributes a test can read; "" for
    "component" (the component legend says those colours)."""
    if mode == "component":
        return ""
    stops = ", ".join(
        f"rgb{tuple(int(x) for x in c)} {100 * i / 4:g}%" for i, c in enumerate(colours.ramp_stops())
    )
    if mode == "speed":
        hi = float(top or 0.0)
        title, lo_txt, mid_txt, hi_txt = "speed (radii per unit time)", "0", f"{hi / 2:.3g}", f"{hi:.3g}"
    else:
        hi = colours.STRAIN_FULL
        title = "bond strain |d &minus; r| / max(r, 1); grey: no bonds"
        lo_txt, mid_txt, hi_txt = "0 %", f"{50 * hi:g} %", f"&ge; {100 * hi:g} %"
    return (
        f'<div id="previs-scale" data-mode="{mode}" data-lo="0" data-hi="{hi:.6g}" '
        'style="font-size:0.8em;padding:2px 0">'
        f"<div>{title}</div>"
        f'<div id="previs-scale-bar" style="height:12px;border-radius:2px;'
        f'background:linear-gradient(to right, {stops})"></div>'
        '<div style="display:flex;justify-content:space-between">'
        f"<span>{lo_txt}</span><span>{mid_txt}</span><span>{hi_txt}</span></div></div>"
    )


# Points are sent as float16 offsets from an origin near the atoms (the node's own position
# carries the origin and the follow shift): half the bytes of float32 for the server to send and
# the page to take and upload. A float16 rounds to within 2^-11 of its value, so while every atom
# is within POINTS_REACH (512 radii) of the origin each drawn coordinate is within 1/8 of a radius
# of the atom's (a sixteenth of an atom's width, below a pixel wherever the view shows more than
# about 150 atoms across). Where the atoms spread farther, the origin moves to their middle; where
# they span more than twice that, the view sends float32 (within 2^-24 of the coordinate).
POINTS_REACH = 512.0
_F16_REACH_BITS = 0x6000  # the float16 bits of 512.0: |x| >= 512, inf and nan have bits at least these


_CHUNK = 1 << 15  # rows per step of encode_points: the origin's tile and the step stay in cache


def encode_points(
    positions: np.ndarray, origin: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray | None:
    """``positions - origin`` as (N, 3) float16, each coordinate within 1/8 of the exact offset;
    None where some coordinate is :data:`POINTS_REACH` or more from ``origin`` (or not finite).
    ``out``: an (N, 3) float16 array to write into (a fresh one if None)."""
    p = np.ascontiguousarray(positions, float).reshape(-1)
    if out is None:
        out = np.empty(p.shape, np.float16)
    flat = out.reshape(-1)
    tile = np.tile(np.asarray(origin, float), min(_CHUNK, len(p) // 3))
    step = len(tile)
    with np.errstate(over="ignore", invalid="ignore"):
        for a in range(0, len(p), max(step, 1)):
            b = min(a + step, len(p))
            np.subtract(p[a:b], tile[: b - a], out=flat[a:b], casting="unsafe")
    bits = np.bitwise_and(flat.view(np.uint16), 0x7FFF)  # |x| >= 512, inf and nan: 0x6000 and up
    if len(bits) and int(bits.max()) >= _F16_REACH_BITS:
        return None
    return out.reshape(-1, 3)


def _box_centre(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, float)
    if not len(p):
        return np.zeros(3)
    lo, hi = np.nanmin(p, axis=0), np.nanmax(p, axis=0)
    c = (lo + hi) / 2
    return np.where(np.isfinite(c), c, 0.0)


class AtomsNode:
    """The atoms in the scene: instanced spheres (``mode == "spheres"``) or points (``"points"``).

    Spheres are sent as float32 positions. Points as float16 offsets from :attr:`origin` (see
    :data:`POINTS_REACH`; :attr:`precision` says which is in use), the node placed at the origin."""

    def __init__(
        self,
        server: viser.ViserServer,
        positions: np.ndarray,
        colors: np.ndarray,
        sphere_limit: int = SPHERE_LIMIT,
    ) -> None:
        n = len(positions)
        self.n = n
        self.mode = "spheres" if n <= sphere_limit else "points"
        self.origin = np.zeros(3)
        self.precision = "float32"
        self._shift = np.zeros(3)
        self.handle: viser.BatchedMeshHandle | viser.PointCloudHandle
        if self.mode == "spheres":
            colors = _to_linear(colors)
            v, f = _icosphere(2 if n <= 2000 else 1)
            self.handle = server.scene.add_batched_meshes_simple(
                "/atoms",
                v,
                f,
                batched_wxyzs=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
                batched_positions=np.asarray(positions, np.float32),
                batched_colors=colors,
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
            )
        else:
            self.origin = _box_centre(positions)
            pts = encode_points(positions, self.origin)
            if pts is not None:
                self.precision = "float16"
            else:
                pts = (np.asarray(positions, float) - self.origin).astype(np.float32)
            self._at = _xyz(self.origin)
            self.handle = server.scene.add_point_cloud(
                "/atoms",
                pts,
                colors,
                point_size=2.0,
                point_shape="circle",
                precision=self.precision,  # type: ignore[arg-type]
                point_shading="gradient",
                position=self._at,
            )

    def update(
        self,
        positions: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        shift: np.ndarray | None = None,
    ) -> None:
        """Draw the atoms at ``positions - shift`` (model positions; ``shift``: the view's follow
        shift, default none) and/or in ``colors`` ((N, 3) uint8 sRGB)."""
        h = self.handle
        shift = self._shift if shift is None else np.asarray(shift, float)
        if isinstance(h, viser.BatchedMeshHandle):
            if positions is not None:
                h.batched_positions = (np.asarray(positions, float) - shift).astype(np.float32)
            if colors is not None:
                h.batched_colors = _to_linear(colors)
            self._shift = shift
            return
        if positions is not None:
            self._points(h, positions)
        at = _xyz(self.origin - shift)
        if at != self._at:
            h.position = at
            self._at = at
        self._shift = shift
        if colors is not None:
            h.colors = colors

    def _points(self, h: viser.PointCloudHandle, positions: np.ndarray) -> None:
        pts = None
        if self.precision == "float16":
            pts = encode_points(positions, self.origin)
            if pts is None:  # spread beyond the reach: the origin to their middle, then float32 if need be
                self.origin = _box_centre(positions)
                pts = encode_points(positions, self.origin)
            if pts is None:
                self.precision = "float32"
                _assign(h, "precision", "float32")
        if pts is None:
            pts = (np.asarray(positions, float) - self.origin).astype(np.float32)
        _assign(h, "points", pts)


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _assign(handle: Any, name: str, value: Any) -> None:
    """Set property ``name`` of a viser node and send it. For a fresh array that nobody writes
    afterwards: viser's own setter compares it with the last one and copies it twice (15 ms a
    frame for 10^6 float16 points), to guard against a caller who reuses one buffer."""
    setattr(handle._impl.props, name, value)
    handle._queue_update(name, value)


class _ViewBase:
    """What the live view and the trajectory view share: the server, the atoms, bonds, colours, the
    status line and the frame thread."""

    gui_status: viser.GuiHtmlHandle  # made by each view's panel

    def __init__(
        self,
        *,
        positions: np.ndarray,
        groups: np.ndarray,
        bonds: np.ndarray,
        desired: np.ndarray,
        gravity: np.ndarray | None,
        host: str,
        port: int,
        fps: float,
        sphere_limit: int,
        title: str,
        follow: bool = True,
        follow_atoms: np.ndarray | None = None,
        meshes: MeshOverlay | None = None,
    ) -> None:
        self.groups = np.asarray(groups, np.int64)
        self.meshes = meshes  # the parts' source meshes, drawn half-transparent when asked
        self._mesh_nodes: dict[str, Any] = {}
        self.bonds = np.asarray(bonds, np.int64).reshape(-1, 2)
        self.desired = np.asarray(desired, float)
        self.fps = float(fps)
        self.server = quiet_server(host, port, label=title)
        self.token = guard.protect(self.server)  # only the page of :attr:`url` may connect
        frame_scene(self.server, positions, gravity)
        self.server.scene.add_grid("/floor", width=200, height=200, visible=False)
        self.atoms = AtomsNode(self.server, positions, colours.by_component(self.groups), sphere_limit)
        self._bond_node: viser.LineSegmentsHandle | None = None
        self._stop = threading.Event()
        self._dirty = threading.Event()
        self.frames_sent = 0  # frames pushed (a new state, new colours, bonds shown or not)
        self.states_sent = 0  # of those, the ones with a new state of the atoms (new positions)
        self._sent_seq: int | None = None
        self._sent_colour_seq = -1
        self._colour_mode = "component"
        self._colour_seq = 0
        self._last_status = 0.0
        self._scale_text = ""
        self._scale_t = 0.0
        p0 = np.asarray(positions, float)
        # Following: the atoms are drawn shifted by how far the followed atoms' centre moved (the
        # model stays where the camera looks, whatever each viewer's orbit and zoom), and each
        # page's camera backs away where they spread beyond what it holds (Follow's rule).
        self._followed = None if follow_atoms is None or not len(follow_atoms) else np.asarray(follow_atoms)
        # The framing is taken from at most FOLLOW_SAMPLE of them, evenly spread over their indices
        # (the percentiles of 10^6 atoms cost 50-80 ms a frame; of 16,384, 1.5 ms).
        n_followed = len(positions) if self._followed is None else len(self._followed)
        if n_followed > FOLLOW_SAMPLE:
            every = np.linspace(0, n_followed - 1, FOLLOW_SAMPLE).round().astype(np.int64)
            self._followed = every if self._followed is None else self._followed[every]
        self._centre0, self._radius = extent(self._of_followed(p0))
        self.shift = np.zeros(3)  # drawn position = model position - shift
        self._fit = 2.4  # camera_for's distance over the radius it frames
        with self.server.gui.add_folder("View"):
            self.gui_colour = self.server.gui.add_dropdown(
                "Colour by", COLOUR_MODES, initial_value="component"
            )
            self.gui_scale = self.server.gui.add_html("", visible=False)
            self.gui_follow = self.server.gui.add_checkbox(
                "Follow the model",
                initial_value=bool(follow),
                hint="the camera moves with the model and backs away as it spreads",
            )
            self.gui_bonds = self.server.gui.add_checkbox("Show bonds", initial_value=False)
            self.gui_meshes = (
                self.server.gui.add_checkbox(
                    "Show meshes",
                    initial_value=False,
                    hint="the source meshes (mesh components, robot links) over their atoms",
                )
                if meshes is not None
                else None
            )
            self.server.gui.add_markdown(
                f"{self.atoms.n} atoms drawn as **{self.atoms.mode}**"
                + (
                    (
                        " (drag an atom to pull it)"
                        if self.atoms.mode == "spheres"
                        else " (click an atom, then drag the arrows to pull it)"
                    )
                    if self._can_poke()
                    else ""
                )
            )

        @self.gui_colour.on_update
        def _(_e) -> None:
            if self.gui_colour.value not in COLOUR_MODES:  # a forged message
                return
            self._colour_mode = self.gui_colour.value
            self._colour_seq += 1
            self._scale_t = 0.0  # the new mode's bar at once
            self._colour_mode_changed()
            self._dirty.set()

        @self.gui_bonds.on_update
        def _(_e) -> None:
            self._colour_seq += 1
            self._dirty.set()

        if self.gui_meshes is not None:

            @self.gui_meshes.on_update
            def _(_e) -> None:
                self._colour_seq += 1
                self._dirty.set()

        self._thread = threading.Thread(target=self._frames, name="previs-view", daemon=True)

    # -- subclasses --------------------------------------------------------------------------
    def _can_poke(self) -> bool:
        return False

    def _follow_paused(self) -> bool:
        """Whether the camera holds still for now (while an atom is dragged)."""
        return False

    def _is_moving(self) -> bool:
        """Whether frames are streaming (then the status line is refreshed at 10 Hz, not per frame)."""
        return True

    def _colour_mode_changed(self) -> None:
        """Called when "Colour by" changes (the live view then asks for velocities, or stops)."""

    def _current(self) -> tuple[int, np.ndarray, np.ndarray | None]:
        """(sequence number, positions (N, 3), velocities (N, 3) or None) of the frame to show."""
        raise NotImplementedError

    def _status(self) -> str:
        raise NotImplementedError

    def _tick(self) -> None:
        """Called once per frame after the atoms are pushed (plots, timeline)."""

    # -- the frame thread --------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The page's address, with the launch's secret: the page hands it to its WebSocket."""
        host = self.server.get_host()
        hp = f"{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.server.get_port()}"
        return f"http://{hp}/?websocket=" + quote(f"ws://{hp}/?token={self.token}", safe="")

    def _colors(self, pos: np.ndarray, vel: np.ndarray | None) -> np.ndarray | None:
        """The colours of ``m = self._colour_mode``; None for speed without velocities (yet)."""
        m = self._colour_mode
        if m == "speed":
            if vel is None:
                return None
            top = colours.top_speed(vel)
            self._show_scale(colour_bar_html(m, top))
            return colours.by_speed(vel, top)
        if m == "bond strain":
            self._show_scale(colour_bar_html(m))
            return colours.by_strain(pos, self.bonds, self.desired)
        self._show_scale("")
        return colours.by_component(self.groups)

    def _show_scale(self, html: str) -> None:
        """The colour bar: shown for speed and strain, its numbers refreshed at most 4 times a
        second (the speed's top changes every frame)."""
        now = time.perf_counter()
        soon = html and self._scale_text and now - self._scale_t < 0.25 and self._is_moving()
        if html == self._scale_text or soon:
            return
        self._scale_text, self._scale_t = html, now
        self.gui_scale.content = html
        self.gui_scale.visible = bool(html)

    def _of_followed(self, pos: np.ndarray) -> np.ndarray:
        return pos if self._followed is None else pos[self._followed]

    def _follow(self, pos: np.ndarray) -> None:
        """Keep the model framed: update :attr:`shift`, and back each page's camera away from a
        model that spread beyond its largest extent so far, as far as it no longer fits."""
        if not self.gui_follow.value or self._follow_paused():
            return
        c, r = extent(self._of_followed(pos))
        self.shift = c - self._centre0
        if r <= self._radius * 1.01:
            return
        grow, self._radius = r / self._radius, r
        for client in self.server.get_clients().values():
            try:
                cam, look = np.asarray(client.camera.position), np.asarray(client.camera.look_at)
            except AssertionError:  # no camera reported yet: it starts from the initial camera
                continue
            dist = float(np.linalg.norm(cam - look))
            new = max(dist, min(dist * grow, self._fit * r))
            if dist > 0 and new > dist * 1.01:
                client.camera.position = look + (cam - look) * (new / dist)

    def _push(self) -> None:
        """Send what changed since the last push: the atoms' positions only for a state not yet
        sent (so every positions update a page receives is a distinct state), colours only where
        they change (the component colours once; speed and strain with each state)."""
        seq, pos, vel = self._current()
        new_state = seq != self._sent_seq
        recolour = self._colour_seq != self._sent_colour_seq
        recolour = recolour or (new_state and self._colour_mode != "component")
        if not (new_state or recolour):
            return
        colors = self._colors(pos, vel) if recolour else None
        if recolour and colors is None:  # no velocities in this state yet: keep the last colours
            recolour = False
            if not new_state:
                return
        if new_state:
            self._follow(pos)
        drawn: np.ndarray | None = None  # positions as drawn, where something needs them here

        def as_drawn() -> np.ndarray:
            nonlocal drawn
            if drawn is None:
                drawn = pos - self.shift
            return drawn

        with self.server.atomic():
            self.atoms.update(pos if new_state else None, colors, self.shift)
            self._draw_meshes(pos)
            if self.gui_bonds.value and len(self.bonds):
                b = self.bonds[:MAX_BONDS_DRAWN]
                d = as_drawn()
                seg = np.stack([d[b[:, 0]], d[b[:, 1]]], axis=1).astype(np.float32)
                if self._bond_node is None:
                    self._bond_node = self.server.scene.add_line_segments(
                        "/bonds", seg, colors=(90, 90, 90), thickness=1.5, thickness_units="screen"
                    )
                else:
                    self._bond_node.points = seg
            elif self._bond_node is not None:
                self._bond_node.remove()
                self._bond_node = None
            self.frames_sent += 1
            self.states_sent += int(new_state)
            self._tick()
            now = time.perf_counter()
            if now - self._last_status >= 0.1 or not self._is_moving():
                self._last_status = now
                self.gui_status.content = self._status()
        self._sent_seq = seq
        if recolour:
            self._sent_colour_seq = self._colour_seq

    def _draw_meshes(self, pos: np.ndarray) -> None:
        """The source meshes where their atoms are (:class:`MeshOverlay`), or none if unticked:
        each mesh is sent once, then moved by its node's pose."""
        if self.meshes is None or self.gui_meshes is None:
            return
        atoms = self.atoms.handle
        if not self.gui_meshes.value:
            if self._mesh_nodes and isinstance(atoms, viser.BatchedMeshHandle):
                atoms.batched_scales = np.ones(self.atoms.n, np.float32)
            for node in self._mesh_nodes.values():
                node.remove()
            self._mesh_nodes.clear()
            return
        from viser.transforms import SO3

        if not self._mesh_nodes and isinstance(atoms, viser.BatchedMeshHandle):
            atoms.batched_scales = np.full(self.atoms.n, MESH_ATOM_SCALE, np.float32)

        for pm in self.meshes.at(pos):
            node = self._mesh_nodes.get(pm.name)
            if node is None:
                node = self.server.scene.add_mesh_simple(
                    f"/meshes/{pm.name}",
                    pm.vertices.astype(np.float32),
                    pm.faces.astype(np.uint32),
                    color=MESH_COLOUR,
                    opacity=MESH_OPACITY,
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
                self._mesh_nodes[pm.name] = node
            node.wxyz = SO3.from_matrix(pm.rotation).wxyz
            node.position = pm.centre - self.shift

    def _frames(self) -> None:
        """Push a frame whenever something is new (a state the simulation published, a control
        changed), at most ``fps`` a second; at least every frame's period for the status line.
        Pushing sends what is newest then: a state that came and went between two pushes is
        skipped, never queued."""
        period = 1.0 / self.fps
        allowed = time.perf_counter()  # the earliest time of the next push
        while not self._stop.is_set():
            self._dirty.wait(period)
            self._dirty.clear()
            wait = allowed - time.perf_counter()
            if wait > 0 and self._stop.wait(wait):
                break
            now = time.perf_counter()
            allowed = max(allowed + period, now - period)  # a late push may catch up by one period
            try:
                self._push()
            except Exception:  # a page that went away mid-update: keep serving the others
                if self._stop.is_set():
                    break

    def start(self):
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the frame thread and the server (the port is free when this returns)."""
        self._stop.set()
        self._dirty.set()
        if self._thread.is_alive():
            self._thread.join(5)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def serve_forever(self) -> None:
        """Block until Ctrl-C, then close."""
        try:
            while not self._stop.is_set():
                time.sleep(0.5)
        finally:
            self.close()


def _status_html(**fields) -> str:
    """The status line, with data attributes a test can read."""
    text = fields.pop("text")
    attrs = " ".join(f'data-{k.replace("_", "-")}="{v}"' for k, v in fields.items())
    return f'<div id="previs-status" {attrs} style="font-family:monospace;font-size:0.85em">{text}</div>'


class LiveView(_ViewBase):
    """A live view of ``sim``: the simulation in its own thread, the page at up to ``fps`` Hz.

    ``names``: component name -> atom indices, for the legend (default: ``sim.names``).
    ``rounds``: playing stops there and the page says the run is done (``previs view`` gives the
    scene's ``rounds``; None runs on); Play then runs on past them. ``follow``: the camera keeps
    the model framed (its atoms that are not held), switchable on the page.
    """

    def __init__(
        self,
        sim: Simulation,
        *,
        names: Mapping[str, np.ndarray] | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        speed: int = 10,
        fps: float = 30.0,
        playing: bool = True,
        sphere_limit: int = SPHERE_LIMIT,
        title: str = "previs",
        rounds: int | None = None,
        follow: bool = True,
        meshes: MeshOverlay | None = None,
    ) -> None:
        w = sim.world
        m = w.model
        # Velocities are copied into the snapshots only while the page colours by speed.
        self.runner = Runner(sim, speed=speed, frame_hz=fps, playing=playing, rounds=rounds, velocities=False)
        moving = np.nonzero(~np.asarray(m.held, bool))[0]
        super().__init__(
            positions=w.positions,
            groups=m.groups,
            bonds=w.bonds,
            desired=w.desired,
            gravity=m.gravity,
            host=host,
            port=port,
            fps=fps,
            sphere_limit=sphere_limit,
            title=title,
            follow=follow,
            follow_atoms=moving if len(moving) else None,
            meshes=meshes,
        )
        self.runner.on_publish = self._dirty.set  # a new state wakes the frame thread
        self.names = dict(names if names is not None else sim.names)
        self._hist: dict[str, list[float]] = {"round": [], "total": [], "kinetic": [], "momentum": []}
        self._hist_seq = -1
        self._last_plot = 0.0
        gui = self.server.gui
        with gui.add_folder("Run"):
            self.gui_play = gui.add_button_group("", ("Play", "Pause", "Round", "Reset"))
            self.gui_speed = gui.add_slider("Rounds/frame", min=1, max=500, step=1, initial_value=speed)
            self.gui_max = gui.add_checkbox("As fast as possible", initial_value=False)
            self.gui_status = gui.add_html(self._status())
        with gui.add_folder("Energy and momentum"):
            self.gui_plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "round"},
                    {"label": "H - H(start)", "stroke": "#1f77b4", "scale": "E"},
                    {"label": "kinetic", "stroke": "#2ca02c", "scale": "E"},
                    {"label": "|p|", "stroke": "#d62728", "scale": "p"},
                ),
                scales={"x": {"time": False}, "E": {"auto": True}, "p": {"auto": True}},
                axes=(
                    {},
                    {"scale": "E", "label": "energy"},
                    {"scale": "p", "side": 1, "label": "|momentum|"},
                ),
                aspect=1.4,
            )
        if self.names:
            legend = " ".join(
                f'<span style="color:rgb{tuple(int(c) for c in colours.PALETTE[g % len(colours.PALETTE)])}">'
                f"&#9679;</span> {name}"
                for name, idx in self.names.items()
                for g in [int(self.groups[idx[0]]) if len(idx) else 0]
            )
            gui.add_html(f'<div style="font-size:0.85em">{legend}</div>')

        @self.gui_play.on_click
        def _(_e) -> None:
            v = self.gui_play.value
            if v == "Play":
                self.runner.play()
            elif v == "Pause":
                self.runner.pause()
            elif v == "Round":
                self.runner.pause()
                self.runner.step(1)
            elif v == "Reset":
                self.runner.reset()
                for h in self._hist.values():
                    h.clear()
            self._dirty.set()

        @self.gui_speed.on_update
        def _(_e) -> None:
            self.runner.speed = guard.bounded(self.gui_speed.value, 1, 500, self.runner.speed)

        @self.gui_max.on_update
        def _(_e) -> None:
            self.runner.max_speed = bool(self.gui_max.value)

        # Callbacks are async so that viser runs them in order on its event loop: an "end" never
        # overtakes the last "update" (which would leave the atom pulled after release).
        if isinstance(h := self.atoms.handle, viser.BatchedMeshHandle):  # spheres

            @h.on_drag("left")
            async def _(e) -> None:
                if e.instance_index is None or e.phase == "end":
                    self.runner.poke(None)
                else:
                    self.runner.poke(int(e.instance_index), np.asarray(e.end_position, float) + self.shift)

        else:  # points cannot be dragged: a click picks the atom, a gizmo on it pulls it
            self._gizmo = None

            @self.server.scene.on_click()  # type: ignore[arg-type]  # typed sync; viser awaits async ones
            async def _(e) -> None:
                pos = self.runner.snapshot().positions
                shift = self.shift.copy()
                atom = pick_atom(pos - shift, np.asarray(e.ray_origin), np.asarray(e.ray_direction))
                if self._gizmo is not None:
                    self._gizmo.remove()
                    self._gizmo = None
                self.runner.poke(None)
                if atom is None:
                    return
                g = self.server.scene.add_transform_controls(
                    "/poke", scale=4.0, disable_rotations=True, position=tuple(pos[atom] - shift)
                )
                self._gizmo = g

                @g.on_update
                async def _(ev) -> None:
                    if ev.phase == "end":
                        self.runner.poke(None)
                    else:
                        self.runner.poke(atom, np.asarray(g.position, float) + shift)

    def _can_poke(self) -> bool:
        return True

    def _colour_mode_changed(self) -> None:
        want = self._colour_mode == "speed"
        if want != self.runner.velocities:
            self.runner.velocities = want
            if want and self.runner.snapshot().velocities is None:
                self.runner.refresh()

    def _follow_paused(self) -> bool:
        return self.runner._poke is not None

    def _is_moving(self) -> bool:
        return self.runner.playing

    def _current(self):
        s = self.runner.snapshot()
        return s.seq, s.positions, s.velocities

    def _status(self) -> str:
        s = self.runner.snapshot()
        r = self.runner
        state = "error" if r.error else ("playing" if r.playing else ("done" if r.done else "paused"))
        text = f"round <b>{s.round}</b> &middot; {s.rounds_per_s:,.0f} rounds/s &middot; {state}"
        if state == "done":
            text = (
                f"round <b>{s.round}</b> &middot; <b>done</b>: the scene's {r.rounds:,} rounds "
                "&middot; Play runs on"
            )
        if r.error:
            text += f"<br>{r.error}"
        return _status_html(
            round=s.round,
            end="" if r.rounds is None else r.rounds,
            rounds_per_s=f"{s.rounds_per_s:.1f}",
            state=state,
            frame=self.frames_sent,
            mode=self.atoms.mode,
            text=text,
        )

    def _tick(self) -> None:
        s = self.runner.snapshot()
        if s.seq != self._hist_seq:
            self._hist_seq = s.seq
            h = self._hist
            if h["round"] and s.energy["round"] < h["round"][-1]:  # a reset
                for v in h.values():
                    v.clear()
            if not h["round"] or s.energy["round"] > h["round"][-1]:  # a new energy sum
                h["round"].append(s.energy["round"])
                h["total"].append(s.energy["total"])
                h["kinetic"].append(s.energy["kinetic"])
                h["momentum"].append(float(np.linalg.norm(s.momentum)))
            if len(h["round"]) > 2000:  # keep the plot light: every other sample of the past
                for k in h:
                    h[k] = h[k][::2]
        now = time.perf_counter()
        if now - self._last_plot > 0.25 and len(self._hist["round"]) > 1:
            self._last_plot = now
            h = self._hist
            data = [np.asarray(h[k], float) for k in ("round", "total", "kinetic", "momentum")]
            data[1] = data[1] - data[1][0]  # H holds the bonds' potential at rest, a large constant
            self.gui_plot.data = tuple(data)

    def start(self):
        self.runner.start()
        return super().start()

    def close(self) -> None:
        self.runner.stop()
        super().close()


class TrajectoryView(_ViewBase):
    """Plays recorded frames with a timeline: ``rounds`` (F,) int and ``frames(i) -> (N, 3)``.

    ``traj`` is anything with ``groups`` (N,), ``bonds`` (B, 2), ``rounds`` (F,),
    ``positions(i) -> (N, 3)`` and optionally ``desired`` (B,), ``velocities(i)`` and ``gravity``.
    ``follow``: the camera keeps the model framed (the atoms that move between the first frame and
    the last), switchable on the page.
    """

    def __init__(
        self,
        traj,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        fps: float = 30.0,
        sphere_limit: int = SPHERE_LIMIT,
        title: str = "previs",
        desired: np.ndarray | None = None,
        gravity: np.ndarray | None = None,
        follow: bool = True,
    ) -> None:
        self.traj = traj
        self.rounds = np.asarray(traj.rounds, np.int64)
        p0 = np.asarray(traj.positions(0), float)
        moving = np.nonzero(np.any(np.asarray(traj.positions(len(self.rounds) - 1), float) != p0, axis=1))[0]
        bonds = np.asarray(getattr(traj, "bonds", np.zeros((0, 2))), np.int64).reshape(-1, 2)
        desired = getattr(traj, "desired", None) if desired is None else desired
        gravity = getattr(traj, "gravity", None) if gravity is None else gravity
        if desired is None or len(desired) != len(bonds):
            desired = np.linalg.norm(p0[bonds[:, 1]] - p0[bonds[:, 0]], axis=1) if len(bonds) else np.zeros(0)
        super().__init__(
            positions=p0,
            groups=traj.groups,
            bonds=bonds,
            desired=desired,
            gravity=gravity,
            host=host,
            port=port,
            fps=fps,
            sphere_limit=sphere_limit,
            title=title,
            follow=follow,
            follow_atoms=moving if len(moving) else None,
        )
        self._frame = 0
        self._cache: tuple[int, np.ndarray] = (0, p0)
        self._playing = True
        self._t_last = time.perf_counter()
        gui = self.server.gui
        with gui.add_folder("Playback"):
            self.gui_play = gui.add_button_group("", ("Play", "Pause"))
            self.gui_time = gui.add_slider(
                "Frame", min=0, max=max(len(self.rounds) - 1, 1), step=1, initial_value=0
            )
            self.gui_rate = gui.add_slider("Frames/s", min=1, max=60, step=1, initial_value=int(min(fps, 30)))
            self.gui_status = gui.add_html(self._status())

        @self.gui_play.on_click
        def _(_e) -> None:
            self._playing = self.gui_play.value == "Play"

        @self.gui_time.on_update
        def _(_e) -> None:
            self._frame = int(guard.bounded(self.gui_time.value, 0, len(self.rounds) - 1, self._frame))
            self._dirty.set()

    def _current(self):
        i = self._frame
        if self._cache[0] != i:
            self._cache = (i, np.asarray(self.traj.positions(i), float))
        vel = None
        if self._colour_mode == "speed":
            if hasattr(self.traj, "velocities"):
                vel = np.asarray(self.traj.velocities(i), float)
            elif i > 0:  # speed from the previous frame's positions, per round
                dr = max(int(self.rounds[i] - self.rounds[i - 1]), 1)
                vel = (self._cache[1] - np.asarray(self.traj.positions(i - 1), float)) / dr
        return i, self._cache[1], vel

    def _is_moving(self) -> bool:
        return self._playing

    def _status(self) -> str:
        i = self._frame
        state = "playing" if self._playing else "paused"
        text = (
            f"round <b>{int(self.rounds[i])}</b> &middot; frame {i + 1}/{len(self.rounds)} &middot; {state}"
        )
        return _status_html(
            round=int(self.rounds[i]), frame=self.frames_sent, state=state, mode=self.atoms.mode, text=text
        )

    def _push(self) -> None:
        now = time.perf_counter()
        if self._playing and now - self._t_last >= 1.0 / guard.bounded(self.gui_rate.value, 1, 60, 30):
            self._t_last = now
            self._frame = (self._frame + 1) % len(self.rounds)
            self.gui_time.value = self._frame  # type: ignore[misc]  # viser's setter is apart from its getter
        super()._push()
