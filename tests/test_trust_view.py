"""The live view obeys only its own page: the launch's token, the Origin check, bounded controls.

A real headless Chromium opens the printed URL (it connects) and the bare address (refused); raw
WebSocket clients stand in for another page, another origin and forged messages."""

from __future__ import annotations

import math
import socket
import time
from urllib.parse import parse_qs, urlsplit

import msgspec
import numpy as np
import pytest
import viser
from playwright.sync_api import sync_playwright
from viser import _messages as vm
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from previs.view import LiveView
from previs.view.guard import origin_ok, poke_target
from previs.view.testing import balls_on_surface, launch

PROTOCOL = f"viser-v{viser.__version__}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def view():
    v = LiveView(balls_on_surface(side=7), port=free_port(), speed=2, fps=15).start()
    yield v
    v.close()


def ws_url(view, token: str | None) -> str:
    base = f"ws://127.0.0.1:{view.server.get_port()}/"
    return base + (f"?token={token}" if token is not None else "")


def refused(url: str, origin: str | None = None) -> bool:
    """Whether the view closes a connection to ``url`` before sending it the scene."""
    headers = {"Origin": origin} if origin else None
    with connect(url, subprotocols=[PROTOCOL], additional_headers=headers, open_timeout=10) as ws:
        try:
            ws.recv(timeout=5)
            return False
        except ConnectionClosed as e:
            return e.rcvd is not None and e.rcvd.code == 1008
        except TimeoutError:
            return False


def send(ws, message) -> None:
    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def wait_clients(view, n: int, timeout: float = 30.0) -> None:
    t0 = time.time()
    while len(view.server.get_clients()) != n and time.time() - t0 < timeout:
        time.sleep(0.1)
    assert len(view.server.get_clients()) == n


def test_the_printed_url_carries_a_fresh_secret(view):
    q = parse_qs(urlsplit(view.url).query)
    token = parse_qs(urlsplit(q["websocket"][0]).query)["token"][0]
    assert token == view.token and len(token) >= 32
    other = LiveView(balls_on_surface(side=3), port=free_port(), playing=False)
    try:
        assert other.token != view.token
    finally:
        other.close()


def test_only_the_page_with_the_token_connects(view, tmp_path):
    with sync_playwright() as pw:
        b = launch(pw, str(tmp_path / "profile"))
        try:
            good = b.new_page()
            good.goto(view.url)
            good.wait_for_selector("#previs-status", timeout=30_000)
            wait_clients(view, 1)
            bare = b.new_page()  # the address without the token: viser's page, but refused
            bare.goto(f"http://127.0.0.1:{view.server.get_port()}/")
            bare.wait_for_timeout(3000)
            assert len(view.server.get_clients()) <= 1
            assert bare.locator("#previs-status").count() == 0
            r0 = view.runner.snapshot().round
            time.sleep(1.0)
            assert view.runner.snapshot().round > r0  # the simulation goes on
        finally:
            b.close()


def test_raw_clients_need_the_token_and_the_view_s_origin(view):
    assert refused(ws_url(view, None))
    assert refused(ws_url(view, "not-the-token"))
    # a page of another origin that learnt the token still cannot drive the view
    assert refused(ws_url(view, view.token), origin="http://evil.example")
    assert refused(ws_url(view, view.token), origin=f"http://127.0.0.1:{view.server.get_port() + 1}")
    assert not refused(ws_url(view, view.token), origin=f"http://127.0.0.1:{view.server.get_port()}")
    assert not refused(ws_url(view, view.token))  # a script (no Origin) with the token


def test_origin_rule():
    assert origin_ok("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert origin_ok("http://localhost:8080", "127.0.0.1:8080")
    assert not origin_ok("http://localhost:8081", "127.0.0.1:8080")
    assert not origin_ok("http://evil.example", "127.0.0.1:8080")
    assert not origin_ok("null", "127.0.0.1:8080")


def test_forged_control_values_are_bounded_on_the_server(view):
    runner = view.runner
    with connect(ws_url(view, view.token), subprotocols=[PROTOCOL], open_timeout=10) as ws:
        ws.recv(timeout=10)  # accepted: the scene arrives
        # a page registers with its first camera message; this one forges the rest
        camera = vm.ViewerCameraMessage((1, 0, 0, 0), (0, 0, 20), 1, 0.1, 1e3, 600, 800, (0, 0, 0), (0, 0, 1))
        send(ws, camera)
        wait_clients(view, 1)
        send(ws, vm.GuiUpdateMessage(view.gui_speed._impl.uuid, {"value": 7}))
        t0 = time.time()
        while runner.speed != 7 and time.time() - t0 < 10:  # an honest message is obeyed
            time.sleep(0.05)
        assert runner.speed == 7
        for value in (10**12, -5, math.nan, "fast"):
            send(ws, vm.GuiUpdateMessage(view.gui_speed._impl.uuid, {"value": value}))
            time.sleep(0.3)
            assert 1 <= runner.speed <= 500
        # a drag toward NaN, far away, or of an atom that does not exist is ignored
        n = view.runner.world.model.n_atoms
        for atom, end in ((0, (math.nan, 0.0, 0.0)), (0, (1e300, 0.0, 0.0)), (n + 5, (0.0, 0.0, 1.0))):
            send(
                ws,
                vm.SceneNodeDragMessage(
                    "update",
                    view.atoms.handle.name,
                    atom,
                    (0.0, 0.0, 0.0),
                    (0.0, 0.0),
                    end,
                    (0.0, 0.0),
                    "left",
                    None,
                ),
            )
        time.sleep(0.5)
        assert runner._poke is None
        ws.send(b"\x00garbage")  # a message that is not viser's: that client only is dropped
        time.sleep(0.5)
    r0 = runner.snapshot().round
    time.sleep(1.0)
    assert runner.error is None and runner.snapshot().round > r0
    assert np.isfinite(runner.snapshot().positions).all()


def test_poke_target_rule():
    pos = np.zeros((2, 3))
    assert poke_target([1, 2, 3], pos).tolist() == [1, 2, 3]
    assert poke_target([math.inf, 0, 0], pos) is None
    assert poke_target([2e4, 0, 0], pos) is None
    assert poke_target("abc", pos) is None
