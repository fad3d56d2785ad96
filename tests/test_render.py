"""Figures, plots and videos: ``previs render``, ``previs plot``, ``--video``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from previs import render
from previs.cli import main
from previs.view.source import open_source
from previs.view.testing import balls_on_surface

SCENES = Path(__file__).resolve().parent.parent / "scenes" / "paper"


def coloured(img: np.ndarray) -> int:
    c = img.astype(int)
    return int(((c.max(axis=2) - c.min(axis=2)) >= 40).sum())


@pytest.mark.parametrize("quality, backend", [("preview", "ovito-opengl"), ("final", "ovito-tachyon")])
def test_figure_rows_and_labels(tmp_path, quality, backend):
    out = tmp_path / "fig.png"
    src = open_source(balls_on_surface(side=9))
    r = render.render_figure([src, src], [0, 40, 80], out, quality=quality, size=(160, 120))
    assert r["backend"] == backend, "OVITO did not render (see the message printed above)"
    assert r["panels"] == 6
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] == 2 * 120 and img.shape[1] > 3 * 160
    for row in range(2):  # every panel holds coloured atoms
        for col in range(3):
            x0 = img.shape[1] - (3 - col) * 160
            assert coloured(img[row * 120 : (row + 1) * 120, x0 : x0 + 160]) > 200


def test_matplotlib_fallback_draws_spheres(tmp_path, monkeypatch):
    monkeypatch.setenv("PREVIS_RENDERER", "matplotlib")
    src = open_source(balls_on_surface(side=5))
    r = render.render_figure([src], [0, 10], tmp_path / "f.png", size=(160, 120))
    assert r["backend"] == "matplotlib"
    assert coloured(np.asarray(Image.open(tmp_path / "f.png").convert("RGB"))) > 300


def test_render_command_with_rows_per_scene(tmp_path, capsys):
    out = tmp_path / "rings.png"
    rows = ["--scene", str(SCENES / "ring-inelastic.toml"), "--scene", str(SCENES / "ring-soft.toml")]
    rc = main(["render", *rows, "--rounds", "0,100", "--rounds", "0,200", "--quality", "preview",
               "--size", "160x120", "--mark", "0", "--out", str(out)])  # fmt: skip
    assert rc == 0 and out.exists()
    assert "4 panels" in capsys.readouterr().out


def test_render_command_errors_are_one_sentence(tmp_path, capsys):
    rc = main(["render", str(SCENES / "ring-soft.toml"), "--rounds", "x", "--out", str(tmp_path / "f.png")])
    assert rc == 1 and "--rounds takes whole numbers" in capsys.readouterr().err


def test_plot_from_a_trajectory(tmp_path):
    from previs.trajectory import record

    scene_file = SCENES / "balls-on-surface.toml"
    from previs import scenefile

    sim = scenefile.load(scene_file).simulation()
    w = record(sim, tmp_path / "b.gsd", every=10, scene_text=scene_file.read_text())
    sim.run(100)
    w.close()
    out = tmp_path / "plot.png"
    d = render.plot_diagnostics(open_source(tmp_path / "b.gsd"), out)
    assert out.exists() and len(d["round"]) == len(d["total"]) >= 10
    for name in ("surface", "ball_a", "ball_b"):
        assert f"kinetic:{name}" in d
    kin = sum(d[f"kinetic:{n}"] for n in ("surface", "ball_a", "ball_b"))
    assert np.allclose(kin, d["kinetic"], rtol=1e-9), "kinetic energy per component does not add up"
    assert main(["plot", str(tmp_path / "b.gsd"), "--out", str(tmp_path / "p2.png")]) == 0


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video(tmp_path, suffix):
    import imageio.v3 as iio
    import imageio_ffmpeg

    out = tmp_path / f"run{suffix}"
    r = render.write_video(open_source(balls_on_surface(side=7)), out, every=20, last=100, size=(160, 120))
    assert r["frames"] == 6
    if suffix == ".gif":
        frames = list(iio.imread(out, index=None))
    else:  # imageio's ffmpeg reader leaves its pipes to the collector (a ResourceWarning): read here
        gen = imageio_ffmpeg.read_frames(str(out))
        w, h = next(gen)["size"]
        frames = [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
    assert len(frames) == 6 and coloured(np.asarray(frames[-1])[..., :3]) > 100
