"""Summary plots of a sweep (matplotlib): each measure against each swept value, spread over seeds.

``plots/<measure>.png`` in the output folder, one panel per numeric axis: the median over the
seeds of each setting (a line per combination of the other axes and scenes, up to eight), the
25-75 % band, and every run as a dot; a 0/1 measure (``turning``) shows its fraction of the
seeds and that fraction's standard error instead. A sweep with no numeric axis (only seeds) gets the
measure's histogram over the runs instead. Without matplotlib (the ``view`` or ``sweep`` extra)
there are no plots, and the sweep says so.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_measures"]


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _window(v: np.ndarray) -> tuple[float, float, int]:
    """A range that shows the bulk of ``v`` (2-98 %, widened) and how many values lie outside."""
    ok = v[np.isfinite(v)]
    lo, hi = np.percentile(ok, [2, 98])
    pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    lo, hi = lo - pad, hi + pad
    return float(lo), float(hi), int(((ok < lo) | (ok > hi)).sum())


def plot_measures(res: Any) -> dict[str, Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("previs sweep: matplotlib is not installed, so no plots (pip install 'previs[sweep]')",
              file=sys.stderr)  # fmt: skip
        return {}
    rows = [r for r in res.rows if r["status"] == "done"]
    if not rows:
        return {}
    axes = [a.name for a in res.sweep.axes if all(_num(v) for v in a.values) and len(set(a.values)) > 1]
    folder = Path(res.folder) / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    group_keys = ["scene", *(a.name for a in res.sweep.axes)]
    for col in res.measure_columns():
        vals = np.array([r.get(col, math.nan) for r in rows], float)
        if not np.isfinite(vals).any():
            continue
        n = max(1, len(axes))
        fig, panels = plt.subplots(1, n, figsize=(5.2 * n, 3.6), squeeze=False)
        binary = bool(np.isin(vals[np.isfinite(vals)], (0.0, 1.0)).all())
        lo, hi, outside = (-0.05, 1.05, 0) if binary else _window(vals)
        beyond = f"; {outside} beyond the axis" if outside else ""
        if not axes:
            ax = panels[0, 0]
            ok = vals[np.isfinite(vals)]
            ax.hist(np.clip(ok, lo, hi), bins=min(30, max(5, len(ok) // 2)), range=(lo, hi), color="#4c72b0",
                    alpha=0.8)  # fmt: skip
            med = float(np.median(ok))
            ax.axvline(med, color="k", lw=1, ls="--", label=f"median {med:.3g}")
            ax.set_xlabel(col)
            ax.set_ylabel("runs")
            lost = len(vals) - len(ok)
            notes = [f"{lost} not finite"] * bool(lost) + [f"{outside} in the end bins"] * bool(outside)
            extra = f" ({', '.join(notes)})" if notes else ""
            ax.set_title(f"{col} over {len(vals)} runs{extra}", fontsize=10)
            ax.legend(frameon=False)
        for ax, x in zip(panels[0], axes if axes else []):
            others = [k for k in group_keys if k != x]
            lines: dict[tuple, list[dict[str, Any]]] = {}
            for r in rows:
                lines.setdefault(tuple(str(r.get(k)) for k in others), []).append(r)
            pooled = len(lines) > 8
            if pooled:
                lines = {("all",): rows}
            for label, rs in lines.items():
                xs = sorted({r[x] for r in rs})
                stats: list[list[float] | np.ndarray] = []  # (lower, middle, upper) per x
                for xv in xs:
                    v = np.array([r.get(col, math.nan) for r in rs if r[x] == xv], float)
                    v = v[np.isfinite(v)]
                    if not len(v):
                        stats.append([np.nan] * 3)
                    elif binary:  # a fraction of the seeds, with its standard error
                        m, se = v.mean(), math.sqrt(v.mean() * (1 - v.mean()) / len(v))
                        stats.append([m - se, m, m + se])
                    else:
                        stats.append(np.percentile(v, [25, 50, 75]))
                st = np.array(stats, float)
                name = ", ".join(
                    f"{k}={v}" for k, v in zip(others, label) if len(set(str(r.get(k)) for r in rows)) > 1
                )
                (ln,) = ax.plot(xs, st[:, 1], marker="o", label=name or None)
                ax.fill_between(xs, st[:, 0], st[:, 2], color=ln.get_color(), alpha=0.18, lw=0)
                ax.scatter([r[x] for r in rs], [r.get(col, math.nan) for r in rs], s=6, color=ln.get_color(),
                           alpha=0.35)  # fmt: skip
            ax.set_xlabel(x)
            ax.set_ylabel(col)
            ax.set_ylim(lo, hi)
            ax.grid(alpha=0.3)
            if any(lbl for lbl in ax.get_legend_handles_labels()[1]):
                ax.legend(frameon=False, fontsize=8)
            seeds = res.sweep.seeds.count
            what = "fraction +- standard error" if binary else "median, 25-75 %"
            ax.set_title(f"{col}: {what} over {seeds} seed{'s' * (seeds > 1)}{beyond}", fontsize=10)
        fig.tight_layout()
        path = folder / (re.sub(r"[^A-Za-z0-9_.\-]+", "_", col) + ".png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        out[f"plot:{col}"] = path
    return out
