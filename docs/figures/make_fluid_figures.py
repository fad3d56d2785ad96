"""The measured statements of docs/fluids.md: tables printed, figures written beside this file.

    python docs/figures/make_fluid_figures.py

Uses the same models as tests/test_fluids.py (imported from there), so the figures show what the
tests hold.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tests"))
from test_fluids import TAU, G, dam_break, settled_height  # noqa: E402


def main() -> None:
    counts = [150, 300, 450, 600, 750]
    heights = [settled_height(n) for n in counts]
    print("| atoms | settled height (radii) | atoms per radius^3 over the floor |")
    print("|---|---|---|")
    for n, h in zip(counts, heights):
        print(f"| {n} | {h:.2f} | {n / (14 * 14 * h):.3f} |")
    dampings = [0.0, 0.002, 0.005, 0.01, 0.02]
    runs = {m: dam_break(m, rounds=2000, every=50)[1] for m in dampings}
    ritter = 2 * math.sqrt(G / TAU * 24.0)
    print("\n| damping | front after 1500 rounds (radii) | front speed / Ritter's |")
    print("|---|---|---|")
    for m, out in runs.items():
        r = np.array([a for a, _ in out], float)
        x = np.array([b for _, b in out])
        w = (x > 10) & (x < 50)
        speed = np.polyfit(r[w] * TAU, x[w], 1)[0] if w.sum() >= 3 else float("nan")
        print(f"| {m:g} | {dict(out)[1500]:.1f} | {speed / ritter:.2f} |")
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(counts, heights, "o-")
    ax[0].set(xlabel="atoms in the box", ylabel="settled height (radii)", title="Denseness follows the count")
    for m, out in runs.items():
        r = np.array([a for a, _ in out], float)
        ax[1].plot(r * TAU, [b for _, b in out], label=f"damping {m:g}")
    t = np.linspace(0, 2000 * TAU, 50)
    ax[1].plot(t, ritter * t, "k--", label="Ritter: 2 sqrt(g h0) t")
    ax[1].set(xlabel="time (tau units)", ylabel="front from the column's face (radii)", ylim=(0, 70),
              title="Dam break: stiffness follows damping")  # fmt: skip
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "fluids-statements.png", dpi=90)


if __name__ == "__main__":
    main()
