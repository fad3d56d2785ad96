"""Figures, plots and videos of a run: ``previs render``, ``previs plot``, ``--video``.

:func:`render_figure` lays out rows of frames like the paper's Figures 1-3: one row per scene (or
trajectory), one panel per round, each panel labelled with its round and each row with its
scene. Panels are drawn by OVITO's Python module: ``quality="final"`` ray-traces them with its
Tachyon renderer (ambient occlusion, shadows, antialiasing), ``"preview"`` uses OVITO's fast
rasterising renderer. Where OVITO cannot be imported or cannot render, a matplotlib renderer of
shaded discs stands in, and :data:`last_backend` (and the command's output) says so.

:func:`plot_diagnostics` draws energy, momentum and kinetic energy per component over the
rounds; :func:`write_video` an MP4 or GIF of a run. Coloured by speed or bond strain, a figure
has a colour bar at its right and every video frame one at its foot, with the scale's numbers
(one scale for the whole figure or video). Needs the ``view`` extra.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PrevisError
from .view import colours
from .view.camera import Follow, up_for, view_direction
from .view.source import Source

__all__ = ["render_figure", "render_panels", "plot_diagnostics", "write_video", "Camera", "last_backend"]

last_backend = ""  # which renderer drew the last panels: "ovito-tachyon", "ovito-opengl", "matplotlib"


class Camera:
    """A fixed perspective camera for a row of panels: it frames every atom of every panel.

    ``direction`` (3,) unit vector of the line of sight, ``position`` (3,), ``fov`` radians."""

    def __init__(
        self,
        frames: Sequence[np.ndarray],
        up: np.ndarray,
        fov_deg: float = 35.0,
        elevation: float = 25.0,
        turn: float = 20.0,
        margin: float = 1.0,
    ) -> None:
        # Frame every atom of every panel, but not atoms that flew far off: the box is clamped to
        # the first panel's box grown by half its size each way (plus 2 radii).
        f0 = np.asarray(frames[0])
        lo0, hi0 = f0.min(axis=0), f0.max(axis=0)
        grow = (hi0 - lo0) / 2 + 2
        allp = np.vstack(frames)
        lo = np.maximum(allp.min(axis=0), lo0 - grow) - 1
        hi = np.minimum(allp.max(axis=0), hi0 + grow) + 1
        self.centre = (lo + hi) / 2
        self.up = np.asarray(up, float)
        self.direction = view_direction(self.up, elevation, turn)
        self.fov = np.radians(fov_deg)
        # distance so that the bounding sphere of the atoms fits the narrower field of view
        r = float(np.linalg.norm(hi - lo)) / 2
        self.distance = max(r, 2.0) / np.sin(self.fov / 2) * margin
        self.position = self.centre - self.direction * self.distance

    def moved(self, position: np.ndarray, look_at: np.ndarray) -> Camera:
        """The same camera (field of view, up) at ``position``, looking at ``look_at``."""
        out = object.__new__(Camera)
        out.__dict__.update(self.__dict__)
        out.position, out.centre = np.asarray(position, float), np.asarray(look_at, float)
        d = out.centre - out.position
        out.distance = float(np.linalg.norm(d))
        out.direction = d / out.distance
        return out


COLOUR_BY = ("component", "height", "speed", "strain")


def _colours(
    src: Source,
    pos: np.ndarray,
    vel: np.ndarray | None,
    by: str,
    initial: np.ndarray | None = None,
    up: np.ndarray | None = None,
    top: float | None = None,
) -> np.ndarray:
    if by not in COLOUR_BY:
        raise PrevisError(f"colour by one of {', '.join(COLOUR_BY)}, not {by!r}")
    if by == "speed" and vel is not None:
        return colours.by_speed(vel, top)
    if by == "strain":
        return colours.by_strain(pos, src.bonds, src.desired)
    if by == "height" and initial is not None and up is not None:
        return colours.by_height(src.groups, pos, initial, up, bonds=src.bonds)
    return colours.by_component(src.groups)


def colour_scale(by: str, states) -> tuple[str, float] | None:
    """(title, top) of the colour bar for ``by`` over ``states``, or None where the colours have
    no scale. Speed runs from 0 to the fastest atom of any of the states (radii per unit time),
    so one scale holds for all; bond strain ``| |d| - r | / max(r, 1)`` from 0 to 5 %."""
    if by == "speed":
        vels = [s.velocities for s in states if s.velocities is not None]
        return ("speed", max((colours.top_speed(v) for v in vels), default=0.0))
    if by == "strain":
        return ("bond strain", colours.STRAIN_FULL)
    return None


def _ticks(by: str, top: float) -> list[tuple[float, str]]:
    if by == "strain":
        return [(0.0, "0 %"), (0.5, f"{50 * top:g} %"), (1.0, f"≥ {100 * top:g} %")]
    return [(0.0, "0"), (0.5, f"{top / 2:.3g}"), (1.0, f"{top:.3g}")]


def _bar_on(im, by: str, scale: tuple[str, float]) -> None:
    """Draw the colour bar of ``scale`` at the foot of the PIL image ``im`` (a video frame)."""
    from PIL import ImageDraw, ImageFont

    title, top = scale
    w, h = im.size
    bw, bh = max(w // 3, 90), 10
    x0, y0 = w - bw - 12, h - bh - 22
    grad = colours.ramp(np.linspace(0.0, 1.0, bw))
    im.paste(_image(np.repeat(grad[None], bh, axis=0)), (x0, y0))
    d = ImageDraw.Draw(im)
    font = ImageFont.load_default(size=11)
    d.rectangle((x0 - 1, y0 - 1, x0 + bw, y0 + bh), outline=(120, 120, 120))
    d.text((x0 + bw, y0 - 3), title, fill=(30, 30, 30), font=font, anchor="rb")
    for t, text in _ticks(by, top):  # PIL's own font has no "≥"
        d.text((x0 + t * (bw - 1), y0 + bh + 2), text.replace("≥", ">="), fill=(30, 30, 30), font=font,
               anchor="lt" if t == 0 else ("rt" if t == 1 else "mt"))  # fmt: skip


def _image(a: np.ndarray):
    from PIL import Image

    return Image.fromarray(np.ascontiguousarray(a, np.uint8))


# -- panel renderers -----------------------------------------------------------------------------
MESH_RGB, MESH_TRANSPARENCY = (0.6, 0.68, 0.8), 0.6  # the source meshes of --mesh, over the atoms
MESH_ATOM_RADIUS = 0.5  # with --mesh the atoms are drawn at half radius, so the mesh around them shows


def _ovito_panels(frames, cols, cam: Camera, size, quality: str, meshes=None) -> list[np.ndarray]:
    # (ovito's type stub lacks OpenGLRenderer, which ovito.vis exports: hence the ignore below)
    from ovito.data import DataCollection
    from ovito.pipeline import Pipeline, StaticSource
    from ovito.vis import OpenGLRenderer, TachyonRenderer, TriangleMeshVis, Viewport  # type: ignore[attr-defined]
    from PIL import Image

    global last_backend
    if quality == "final":
        renderer = TachyonRenderer(
            ambient_occlusion=True,
            shadows=True,
            antialiasing=True,
            antialiasing_samples=8,
            ambient_occlusion_samples=12,
        )
        last_backend = "ovito-tachyon"
    else:
        renderer = OpenGLRenderer()
        last_backend = "ovito-opengl"
    out = []
    with tempfile.TemporaryDirectory(prefix="previs-render-") as tmp:
        for k, (pos, col) in enumerate(zip(frames, cols)):
            dc = DataCollection()
            p = dc.create_particles(count=len(pos))
            p.create_property("Position", data=pos)
            radius = MESH_ATOM_RADIUS if meshes else 1.0
            p.create_property("Radius", data=np.full(len(pos), radius))
            p.create_property("Color", data=col.astype(float) / 255.0)
            for pm in meshes[k] if meshes else []:  # half-transparent, over the atoms
                vis = TriangleMeshVis(color=MESH_RGB, transparency=MESH_TRANSPARENCY, backface_culling=False)
                tm = dc.triangle_meshes.create(pm.name, vis=vis)
                tm.set_vertices(pm.placed())
                tm.set_faces(pm.faces)
            pipe = Pipeline(source=StaticSource(data=dc))
            pipe.add_to_scene()
            try:
                vp = Viewport(
                    type=Viewport.Type.Perspective,
                    camera_pos=tuple(cam.position),
                    camera_dir=tuple(cam.direction),
                    camera_up=tuple(cam.up),
                    fov=cam.fov,
                )
                f = os.path.join(tmp, f"p{k}.png")
                vp.render_image(size=size, filename=f, background=(1.0, 1.0, 1.0), renderer=renderer)
                out.append(np.asarray(Image.open(f).convert("RGB")))
            finally:
                pipe.remove_from_scene()
    return out


def _matplotlib_panels(frames, cols, cam: Camera, size, meshes=None) -> list[np.ndarray]:
    """Fallback: perspective-projected discs, far to near, each shaded like a lit sphere."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    global last_backend
    last_backend = "matplotlib"
    d = cam.direction
    right = np.cross(d, cam.up)
    right /= np.linalg.norm(right)
    upv = np.cross(right, d)
    f = 1 / np.tan(cam.fov / 2)
    out = []
    for k, (pos, col) in enumerate(zip(frames, cols)):
        rel = pos - cam.position
        z = rel @ d
        keep = z > 0.5
        x, y, z, c = (rel @ right)[keep], (rel @ upv)[keep], z[keep], col[keep]
        radius = MESH_ATOM_RADIUS if meshes else 1.0
        sx, sy, sr = f * x / z, f * y / z, radius * f / z  # normalised device units
        fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
        ax = fig.add_axes((0, 0, 1, 1))
        aspect = size[0] / size[1]
        ax.set_xlim(-aspect, aspect)
        ax.set_ylim(-1, 1)
        ax.set_aspect("equal")
        ax.axis("off")
        order = np.argsort(-z)
        for i in order:  # three discs make a lit sphere: body, shade ring, highlight
            base = c[i] / 255.0
            ax.add_patch(plt.Circle((sx[i], sy[i]), sr[i], color=base * 0.55, lw=0))
            ax.add_patch(
                plt.Circle((sx[i] - 0.12 * sr[i], sy[i] + 0.12 * sr[i]), sr[i] * 0.82, color=base, lw=0)
            )
            hl = np.minimum(base * 0.4 + 0.6, 1)
            ax.add_patch(
                plt.Circle((sx[i] - 0.35 * sr[i], sy[i] + 0.35 * sr[i]), sr[i] * 0.25, color=hl, lw=0)
            )
        for pm in meshes[k] if meshes else []:  # half-transparent triangles over the discs
            from matplotlib.collections import PolyCollection

            v = pm.placed() - cam.position
            vz = np.maximum(v @ d, 0.5)
            tri = np.stack([f * (v @ right) / vz, f * (v @ upv) / vz], axis=1)[pm.faces]
            ax.add_collection(PolyCollection(tri, facecolors=(*MESH_RGB, 0.12), edgecolors="none"))
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        out.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    return out


def render_panels(
    frames, cols, cam: Camera, size=(480, 360), quality: str = "final", meshes=None
) -> list[np.ndarray]:
    """Images (H, W, 3) uint8 of atoms at ``frames`` [(N, 3)] coloured ``cols`` [(N, 3) uint8],
    seen by ``cam``; ``meshes``: per frame, the :class:`~previs.view.meshes.PlacedMesh` list to
    draw half-transparent over the atoms. OVITO where it works, else matplotlib (see
    :data:`last_backend`)."""
    if quality not in ("final", "preview"):
        raise PrevisError(f"quality must be 'final' or 'preview', got {quality!r}")
    if os.environ.get("PREVIS_RENDERER") != "matplotlib":
        try:
            return _ovito_panels(frames, cols, cam, size, quality, meshes)
        except ImportError as e:
            reason = f"OVITO is not importable ({e})"
        except Exception as e:  # OVITO present but cannot render here (no Vulkan/OpenGL, ...)
            reason = f"OVITO could not render ({type(e).__name__}: {e})"
        print(f"previs: {reason}; drawing with matplotlib instead")
    return _matplotlib_panels(frames, cols, cam, size, meshes)


# -- figures -------------------------------------------------------------------------------------
def render_figure(
    sources: Sequence[Source],
    rounds: Sequence[Any],
    out: str | Path,
    *,
    quality: str = "final",
    size: tuple[int, int] = (480, 360),
    colour_by: str = "component",
    row_labels: Sequence[str] | None = None,
    title: str | None = None,
    same_camera: bool = False,
    camera: dict | None = None,
    marks: Sequence[int] = (),
    follow: bool = False,
    mesh: bool = False,
) -> dict:
    """A grid of panels: one row per source, one column per round, written to ``out`` (PNG, PDF...).

    ``rounds``: one list of rounds for every row, or a list of lists (one per row, of equal lengths).

    Each row has its own fixed camera (``same_camera``: one for every row, for variants of one
    scene); ``marks``: atoms drawn black, to show turning (a ring rolling); ``camera``: keywords
    for :class:`Camera` (``elevation``, ``turn``, ``fov_deg``, ``margin``); ``follow``: frame each
    panel on its own atoms (a model that sinks or flies off stays in the picture); ``mesh``: draw
    the source meshes of mesh components and robot links half-transparent over their atoms
    (:class:`~previs.view.meshes.MeshOverlay`), the atoms at half radius inside them (a row whose
    scene has no mesh is an error).
    Returns ``{"seconds", "backend", "panels"}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    per_row = (
        [list(r) for r in rounds] if rounds and not np.isscalar(rounds[0]) else [list(rounds)] * len(sources)
    )
    if len(per_row) != len(sources):
        raise PrevisError(f"{len(per_row)} lists of rounds for {len(sources)} rows: give one, or one per row")
    if len({len(r) for r in per_row}) != 1:
        raise PrevisError("every row needs the same number of rounds")
    rows = []
    overlays = []
    for src, rr in zip(sources, per_row):
        if mesh:
            from .view.meshes import MeshOverlay

            overlay = MeshOverlay.of(src.scene, src.names, src.at([0])[0].positions)
            if overlay is None:
                raise PrevisError(f"--mesh: {src.label} has no mesh component or robot link to draw")
            overlays.append(overlay)
        states = src.at(rr)
        rows.append((src, states))
    views = []  # (up, the frames of the row)
    for src, states in rows:
        up = up_for(src.gravity if src.gravity is not None else np.zeros(3))
        views.append((up, [s.positions for s in states]))
    if same_camera:
        allf = [f for _, fr in views for f in fr]
        shared = Camera(allf, views[0][0], **(camera or {}))
        cams = [shared for _ in views]
    else:
        cams = [Camera(fr, up, **(camera or {})) for up, fr in views]
    scale = colour_scale(colour_by, [s for _, states in rows for s in states])
    top = scale[1] if scale else None
    images = []
    for k, ((src, states), cam) in enumerate(zip(rows, cams)):
        placed = [overlays[k].at(s.positions) for s in states] if mesh else None
        p0 = src.at([0])[0].positions if colour_by == "height" else None
        cols = [_colours(src, s.positions, s.velocities, colour_by, p0, cam.up, top) for s in states]
        for col in cols:
            col[[m for m in marks if m < len(col)]] = (25, 25, 25)
        if follow:  # each panel framed on its own atoms, the line of sight kept
            kw = camera or {}
            images.append(
                [render_panels([s.positions], [c], Camera([s.positions], cam.up, **kw), size, quality,
                               [placed[i]] if placed else None)[0]
                 for i, (s, c) in enumerate(zip(states, cols))]
            )  # fmt: skip
        else:
            images.append(render_panels([s.positions for s in states], cols, cam, size, quality, placed))
    nr, nc = len(rows), len(per_row[0])
    w, h = size[0] / 100, size[1] / 100
    label_w = 0.35 if nr > 1 or row_labels else 0.0
    bar_w = 1.0 if scale else 0.0
    fig = plt.figure(figsize=(nc * w + label_w + bar_w, nr * h + (0.3 if title else 0)), dpi=100)
    top = 1 - (0.3 / fig.get_figheight() if title else 0)
    for r, row in enumerate(images):
        for c, img in enumerate(row):
            x0 = (label_w + c * w) / fig.get_figwidth()
            y0 = top - (r + 1) * h / fig.get_figheight()
            ax = fig.add_axes((x0, y0, w / fig.get_figwidth(), h / fig.get_figheight()))
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            for s in ax.spines.values():
                s.set_color("0.8")
            ax.text(
                0.03,
                0.95,
                f"{int(rows[r][1][c].round)}",
                transform=ax.transAxes,
                va="top",
                ha="left",
                fontsize=12,
                fontweight="bold",
                color="0.15",
            )
        if label_w:
            label = row_labels[r] if row_labels else rows[r][0].label
            fig.text(
                label_w / 2 / fig.get_figwidth(),
                top - (r + 0.5) * h / fig.get_figheight(),
                label,
                rotation=90,
                ha="center",
                va="center",
                fontsize=11,
            )
    if scale:  # one scale for every panel, at the right
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import ListedColormap, Normalize

        fw, fh = fig.get_figwidth(), fig.get_figheight()
        span = min(nr * h * 0.8, 3.0)  # inches, centred on the rows
        middle = top - nr * h / 2 / fh
        cax = fig.add_axes(((label_w + nc * w + 0.15) / fw, middle - span / 2 / fh, 0.15 / fw, span / fh))
        cmap = ListedColormap(colours.ramp(np.linspace(0, 1, 256)) / 255.0)
        bar = fig.colorbar(ScalarMappable(Normalize(0, scale[1] or 1.0), cmap), cax=cax)
        bar.set_ticks([t * scale[1] for t, _ in _ticks(colour_by, scale[1])],
                      labels=[text for _, text in _ticks(colour_by, scale[1])])  # fmt: skip
        bar.ax.tick_params(labelsize=8)
        grey = colour_by == "strain" and span >= 1.6  # room to say what grey atoms are
        bar.set_label(scale[0] + ("; grey: no bonds" if grey else ""), fontsize=8)
    if title:
        fig.text(0.5, 1 - 0.15 / fig.get_figheight(), title, ha="center", va="center", fontsize=12)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return {"seconds": time.perf_counter() - t0, "backend": last_backend, "panels": nr * nc}


# -- plots ---------------------------------------------------------------------------------------
def diagnostics(src: Source, every: int = 10, last: int | None = None) -> dict[str, np.ndarray]:
    """Per state: ``round`` (F,), energy parts (F,) (``total``, ``kinetic``, ``bond``, ``collision``,
    ``gravity``; NaN without the scene), ``momentum`` (F, 3), and ``kinetic:<component>`` (F,)
    = tau/2 sum |v|^2 over the component's atoms."""
    world = src.world_for_diagnostics()
    tau = src.tau if src.tau is not None else (world.model.tau if world is not None else 1.0)
    rows: dict[str, list] = {"round": [], "momentum": []}
    for s in src.frames(every, last):
        rows["round"].append(s.round)
        v = s.velocities if s.velocities is not None else np.zeros_like(s.positions)
        rows["momentum"].append(v.sum(axis=0))
        if world is not None:
            world.set_state(s.positions, v, s.round)
            for k, val in world.energy().items():
                rows.setdefault(k, []).append(val)
        for name, idx in src.names.items():
            rows.setdefault(f"kinetic:{name}", []).append(tau / 2 * float((v[idx] ** 2).sum()))
    if world is None:
        rows["kinetic"] = list(np.sum([rows[f"kinetic:{n}"] for n in src.names], axis=0))
    return {k: np.asarray(v, float) for k, v in rows.items()}


def _logged(src: Source) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """The trajectory's scalar logs (grip forces, joint angles, motor efforts), by kind."""
    traj = getattr(src, "traj", None)
    if traj is None or not hasattr(traj, "logs"):
        return {}
    out: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for name, (values, kind) in traj.logs().items():
        if values.shape[1] == 1 and kind:
            out.setdefault(kind, {})[name] = (np.asarray(traj.rounds), values[:, 0])
    return out


def plot_diagnostics(src: Source, out: str | Path, every: int = 10, last: int | None = None) -> dict:
    """Energy (total H and its parts), |momentum| and its components, kinetic energy per component,
    over the rounds; three stacked plots written to ``out``, and one more per kind of reading the
    trajectory logs (contact forces, joint angles: in the scene's units if it has them). Returns
    the data plotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = diagnostics(src, every, last)
    r = d["round"]
    logged = _logged(src)
    fig, axs = plt.subplots(3 + len(logged), 1, figsize=(8, 9 + 2.6 * len(logged)), sharex=True,
                            constrained_layout=True)  # fmt: skip
    ax = axs[0]
    if "total" in d:
        for k, style in (
            ("total", "-"),
            ("kinetic", "--"),
            ("bond", ":"),
            ("collision", ":"),
            ("gravity", "-."),
        ):
            if k in d and np.any(d[k] != d[k][0]):
                lab = "H (total)" if k == "total" else k
                ax.plot(r, d[k] - d[k][0], style, label=lab, lw=2 if k == "total" else 1)
        # the potentials carry large constants (r^2 ln s): changes show what moves between parts
        ax.set_ylabel(f"energy change since round {int(r[0])}")
    else:
        ax.plot(r, d["kinetic"], label="kinetic")
        ax.set_ylabel("kinetic energy (no scene: no potential)")
    ax.legend(fontsize=8, ncols=3)
    ax.set_title(f"{src.label}: energy, momentum, kinetic energy per component")
    ax = axs[1]
    p = d["momentum"]
    ax.plot(r, np.linalg.norm(p, axis=1), "k-", lw=2, label="|p|")
    for i, axis in enumerate("xyz"):
        ax.plot(r, p[:, i], lw=1, label=f"p{axis}")
    ax.set_ylabel("momentum (sum of v)")
    ax.legend(fontsize=8, ncols=4)
    ax = axs[2]
    for g, name in enumerate(src.names):
        ax.plot(r, d[f"kinetic:{name}"], color=colours.PALETTE[g % len(colours.PALETTE)] / 255, label=name)
    ax.set_ylabel("kinetic energy")
    ax.legend(fontsize=8, ncols=3)
    units = getattr(src.scene, "units", None)
    for ax, (kind, series) in zip(axs[3:], logged.items()):
        for name, (rounds, values) in series.items():
            ax.plot(rounds, values if units is None else units.to(values, kind), lw=1, label=name)
        ax.set_ylabel(f"{kind} ({units.label(kind)})" if units is not None else f"{kind} (atom units)")
        ax.legend(fontsize=8, ncols=2)
    axs[-1].set_xlabel("round" if units is None else f"round (1 round = {units.text['time']})")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return d


# -- video ---------------------------------------------------------------------------------------
def write_video(
    src: Source,
    out: str | Path,
    *,
    every: int = 10,
    last: int | None = None,
    fps: int = 30,
    size: tuple[int, int] = (640, 480),
    quality: str = "preview",
    colour_by: str = "component",
    camera: dict | None = None,
    marks: Sequence[int] = (),
    follow: bool = False,
    title: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict:
    """An MP4 (H.264, imageio-ffmpeg) or GIF of the run, a frame every ``every`` rounds, each
    labelled with its round.

    ``camera``: keywords for :class:`Camera` (``elevation``, ``turn``, ``fov_deg``, ``margin``),
    which frames the first frame; ``follow``: the camera moves with the model's atoms that are not
    held and backs away as they spread (:class:`~previs.view.camera.Follow`, as in the live view);
    ``marks``: atoms drawn black; ``title``: drawn at the top of every frame. ``progress(done,
    total, stage)`` is called as frames are computed (``stage`` "computing") and rendered
    ("rendering"). Returns ``{"frames", "seconds", "backend"}``."""
    import imageio.v3 as iio
    from PIL import Image, ImageDraw, ImageFont

    t0 = time.perf_counter()
    out = Path(out)
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise PrevisError(f"--video writes .mp4 or .gif, not {out.suffix or 'no suffix'!r}")
    up = up_for(src.gravity if src.gravity is not None else np.zeros(3))
    total = src.frame_count(every, last)
    tell = progress or (lambda done, total, stage: None)
    states = []
    for s in src.frames(every, last):
        states.append(s)
        tell(len(states), total, "computing")
    total = len(states)
    cam0 = Camera([states[0].positions], up, **(camera or {}))
    moving = None if src.held is None else np.nonzero(~src.held)[0]
    fit = (camera or {}).get("margin", 1.0) / np.sin(cam0.fov / 2)  # as Camera frames a radius
    follower = Follow(states[0].positions, moving, fit=fit) if follow else None
    scale = colour_scale(colour_by, states)
    top = scale[1] if scale else None
    font = ImageFont.load_default(size=max(11, size[1] // 30))
    imgs = []
    batch = 1 if follow else 16
    for k in range(0, total, batch):
        chunk = states[k : k + batch]
        cam = cam0
        if follower is not None:
            moved = follower.update(chunk[0].positions, cam0.position, cam0.centre)
            if moved is not None:
                cam0 = cam0.moved(*moved)
            cam = cam0
        cols = [
            _colours(src, s.positions, s.velocities, colour_by, states[0].positions, up, top) for s in chunk
        ]
        for c in cols:
            c[list(marks)] = (25, 25, 25)
        for s, img in zip(chunk, render_panels([s.positions for s in chunk], cols, cam, size, quality)):
            im = Image.fromarray(img)
            d = ImageDraw.Draw(im)
            d.text((10, 8), f"round {s.round}", fill=(30, 30, 30), font=font)
            if title:
                d.text((size[0] / 2, 8), title, fill=(30, 30, 30), font=font, anchor="mt")
            if scale:
                _bar_on(im, colour_by, scale)
            imgs.append(np.asarray(im))
        tell(len(imgs), total, "rendering")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        iio.imwrite(out, np.stack(imgs), extension=".gif", duration=1000 / fps, loop=0)
    else:
        iio.imwrite(out, np.stack(imgs), extension=".mp4", fps=fps)
    return {"frames": len(imgs), "seconds": time.perf_counter() - t0, "backend": last_backend}
