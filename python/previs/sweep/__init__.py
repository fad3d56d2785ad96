"""Many runs of one scene: values by dotted key, seeds, measures, one table (``docs/sweeps.md``).

::

    from previs import sweep

    sw = sweep.load("sweeps/ring-drops.toml")          # or sweep.Sweep(scene=..., values=..., ...)
    res = sweep.run(sw, "runs/ring-drops", workers=2)  # backend="local" (default), "serial", "ray"
    res.rows, res.table, res.paths                      # rows, a pyarrow.Table, the files written

Modules: :mod:`~previs.sweep.spec` (the sweep and its runs), :mod:`~previs.sweep.keys` (dotted
keys into a scene), :mod:`~previs.sweep.measures` and :mod:`~previs.sweep.claims` (what is
measured), :mod:`~previs.sweep.worker` (one run), :mod:`~previs.sweep.backends` (where runs
execute), :mod:`~previs.sweep.table`, :mod:`~previs.sweep.runner`, :mod:`~previs.sweep.plot`.
"""

from __future__ import annotations

from .backends import BackendError, cores, make, map_calls
from .measures import Measure, MeasureError
from .runner import Results, run, summary
from .spec import Axis, RunSpec, Seeds, Sweep, SweepError, load, loads
from .table import read_rows

__all__ = [
    "Sweep",
    "Seeds",
    "Axis",
    "Measure",
    "RunSpec",
    "Results",
    "load",
    "loads",
    "run",
    "summary",
    "read_rows",
    "make",
    "map_calls",
    "cores",
    "SweepError",
    "MeasureError",
    "BackendError",
]
