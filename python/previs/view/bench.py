"""Measure the live view in headless Chromium: frames per second the page receives and draws.

    python -m previs.view.bench [--seconds 6] [--out results.json]
    python -m previs.view.bench --fluid 100000 --fluid 1000000    # dam breaks of that many atoms

For each model (the paper's scenes, and gases of 10^4 and 10^5 atoms drawn as spheres and as
points), it starts a :class:`~previs.view.LiveView` (rounds as fast as possible, one frame of
rounds per engine call, paced at 30 frames a second as by default; ``--max-speed`` for flat out),
opens the page, and reports over a window of ``--seconds``:
``sent_fps`` (frames the server pushed), ``received_fps`` (websocket messages the browser
received per second: about one per frame, each frame being sent as one atomic batch; the plot
and status line ride in the same batches), ``drawn_fps`` (the page's requestAnimationFrame rate) and
``rounds_per_s``. The machine's WebGL is software (SwiftShader) when Chromium runs with
--disable-gpu: a real GPU draws far faster; these numbers are a floor.
"""

from __future__ import annotations

import argparse
import json
import socket
import tempfile
import time
from pathlib import Path

from ..simulation import Simulation
from .app import LiveView
from .testing import gas, launch

_RAF = """() => { window.__previsFrames = 0; const f = () => { window.__previsFrames++;
  requestAnimationFrame(f); }; requestAnimationFrame(f); }"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure(
    browser,
    sim: Simulation,
    name: str,
    *,
    sphere_limit: int,
    seconds: float,
    speed: int = 1,
    max_speed: bool = False,
    warmup: float = 3.0,
) -> dict:
    view = LiveView(sim, port=_port(), speed=speed, fps=30, playing=True, sphere_limit=sphere_limit)
    view.runner.max_speed = max_speed
    view.start()
    page = browser.new_page()
    frames: list[float] = []  # websocket messages from the server, as the browser receives them
    page.on("websocket", lambda ws: ws.on("framereceived", lambda _p: frames.append(time.perf_counter())))
    try:
        t_load = time.perf_counter()
        page.goto(view.url)
        page.wait_for_function(
            "() => +document.querySelector('#previs-status')?.dataset.frame > 5", timeout=120_000
        )
        load_s = time.perf_counter() - t_load
        page.evaluate(_RAF)
        page.wait_for_timeout(warmup * 1000)  # let a backlog of frames drain before the window opens

        def sample():
            return page.evaluate("() => [performance.now(), window.__previsFrames]")

        a = sample()
        r0, s0, n0 = view.runner.snapshot().round, view.frames_sent, len(frames)
        t0 = time.perf_counter()
        page.wait_for_timeout(seconds * 1000)  # (Playwright delivers the events while it waits)
        b = sample()
        t1 = time.perf_counter()
        r1, s1, n1 = view.runner.snapshot().round, view.frames_sent, len(frames)
        return {
            "model": name, "atoms": view.atoms.n, "mode": view.atoms.mode, "load_s": round(load_s, 2),
            "sent_fps": round((s1 - s0) / (t1 - t0), 1),
            "received_fps": round((n1 - n0) / (t1 - t0), 1),
            "drawn_fps": round((b[1] - a[1]) / ((b[0] - a[0]) / 1000), 1),
            "rounds_per_s": round((r1 - r0) / (t1 - t0), 1),
        }  # fmt: skip
    finally:
        page.close()
        view.close()


def dam_break(n: int) -> Simulation:
    """A dam break of about ``n`` fluid atoms (docs/fluids.md): a column 2.5 k wide, k deep and
    4 k high at denseness 0.1 (``k = n^(1/3)``) at one end of a tank 10 k long of held atoms 2 apart."""
    from .. import fluids as F
    from .. import scene as S

    k = n ** (1 / 3)
    sc = S.Scene(tau=0.02)
    sc.add(F.open_box("tank", (10 * k, k + 2.5, 4.2 * k), spacing=2.0))
    sc.add(F.fluid("water", "box", size=(2.5 * k, k, 4 * k), center=(-3.75 * k + 1.6, 0, 2 * k + 1.6),
                   count=n, gravity=(0, 0, -0.002), damping=0.0005))  # fmt: skip
    sc.collide("water", "tank")
    return sc.simulation()


def main(argv=None) -> int:
    from playwright.sync_api import sync_playwright

    from .. import scenefile

    ap = argparse.ArgumentParser(prog="python -m previs.view.bench")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--scenes", default=str(Path(scenefile.__file__).resolve().parents[2] / "scenes" / "paper")
    )
    ap.add_argument("--max-speed", action="store_true", help="rounds as fast as possible")
    ap.add_argument("--skip-large-spheres", action="store_true", help="leave out 10^5 atoms as spheres")
    ap.add_argument("--fluid", type=int, action="append", metavar="N",
                    help="only a dam break of N fluid atoms, drawn as points (repeatable)")  # fmt: skip
    a = ap.parse_args(argv)
    cases = []
    for f in ("rod-rod", "balls-on-surface", "ring-inelastic"):
        path = Path(a.scenes) / f"{f}.toml"
        cases.append((f, lambda p=path: scenefile.load(p).simulation(), 10**9, 10))
    for n in (10_000, 100_000):
        cases.append((f"gas-{n}", lambda n=n: gas(n), 10**9, 1))  # spheres
        cases.append((f"gas-{n}", lambda n=n: gas(n), 0, 1))  # points
    if a.fluid:
        cases = [(f"dam-break-{n}", lambda n=n: dam_break(n), 0, 1) for n in a.fluid]
    if a.skip_large_spheres:
        cases = [c for c in cases if not (c[0] == "gas-100000" and c[2])]
    rows = []
    with sync_playwright() as pw, tempfile.TemporaryDirectory() as prof:
        browser = launch(pw, prof, {"width": 1000, "height": 700})
        for name, make, limit, speed in cases:
            row = measure(browser, make(), name, sphere_limit=limit, seconds=a.seconds, speed=speed,
                          max_speed=a.max_speed)  # fmt: skip
            print(json.dumps(row), flush=True)
            rows.append(row)
        browser.close()
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
