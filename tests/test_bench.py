"""The benchmark's gather-floor report (`bench/run.py --limits`): previs's 1M rounds set beside
the floor that the peers' limits program measured in the same invocation."""

import importlib.util
import os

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
