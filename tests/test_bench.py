"""The benchmark: its workloads (`previs.workloads`, the arrays of docs/benchmarks.md), a run
without the peers, and its gather-floor report (`bench/run.py --limits`: previs's 1M rounds set
beside the floor that the peers' limits program measured in the same invocation)."""

import hashlib
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_run", os.path.join(ROOT, "bench", "run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


LIMITS = {
    "copy_1t": {"GBps_read_plus_write": 15.8},
    "compute_1t": {"pairs_per_s": 0.86e9},
    "copy_2t": {"GBps_read_plus_write": 17.6},
    "compute_2t": {"pairs_per_s": 2.1e9},
    "csr_fluid_1t": {"entries": 5939620, "best_s": 0.0267},
    "csr_fluid_2t": {"entries": 5939620, "best_s": 0.0141},
    "csr_block_1t": {"entries": 25463592, "best_s": 0.0518},
    "csr_block_2t": {"entries": 25463592, "best_s": 0.0320},
}


def row(name, seconds, threads, rounds=100):
    return {"workload": name, "median_s": seconds, "rounds": rounds, "threads": threads}


def test_each_1m_round_is_set_beside_its_floor_at_its_thread_count(bench):
    rows = [
        row("fluid-1000000", 4.9, 2),  # 49 ms a round against 14.1
        row("block-1000000", 2.4, 1),  # one thread: the one-thread gather, 51.8 ms
        row("fluid-97336", 0.5, 2),  # no floor measured at this size
        {"workload": "block-1000000", "error": "killed"},
    ]
    fl = bench.floors(rows, LIMITS)
    assert [f["workload"] for f in fl] == ["fluid-1000000", "block-1000000"]
    fluid, block = fl
    assert fluid["floor_ms"] == pytest.approx(14.1)
    assert fluid["over_floor"] == pytest.approx(49 / 14.1)
    assert not fluid["met"]
    assert block["floor_threads"] == 1 and block["floor_ms"] == pytest.approx(51.8)
    assert block["over_floor"] == pytest.approx(24 / 51.8) and block["met"]
    text = bench.limit_lines(LIMITS, fl)
    assert "fluid-1000000: 49 ms a round on 2 thread(s); gather floor 14.1 ms" in text
    assert "3.48x the floor (target <= 2x: not met)" in text
    assert "2 thread(s): copy 17.6 GB/s" in text


def test_more_threads_than_measured_compare_with_the_two_thread_gather(bench):
    (f,) = bench.floors([row("fluid-1000000", 2.82, 8)], LIMITS)
    assert f["floor_threads"] == 2 and f["over_floor"] == pytest.approx(28.2 / 14.1) and f["met"]


def test_no_limits_program_says_why_and_sets_no_floor(bench, tmp_path):
    lim = bench.machine_limits(str(tmp_path), timeout=10)
    assert "no limits/limits.py" in lim["error"] and str(tmp_path) in lim["error"]
    assert bench.floors([row("fluid-1000000", 4.9, 2)], lim) == []
    assert bench.limit_lines(lim, []).startswith("Machine limits: none (no limits/limits.py")
    (tmp_path / "limits").mkdir()
    (tmp_path / "limits" / "limits.py").write_text("")
    assert "no .venv" in bench.machine_limits(str(tmp_path), timeout=10)["error"]


# ------------------------------------------------------------------------------------ workloads

# docs/benchmarks.md: atoms and bonds of every workload below 10^6 atoms (built here in a second).
COUNTS = {
    "paper-rods": (140, 4830),
    "paper-balls": (627, 2352),
    "paper-ring": (309, 180),
    "fluid-1000": (1000, 0),
    "fluid-10648": (10648, 0),
    "fluid-97336": (97336, 0),
    "block-1000": (1196, 10476),
    "block-10648": (11324, 125748),
    "block-97336": (99836, 1209060),
}

# The first 16 hex digits of the SHA-256 of each check workload's arrays, from the peers'
# workloads.py: previs and the peers time the same work only while these hold (the fluid's also
# rests on numpy's PCG64 stream and its uniform and normal draws, which numpy has kept so far).
PEERS_DIGEST = {
    "paper-rods": "f639248a6a0a6c7e",
    "paper-balls": "e7b6cfc77f871380",
    "paper-ring": "2e1c648786a1160c",
    "fluid-1000": "5c056d15a438f019",
    "block-1000": "3f5a30c1f601e0e3",
}
FIELDS = ("pos", "vel", "damping", "gravity", "held", "bonds", "rest", "group", "allow", "min_gap")


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_each_workload_has_the_atoms_and_bonds_of_the_benchmarks_doc(name):
    from previs import workloads

    w = workloads.build(name)
    atoms, bonds = COUNTS[name]
    assert (w.n, len(w.bonds), len(w.rest)) == (atoms, bonds, bonds)
    assert w.rounds == (4000 if name.startswith("paper-") else 100)
    if bonds:
        assert np.all(w.bonds[:, 0] < w.bonds[:, 1]) and len(np.unique(w.bonds, axis=0)) == bonds
    if name.startswith("block-"):
        n = round(w.meta["block_atoms"] ** (1 / 3))
        assert bonds == 3 * n * n * (n - 1) + 6 * n * (n - 1) ** 2 + 4 * (n - 1) ** 3
        assert w.held.sum() == (n + 4) ** 2 and np.all(w.pos[w.held, 2] == -2.0)
        assert np.allclose(np.sort(np.unique(np.round(w.rest, 12))), [1, np.sqrt(2), np.sqrt(3)])


@pytest.mark.parametrize("name", sorted(PEERS_DIGEST))
def test_the_check_workloads_are_the_peers_arrays_bit_for_bit(name):
    from previs import workloads

    w = workloads.build(name)
    h = hashlib.sha256()
    for f in FIELDS:
        h.update(getattr(w, f).tobytes())
    assert h.hexdigest()[:16] == PEERS_DIGEST[name]


def test_every_workload_name_builds_and_an_unknown_one_says_which_exist():
    from previs import workloads

    assert workloads.ALL == workloads.PAPER + workloads.SCALE and len(workloads.ALL) == 11
    assert workloads.build("paper-ring", rounds=7).rounds == 7
    with pytest.raises(ValueError, match="unknown workload 'fluid-5'.*paper-rods"):
        workloads.build("fluid-5")


def test_a_workload_model_matches_the_brute_force_round(bench):
    import previs
    from previs import workloads

    w = workloads.build("paper-ring")
    world = previs.World(w.model(), threads=1)
    world.step(30)
    ref = bench.brute_force_reference(w, 30)
    assert np.abs(world.positions - ref).max() <= 1e-12
    assert not np.array_equal(ref, w.pos)  # the ring has moved


def test_the_benchmark_runs_without_the_peers(tmp_path):
    out = tmp_path / "out.json"
    env = {k: v for k, v in os.environ.items() if k != "PREVIS_PEERS_DIR"}
    p = subprocess.run(
        [sys.executable, os.path.join(ROOT, "bench", "run.py"), "--workloads", "paper-ring", "--reps", "1",
         "--json", str(out)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    assert "gate paper-ring" in p.stdout and "brute force" in p.stdout and "ok" in p.stdout
    assert "| paper-ring | 309 |" in p.stdout
    rec = json.loads(out.read_text())
    assert rec["gate"][0]["ok"] and rec["rows"][0]["rounds"] == 4000 and rec["rows"][0]["median_s"] > 0


def test_peers_without_a_folder_say_how_to_give_one():
    env = {k: v for k, v in os.environ.items() if k != "PREVIS_PEERS_DIR"}
    p = subprocess.run(
        [sys.executable, os.path.join(ROOT, "bench", "run.py"), "--peers", "--workloads", "paper-ring"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert p.returncode != 0 and "--peers DIR" in p.stderr
