"""The self-contained HTML export, played in headless Chromium from file:// with no network, and
the trajectory view (``previs view TRAJ``) with its timeline."""

from __future__ import annotations

import time

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from previs import scenefile
from previs.cli import main
from previs.trajectory import record
from previs.view import TrajectoryView
from previs.view.source import open_source
from previs.view.testing import PageLog, balls_on_surface, coloured_pixels, launch, screenshot_rgb
from tests.test_view import free_port, nobody_listens, status

VIEWPORT = {"width": 1000, "height": 700}
SCENE = scenefile.__file__.rsplit("python", 1)[0] + "scenes/paper/balls-on-surface.toml"


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with sync_playwright() as pw:
        b = launch(pw, str(tmp_path_factory.mktemp("chromium-profile")), VIEWPORT)
        yield b
        b.close()


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    path = tmp_path_factory.mktemp("traj") / "balls.gsd"
    sim = balls_on_surface(side=9)
    w = record(sim, path, every=10)
    sim.run(300)
    w.close()
    return path


def test_export_plays_offline_from_file(browser, trajectory, tmp_path):
    out = tmp_path / "balls.html"
    assert main(["export", str(trajectory), "--html", str(out), "--fps", "10"]) == 0
    html = out.read_text()
    assert "__VISER_EMBED_DATA__" in html and "http://" not in html.split("__VISER_EMBED_DATA__")[1][:100]
    page = browser.new_page()
    log = PageLog(page)
    page.goto(out.as_uri())
    time_box = page.locator("input.mantine-Input-input").first  # the playback bar's time
    time_box.wait_for(timeout=30_000)
    page.wait_for_timeout(1500)
    t1 = t2 = float(time_box.input_value())
    t0 = time.time()
    while t2 == t1 and time.time() - t0 < 20:  # poll: on a loaded machine frames come late
        page.wait_for_timeout(200)
        t2 = float(time_box.input_value())
    assert t2 != t1, "the animation does not play"
    img = screenshot_rgb(page, clip={"x": 0, "y": 150, "width": 1000, "height": 480})
    assert coloured_pixels(img) > 3000, "no atoms drawn"
    bar = page.locator("button").filter(has=page.locator("svg")).nth(1)  # play/pause of the bar
    bar.click()
    page.wait_for_timeout(300)
    t3 = float(time_box.input_value())
    page.wait_for_timeout(800)
    assert float(time_box.input_value()) == t3, "pause did not stop the animation"
    assert not log.errors, f"console errors: {log.errors}"
    assert not log.foreign(), f"requests beyond the file: {log.foreign()}"
    page.close()


def test_trajectory_view_plays_with_a_timeline(browser, trajectory):
    port = free_port()
    view = TrajectoryView(open_source(trajectory).traj, port=port, fps=15).start()
    try:
        page = browser.new_page()
        log = PageLog(page)
        page.goto(view.url)
        page.wait_for_selector("#previs-status", timeout=30_000)
        # Poll until the round moves on: on a loaded machine headless Chromium's software WebGL
        # can hold the page's updates back for tens of seconds (seen at 20 s beside two busy
        # processes), while the view itself keeps playing.
        first = status(page)["round"]
        t0 = time.time()
        while status(page)["round"] == first and time.time() - t0 < 90:
            page.wait_for_timeout(200)
        assert status(page)["round"] != first, "the trajectory does not play"
        assert page.get_by_text("Frame", exact=True).count() >= 1, "no timeline slider"
        page.get_by_role("button", name="Pause").click()
        page.wait_for_timeout(500)
        r = status(page)["round"]
        page.wait_for_timeout(800)
        assert status(page)["round"] == r
        view.gui_time.value = 3  # the timeline jumps to a frame (as dragging its slider does)
        page.wait_for_timeout(800)
        assert status(page)["round"] == "30"
        assert np.array_equal(view._current()[1], open_source(trajectory).traj.positions(3))
        assert not log.errors, f"console errors: {log.errors}"
        assert not log.foreign(), f"requests beyond loopback: {log.foreign()}"
        page.close()
    finally:
        view.close()
    assert nobody_listens(port)


def test_export_a_scene_directly(tmp_path):
    from previs.view.export import export_html

    r = export_html(open_source(SCENE), tmp_path / "b.html", every=100, last=400)
    assert r["frames"] == 5 and r["bytes"] > 100_000
