"""The live view in a real headless Chromium: it loads cleanly and offline, draws spheres, pauses
and plays, pokes an atom by dragging, and shuts down."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from previs import Model, World
from previs.simulation import Simulation
from previs.view import LiveView
from previs.view.testing import PageLog, balls_on_surface, coloured_pixels, launch, screenshot_rgb

VIEWPORT = {"width": 1000, "height": 700}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def nobody_listens(port: int) -> bool:
    """No server accepts connections on the port (closed connections may linger in TIME_WAIT)."""
    with socket.socket() as s:
        try:
            s.connect(("127.0.0.1", port))
        except ConnectionRefusedError:
            return True
        return False


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with sync_playwright() as pw:
        b = launch(pw, str(tmp_path_factory.mktemp("chromium-profile")), VIEWPORT)
        yield b
        b.close()


def status(page) -> dict:
    el = page.locator("#previs-status")
    return {k: el.get_attribute(f"data-{k}") for k in ("round", "state", "frame", "mode")}


def wait_round_above(page, r: int, timeout: float = 20.0) -> int:
    t0 = time.time()
    while time.time() - t0 < timeout:
        now = int(status(page)["round"])
        if now > r:
            return now
        time.sleep(0.1)
    raise AssertionError(f"round counter stuck at {status(page)['round']} (waited for > {r})")


def open_view(browser, view):
    page = browser.new_page()
    log = PageLog(page)
    page.goto(view.url)
    page.wait_for_selector("#previs-status", timeout=30_000)
    return page, log


def test_page_loads_offline_draws_spheres_pauses_and_plays(browser):
    port = free_port()
    # A small surface: the page renders in software on a shared CI machine.
    view = LiveView(balls_on_surface(side=11), port=port, speed=5, fps=15).start()
    try:
        assert view.server.get_host() == "127.0.0.1"
        page, log = open_view(browser, view)
        wait_round_above(page, 20)
        page.wait_for_timeout(1500)  # let the first frames draw
        assert status(page)["mode"] == "spheres"
        img = screenshot_rgb(page, clip={"x": 0, "y": 0, "width": 640, "height": 700})  # left of the panel
        assert coloured_pixels(img) > 5000, "no coloured spheres in the screenshot"

        page.get_by_role("button", name="Pause").click()
        page.wait_for_timeout(500)
        r1 = int(status(page)["round"])
        page.wait_for_timeout(1000)
        assert int(status(page)["round"]) == r1, "round counter moved while paused"
        assert status(page)["state"] == "paused"

        page.get_by_role("button", name="Round").click()
        page.wait_for_timeout(700)
        assert int(status(page)["round"]) == r1 + 1, "single round did not advance by one"

        page.get_by_role("button", name="Play").click()
        wait_round_above(page, r1 + 20)

        page.get_by_role("button", name="Reset").click()
        page.wait_for_timeout(300)
        assert int(status(page)["round"]) < r1

        assert not log.errors, f"console errors: {log.errors}"
        assert not log.foreign(), f"requests beyond loopback: {log.foreign()}"
        page.close()
    finally:
        view.close()


def one_atom_and_two_anchors() -> Simulation:
    """Atom 0 at the origin (the middle of the screen), two far atoms to frame it; no forces."""
    m = Model([[0.0, 0.0, 0.0], [-6.0, 0.0, 0.0], [6.0, 0.0, 0.0]], tau=0.05, groups=[0, 1, 1])
    return Simulation(World(m), {"ball": np.array([0]), "anchors": np.array([1, 2])})


def test_dragging_an_atom_pulls_it_toward_the_pointer(browser):
    port = free_port()
    view = LiveView(one_atom_and_two_anchors(), port=port, speed=2, fps=15).start()
    try:
        page, log = open_view(browser, view)
        wait_round_above(page, 5)
        page.wait_for_timeout(1000)
        cx, cy = 500, 350
        # the atom is drawn at the middle of the screen
        img = screenshot_rgb(page, clip={"x": cx - 20, "y": cy - 20, "width": 40, "height": 40})
        assert coloured_pixels(img) > 400, "atom 0 not at the middle of the screen"
        before = view.runner.snapshot().positions[0].copy()
        page.mouse.move(cx, cy)
        page.mouse.down()
        for k in range(1, 21):  # drag right and up, then hold
            page.mouse.move(cx + 8 * k, cy - 3 * k)
            page.wait_for_timeout(30)
        page.wait_for_timeout(1500)
        page.mouse.up()
        after = view.runner.snapshot().positions
        moved = np.linalg.norm(after[0] - before)
        assert moved > 0.5, f"dragged atom moved only {moved:.3f}"
        assert np.allclose(after[1:], [[-6, 0, 0], [6, 0, 0]]), "atoms that were not dragged moved"
        # Chromium's note on viser's client calling preventDefault in a passive touch/wheel
        # listener during a drag is harmless (the drag works, as measured above); anything else fails.
        passive = "Unable to preventDefault inside passive event listener invocation."
        assert not [e for e in log.errors if e != passive], f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()


def test_server_shuts_down_cleanly(browser):
    port = free_port()
    before = {t.name for t in threading.enumerate()}
    view = LiveView(one_atom_and_two_anchors(), port=port).start()
    page, _ = open_view(browser, view)
    view.close()
    assert not view.runner._thread.is_alive() and not view._thread.is_alive()
    time.sleep(0.3)
    assert nobody_listens(port), "the server still accepts connections after close()"
    left = {t.name for t in threading.enumerate()} - before
    assert not [n for n in left if n.startswith("previs")], f"threads left running: {left}"
    page.close()


def test_points_mode_click_picks_an_atom_for_the_gizmo(browser):
    port = free_port()
    view = LiveView(one_atom_and_two_anchors(), port=port, fps=15, sphere_limit=0).start()
    try:
        page, log = open_view(browser, view)
        assert status(page)["mode"] == "points"
        page.wait_for_timeout(1000)
        page.mouse.click(500, 350)  # atom 0 is drawn at the middle of the screen
        t0 = time.time()
        while view._gizmo is None and time.time() - t0 < 10:
            time.sleep(0.1)
        assert view._gizmo is not None, "a click on the atom gave no gizmo"
        assert np.allclose(view._gizmo.position, [0, 0, 0])
        # what dragging the gizmo does: pull atom 0 toward it while held
        view.runner.poke(0, np.array([0.0, 2.0, 0.0]))
        wait_moved = time.time()
        while view.runner.snapshot().positions[0, 1] < 0.3 and time.time() - wait_moved < 15:
            time.sleep(0.1)
        view.runner.poke(None)
        assert view.runner.snapshot().positions[0, 1] >= 0.3
        assert not log.errors, f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()


def drifting_block() -> Simulation:
    """Eight bonded atoms (a 2 x 2 x 2 block) moving along +x at 0.1 radii per round, and a held
    atom left behind at the origin (held: the camera does not follow it)."""
    block = np.array([[x, y, z] for z in (0, 2) for y in (0, 2) for x in (0, 2)], float) + [0, -1, -1]
    pos = np.vstack([block, [[-3.0, 0.0, 0.0]]])
    vel = np.zeros((9, 3))
    vel[:8, 0] = 2.0  # tau 0.05: 0.1 per round
    bonds = [(i, k) for i in range(8) for k in range(i + 1, 8)]
    m = Model(pos, tau=0.05, velocities=vel, bonds=bonds, groups=[0] * 8 + [1], held=[8])
    return Simulation(World(m), {"block": np.arange(8), "post": np.array([8])})


def centre_pixels(page) -> int:
    return coloured_pixels(screenshot_rgb(page, clip={"x": 300, "y": 200, "width": 300, "height": 300}))


def test_the_view_follows_a_model_that_moves_away_and_can_stay_put(browser):
    view = LiveView(drifting_block(), port=free_port(), speed=5, fps=15).start()
    try:
        page, log = open_view(browser, view)
        assert page.get_by_label("Follow the model").is_checked()  # on by default
        wait_round_above(page, 300)  # 30 radii along x: far out of the first framing
        page.get_by_role("button", name="Pause").click()
        page.wait_for_timeout(1500)
        centre = view.runner.snapshot().positions[:8].mean(axis=0)
        assert centre[0] > 30 and abs(view.shift[0] - (centre[0] - 1.0)) < 0.6  # the block's start: x = 1
        assert centre_pixels(page) > 2000, "the block left the picture while followed"
        page.get_by_label("Follow the model").click()  # off: the block goes its way
        t0 = time.time()
        while view.gui_follow.value and time.time() - t0 < 10:
            time.sleep(0.1)
        shift = view.shift.copy()
        page.get_by_role("button", name="Play").click()
        wait_round_above(page, int(status(page)["round"]) + 300, timeout=60)
        page.get_by_role("button", name="Pause").click()
        page.wait_for_timeout(1500)
        assert np.array_equal(view.shift, shift), "it kept following with follow off"
        assert centre_pixels(page) < 200, "the block stayed in the picture with follow off"
        assert not log.errors, f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()


def test_a_live_scene_stops_at_its_rounds_says_so_and_play_runs_on(browser):
    view = LiveView(balls_on_surface(side=5), port=free_port(), speed=7, fps=15, rounds=100).start()
    try:
        page, log = open_view(browser, view)
        t0 = time.time()
        while status(page)["state"] != "done" and time.time() - t0 < 30:
            time.sleep(0.1)
        assert (status(page)["round"], status(page)["state"]) == ("100", "done")
        assert "the scene's 100 rounds" in page.locator("#previs-status").inner_text()
        page.wait_for_timeout(800)
        assert status(page)["round"] == "100", "it ran on past the scene's rounds"
        page.get_by_role("button", name="Play").click()
        wait_round_above(page, 150)
        page.get_by_role("button", name="Reset").click()  # and stops at them again
        t0 = time.time()
        while status(page)["state"] != "done" and time.time() - t0 < 30:
            time.sleep(0.1)
        assert status(page)["round"] == "100"
        assert not log.errors, f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()


def choose_colour(page, mode: str) -> None:
    page.get_by_label("Colour by").click()
    page.get_by_role("option", name=mode).click()
    page.wait_for_timeout(800)


def test_colouring_by_strain_or_speed_shows_its_colour_bar(browser):
    view = LiveView(balls_on_surface(side=9), port=free_port(), speed=5, fps=15).start()
    try:
        page, log = open_view(browser, view)
        wait_round_above(page, 50)
        scale = page.locator("#previs-scale")
        assert scale.count() == 0 or not scale.is_visible(), "a colour bar for component colours"
        choose_colour(page, "bond strain")
        page.wait_for_selector("#previs-scale", state="visible", timeout=15_000)
        assert scale.get_attribute("data-mode") == "bond strain" and scale.get_attribute("data-hi") == "0.05"
        assert "0 %" in scale.inner_text() and "5 %" in scale.inner_text()
        bar = page.locator("#previs-scale-bar").bounding_box()
        assert bar["width"] > 100
        img = screenshot_rgb(page, clip=bar)
        assert coloured_pixels(img) > 0.8 * bar["width"] * bar["height"], "the bar shows no colours"
        low, high = np.median(img[:, 3], axis=0), np.median(img[:, -4], axis=0)  # inside the rounded ends
        assert abs(low - (68, 1, 84)).max() < 25 and abs(high - (253, 231, 37)).max() < 25  # the ramp's ends
        choose_colour(page, "speed")
        page.get_by_role("button", name="Pause").click()
        page.wait_for_timeout(800)
        top = np.linalg.norm(view.runner.snapshot().velocities, axis=1).max()
        assert scale.get_attribute("data-mode") == "speed"
        assert float(scale.get_attribute("data-hi")) == pytest.approx(top, rel=1e-5) and top > 0
        choose_colour(page, "component")
        page.wait_for_selector("#previs-scale", state="hidden", timeout=15_000)  # no bar for components
        assert not log.errors, f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()


def test_the_readmes_live_view_example_serves_and_stops(browser):
    import os
    import re
    import signal
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    blocks = re.findall(r"```python\n(.*?)```", (root / "README.md").read_text(), re.S)
    (code,) = [b for b in blocks if "LiveView" in b]
    with subprocess.Popen(  # the with block closes its pipes (a ResourceWarning otherwise)
        [sys.executable, "-c", code],
        cwd=root,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ) as p:
        try:
            line = p.stdout.readline()
            assert line.startswith("open http://127.0.0.1:"), line + p.stderr.read() if p.poll() else line
            page = browser.new_page()
            log = PageLog(page)
            page.goto(line.split()[1])
            page.wait_for_selector("#previs-status", timeout=30_000)
            wait_round_above(page, 20)
            assert status(page)["mode"] == "spheres" and not log.errors
            page.close()
            p.send_signal(signal.SIGINT)  # Ctrl-C: the example closes the view and ends cleanly
            assert p.wait(20) == 0 and "Traceback" not in p.stderr.read()
        finally:
            if p.poll() is None:
                p.kill()
