"""Run the sweeps behind docs/paper.md's statistics: each is a sweep file in sweeps/.

Usage (from the repository root, after ``make build``)::

    .venv/bin/python scripts/sweep_paper.py ring-drops          # one sweep
    .venv/bin/python scripts/sweep_paper.py all --workers 2     # every one, in turn
    .venv/bin/python scripts/sweep_paper.py --list
    .venv/bin/python scripts/sweep_paper.py claims              # each shipped scene's claims, one run

Each is the same as ``previs sweep sweeps/NAME.toml --out runs/sweeps/NAME`` (options after the
names go to ``previs sweep``: ``--backend ray``, ``--workers N``, ...). A rerun skips the runs
already in a sweep's table. ``claims`` runs every shipped scene of scenes/paper once, at its own
rounds, with its claim of :mod:`previs.sweep.claims` (``tests/test_paper_claims.py`` asserts them).
"""

from __future__ import annotations

import sys
from pathlib import Path

from previs import sweep
from previs.cli import main as previs

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = {p.stem: p for p in sorted((ROOT / "sweeps").glob("*.toml"))}
CLAIMS = {
    "rod-rod": "strings_collide",
    "rod-thread": "strings_collide",
    "thread-thread": "strings_collide",
    "balls-on-surface": "balls_on_surface",
    "ring-inelastic": "ring_rolls",
    "ring-elastic": "ring_rolls",
    "ring-soft": "ring_falls_sideways",
}


def claims() -> int:
    for name, claim in CLAIMS.items():
        sw = sweep.Sweep(
            scene=ROOT / "scenes" / "paper" / f"{name}.toml", measures=[claim], every=10, name=name
        )
        res = sweep.run(
            sw, ROOT / "runs" / "sweeps" / "claims" / name, backend="serial", quiet=True, plot=False
        )
        row = res.rows[0]
        cols = ", ".join(f"{k.split('.', 1)[1]} {row[k]:.4g}" for k in res.measure_columns())
        print(
            f"{name} ({row['rounds']} rounds): {cols}"
            if row["status"] == "done"
            else f"{name}: {row['error']}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((i for i, a in enumerate(argv) if a.startswith("-")), len(argv))
    names, opts = argv[:first], argv[first:]
    if "--list" in opts or not names:
        for name, path in SWEEPS.items():
            first = path.read_text(encoding="utf-8").splitlines()[0].lstrip("# ")
            print(f"{name:20s} {first}")
        return 0 if "--list" in opts else 2
    if names == ["claims"]:
        return claims()
    names = list(SWEEPS) if names == ["all"] else names
    unknown = [n for n in names if n not in SWEEPS]
    if unknown:
        print(f"no sweep {unknown[0]!r} (sweeps: {', '.join(SWEEPS)}, or all)", file=sys.stderr)
        return 2
    code = 0
    for name in names:
        out = ROOT / "runs" / "sweeps" / name
        code = max(code, previs(["sweep", str(SWEEPS[name]), "--out", str(out), *opts]))
    return code


if __name__ == "__main__":
    sys.exit(main())
