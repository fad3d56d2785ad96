"""Nothing lost, nothing corrupt unseen: trajectories are not written over, survive a full disk,
and every frame's state is checked against its checksum."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gsd.hoomd
import numpy as np
import pytest

from previs import scenefile
from previs.trajectory import Trajectory, TrajectoryError, record

ROOT = Path(__file__).resolve().parents[1]
RODS = ROOT / "scenes" / "paper" / "rod-thread.toml"

# A disk of LIMIT bytes: writes past it fail (EFBIG, as ENOSPC would), and the free space the
# writer sees shrinks as the file grows, as on a small tmpfs.
FULL_DISK = textwrap.dedent(
    """
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    import previs.trajectory as T
    if sys.argv[2] == "tmpfs":
        T._free_bytes = lambda p: max(0, limit - (p.stat().st_size if p.exists() else 0))
    from previs import cli
    sys.exit(cli.main(sys.argv[3:]))
    """
)


def previs(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "previs.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture
def traj(tmp_path):
    r = previs("run", RODS, "--rounds", 40, "--every", 10, "--out", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return tmp_path / "out" / "rod-thread.gsd"


def test_export_xyz_does_not_write_over_its_input(traj, tmp_path):
    before = traj.read_bytes()
    r = previs("export-xyz", traj, traj, cwd=tmp_path)
    assert r.returncode == 1 and "is the trajectory being exported" in r.stderr
    other = tmp_path / "other.gsd"
    other.write_bytes(before)
    r = previs("export-xyz", traj, other, cwd=tmp_path)
    assert r.returncode == 1 and "is an existing trajectory" in r.stderr
    assert traj.read_bytes() == before and other.read_bytes() == before


def test_a_second_run_does_not_replace_the_first_without_force(traj, tmp_path):
    before = traj.read_bytes()
    r = previs("run", RODS, "--rounds", 20, "--out", "out", cwd=tmp_path)
    assert r.returncode == 1 and "exists; pass --resume to continue it or --force" in r.stderr
    assert traj.read_bytes() == before
    r = previs("run", RODS, "--rounds", 20, "--every", 10, "--out", "out", "--force", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with Trajectory(traj) as t:
        assert t.rounds.tolist() == [0, 10, 20]


@pytest.mark.parametrize("disk, flush", [("tmpfs", []), ("any", ["--flush", "0"])])
def test_a_full_disk_keeps_the_frames_written_and_says_how_many(tmp_path, disk, flush):
    args = ["run", str(RODS), "--rounds", 400, "--every", 10, "--out", "out", "-q", *flush]
    r = subprocess.run(
        [sys.executable, "-c", FULL_DISK, "300000", disk, *map(str, args)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    with Trajectory(tmp_path / "out" / "rod-thread.gsd") as t:
        kept = t.frames
        assert t.rounds.tolist() == list(range(0, 10 * kept, 10))
        t.state(-1)  # the last frame is complete and checks
    assert kept >= 20  # ~19 kB a frame on a 300 kB disk (before: 1 frame with the default flush)
    assert (
        f"File too large; it keeps {kept} complete frames, up to round {10 * (kept - 1)}, readable"
        in r.stderr
    )


def flip_in_frame(path: Path, frame: int) -> None:
    with Trajectory(path) as t:
        raw = t._f.read_chunk(frame=frame, name="log/previs/position").tobytes()
    data = bytearray(path.read_bytes())
    at = data.find(raw)
    assert at > 0
    data[at + 13] ^= 0x40
    path.write_bytes(bytes(data))


def test_a_flipped_byte_is_caught_naming_the_frame(traj, tmp_path):
    flip_in_frame(traj, 2)
    with Trajectory(traj) as t:
        assert t.checked
        t.positions(1)
        with pytest.raises(
            TrajectoryError, match=r"frame 2 \(round 20\) is corrupt: its state does not match"
        ):
            t.positions(2)
    for cmd in (["info", traj], ["export-xyz", traj, tmp_path / "x.xyz"]):
        r = previs(*cmd, cwd=tmp_path)
        assert r.returncode == 1 and "frame 2 (round 20) is corrupt" in r.stderr, r.stderr


def test_a_trajectory_without_checksums_still_reads_with_a_note(tmp_path):
    path = tmp_path / "old.gsd"
    with gsd.hoomd.open(str(path), "w") as f:
        for step in (0, 10):
            fr = gsd.hoomd.Frame()
            fr.configuration.step = step
            fr.particles.N = 2
            fr.particles.types = ["a"]
            fr.particles.position = np.zeros((2, 3), np.float32) + step
            fr.log["previs/position"] = np.zeros((2, 3)) + step
            fr.log["previs/velocity"] = np.zeros((2, 3))
            f.append(fr)
    with Trajectory(path) as t:
        assert not t.checked and t.positions(1)[0, 0] == 10
    r = previs("info", path, cwd=tmp_path)
    assert r.returncode == 0 and "checksums   none (written before previs checked frames)" in r.stdout


def test_resume_refuses_a_trajectory_of_another_or_unknown_scene(tmp_path):
    sim = scenefile.load(RODS).simulation()
    out = tmp_path / "out"
    out.mkdir()
    w = record(sim, out / "rod-thread.gsd", every=10)  # no scene recorded
    sim.run(20)
    w.close()
    r = previs("run", RODS, "--out", "out", "--resume", cwd=tmp_path)
    assert r.returncode == 1 and "does not record the scene that made it" in r.stderr
    os.remove(out / "rod-thread.gsd")
    r = previs("run", RODS, "--rounds", 20, "--out", "out", cwd=tmp_path)
    assert r.returncode == 0
    with Trajectory(out / "rod-thread.gsd") as t:
        assert len(t.scene_hash) == 64
    sc = scenefile.load(RODS)
    sc.tau = 0.005
    scenefile.save(sc, tmp_path / "rod-thread.toml")
    r = previs("run", "rod-thread.toml", "--out", "out", "--resume", cwd=tmp_path)
    assert r.returncode == 1 and "was made by a different version of rod-thread.toml" in r.stderr
