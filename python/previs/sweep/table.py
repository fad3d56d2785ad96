"""The results table of a sweep: one row per run, kept as it grows, written as Parquet and CSV.

In the output folder:

- ``runs.jsonl``: the journal, one JSON line per finished run, appended and flushed as each run
  ends (floats written by ``repr``, so read back bit for bit): what a resumed sweep reads;
- ``results.parquet`` and ``results.csv`` (pyarrow): the table, rewritten from the journal when
  the sweep ends or is interrupted.

Columns, in order: ``run`` (its index in the sweep), ``scene``, one per swept axis, ``seed``, one
per jittered key (its value in this run), the measures (``name`` or ``name.key``), then ``rounds``,
``wall_s``, ``cpu_s``, ``status`` (done, failed, lost), ``error``, ``worker``, ``key`` (the resume key).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import PrevisError

__all__ = ["Journal", "write_table", "read_rows", "need_pyarrow", "TAIL"]

TAIL = ("rounds", "wall_s", "cpu_s", "status", "error", "worker", "key")


def need_pyarrow():
    try:
        import pyarrow  # noqa: F401
        import pyarrow.csv  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise PrevisError(
            "previs sweep writes its table with pyarrow, which is not installed: pip install 'previs[sweep]'"
        ) from None
    return pyarrow


class Journal:
    """``runs.jsonl`` of an output folder: the rows so far (by resume key) and appending."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / "runs.jsonl"
        self.rows: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            for line in self.path.read_text(encoding="utf-8").splitlines():
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line torn by a kill: that run is simply run again
                self.rows[row["key"]] = row
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = self.path.open("a", encoding="utf-8")

    def add(self, row: dict[str, Any]) -> None:
        self.rows[row["key"]] = row
        self.file.write(json.dumps(row, allow_nan=True) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def _columns(rows: list[dict[str, Any]], first: list[str]) -> list[str]:
    cols = list(first)
    for r in rows:
        for k in r:
            if k not in cols and k not in TAIL:
                cols.append(k)
    return cols + [c for c in TAIL if c not in cols]


def write_table(rows: Iterable[dict[str, Any]], folder: Path, first: list[str]) -> tuple[Path, Path]:
    """Write ``results.parquet`` and ``results.csv`` from ``rows`` (sorted by run)."""
    pa = need_pyarrow()
    import pyarrow.csv
    import pyarrow.parquet

    rows = sorted(rows, key=lambda r: r["run"])
    cols = _columns(rows, first)
    data: dict[str, list] = {c: [r.get(c) for r in rows] for c in cols}
    arrays = []
    for c in cols:
        vals = data[c]
        kinds = {type(v) for v in vals if v is not None}
        if kinds and kinds <= {int, float} and (float in kinds or c not in ("run", "seed", "rounds")):
            arrays.append(pa.array([math.nan if v is None else float(v) for v in vals], pa.float64()))
        elif kinds <= {int}:
            arrays.append(pa.array(vals, pa.int64()))
        elif kinds <= {bool}:
            arrays.append(pa.array(vals, pa.bool_()))
        elif kinds <= {str}:
            arrays.append(pa.array(["" if v is None else v for v in vals], pa.string()))
        else:  # lists, vectors and mixed values: their JSON text
            arrays.append(pa.array([None if v is None else json.dumps(v) for v in vals], pa.string()))
    table = pa.table(arrays, names=cols)
    folder.mkdir(parents=True, exist_ok=True)
    pq, csv = folder / "results.parquet", folder / "results.csv"
    pyarrow.parquet.write_table(table, pq)
    pyarrow.csv.write_csv(table, csv)
    return pq, csv


def read_rows(folder: str | Path) -> list[dict[str, Any]]:
    """The rows of ``results.parquet`` in ``folder`` as dicts (for tests and scripts)."""
    need_pyarrow()
    import pyarrow.parquet

    return pyarrow.parquet.read_table(Path(folder) / "results.parquet").to_pylist()
