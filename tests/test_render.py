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
# imageio-ffmpeg's frame reader leaves its ffmpeg pipes to the garbage collector (a ResourceWarning
# raised as an unraisable exception); the video under test is previs's, the reader is the check's
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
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


RAMP_LOW, RAMP_HIGH = (68, 1, 84), (253, 231, 37)  # the colour ramp's two ends


def has_colour(img: np.ndarray, rgb, tol: int = 12) -> int:
    return int((np.abs(img[..., :3].astype(int) - rgb).max(axis=2) <= tol).sum())


@pytest.mark.parametrize("by", ["strain", "speed"])
def test_a_figure_coloured_by_strain_or_speed_has_a_colour_bar(tmp_path, by):
    src = open_source(balls_on_surface(side=7))
    plain, barred = tmp_path / "plain.png", tmp_path / "bar.png"
    render.render_figure([src], [0, 60], plain, quality="preview", size=(160, 120))
    render.render_figure([src], [0, 60], barred, quality="preview", size=(160, 120), colour_by=by)
    a, b = (np.asarray(Image.open(p).convert("RGB")) for p in (plain, barred))
    assert b.shape[1] == a.shape[1] + 100, "no room for the colour bar"
    bar = b[:, -100:]  # the bar holds the whole ramp, both ends
    assert has_colour(bar, RAMP_LOW, 20) > 10 and has_colour(bar, RAMP_HIGH, 20) > 10
    assert render.colour_scale("strain", [])[1] == 0.05
    top = render.colour_scale("speed", src.at([0, 60]))[1]
    assert top == pytest.approx(np.linalg.norm(src.at([60])[0].velocities, axis=1).max())


def first_frame(path) -> np.ndarray:
    import imageio.v3 as iio

    return np.asarray(iio.imread(path, index=0))[..., :3]


def test_video_takes_the_camera_marks_title_and_colour_bar(tmp_path, capsys):
    scene = str(SCENES / "rod-thread.toml")
    args = ["render", scene, "--every", "10", "--last", "0", "--size", "200x150", "--quality", "preview"]

    def video(name, *extra) -> np.ndarray:
        assert main([*args, "--video", str(tmp_path / name), *extra]) == 0
        return first_frame(tmp_path / name)

    base = video("base.gif")
    near = video("near.gif", "--zoom", "2")
    assert coloured(near) > 1.8 * coloured(base), "--zoom did not bring the camera closer"
    high = video("high.gif", "--elevation", "80")
    assert np.abs(high.astype(int) - base).max(axis=2).astype(bool).sum() > 1000, "--elevation did nothing"
    marked = video("marked.gif", *[a for m in range(0, 70, 2) for a in ("--mark", str(m))])
    dark = lambda img: int((img.astype(int).max(axis=2) < 60).sum())  # noqa: E731
    assert dark(marked) > dark(base) + 100, "--mark drew no atom black"
    strain = video("strain.gif", "--colour-by", "strain", "--title", "a title")
    foot = strain[-40:, -110:]  # the colour bar, with both ends of the ramp
    assert has_colour(foot, RAMP_LOW, 20) > 10 and has_colour(foot, RAMP_HIGH, 20) > 10
    assert not np.array_equal(strain[:25, 60:140], base[:25, 60:140]), "no title drawn"
    capsys.readouterr()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--video", "v.gif", "--rounds", "0,10"], "takes its frames from --every and --last, not --rounds"),
        (["--video", "v.gif", "--out", "f.png"], "--video names the file to write; --out is a figure's"),
        (["--video", "v.gif", "--label", "x"], "--label names a figure's rows"),
        (["--every", "5"], "--every and --last choose a video's frames; a figure takes --rounds"),
        (["--mark", "140"], "--mark 140: no such atom (the model has atoms 0..139)"),
        (["--zoom", "0"], "--zoom must be > 0"),
    ],
)
def test_render_refuses_what_it_cannot_apply(tmp_path, capsys, extra, message):
    rc = main(["render", str(SCENES / "rod-thread.toml"), *extra])
    assert rc == 1 and message in capsys.readouterr().err


def test_video_progress_bar_in_a_terminal(tmp_path):
    """Like previs run's: on a terminal, the frames computed and rendered, with a rate."""
    import os
    import pty
    import subprocess
    import sys

    leader, follower = pty.openpty()
    cmd = [sys.executable, "-m", "previs.cli", "render", str(SCENES / "rod-thread.toml"), "--video", "v.gif",
           "--every", "20", "--last", "200", "--size", "120x90", "--quality", "preview"]  # fmt: skip
    env = {**os.environ, "COLUMNS": "120", "TERM": "xterm"}
    p = subprocess.Popen(cmd, cwd=tmp_path, stdin=follower, stdout=follower, stderr=follower, env=env)
    os.close(follower)
    out = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        out += chunk
    assert p.wait(120) == 0, out.decode(errors="replace")
    os.close(leader)
    text = out.decode(errors="replace")
    assert "video: rendering" in text and "frames/s" in text and "11/11" in text
    assert "wrote v.gif: 11 frames" in text


def test_write_video_reports_progress_and_follows(tmp_path):
    src = open_source(balls_on_surface(side=5))
    seen = []
    r = render.write_video(src, tmp_path / "v.gif", every=20, last=100, size=(120, 90), follow=True,
                           progress=lambda done, total, stage: seen.append((stage, done, total)))  # fmt: skip
    assert r["frames"] == 6 == src.frame_count(20, 100)
    assert [s for s in seen if s[0] == "computing"][-1] == ("computing", 6, 6)
    assert [s for s in seen if s[0] == "rendering"][-1] == ("rendering", 6, 6)
