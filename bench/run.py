"""The workloads of docs/benchmarks.md on previs, optionally side by side with the peers.

    .venv/bin/python bench/run.py                              # every workload, previs alone
    .venv/bin/python bench/run.py --workloads paper-rods,fluid-1000 --threads 1,2
    .venv/bin/python bench/run.py --workloads scale --threads 1,2,default --busy 1   # beside a busy process
    .venv/bin/python bench/run.py --peers DIR --json out.json  # numba, Taichi (and LAMMPS) too
    .venv/bin/python bench/run.py --peers DIR --interleave 3   # previs and the peers in turn, 3 times
    .venv/bin/python bench/run.py --workloads fluid-1000000,block-1000000 --peers DIR --limits  # + the floor

The workloads come from ``previs.workloads``, whose arrays are the peers' bit for bit, so previs
and the peers run the same work. The peers (their folder ``DIR``, set up by its ``setup.sh``) are
used only when ``--peers`` is given; ``--peers`` without a folder takes ``$PREVIS_PEERS_DIR``.

Before any timing, a correctness gate: previs's positions after 50 rounds of each check workload
(the paper scenes, fluid-1000, block-1000) must equal a float64 reference to 1e-10, and be
bit-identical for 1, 2 and 8 threads. The reference is the numpy peer's (``ref_cache/`` of the
peers' folder, made by its ``make_ref.py``) with ``--peers``, and the tests' brute-force round
(``tests/reference.py``, written from docs/model.md) without.

Each previs workload runs in a child process of its own (so that its peak resident memory is its
own): setup, one warm-up round, then ``--reps`` timed runs of the workload's rounds from round 0;
the median is reported. A further run with the core's phase counters on gives the breakdown
(neighbour search, bonds, collisions, integration), which costs a little more than the plain run.
Peers run through their own harness (``peer_*.py --workload``) with their own virtual environments
in the peers' folder, one thread below 5,000 atoms and two above, as in the peers' results. With
``--interleave K`` previs and then each peer run K times in turn, and the medians are over all
their runs (the machine these figures come from is shared, and its speed moves within minutes).

With ``--limits`` the same invocation also runs the peers' machine-limits program
(``limits/limits.py``: memory bandwidth, the pair force's rate, and a per-atom gather over the
given contacts of fluid-1M and bonds of block-1M, no neighbour search), after the timings, and
sets previs's 1M rounds beside that **gather floor** measured on this machine: the target is a
round within 2x of it (docs/performance.md).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CHECK_TOL = 1e-10
SMALL = 5000  # peers run on one thread below this many atoms (as in their RESULTS)
PEERS = {
    "numba": (".venv", "peer_numba.py", {"NUMBA_NUM_THREADS": "2"}, {"NUMBA_NUM_THREADS": "1"}),
    "taichi": (".venv-taichi", "peer_taichi.py", {"PEER_THREADS": "2"}, {"PEER_THREADS": "1"}),
    "lammps": (
        ".venv",
        "peer_lammps.py",
        {"OMP_NUM_THREADS": "2", "PEER_THREADS": "2", "LD_LIBRARY_PATH": "{peers}/.venv/lib"},
        {"OMP_NUM_THREADS": "1", "PEER_THREADS": "1"},
    ),
}


def peers_dir(given: str | None) -> str | None:
    """The peers' folder: ``--peers DIR``, or ``$PREVIS_PEERS_DIR`` for a bare ``--peers``; None
    (previs alone) without ``--peers``."""
    if given is None:
        return None
    d = given or os.environ.get("PREVIS_PEERS_DIR")
    if not d:
        sys.exit("--peers needs the peers' folder: --peers DIR, or set PREVIS_PEERS_DIR")
    d = os.path.abspath(d)
    if not os.path.isdir(d):
        sys.exit(f"--peers {d}: no such folder")
    return d


def cpu_info() -> dict:
    """The CPU's model name and the build of the engine's round and list search that runs on it
    (`avx512`, `avx2` or `portable`, as the engine reports it): figures from different builds are
    not comparable (bench/results/ files them by CPU and build)."""
    from previs import _core  # noqa: PLC0415  (the child processes import the engine themselves)

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(
                (v.strip() for k, _, v in (line.partition(":") for line in f) if k.strip() == "model name"),
                model,
            )
    except OSError:
        pass
    return {"cpu": model, "build": _core.SIMD_BUILD}


# ----------------------------------------------------------------------------------------- child


def child(args) -> None:
    """One previs workload in this process: JSON on stdout."""
    import previs
    from previs import workloads

    w = workloads.build(args.child)
    threads = None if args.threads_one in (None, 0) else args.threads_one
    t0 = time.perf_counter()
    model = w.model(friction=args.friction)
    world = previs.World(model, threads=threads)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    world.step(1)
    first = time.perf_counter() - t0
    times = []
    serial0 = world.serial_rounds
    for _ in range(args.reps):
        world.reset()
        t0 = time.perf_counter()
        world.step(w.rounds)
        times.append(time.perf_counter() - t0)
    serial_share = (world.serial_rounds - serial0) / (args.reps * w.rounds)
    finite = bool(np.isfinite(world.positions).all())
    core = world._w
    phases = None
    if hasattr(core, "set_profiling"):
        world.reset()
        core.set_profiling(True)
        t0 = time.perf_counter()
        world.step(w.rounds)
        prof_s = time.perf_counter() - t0
        phases = dict(core.profile())
        phases["wall_s"] = prof_s
        core.set_profiling(False)
    contacts = len(world.contacts())
    rec = {
        "workload": w.name,
        "friction": args.friction,
        "atoms": w.n,
        "bonds": len(w.bonds),
        "rounds": w.rounds,
        "threads": world.threads,
        "threads_given": threads is not None,
        "serial_share": serial_share,
        "setup_s": setup,
        "first_round_s": first,
        "times_s": times,
        "median_s": statistics.median(times),
        "finite": finite,
        "contacts_end": contacts,
        "phases": phases,
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    print(json.dumps(rec))


def run_child(name: str, threads: int | None, reps: int, friction: float = 0.0) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", name, "--reps", str(reps)]
    if threads:
        cmd += ["--threads-one", str(threads)]
    if friction:
        cmd += ["--friction", str(friction)]
    # numpy's OpenBLAS threads spin for a while after any BLAS call made while building the
    # model, on the cores the rounds need (perf showed up to a tenth of a run's samples there);
    # the engine itself uses no BLAS.
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        return {"workload": name, "error": (p.stdout + p.stderr)[-800:]}
    return json.loads(p.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------------------------------ gate


def peer_reference(pdir: str, name: str) -> np.ndarray:
    """The numpy peer's positions after the gate's rounds of check workload ``name``."""
    f = os.path.join(pdir, "ref_cache", f"{name}.npz")
    if not os.path.exists(f):
        py = os.path.join(pdir, ".venv", "bin", "python")
        if not os.path.exists(py):
            sys.exit(f"no reference {f}: run the peers' setup.sh (or make_ref.py) in {pdir}")
        subprocess.run([py, "make_ref.py"], cwd=pdir, check=True, capture_output=True)
    return np.load(f)["pos"]


def brute_force_reference(w, rounds: int) -> np.ndarray:
    """The positions after ``rounds`` rounds of workload ``w`` by the tests' brute-force round
    (``tests/reference.py``: every pair, written from docs/model.md), with the workload's own
    pair rule as its dense may-collide matrix."""
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    try:
        import reference  # noqa: PLC0415  (the tests' module, by path)
    finally:
        sys.path.pop(0)
    m = reference.RefModel(w.pos, w.vel, w.tau, bonds=w.bonds, desired=w.rest, damping=w.damping,
                           gravity=w.gravity, held=w.held)  # fmt: skip
    allowed = w.collide_matrix()
    pos, vel = m.pos.copy(), m.vel.copy()
    for _ in range(rounds):
        j = reference.impulses(m, pos, vel, allowed)
        j[m.held] = 0.0
        vel = vel + j
        pos = pos + m.tau * vel
    return pos


def brute_force_child(name: str, rounds: int) -> np.ndarray:
    """:func:`brute_force_reference` of workload ``name`` in a child process: its dense pair
    matrices (over 100 MB at fluid-1000) then never enter this process, whose peak resident size
    every timed child inherits through exec."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "ref.npy")
        cmd = [sys.executable, os.path.abspath(__file__), "--reference", name, str(rounds), out]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"the brute-force reference of {name} failed: {(p.stdout + p.stderr)[-600:]}")
        return np.load(out)


def gate(pdir: str | None, names: list[str]) -> list[dict]:
    """50 rounds of each check workload: |previs - reference| <= 1e-10 (the numpy peer's with the
    peers' folder, the brute force without), identical for 1, 2 and 8 threads."""
    import previs
    from previs import workloads

    against = "numpy peer" if pdir else "brute force"
    out = []
    for name in names:
        w = workloads.build(name)
        rounds = workloads.CHECK_ROUNDS
        ref = peer_reference(pdir, name) if pdir else brute_force_child(name, rounds)
        model = w.model()
        got = {}
        for t in (1, 2, 8):
            world = previs.World(model, threads=t)
            world.step(rounds)
            got[t] = world.positions
        diff = float(np.abs(got[1] - ref).max())
        same = all(np.array_equal(got[1], got[t]) for t in (2, 8))
        ok = diff <= CHECK_TOL and same
        out.append(
            {
                "workload": name,
                "reference": against,
                "max_abs_diff": diff,
                "threads_identical": same,
                "ok": ok,
            }
        )
        print(
            f"gate {name:12s} max |previs - {against}| = {diff:.1e}  1/2/8 threads identical: {same}"
            f"  {'ok' if ok else 'FAILED'}",
            flush=True,
        )
    return out


def check_for(name: str) -> str:
    if name.startswith("fluid-"):
        return "fluid-1000"
    if name.startswith("block-"):
        return "block-1000"
    return name


# ----------------------------------------------------------------------------------------- peers


def run_peer(pdir: str, peer: str, name: str, atoms: int, reps: int, timeout: int, budget: float) -> dict:
    venv, script, env2, env1 = PEERS[peer]
    py = os.path.join(pdir, venv, "bin", "python")
    if not os.path.exists(py):
        return {"peer": peer, "error": f"no {venv} in the peers' folder (run its setup.sh)"}
    env = dict(os.environ, PEER_BUDGET_S=str(budget))
    env.update({k: v.format(peers=pdir) for k, v in env2.items()})
    if atoms < SMALL:
        env.update(env1)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out.json")
        cmd = [py, script, "--workload", name, "--reps", str(reps), "--out", out]
        try:
            p = subprocess.run(cmd, cwd=pdir, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"peer": peer, "error": f"timeout after {timeout} s"}
        if p.returncode != 0 or not os.path.exists(out):
            return {"peer": peer, "error": (p.stdout + p.stderr)[-600:]}
        with open(out) as f:
            rec = json.load(f)
    scale = rec["rounds"] / rec["rounds_timed"]
    rec["median_s"] = statistics.median(rec["times_s"]) * scale
    rec["threads"] = 1 if atoms < SMALL else 2
    return rec


def threads_cell(r: dict) -> str:
    """The pool's threads; for the World's own choice (no count given, a pool) also the share of
    the timed rounds that ran on one thread alone (where it measured faster, and its probes)."""
    if r.get("threads_given", True) or r["threads"] == 1:
        return str(r["threads"])
    return f"{r['threads']}, chosen ({100 * (r.get('serial_share') or 0.0):.0f}% on 1)"


def lammps_installed(pdir: str) -> bool:
    py = os.path.join(pdir, ".venv", "bin", "python")
    if not os.path.exists(py):
        return False
    env = dict(os.environ, LD_LIBRARY_PATH=os.path.join(pdir, ".venv", "lib"))
    p = subprocess.run(
        [py, "-c", "import lammps; lammps.lammps(cmdargs=['-log','none','-screen','none'])"],
        env=env,
        capture_output=True,
    )
    return p.returncode == 0


def merge_parts(parts: list[dict]) -> dict:
    """One row from `--interleave` turns of previs and the peers: medians over every timed run,
    the phase profile of the first turn, the largest resident size of any turn, and per turn the
    speed-up over each peer (`turn_speedups`), to show the spread."""
    r = dict(parts[0])
    if len(parts) == 1 or "error" in r:
        return r
    r["times_s"] = [x for q in parts for x in q["times_s"]]
    r["median_s"] = statistics.median(r["times_s"])
    r["max_rss_mib"] = max(q["max_rss_mib"] for q in parts)
    r["serial_share"] = statistics.mean(q.get("serial_share", 0.0) for q in parts)
    r["peers"], r["turn_speedups"] = {}, {}
    for p in parts[0]["peers"]:
        runs = [q["peers"][p] for q in parts]
        if any("error" in x for x in runs):
            r["peers"][p] = next(x for x in runs if "error" in x)
            continue
        merged = dict(runs[0])
        scaled = [t * x["rounds"] / x["rounds_timed"] for x in runs for t in x["times_s"]]
        merged["median_s"] = statistics.median(scaled)
        merged["turns"] = len(runs)
        r["peers"][p] = merged
        r["turn_speedups"][p] = [x["median_s"] / q["median_s"] for x, q in zip(runs, parts)]
    return r


# ---------------------------------------------------------------------------------------- limits

# The 1M workloads whose round the gather floor bounds, and the gather of `limits.py` that
# measures it: a pass over fluid-1M's contacts at round 0, or block-1M's bonds, each pair read
# from both ends.
FLOOR_OF = {"fluid-1000000": "csr_fluid", "block-1000000": "csr_block"}
FLOOR_TARGET = 2.0  # the target: a round within 2x of the floor


def machine_limits(pdir: str, timeout: int) -> dict:
    """The peers' `limits/limits.py`, run now with the peers' own environment (it compiles its C
    program with gcc and needs scipy): its JSON, or `{"error": ...}` saying why there is none."""
    py = os.path.join(pdir, ".venv", "bin", "python")
    script = os.path.join(pdir, "limits", "limits.py")
    if not os.path.exists(script):
        return {"error": f"no limits/limits.py in the peers' folder {pdir}"}
    if not os.path.exists(py):
        return {"error": f"no .venv in the peers' folder {pdir} (run its setup.sh)"}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "limits.json")
        try:
            p = subprocess.run([py, script, out], cwd=pdir, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"error": f"limits/limits.py: timeout after {timeout} s"}
        if p.returncode != 0 or not os.path.exists(out):
            return {"error": "limits/limits.py failed: " + (p.stdout + p.stderr)[-600:]}
        with open(out) as f:
            return json.load(f)


def floors(rows: list[dict], lim: dict) -> list[dict]:
    """previs's round against the gather floor of the same invocation, for the rows `FLOOR_OF`
    names: the floor is the gather's best pass at the row's thread count (1 or 2: those the
    limits program measures; more threads are compared with its 2-thread pass)."""
    if "error" in lim:
        return []
    out = []
    for r in rows:
        key = FLOOR_OF.get(r.get("workload"))
        if key is None or "error" in r:
            continue
        t = 1 if r["threads"] == 1 else 2
        g = lim.get(f"{key}_{t}t")
        if not g:
            continue
        round_s = r["median_s"] / r["rounds"]
        ratio = round_s / g["best_s"]
        out.append(
            {
                "workload": r["workload"],
                "threads": r["threads"],
                "floor_threads": t,
                "round_ms": 1e3 * round_s,
                "floor_ms": 1e3 * g["best_s"],
                "entries": g["entries"],
                "over_floor": ratio,
                "met": ratio <= FLOOR_TARGET,
            }
        )
    return out


def limit_lines(lim: dict, fl: list[dict]) -> str:
    if "error" in lim:
        return f"Machine limits: none ({lim['error'][-300:]})"
    out = ["Machine limits, this invocation (the peers' limits/limits.py):"]
    for t in (1, 2):
        c, p = lim.get(f"copy_{t}t"), lim.get(f"compute_{t}t")
        if c and p:
            out.append(
                f"- {t} thread(s): copy {c['GBps_read_plus_write']:.1f} GB/s (read + write), "
                f"collision force {p['pairs_per_s'] / 1e9:.2f} G pairs/s"
            )
    for f in fl:
        out.append(
            f"- {f['workload']}: {f['round_ms']:.3g} ms a round on {f['threads']} thread(s); gather floor "
            f"{f['floor_ms']:.3g} ms ({f['entries']:,} entries, {f['floor_threads']} thread(s)); "
            f"{f['over_floor']:.2f}x the floor (target <= {FLOOR_TARGET:g}x: "
            f"{'met' if f['met'] else 'not met'})"
        )
    return "\n".join(out)


# ----------------------------------------------------------------------------------------- table


def fmt_s(x):
    return "-" if x is None else (f"{x:.3g}" if x < 100 else f"{x:.0f}")


def table(rows: list[dict], peer_names: list[str]) -> str:
    head = [
        "workload",
        "atoms",
        "thr",
        "previs s",
        "ms/round",
        "M atom-rnd/s",
        "M bond/s",
        "M pair/s",
        "search",
        "bonds",
        "collide",
        "integ",
        "rebuilds",
        "RSS MiB",
    ]
    for p in peer_names:
        head += [f"{p} s", f"{p}/previs"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['workload']} | error: {r['error'][-200:]!r} |")
            continue
        s = r["median_s"]
        ph = r.get("phases") or {}
        bond_rate = r["bonds"] * r["rounds"] / s / 1e6
        pairs = ph.get("contact_pairs")
        pair_rate = "-" if pairs is None else f"{pairs / s / 1e6:.3g}"
        tot = sum(ph.get(k, 0.0) for k in ("search_s", "bonds_s", "collisions_s", "integration_s")) or None

        def share(k, ph=ph, tot=tot):
            return "-" if not tot else f"{100 * ph.get(k, 0.0) / tot:.0f}%"

        cells = [
            r["workload"],
            f"{r['atoms']:,}",
            threads_cell(r),
            fmt_s(s),
            f"{1e3 * s / r['rounds']:.3g}",
            f"{r['atoms'] * r['rounds'] / s / 1e6:.3g}",
            f"{bond_rate:.3g}",
            pair_rate,
            share("search_s"),
            share("bonds_s"),
            share("collisions_s"),
            share("integration_s"),
            str(ph.get("rebuilds", "-")),
            f"{r['max_rss_mib']:.0f}",
        ]
        for p in peer_names:
            pr = r.get("peers", {}).get(p)
            if not pr or "error" in pr:
                cells += ["err" if pr else "-", "-"]
            else:
                star = "*" if pr.get("rounds_timed", r["rounds"]) < r["rounds"] else ""
                cells += [fmt_s(pr["median_s"]) + star, f"{pr['median_s'] / s:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def turn_lines(rows: list[dict]) -> str:
    """With `--interleave`: the speed-up over the fastest peer in each turn, per workload."""
    out = []
    runs_of = collections.Counter(r["workload"] for r in rows)
    for r in rows:
        per = r.get("turn_speedups") or {}
        ok = {p: v for p, v in per.items() if "error" not in r["peers"][p]}
        if ok:
            best = min(ok, key=lambda p: r["peers"][p]["median_s"])
            turns = ", ".join(f"{x:.2f}" for x in ok[best])
            # Where a workload ran at several thread counts, which row this is.
            which = ""
            if runs_of[r["workload"]] > 1:
                given = r.get("threads_given", True)
                which = f" (threads {'' if given else 'default: '}{threads_cell(r)})"
            out.append(f"- {r['workload']}{which}: over {best}, turn by turn {turns}")
    return ("Speed-up in each turn:\n" + "\n".join(out)) if out else ""


def scaling(rows: list[dict]) -> dict:
    """Fitted exponent a of seconds per round ~ N^a per family (fluid, block), over the sizes run."""
    out = {}
    for fam in ("fluid", "block"):
        pts = [
            (r["atoms"], r["median_s"] / r["rounds"])
            for r in rows
            if "error" not in r and r["workload"].startswith(fam + "-")
        ]
        if len({n for n, _ in pts}) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            out[fam] = float(np.polyfit(x, y, 1)[0])
    return out


def run_all(args, names: list[str], threads: list, peer_names: list[str], rows: list[dict]) -> None:
    """Each workload: previs at each thread count and then each peer, `--interleave` times in
    turn (so the thread counts, too, see the same spells of load), each peer's runs shared by
    every thread count's row."""
    for name in names:
        parts: dict = {t: [] for t in threads}
        for _ in range(args.interleave):
            atoms = None
            for t in threads:
                if parts[t] and "error" in parts[t][0]:
                    continue
                r = run_child(name, t, args.reps, args.friction)
                if "error" in r:
                    parts[t] = [r]
                    continue
                parts[t].append(r)
                atoms = r["atoms"]
            if atoms is None:
                break
            peers = {
                p: run_peer(args.pdir, p, name, atoms, args.peer_reps, args.peer_timeout, args.peer_budget)
                for p in peer_names
            }
            for t in threads:
                if "error" not in parts[t][0]:
                    parts[t][-1]["peers"] = peers
        for t in threads:
            r = merge_parts(parts[t])
            rows.append(r)
            msg = r.get("error", "")[-300:] or (
                f"{r['median_s']:.4g} s ({1e3 * r['median_s'] / r['rounds']:.3g} ms/round, "
                f"{r['threads']} thr)"
                + "".join(
                    f"; {p} {pr.get('median_s', float('nan')):.4g} s"
                    for p, pr in r["peers"].items()
                    if "error" not in pr
                )
            )
            print(f"[{time.strftime('%H:%M:%S')}] {name}: {msg}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workloads", default="all", help="comma list, 'all', 'paper' or 'scale'")
    ap.add_argument(
        "--threads",
        default="default",
        help="comma list of thread counts; 'default': the World's own choice (by size, then by measurement)",
    )
    ap.add_argument(
        "--busy",
        type=int,
        default=0,
        help="run this many busy-looping processes beside the timings (a machine where another "
        "process wants a core)",
    )
    ap.add_argument("--reps", type=int, default=3, help="timed runs per workload (median reported)")
    ap.add_argument(
        "--peers",
        nargs="?",
        const="",
        default=None,
        metavar="DIR",
        help="run numba, Taichi and LAMMPS side by side, from the peers' folder DIR (default "
        "$PREVIS_PEERS_DIR), and gate against the numpy peer's reference",
    )
    ap.add_argument("--peer-list", default="numba,taichi,lammps")
    ap.add_argument("--peer-reps", type=int, default=2)
    ap.add_argument("--peer-timeout", type=int, default=600)
    ap.add_argument(
        "--peer-budget",
        type=float,
        default=90.0,
        help="seconds for one timed peer run; past it the peer times fewer rounds and scales them "
        "to the full count (their harness's rule)",
    )
    ap.add_argument(
        "--interleave",
        type=int,
        default=1,
        help="run previs (at each thread count) and then each peer this many times in turn, and take "
        "the medians over all (on a shared machine, all then see the same spells of load)",
    )
    ap.add_argument(
        "--limits",
        action="store_true",
        help="after the timings, run the peers' limits/limits.py (bandwidth, pair rate, the gather "
        "floor of fluid-1M and block-1M; from --peers DIR or $PREVIS_PEERS_DIR) and set the 1M "
        "rounds beside that floor",
    )
    ap.add_argument("--limits-timeout", type=int, default=900, help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None, help="write every record here")
    ap.add_argument("--md", default=None, help="write the table (markdown) here")
    ap.add_argument("--no-gate", action="store_true")
    ap.add_argument(
        "--friction",
        type=float,
        default=0.0,
        metavar="MU",
        help="time the workloads with Coulomb friction MU on every pair of components that may collide "
        "(docs/grasping.md; the gate checks the paper's model, without it)",
    )
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--reference", nargs=3, default=None, help=argparse.SUPPRESS)  # NAME ROUNDS OUT
    ap.add_argument("--threads-one", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.interleave < 1 or args.reps < 1 or args.peer_reps < 1:
        sys.exit("--interleave, --reps and --peer-reps must be at least 1")
    if args.child:
        child(args)
        return
    if args.reference:
        from previs import workloads

        name, rounds, out = args.reference
        np.save(out, brute_force_reference(workloads.build(name), int(rounds)))
        return
    from previs import workloads as W

    args.pdir = peers_dir(args.peers)
    groups = {"all": W.ALL, "paper": W.PAPER, "scale": W.SCALE}
    names = []
    for part in args.workloads.split(","):
        names += groups.get(part, [part])
    unknown = [n for n in names if n not in W.ALL]
    if unknown:
        sys.exit(f"unknown workloads {unknown}; known: {', '.join(W.ALL)}")
    try:
        threads = [None if t == "default" else int(t) for t in args.threads.split(",")]
    except ValueError:
        sys.exit(f"--threads takes thread counts and 'default', comma-separated; got {args.threads!r}")
    if any(t is not None and t < 1 for t in threads) or args.busy < 0:
        sys.exit("--threads counts must be at least 1, and --busy at least 0")
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    gate_res = []
    if not args.no_gate:
        checks = sorted({check_for(n) for n in names}, key=W.CHECKS.index)
        gate_res = gate(args.pdir, checks)
        if not all(g["ok"] for g in gate_res):
            sys.exit("correctness gate failed: no timings")
    peer_names = []
    if args.pdir:
        peer_names = [p for p in args.peer_list.split(",") if p != "lammps" or lammps_installed(args.pdir)]
    rows = []
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        run_all(args, names, threads, peer_names, rows)
    finally:
        for b in busy:
            b.kill()
            b.wait()
    tab = table(rows, peer_names)
    print()
    print(
        f"Seconds for the rounds (median of {args.reps * args.interleave}; peers: median of "
        f"{args.peer_reps * args.interleave}; {args.interleave} turn(s) each, in turn); "
        "<peer>/previs = peer seconds / previs seconds (the speed-up, >= 3 is the target). "
        "Phases: share of the profiled run."
    )
    print(tab)
    turns = turn_lines(rows)
    if turns:
        print(turns)
    fit = scaling(rows)
    if fit:
        print("Cost per round ~ N^a, fitted: " + ", ".join(f"{k} a = {v:.2f}" for k, v in fit.items()))
    lim, fl, lims = None, [], ""
    if args.limits:
        print(f"[{time.strftime('%H:%M:%S')}] machine limits (the peers' limits/limits.py) ...", flush=True)
        ldir = args.pdir or os.environ.get("PREVIS_PEERS_DIR")
        if ldir:
            lim = machine_limits(os.path.abspath(ldir), args.limits_timeout)
        else:
            lim = {"error": "no peers' folder for limits/limits.py: give --peers DIR or set PREVIS_PEERS_DIR"}
        fl = floors(rows, lim)
        lims = limit_lines(lim, fl)
        print(lims)
    meta = {
        "started": started,
        "host": platform.node(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "load_avg_at_start": os.getloadavg(),
        "command": " ".join(sys.argv),
        "busy_processes": args.busy,
        **cpu_info(),
    }
    if args.json:
        with open(args.json, "w") as f:
            rec = {"meta": meta, "gate": gate_res, "rows": rows, "scaling": fit}
            if args.limits:
                rec["limits"], rec["floors"] = lim, fl
            json.dump(rec, f, indent=1)
    if args.md:
        with open(args.md, "w") as f:
            load = meta["load_avg_at_start"][0]
            beside = f", {args.busy} busy-looping process(es) beside" if args.busy else ""
            f.write(
                f"`{meta['command']}` ({started}, load average at start {load:.1f}{beside}; "
                f"{meta['cpu']}, {meta['build']} build)\n\n"
            )
            f.write(tab + "\n")
            if turns:
                f.write("\n" + turns + "\n")
            if fit:
                f.write(
                    "\nCost per round ~ N^a: " + ", ".join(f"{k} a = {v:.2f}" for k, v in fit.items()) + "\n"
                )
            if lims:
                f.write("\n" + lims + "\n")


if __name__ == "__main__":
    main()
