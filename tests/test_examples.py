"""Every script in examples/ runs as a user runs it (a fresh interpreter, from the repository root)
and does what its docstring says, checked from what it prints or writes; the long ones with small
sizes."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
NUM = r"[-+]?\d[\d,]*\.?\d*"


def run(name: str, *args: object, timeout: float = 120) -> str:
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert r.returncode == 0, f"{name} failed:\n{r.stderr[-3000:]}"
    assert "Traceback" not in r.stderr, r.stderr
    return r.stdout


def test_every_example_has_a_test():
    here = Path(__file__).read_text(encoding="utf-8")
    untested = [p.name for p in sorted(EXAMPLES.glob("*.py")) if f'"{p.name}"' not in here]
    assert untested == []


def test_rods_collide_and_bounce_apart():
    out = run("rods.py")
    rows = re.findall(rf"x-gap of the rods\s+({NUM}), rod velocities ({NUM}) ({NUM})", out)
    gaps = [float(g) for g, _, _ in rows]
    (v0, v1), (w0, w1) = map(float, rows[0][1:]), map(float, rows[-1][1:])
    assert len(rows) == 8 and v0 > 0 > v1, "the rods first move towards each other"
    assert w0 < 0 < w1 and gaps[-1] > gaps[-2] > min(gaps), "and part after touching"
    e0, e1 = map(float, re.search(rf"energy ({NUM}) -> ({NUM})", out).groups())
    assert abs(e1 - e0) < 1e-6 * abs(e0)


def test_flat_tyre_veers_and_good_tyres_go_straight():
    out = run("flat_tyre.py", "--rounds", 800)
    good = re.search(rf"good tyres.*sideways\s+({NUM}), heading now\s+({NUM}) degrees", out)
    flat = re.search(rf"flat left tyre.*sideways\s+({NUM}), heading now\s+({NUM}) degrees", out)
    assert good and flat, out
    assert abs(float(good[1])) < 0.1 and abs(float(good[2])) < 0.5
    assert float(flat[2]) < -5.0, "the flat left tyre turns the robot right (negative yaw)"


def test_gripper_grips_carries_and_lets_go():
    out = run("gripper.py")
    events = re.search(r"events: (.*)", out)[1]
    assert "grip (" in events and "release" in events and events.index("grip") < events.index("release")
    sag = float(re.search(rf"sagged up to ({NUM}) radii", out)[1])
    at = [float(x) for x in re.search(r"carried to \[([^\]]*)\]", out)[1].split()]
    assert sag > 1.0, "the thread hangs from the grip"
    assert at[0] > 15.0, "carried about 20 radii along x"


def test_panda_hand_from_its_urdf_lifts_the_thread_by_friction():
    out = run("panda_hand_thread.py")
    rest, low, lifted, between = re.search(
        rf"rested at height ({NUM}); its lowest atom is now at ({NUM}) \(({NUM}) above where it lay\), "
        r"(\d+) atoms between the fingers",
        out,
    ).groups()
    assert float(low) > float(rest) + 10.0, "the whole thread is off the floor, well above it"
    assert int(between) >= 2, "held between the fingertips"
    opening = [float(x) for x in re.findall(rf"finger opening\s+({NUM})", out)]
    assert opening[0] == 3.0 and 0.5 < opening[-1] < 2.0, "the fingers closed and stopped on the thread"


def test_wheeled_robot_reaches_the_goal_on_both_floors():
    out = run("wheeled_robot.py")
    rows = dict(
        (floor, (int(r), float(d)))
        for floor, r, d in re.findall(r"(\w+)\s+floor: arrived at round (\d+), floor caved in by (\S+)", out)
    )
    assert set(rows) == {"held", "elastic"}, out
    assert rows["held"][1] == 0.0 and rows["elastic"][1] > 0.5, "only the elastic floor gives"


def test_control_speed_reports_each_setup():
    out = run("control_speed.py", "--rounds", 200, "--repeat", 1)
    rows = re.findall(rf"^(\S.*?)\s+({NUM})\s+({NUM})\s+({NUM})\s+({NUM})$", out, re.M)
    assert len(rows) == 5, out
    assert all(float(w.replace(",", "")) > 0 and float(c.replace(",", "")) > 0 for _, w, c, _, _ in rows)


def test_train_mlp_writes_weights_no_worse_than_its_start_and_a_plot(tmp_path):
    from previs.control.mlp import MLP

    w, png = tmp_path / "w.json", tmp_path / "p.png"
    out = run(
        "train_mlp.py", "--iterations", 1, "--population", 2, "--rounds", 120, "--out", w, "--plot", png
    )
    best, start = map(float, re.search(rf"best score ({NUM}) \(start ({NUM})\)", out).groups())
    assert best >= start
    net = MLP.load(w)
    assert net.params().shape == MLP((4, 4, 2)).params().shape and json.loads(w.read_text())
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_robot_scenes_writes_the_shipped_scenes(tmp_path):
    out = run("write_robot_scenes.py", tmp_path)
    written = sorted(p.name for p in tmp_path.glob("*.toml"))
    assert len(written) >= 5 and out.count("wrote") == len(written)
    for name in written:
        assert (tmp_path / name).read_text() == (ROOT / "scenes" / "robotics" / name).read_text(), name
