"""Headless Chromium for the view tests: Debian's chromium driven by Playwright.

The tests never skip for want of a browser: ``make test`` installs chromium (``make browsers``);
if it is still missing, :func:`chromium_path` fails the test with the reason.
"""

from __future__ import annotations

import os
import shutil
from urllib.parse import urlparse

import numpy as np
import pytest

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
