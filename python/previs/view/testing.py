"""Helpers for testing the view: small models, and headless Chromium driven by Playwright.

Used by the project's tests (tests/test_view*.py) and by anyone testing a view of their own.
:func:`launch` starts Debian's chromium (Playwright cannot download browsers here); the tests
never skip for want of it: :func:`chromium_path` fails with the reason (run ``make browsers``).
"""

from __future__ import annotations

import os
import shutil
from urllib.parse import urlparse

import numpy as np

from ..model import Model, World
from ..simulation import Simulation


def balls_on_surface(side: int = 25, tau: float = 0.05, gravity: float = 0.002) -> Simulation:
    """The paper's section 4: a side x side plane bound within 0 < d < 2, two balls above it."""
    xy = np.array([(x - (side - 1) / 2, y - (side - 1) / 2, 0.0) for y in range(side) for x in range(side)])
    balls = np.array([[3.0, 2.0, 4.0], [-4.0, -3.0, 7.0]])
    pos = np.vstack([xy, balls])
    n = len(pos)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    i, k = np.where(np.triu((d > 0) & (d < 2), 1))
    grav = np.zeros((n, 3))
    grav[side * side :, 2] = -gravity
    groups = np.zeros(n, np.int64)
    groups[side * side :] = 1
    m = Model(pos, tau=tau, bonds=np.stack([i, k], 1), groups=groups, collide=[(0, 1), (1, 1)], gravity=grav)
    names = {"surface": np.arange(side * side), "balls": np.arange(side * side, n)}
    return Simulation(World(m), names)


def gas(n: int, spacing: float = 1.9, seed: int = 42) -> Simulation:
    """n unbonded atoms on a cubic lattice with random velocities (the benchmarks' fluid)."""
    s = int(np.ceil(n ** (1 / 3)))
    c, b, a = np.meshgrid(np.arange(s), np.arange(s), np.arange(s), indexing="ij")
    pos = spacing * np.stack([a.ravel(), b.ravel(), c.ravel()], axis=1)[:n].astype(float)
    rng = np.random.default_rng(seed)
    pos += rng.uniform(-0.05, 0.05, size=pos.shape)
    vel = rng.normal(0.0, 0.1, size=pos.shape)
    m = Model(pos, tau=0.05, velocities=vel, collide=[(0, 0)])
    return Simulation(World(m), {"gas": np.arange(n)})


ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path() -> str:
    path = os.environ.get("PREVIS_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        import pytest

        pytest.fail("chromium is not installed: run `make browsers` (apt-get install -y chromium)")
    return path


def launch(pw, profile: str, viewport: dict | None = None):
    """A headless Chromium with a fresh profile directory ``profile`` (Playwright passes it as
    --user-data-dir): a browser context; ``new_page()`` on it opens pages."""
    return pw.chromium.launch_persistent_context(
        profile, executable_path=chromium_path(), headless=True, args=ARGS,
        viewport=viewport or {"width": 1200, "height": 800},
    )  # fmt: skip


class PageLog:
    """Console errors, page errors and every request a page makes."""

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        self.requests: list[str] = []
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        page.on("request", lambda r: self.requests.append(r.url))

    def foreign(self) -> list[str]:
        """Requests to anything but loopback, file: and in-page data/blob URLs."""
        out = []
        for u in self.requests:
            p = urlparse(u)
            if p.scheme in ("data", "blob", "file", "about"):
                continue
            if p.hostname not in ("127.0.0.1", "localhost", "::1"):
                out.append(u)
        return out


def screenshot_rgb(page, clip: dict | None = None) -> np.ndarray:
    """(H, W, 3) uint8 of the page (or a clip of it)."""
    import io

    from PIL import Image

    png = page.screenshot(clip=clip) if clip else page.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def coloured_pixels(img: np.ndarray, min_chroma: int = 40) -> int:
    """Pixels that are clearly coloured (max - min channel >= ``min_chroma``): atoms, not the white
    background, the grey grid or black text."""
    c = img.astype(int)
    return int(((c.max(axis=2) - c.min(axis=2)) >= min_chroma).sum())
