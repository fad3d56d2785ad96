"""previs sweep: the runs a sweep expands to, its table, resuming, failures, bad input, and the
same measures, bit for bit, one by one, on the local pool and on a real local Ray (loopback)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from previs import PrevisError
from previs import sweep as S
from previs.cli import main as cli

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "scenes" / "paper" / "ring-inelastic.toml"
MEASURES = [
    {"use": "roundness", "atoms": "ring", "reduce": "max"},
    {"use": "spin", "atoms": "ring", "reduce": "last", "name": "turned"},
    {"use": "rebound", "a": "ring", "b": "surface", "keys": ["closest", "gap_end"]},
    {"use": "tests.sweep_helpers:height"},
    {"use": "tests.sweep_helpers:energy"},
]


def eight(**kw) -> S.Sweep:
    """8 short runs: 2 values of tau x 4 shifted drops of the paper's ring."""
    args = dict(scene=RING, values={"tau": [0.02, 0.05]}, seeds=S.Seeds(4, {"ring.offset[0]": 0.001}),
                measures=MEASURES, rounds=300)  # fmt: skip
    args.update(kw)
    return S.Sweep(**args)


def measures(rows) -> dict[int, dict[str, int]]:
    """Each run's measures as the bits of their float64s (NaN-safe, exact)."""
    out = {}
    for r in rows:
        assert r["status"] == "done", r["error"]
        cols = [k for k in r if k.startswith(("roundness", "turned", "rebound", "height", "energy"))]
        out[r["run"]] = {k: int(np.float64(r[k]).view(np.int64)) for k in cols}
    return out


@pytest.fixture(scope="module")
def ray_local():
    """A real local Ray on the loopback address, stopped after this module's tests."""
    import ray  # the ray extra: make build installs it, and these tests never skip without it

    ray.init(num_cpus=2, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False,
             configure_logging=False)  # fmt: skip
    yield ray
    ray.shutdown()
    assert not ray.is_initialized()


def test_values_expand_into_runs_grid_zip_ranges_random_and_set():
    sw = eight(values={"tau": {"start": 0.02, "stop": 0.05, "step": 0.01},
                       "g": {"set": {"ring.gravity[1]": -1.0}, "list": [0.001, 0.002]}})  # fmt: skip
    runs = sw.runs()
    assert len(runs) == 4 * 2 * 4
    assert [r.point["tau"] for r in runs[::8]] == pytest.approx([0.02, 0.03, 0.04, 0.05])
    r = runs[5]  # tau 0.02, g 0.002, seed 1
    assert r.settings == {"rounds": 300, "tau": 0.02, "ring.gravity[1]": -0.002, "ring.offset[0]": 0.001}
    assert len({r.key for r in runs}) == len(runs)
    z = eight(values={"tau": [0.02, 0.05], "ring.radius": [4.0, 4.5]}, combine="zip", seeds=S.Seeds(1))
    assert [r.point for r in z.runs()] == [
        {"tau": 0.02, "ring.radius": 4.0},
        {"tau": 0.05, "ring.radius": 4.5},
    ]
    a = eight(values={"tau": {"uniform": [0.02, 0.05], "samples": 5}}).runs()
    b = eight(values={"tau": {"uniform": [0.02, 0.05], "samples": 5}}).runs()
    assert [r.point for r in a] == [r.point for r in b]  # drawn from the sweep's seed
    assert all(0.02 <= r.point["tau"] <= 0.05 for r in a)
    assert eight(values={"tau": {"start": 0.02, "stop": 0.06, "num": 3}}).axes[0].values == [0.02, 0.04, 0.06]
    # a key set here gives the same scene as setting it in the file
    sc = S.keys.apply(sw.scenes[str(RING)], r.settings)
    assert sc["ring"].gravity == (0.0, -0.002, 0.0) and sc["ring"].offset == (0.001, 0.0, 0.0)
    assert sc.tau == 0.02 and sc.rounds == 300


def test_same_table_one_by_one_on_the_local_pool_and_on_ray(tmp_path, ray_local):
    one = S.run(eight(), tmp_path / "serial", backend="serial", quiet=True, plot=False)
    pool = S.run(eight(), tmp_path / "pool", backend="local", workers=2, quiet=True, plot=False)
    ray = S.run(eight(), tmp_path / "ray", backend="ray", workers=2, quiet=True, plot=False)
    assert len(one.rows) == 8 and one.done == 8
    assert measures(one.rows) == measures(pool.rows) == measures(ray.rows)
    assert len({r["worker"] for r in pool.rows}) == 2  # both workers took runs
    # the files hold the same table: every column, the measures as the same float64s
    t = S.read_rows(tmp_path / "pool")
    assert measures(t) == measures(one.rows)
    assert [c for c in t[0]][:5] == ["run", "scene", "tau", "seed", "ring.offset[0]"]
    assert {"rounds", "wall_s", "status", "error", "key"} <= set(t[0])
    assert (tmp_path / "pool" / "results.csv").read_text().count("\n") == 9
    assert all(r["rounds"] == 300 for r in t)


def test_a_rerun_skips_the_runs_already_in_the_table(tmp_path):
    first = S.run(eight(seeds=S.Seeds(2, {"ring.offset[0]": 0.001})), tmp_path, backend="serial", quiet=True,
                  plot=False)  # fmt: skip
    assert first.ran == 4
    again = S.run(eight(), tmp_path, backend="serial", quiet=True, plot=False)
    assert (again.ran, again.skipped, len(again.rows)) == (4, 4, 8)
    assert measures(again.rows) == measures(S.run(eight(), tmp_path / "fresh", backend="serial", quiet=True,
                                                  plot=False).rows)  # fmt: skip
    # a changed scene value is a new run, not a skipped one
    assert S.run(eight(rounds=200), tmp_path, backend="serial", quiet=True, plot=False).skipped == 0


def test_a_failing_run_is_a_row_with_its_error_and_the_others_go_on(tmp_path):
    fails = {"use": "tests.sweep_helpers:fails", "key": "ring.n", "at": 21}
    sw = eight(values={"ring.n": [20, 0, 21]}, seeds=S.Seeds(1), measures=[*MEASURES, fails])
    res = S.run(sw, tmp_path, backend="local", workers=2, quiet=True, plot=False)
    by = {r["ring.n"]: r for r in res.rows}
    assert by[20]["status"] == "done" and by[20]["error"] == ""
    assert by[0]["status"] == "failed"
    assert by[0]["error"] == "SceneError: component 'ring': n must be >= 1, got 0"
    assert by[21]["status"] == "failed"
    assert by[21]["error"] == "ValueError: this measure refuses ring.n = 21"
    assert "this measure refuses" in (tmp_path / "errors.log").read_text()
    assert math.isnan(S.read_rows(tmp_path)[1]["roundness"])


def test_a_runaway_is_a_failed_row_naming_the_round(tmp_path):
    sw = eight(values={"tau": [0.05, 2.0]}, seeds=S.Seeds(1), rounds=2000)
    sw.scenes[str(RING)].check_stability = False
    res = S.run(sw, tmp_path, backend="serial", quiet=True, plot=False)
    bad = [r for r in res.rows if r["tau"] == 2.0][0]
    assert bad["status"] == "failed" and bad["error"].startswith("RunawayError: ")
    assert 0 < bad["rounds"] < 2000
    assert [r for r in res.rows if r["tau"] == 0.05][0]["status"] == "done"


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_killed_worker_is_retried_or_its_run_recorded_lost(tmp_path, backend, request):
    if backend == "ray":
        request.getfixturevalue("ray_local")
    marker = tmp_path / "killed"
    once = eight(measures=[*MEASURES, {"use": "tests.sweep_helpers:kill_once", "marker": str(marker),
                                       "at": 0.05}], seeds=S.Seeds(2))  # fmt: skip
    res = S.run(once, tmp_path / "once", backend=backend, workers=2, quiet=True, plot=False)
    assert marker.exists()  # a worker was killed mid-run ...
    assert res.done == 4  # ... and its run tried again: nothing lost
    assert measures(res.rows) == measures(S.run(eight(seeds=S.Seeds(2)), tmp_path / "ref", backend="serial",
                                                quiet=True, plot=False).rows)  # fmt: skip
    always = eight(
        measures=[*MEASURES, {"use": "tests.sweep_helpers:kill_always", "at": 0.05}], seeds=S.Seeds(2)
    )
    res = S.run(always, tmp_path / "always", backend=backend, workers=2, quiet=True, plot=False)
    lost = [r for r in res.rows if r["status"] != "done"]
    assert [r["tau"] for r in lost] == [0.05, 0.05]
    assert all(r["status"] == "lost" and r["error"].startswith("WorkerDied: ") for r in lost)
    if backend == "local":
        assert "SIGKILL" in lost[0]["error"]
    assert sum(r["status"] == "done" for r in res.rows) == 2  # the other runs all finished


def test_trajectories_are_kept_only_when_asked(tmp_path):
    S.run(eight(seeds=S.Seeds(1)), tmp_path / "no", backend="serial", quiet=True, plot=False)
    assert not (tmp_path / "no" / "trajectories").exists()
    S.run(eight(seeds=S.Seeds(1)), tmp_path / "yes", backend="serial", quiet=True, plot=False,
          keep_trajectories=True)  # fmt: skip
    from previs.trajectory import Trajectory

    files = sorted((tmp_path / "yes" / "trajectories").glob("*.gsd"))
    assert len(files) == 2
    with Trajectory(files[0]) as t:
        assert t.rounds[-1] == 300


def test_the_summary_plot_of_each_measure(tmp_path):
    res = S.run(eight(measures=MEASURES[:2]), tmp_path, backend="serial", quiet=True)
    plots = [p for k, p in res.paths.items() if k.startswith("plot:")]
    assert {p.name for p in plots} == {"roundness.png", "turned.png"}
    assert all(p.stat().st_size > 5000 for p in plots)


def one_sentence(e: BaseException) -> str:
    msg = str(e)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_bad_input_gets_one_clear_sentence(tmp_path, monkeypatch):
    with pytest.raises(PrevisError) as e:
        eight(values={"ring.gravty[1]": [0.1]})
    assert "unknown key 'ring.gravty[1]'" in one_sentence(e.value) and "did you mean 'ring.gravity'" in str(
        e.value
    )
    with pytest.raises(PrevisError) as e:
        eight(seeds=S.Seeds(2, {"rng.offset[0]": 0.001}))
    assert "did you mean 'ring.offset'" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        eight(values={"tau": {"start": 0.05, "stop": 0.02, "step": 0.01}})
    assert "values.tau: the range from 0.05 to 0.02 by step 0.01 has no values" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        eight(values={"tau": {"start": 0.02, "stop": 0.05, "num": 0}})
    assert "has no values" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        eight(measures=["ring_roll"])
    assert "unknown measure 'ring_roll'; did you mean 'ring_rolls'?" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        eight(measures=[{"use": "roundness", "atoms": "rim", "reduce": "max"}])
    assert "'rim' is not a component" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        eight(measures=[{"use": "roundness", "atoms": "ring"}])
    assert "reduce = max" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        S.run(eight(), tmp_path, backend="local", workers=S.cores() + 1, quiet=True)
    assert "more than this machine's" in one_sentence(e.value)
    with pytest.raises(PrevisError) as e:
        S.run(eight(), tmp_path, backend="ray", address="127.0.0.1:1", quiet=True)  # nothing listens there
    assert one_sentence(e.value).startswith("cannot reach a Ray cluster at 127.0.0.1:1: ")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the ray extra were not installed
    with pytest.raises(PrevisError) as e:
        S.run(eight(), tmp_path, backend="ray", quiet=True)
    assert one_sentence(e.value) == (
        "the ray backend needs Ray, which is not installed: pip install 'previs[ray]'"
    )


def test_bad_sweep_file_from_the_command_line(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(
        f'scene = "{RING}"\n[values]\n"ring.gravty" = [[0, -0.001, 0]]\n[[measure]]\nuse = "ring_rolls"\n'
    )
    assert cli(["sweep", str(f), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("previs: error: ") and "did you mean 'ring.gravity'" in err and "\n" not in err
    f.write_text(f'scene = "{RING}"\n[[measure]]\nuse = "ring_rolls"\n')
    assert cli(["sweep", str(f), "--backend", "dask", "--out", str(tmp_path / "o")]) == 1
    assert "unknown backend 'dask' (backends: local, serial, ray)" in capsys.readouterr().err


def test_ctrl_c_stops_the_sweep_and_keeps_the_finished_rows(tmp_path):
    f = tmp_path / "slow.toml"
    f.write_text(
        f'scene = "{RING}"\nrounds = 100\n[seeds]\ncount = 8\njitter = {{ "ring.offset[0]" = 0.001 }}\n'
        '[[measure]]\nuse = "tests.sweep_helpers:slow"\nseconds = 0.3\n'
    )
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "previs.cli",
        "sweep",
        str(f),
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-plot",
    ]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    journal = out / "runs.jsonl"
    t0 = time.time()
    while time.time() - t0 < 60 and (not journal.exists() or journal.read_text().count("\n") < 2):
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=30)
    assert p.returncode == 130, stderr
    assert "interrupted; the table keeps the" in stderr
    rows = S.read_rows(out)
    assert 2 <= len(rows) < 8 and all(r["status"] == "done" for r in rows)
    again = subprocess.run([*cmd, "-q"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert f"{8 - len(rows)} ran, {len(rows)} already in the table" in again.stdout
    assert len(S.read_rows(out)) == 8


def test_the_controller_search_runs_its_candidates_on_a_backend_with_the_same_result():
    from previs.control.mlp import random_search
    from tests.sweep_helpers import bowl

    alone = random_search(bowl, np.zeros(3), iterations=6, population=4)
    pool = S.make("local", 2, 1)
    try:
        on_pool = random_search(None, np.zeros(3), iterations=6, population=4,
                                scores=lambda xs: S.map_calls(pool, bowl, [(x,) for x in xs]))  # fmt: skip
        with pytest.raises(PrevisError, match=r"^bowl call 1 of 2 failed: TypeError: unsupported operand"):
            S.map_calls(pool, bowl, [(np.zeros(3),), (None,)])
    finally:
        pool.close()
    assert np.array_equal(alone[0], on_pool[0]) and alone[1] == on_pool[1]


def test_controller_params_are_swept_by_dotted_key(tmp_path):
    robot = ROOT / "scenes" / "robotics" / "mlp-robot.toml"
    sw = S.Sweep(scene=robot, values={"controller.mlp.params.goal[0]": [50.0, 40.0]}, rounds=20,
                 measures=["tests.sweep_helpers:goal_x"])  # fmt: skip
    res = S.run(sw, tmp_path, backend="serial", quiet=True, plot=False)
    assert [(r["status"], r["goal_x"]) for r in res.rows] == [("done", 50.0), ("done", 40.0)]
