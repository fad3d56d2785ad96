"""Measure the live view in headless Chromium: distinct states per second the page receives and
the frames it draws, and where the machine's time goes meanwhile.

    python -m previs.view.bench [--seconds 6] [--out results.json]
    python -m previs.view.bench --fluid 100000 --fluid 1000000    # dam breaks of that many atoms

For each model (the paper's scenes, and gases of 10^4 and 10^5 atoms drawn as spheres and as
points), it starts a :class:`~previs.view.LiveView` (rounds as fast as possible, one frame of
rounds per engine call, paced at 30 frames a second as by default; ``--max-speed`` for flat out),
opens the page, and reports over a window of ``--seconds``:

- ``received_fps``: distinct states of the atoms the page received per second. The page counts
  them itself (a script wraps its ``Worker``, which holds viser's websocket): every batch the
  worker hands the page's main thread that carries a new positions buffer for the atoms. The
  view sends positions only for a state it has not sent (a new round, or a reset), so each one is
  a distinct state; a state the page had not taken when a newer one came is never sent (viser
  keeps the newest update of a node's property), so none is counted twice. Nothing is copied
  out of the browser for counting: the page is driven over the DevTools protocol without its
  Network domain (:class:`Page`).
- ``received_mb_s``: megabytes of positions those states carried per second.
- ``sent_fps``: distinct states the server pushed (into viser's outgoing buffer; a page that is
  behind skips to the newest, so this can exceed ``received_fps``).
- ``precision``: of the positions sent (float16 for points, float32 for spheres: see
  :data:`~previs.view.app.POINTS_REACH`).
- ``drawn_fps``: the page's requestAnimationFrame rate; ``rounds_per_s``.
- ``cpu``: cores busy over the window, by who: ``engine`` (the simulation thread and the
  engine's workers), ``frames`` (the view's frame thread: colours, encoding), ``server`` (viser's
  event loop: serialising, the websocket), ``browser`` (Chromium's page and its worker: decoding,
  three.js), ``webgl`` (Chromium's GPU process: the software WebGL drawing), ``bench`` (this
  module's own thread); ``rest`` is what was left of the machine's cores (idle, or other work).

The machine's WebGL is software (SwiftShader) when Chromium runs with --disable-gpu: a real GPU
draws far faster, and leaves the cores that SwiftShader takes here to the engine and the server.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

from ..simulation import Simulation
from .app import LiveView
from .testing import ARGS, chromium_path, gas

_RAF = """() => { window.__previsFrames = 0; const f = () => { window.__previsFrames++;
  requestAnimationFrame(f); }; requestAnimationFrame(f); }"""

# Counts, in the page, the batches the websocket worker hands the main thread that carry a new
# positions buffer for the atoms (points or spheres), and their bytes.
COUNT_STATES = """(() => {
  const W = window.Worker;
  window.__previsStates = 0; window.__previsBytes = 0;
  window.Worker = class extends W {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (e) => {
        const d = e.data;
        if (!d || d.type !== "message_batch") return;
        for (const m of d.messages) {
          if (m.type !== "SceneNodeUpdateMessage" || m.name !== "/atoms" || !m.updates) continue;
          const a = m.updates.points || m.updates.batched_positions;
          if (a) { window.__previsStates++; window.__previsBytes += a.byteLength; }
        }
      });
    }
  };
})();"""

_TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(path: str) -> float:
    """utime + stime of a /proc stat file, in seconds (0 if it is gone)."""
    try:
        with open(path) as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / _TICK


def _children() -> dict[int, int]:
    """pid -> parent pid of every process."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    out[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
    return out


def cpu_by_part(view: LiveView) -> dict[str, float]:
    """CPU seconds used so far by the parts of a measurement (see the module's ``cpu``)."""
    me = os.getpid()
    tids = {
        "engine": view.runner._thread.native_id,
        "frames": view._thread.native_id,
        "server": getattr(view.server._websock_server, "_server_thread", None),
    }
    tids["server"] = getattr(tids["server"], "native_id", None)
    out = dict.fromkeys(("engine", "frames", "server", "browser", "webgl", "bench"), 0.0)
    known = {t for t in tids.values() if t}
    for part, tid in tids.items():
        if tid:
            out[part] += _cpu_s(f"/proc/{me}/task/{tid}/stat")
    main = threading.main_thread().native_id
    for t in os.listdir(f"/proc/{me}/task"):  # the engine's workers; the main thread is this one's
        tid = int(t)
        if tid not in known:
            out["bench" if tid == main else "engine"] += _cpu_s(f"/proc/{me}/task/{t}/stat")
    parents = _children()
    below = {me}
    grew = True
    while grew:
        grew = False
        for pid, ppid in parents.items():
            if ppid in below and pid not in below:
                below.add(pid)
                grew = True
    for pid in below - {me}:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                gpu = b"--type=gpu-process" in f.read()
        except OSError:
            continue
        part = "webgl" if gpu else "browser"
        out[part] += _cpu_s(f"/proc/{pid}/stat")
    return out


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Page:
    """One page of a headless Chromium (the tests' flags, :data:`~previs.view.testing.ARGS`; as
    root, without the right to raise its own priority, as a user's browser runs), driven over the
    DevTools protocol with its Page and Runtime domains only. (Playwright turns
    on the Network domain, which copies every websocket frame out of the browser, base64-encoded:
    0.6 of a core at 10^5 atoms, a cost no user's browser has.)"""

    def __init__(self, viewport: tuple[int, int] = (1000, 700)) -> None:
        import websockets.sync.client

        self._profile = tempfile.TemporaryDirectory()
        args = [chromium_path(), *ARGS, f"--user-data-dir={self._profile.name}", "--remote-debugging-port=0",
                f"--window-size={viewport[0]},{viewport[1]}", "about:blank"]  # fmt: skip
        if os.geteuid() == 0 and shutil.which("setpriv"):
            # As root Chromium raises its GPU process (the software WebGL) to nice -8, ahead of the
            # engine; a user's browser cannot. Without CAP_SYS_NICE it stays at 0, as theirs does.
            args = ["setpriv", "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", "--", *args]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        active = Path(self._profile.name) / "DevToolsActivePort"
        t0 = time.perf_counter()
        while not (active.exists() and active.read_text().count("\n") >= 1):
            if time.perf_counter() - t0 > 30 or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("headless Chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(active.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as r:
            target = next(t for t in json.load(r) if t["type"] == "page")
        self._ws = websockets.sync.client.connect(target["webSocketDebuggerUrl"], max_size=None)
        self._id = 0
        self.call("Page.enable")

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:  # events (of the Page domain) are passed over
            m = json.loads(self._ws.recv(timeout=120))
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})

    def evaluate(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float) -> None:
        t0 = time.perf_counter()
        while not self.evaluate(expression):
            if time.perf_counter() - t0 > timeout:
                raise TimeoutError(f"waited {timeout:g} s for {expression}")
            time.sleep(0.1)

    def close(self) -> None:
        if hasattr(self, "_ws"):
            self._ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._profile.cleanup()


def measure(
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
    page = Page()
    try:
        page.call("Page.addScriptToEvaluateOnNewDocument", source=COUNT_STATES)
        t_load = time.perf_counter()
        page.call("Page.navigate", url=view.url)
        page.wait_for("+document.querySelector('#previs-status')?.dataset.frame > 5", timeout=120)
        load_s = time.perf_counter() - t_load
        page.evaluate(f"({_RAF})()")
        time.sleep(warmup)  # let a backlog of frames drain before the window opens

        def sample():
            return page.evaluate(
                "[performance.now(), window.__previsFrames, window.__previsStates, window.__previsBytes]"
            )

        a = sample()
        sent = lambda: getattr(view, "states_sent", view.frames_sent)  # noqa: E731  (older views: frames)
        r0, s0, c0 = view.runner.snapshot().round, sent(), cpu_by_part(view)
        t0 = time.perf_counter()
        time.sleep(seconds)
        b = sample()
        t1 = time.perf_counter()
        r1, s1, c1 = view.runner.snapshot().round, sent(), cpu_by_part(view)
        dt, dt_page = t1 - t0, (b[0] - a[0]) / 1000
        cpu = {k: round((c1[k] - c0[k]) / dt, 2) for k in c0}
        cpu["rest"] = round(max((os.cpu_count() or 1) - sum(cpu.values()), 0.0), 2)
        return {
            "model": name, "atoms": view.atoms.n, "mode": view.atoms.mode,
            "precision": getattr(view.atoms, "precision", "float32"), "load_s": round(load_s, 2),
            "sent_fps": round((s1 - s0) / dt, 1),
            "received_fps": round((b[2] - a[2]) / dt_page, 1),
            "received_mb_s": round((b[3] - a[3]) / dt_page / 1e6, 1),
            "drawn_fps": round((b[1] - a[1]) / dt_page, 1),
            "rounds_per_s": round((r1 - r0) / dt, 1),
            "cpu": cpu,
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
    from .. import scenefile

    ap = argparse.ArgumentParser(prog="python -m previs.view.bench")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--warmup", type=float, default=3.0, help="seconds before the window opens")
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
    for name, make, limit, speed in cases:
        row = measure(make(), name, sphere_limit=limit, seconds=a.seconds, speed=speed, max_speed=a.max_speed,
                      warmup=a.warmup)  # fmt: skip
        print(json.dumps(row), flush=True)
        rows.append(row)
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
