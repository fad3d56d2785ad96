"""One self-contained HTML file that plays a run offline: viser's scene serializer and its
prebuilt client, the frames embedded in the page (zstd-compressed, base64).

The page has viser's playback bar: play/pause, the time and a timeline slider, and a speed
choice. Each frame's round is shown as a label in the scene. Nothing is fetched: the page works
from ``file://`` with no network.
"""

from __future__ import annotations

import contextlib
import io
import socket
import time
from pathlib import Path

from . import colours
from .source import Source

__all__ = ["export_html"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def export_html(
    src: Source,
    out: str | Path,
    *,
    every: int = 10,
    last: int | None = None,
    fps: float = 30.0,
    sphere_limit: int | None = None,
) -> dict:
    """Write ``out``: the run of ``src`` (a frame every ``every`` rounds up to ``last``), played at
    ``fps`` frames per second. Returns ``{"frames", "bytes", "seconds", "mode"}``."""
    from .app import SPHERE_LIMIT, AtomsNode, frame_scene, quiet_server

    t0 = time.perf_counter()
    states = list(src.frames(every, last))
    # A private server on loopback only holds the scene while it is serialized; no page connects.
    server = quiet_server("127.0.0.1", _free_port())
    try:
        frame_scene(server, states[0].positions, src.gravity)
        atoms = AtomsNode(
            server,
            states[0].positions,
            colours.by_component(src.groups),
            SPHERE_LIMIT if sphere_limit is None else sphere_limit,
        )
        top = states[0].positions.max(axis=0) + 2.0  # the round, above the atoms' highest corner
        label = server.scene.add_label("/round", f"{src.label}: round {states[0].round}", position=tuple(top))
        rec = server.get_scene_serializer()
        for s in states[1:]:
            rec.insert_sleep(1.0 / fps)
            atoms.update(s.positions)
            label.text = f"{src.label}: round {s.round}"
        rec.insert_sleep(1.0 / fps)
        html = rec.as_html()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(html, encoding="utf-8")
    return {
        "frames": len(states),
        "bytes": out.stat().st_size,
        "seconds": time.perf_counter() - t0,
        "mode": atoms.mode,
    }
