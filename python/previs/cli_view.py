"""``previs view``, ``previs render``, ``previs plot`` and ``previs export``: seeing a run.

``view SCENE|TRAJ`` serves the live browser view (or plays a trajectory with a timeline);
``render`` lays out rows of frames like the paper's figures (and ``--video`` writes a run as
MP4/GIF); ``plot`` draws energy, momentum and kinetic energy per component; ``export --html``
writes one self-contained HTML animation. All need the ``view`` extra; each says so if missing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import trust as _trust
from .errors import PrevisError

__all__ = ["register"]


def _need_view_extra():
    try:
        import viser  # noqa: F401
    except ImportError:
        raise PrevisError("this command needs the view extra: pip install 'previs[view]'") from None


def _common() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    _trust.add_option(c)
    return c


def register(sub) -> None:
    common = _common()
    p = sub.add_parser(
        "view", parents=[common], help="live 3-D view of a scene in the browser (or play a trajectory)"
    )
    p.add_argument("target", help="scene file (.toml) or trajectory (.gsd)")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (default: 127.0.0.1, this machine only)"
    )
    p.add_argument("--port", type=int, default=8080, help="port (default: 8080; the next free one if taken)")
    p.add_argument("--speed", type=int, default=10, help="rounds per frame (default: 10)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second sent to the page (default: 30)")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument(
        "--rounds",
        type=int,
        default=None,
        help="a scene: stop there, showing it is done (default: the scene's rounds); Play runs on",
    )
    p.add_argument(
        "--no-follow",
        dest="follow",
        action="store_false",
        help="a fixed camera (by default it follows the model; a checkbox on the page switches it)",
    )
    p.add_argument(
        "--sphere-limit",
        type=int,
        default=None,
        help="draw points instead of spheres above this many atoms (default: 10000)",
    )
    p.set_defaults(func=_view)

    p = sub.add_parser("render", parents=[common], help="figure: rows of frames at given rounds (or --video)")
    p.add_argument("target", nargs="?", help="scene file or trajectory (or give --scene, repeatable)")
    p.add_argument(
        "--scene", action="append", default=[], help="a row: scene file or trajectory (repeatable)"
    )
    p.add_argument(
        "--label", action="append", default=[], help="row label, one per row (default: scene name)"
    )
    p.add_argument(
        "--rounds",
        action="append",
        default=[],
        help="comma-separated rounds (default: 0,250,350,450,700); once for all rows or once per row",
    )
    p.add_argument("--out", default=None, help="image to write (default: figure.png)")
    p.add_argument(
        "--quality",
        choices=("final", "preview"),
        default="final",
        help="final: ray-traced (OVITO Tachyon); preview: fast rasterised (default: final)",
    )
    p.add_argument("--size", default="480x360", help="panel size in pixels, WxH (default: 480x360)")
    p.add_argument(
        "--colour-by",
        choices=("component", "height", "speed", "strain"),
        default="component",
        help="height: darker where atoms sank since round 0, lighter where they rose",
    )
    p.add_argument(
        "--same-camera", action="store_true", help="one camera for all rows (variants of one scene)"
    )
    p.add_argument("--elevation", type=float, default=25.0, help="camera elevation in degrees (default: 25)")
    p.add_argument(
        "--turn", type=float, default=20.0, help="camera turn about the up axis, degrees (default: 20)"
    )
    p.add_argument(
        "--mark",
        type=int,
        action="append",
        default=[],
        help="draw this atom black (repeatable), to show turning",
    )
    p.add_argument("--zoom", type=float, default=1.0, help="closer than the default framing (> 1) or further")
    p.add_argument(
        "--follow",
        action="store_true",
        help="frame each panel on its own atoms (a video: the camera moves with the model)",
    )
    p.add_argument(
        "--mesh",
        action="store_true",
        help="draw the mesh components' and robot links' meshes over their atoms",
    )
    p.add_argument("--title", default=None, help="a title above the figure (or on every video frame)")
    p.add_argument("--video", default=None, help="instead of a figure, write the run as .mp4 or .gif")
    p.add_argument("--every", type=int, default=None, help="video: rounds between frames (default: 10)")
    p.add_argument("--last", type=int, default=None, help="video: last round (default: the scene's rounds)")
    p.add_argument("--quiet", "-q", action="store_true", help="video: no progress bar")
    p.set_defaults(func=_render)

    p = sub.add_parser(
        "plot", parents=[common], help="energy, momentum and kinetic energy per component over rounds"
    )
    p.add_argument("target", help="trajectory (.gsd) or scene file")
    p.add_argument("--out", default=None, help="image to write (default: TARGET's name + .png)")
    p.add_argument("--every", type=int, default=10, help="a scene: rounds between samples (default: 10)")
    p.add_argument("--last", type=int, default=None, help="a scene: last round (default: the scene's rounds)")
    p.set_defaults(func=_plot)

    p = sub.add_parser(
        "export", parents=[common], help="write a self-contained HTML animation (plays offline)"
    )
    p.add_argument("target", help="trajectory (.gsd) or scene file")
    p.add_argument("--html", required=True, help="the .html file to write")
    p.add_argument(
        "--every",
        type=int,
        default=None,
        help="rounds between frames (default: every recorded frame; a scene: 20)",
    )
    p.add_argument("--last", type=int, default=None, help="last round (default: all)")
    p.add_argument("--fps", type=float, default=30.0, help="playback frames per second (default: 30)")
    p.set_defaults(func=_export)


def _source(target):
    from .view.source import open_source

    return open_source(target)


def _check_address(host: str, port: int) -> None:
    """``--host`` and ``--port`` usable here, checked before the server tries (viser would retry
    1,000 ports on an address this machine does not have, then hang)."""
    import socket

    if not 0 <= port <= 65535:
        raise PrevisError(f"--port must be between 0 and 65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
        with socket.socket(infos[0][0], socket.SOCK_STREAM) as s:
            s.bind((infos[0][4][0], 0))
    except (OSError, UnicodeError) as e:
        raise PrevisError(f"cannot serve on --host {host!r}: {getattr(e, 'strerror', None) or e}") from None


def _view(args) -> int:
    _need_view_extra()
    from .view.app import SPHERE_LIMIT, LiveView, TrajectoryView

    _check_address(args.host, args.port)
    src = _source(args.target)
    limit = SPHERE_LIMIT if args.sphere_limit is None else args.sphere_limit
    title = f"previs: {src.label}"
    view: TrajectoryView | LiveView
    if src.recorded:
        if args.rounds is not None:
            raise PrevisError("--rounds stops a live scene; a trajectory plays the frames it holds")
        view = TrajectoryView(
            src.traj,
            host=args.host,
            port=args.port,
            fps=args.fps,
            sphere_limit=limit,
            title=title,
            desired=src.desired,
            gravity=src.gravity,
            follow=args.follow,
        )
    else:
        if args.rounds is not None and args.rounds < 0:
            raise PrevisError(f"--rounds must be >= 0, got {args.rounds}")
        end = args.rounds
        if end is None and src.scene is not None:
            end = src.scene.rounds
        from .view.meshes import MeshOverlay

        view = LiveView(
            src.sim,
            meshes=MeshOverlay.of(src.scene, src.sim.names, src.sim.world.positions),
            host=args.host,
            port=args.port,
            speed=args.speed,
            fps=args.fps,
            playing=not args.paused,
            sphere_limit=limit,
            title=title,
            rounds=end,
            follow=args.follow,
        )
    view.start()
    what = "trajectory" if src.recorded else "scene"
    print(
        f"previs view: {what} {src.label!r}, {src.n_atoms} atoms drawn as {view.atoms.mode}"
        + (f" (points above {limit} atoms)" if view.atoms.mode == "spheres" else f" (more than {limit})")
    )
    print(f"open {view.url} in a browser (Ctrl-C to stop)", flush=True)
    if not src.recorded and end is not None:
        print(f"it stops at round {end:,}, showing it is done (Play on the page runs on)", flush=True)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"note: serving on {args.host}: other machines reach the page, but only with the URL's "
            "token (keep it secret; replace 127.0.0.1 in both places by this machine's address)",
            file=sys.stderr,
        )
    view.serve_forever()
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise PrevisError(f"--size takes WIDTHxHEIGHT, for example 480x360, got {text!r}") from None
    return w, h


def _render(args) -> int:
    _need_view_extra()
    from . import render
    from .view.source import parse_rounds

    targets = ([args.target] if args.target else []) + list(args.scene)
    if not targets:
        raise PrevisError("render needs a scene or trajectory (or --scene, once per row)")
    sources = [_source(t) for t in targets]
    n = sources[0].n_atoms
    bad = [m for m in args.mark if not 0 <= m < min(s.n_atoms for s in sources)]
    if bad:
        raise PrevisError(f"--mark {bad[0]}: no such atom (the model has atoms 0..{n - 1})")
    if args.zoom <= 0:
        raise PrevisError(f"--zoom must be > 0, got {args.zoom:g}")
    camera = {"elevation": args.elevation, "turn": args.turn, "margin": 1.0 / args.zoom}
    if args.video:
        # what a figure takes but a video of one run cannot: refused, never ignored
        for given, why in (
            (len(sources) > 1, "--video takes one scene or trajectory"),
            (args.rounds, "--video takes its frames from --every and --last, not --rounds"),
            (args.label, "--label names a figure's rows; a video has one scene (--title puts text on it)"),
            (args.same_camera, "--same-camera shares a camera between a figure's rows; a video has one row"),
            (args.out, "--video names the file to write; --out is a figure's"),
            (args.mesh, "--mesh draws the meshes on a figure, not a video"),
        ):
            if given:
                raise PrevisError(why)
        if args.every is not None and args.every < 1:
            raise PrevisError(f"--every must be >= 1, got {args.every}")
        from .cli_run import _Progress

        bar = _Progress(0, "video", args.quiet, unit="frames")
        try:
            r = render.write_video(
                sources[0],
                args.video,
                every=args.every or 10,
                last=args.last,
                size=_size(args.size),
                quality="preview" if args.quality == "preview" else "final",
                colour_by=args.colour_by,
                camera=camera,
                marks=args.mark,
                follow=args.follow,
                title=args.title,
                progress=bar.frames,
            )
        finally:
            bar.stop()
        print(f"wrote {args.video}: {r['frames']} frames in {r['seconds']:.1f} s ({r['backend']})")
        return 0
    if args.every is not None or args.last is not None:
        raise PrevisError("--every and --last choose a video's frames; a figure takes --rounds")
    if args.label and len(args.label) != len(sources):
        raise PrevisError(f"--label given {len(args.label)} times for {len(sources)} rows")
    rounds = [parse_rounds(r) for r in (args.rounds or ["0,250,350,450,700"])]
    if len(rounds) not in (1, len(sources)):
        raise PrevisError(
            f"--rounds given {len(rounds)} times for {len(sources)} rows: once, or once per row"
        )
    out = args.out or "figure.png"
    r = render.render_figure(
        sources,
        rounds if len(rounds) > 1 else rounds[0],
        out,
        quality=args.quality,
        size=_size(args.size),
        colour_by=args.colour_by,
        row_labels=args.label or None,
        title=args.title,
        same_camera=args.same_camera,
        camera=camera,
        marks=args.mark,
        follow=args.follow,
        mesh=args.mesh,
    )
    print(f"wrote {out}: {r['panels']} panels in {r['seconds']:.1f} s ({r['backend']})")
    return 0


def _plot(args) -> int:
    _need_view_extra()
    from . import render

    src = _source(args.target)
    out = args.out or str(Path(args.target).with_suffix(".png"))
    d = render.plot_diagnostics(src, out, every=args.every, last=args.last)
    print(f"wrote {out}: {len(d['round'])} samples, rounds {int(d['round'][0])}..{int(d['round'][-1])}")
    return 0


def _export(args) -> int:
    _need_view_extra()
    from .view.export import export_html

    src = _source(args.target)
    every = args.every or (1 if src.recorded else 20)  # a trajectory: frames whose round divides by it
    r = export_html(src, args.html, every=every, last=args.last, fps=args.fps)
    print(f"wrote {args.html}: {r['frames']} frames, {r['bytes'] / 1e6:.1f} MB, atoms as {r['mode']}")
    return 0
