"""The source meshes drawn over their atoms: they follow the atoms (a rigid fit), ``previs
render --mesh`` draws them half-transparent, and the live view's "Show meshes" checkbox shows and
hides them in a real headless Chromium."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from previs import PrevisError, render
from previs import scene as S
from previs.view.meshes import MeshOverlay
from previs.view.source import open_source

SCENE = """tau = 0.05
rounds = 100
collide = [["cube", "floor"]]
[[component]]
name = "floor"
shape = "plane"
n = [16, 16]
held = true
bonds = "none"
[[component]]
name = "cube"
shape = "box"
size = [6, 6, 6]
center = [0, 0, 5]
velocity = [0.02, 0, 0]
"""


def _cube_scene(tmp_path, text: str = SCENE):
    f = tmp_path / "cube.toml"
    f.write_text(text)
    return f


def test_a_mesh_follows_its_atoms_turned_and_moved():
    sc = S.Scene(tau=0.05)
    sc.add(S.box("cube", (4, 6, 8), center=(1, 2, 3)))
    sim = sc.simulation()
    p0 = sim.world.positions.copy()
    overlay = MeshOverlay.of(sc, sim.names, p0)
    assert overlay is not None and overlay.names == ["cube"]
    (start,) = overlay.at(p0)
    mesh = S.source_mesh(sc.components["cube"])
    assert np.allclose(start.placed(), mesh.vertices)  # where it was built: on its atoms
    R = S._rotation((1, 1, 0), 40.0)
    moved = (p0 - p0.mean(axis=0)) @ R.T + (10.0, -3.0, 7.0)
    (now,) = overlay.at(moved)
    want = (mesh.vertices - p0.mean(axis=0)) @ R.T + (10.0, -3.0, 7.0)
    assert np.allclose(now.placed(), want, atol=1e-9)


def test_render_mesh_draws_the_meshes_over_the_atoms(tmp_path, monkeypatch):
    monkeypatch.setenv("PREVIS_RENDERER", "matplotlib")  # any machine: no OpenGL needed
    src = open_source(_cube_scene(tmp_path))
    out = {}
    for mesh in (False, True):
        png = tmp_path / f"m{mesh}.png"
        r = render.render_figure([src], [0, 50], png, size=(240, 180), mesh=mesh)
        assert r["backend"] == "matplotlib" and r["panels"] == 2
        from PIL import Image

        out[mesh] = np.asarray(Image.open(png).convert("RGB")).astype(int)
    changed = np.abs(out[True] - out[False]).sum(axis=2) > 6
    assert changed.sum() > 500, "the half-transparent mesh tints the panels"
    assert not changed.all()
    f = tmp_path / "plain.toml"
    f.write_text('tau = 0.05\n[[component]]\nname = "t"\nshape = "string"\nn = 3\n')
    with pytest.raises(PrevisError, match="has no mesh component or robot link to draw"):
        render.render_figure([open_source(f)], [0], tmp_path / "x.png", mesh=True)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    from previs.view.testing import launch

    with sync_playwright() as pw:
        b = launch(pw, str(tmp_path_factory.mktemp("chromium-profile")), {"width": 1000, "height": 700})
        yield b
        b.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_live_view_shows_and_hides_the_meshes(browser, tmp_path):
    from previs.view import LiveView
    from previs.view.testing import PageLog, screenshot_rgb

    src = open_source(_cube_scene(tmp_path))
    sim = src.fresh_simulation()
    overlay = MeshOverlay.of(src.scene, sim.names, sim.world.positions)
    view = LiveView(sim, port=_free_port(), speed=1, fps=15, playing=False, meshes=overlay).start()
    try:
        page = browser.new_page()
        log = PageLog(page)
        page.goto(view.url)
        page.wait_for_selector("#previs-status", timeout=30_000)
        page.wait_for_timeout(1500)
        clip = {"x": 0, "y": 0, "width": 640, "height": 700}
        before = screenshot_rgb(page, clip=clip).astype(int)
        box = page.get_by_label("Show meshes")
        assert not box.is_checked()  # off by default
        box.click()
        page.wait_for_timeout(1500)
        assert set(view._mesh_nodes) == {"cube"}
        shown = screenshot_rgb(page, clip=clip)
        page.screenshot(path=str(tmp_path / "shown.png"))  # to look at (pytest --basetemp)
        changed = (np.abs(shown.astype(int) - before).sum(axis=2) > 12).sum()
        assert changed > 300, "the mesh is drawn over the cube"
        box.click()
        page.wait_for_timeout(1000)
        assert view._mesh_nodes == {}
        after = screenshot_rgb(page, clip=clip).astype(int)
        assert (np.abs(after - before).sum(axis=2) > 12).sum() < changed / 4, "hidden again"
        assert not log.errors, f"console errors: {log.errors}"
        page.close()
    finally:
        view.close()
