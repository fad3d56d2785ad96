"""The measured statements of docs/fluids.md: tables printed, figures written beside this file.

    python docs/figures/make_fluid_figures.py            # all
    python docs/figures/make_fluid_figures.py repose     # the angle of repose only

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
from test_fluids import TAU, G, dam_break, repose_angle, settled_height  # noqa: E402


def repose() -> None:
    """The angle of repose of singles, pairs and triples, four seeded pours each, with friction
    0.8 and without; a figure of the means and their spreads."""
    kinds, seeds = ("single", "pair", "triple"), range(4)
    runs = {mu: {g: [repose_angle(g, s, mu=mu) for s in seeds] for g in kinds} for mu in (0.8, 0.0)}
    print("| grain | friction 0.8: angle (deg) | each pour | no friction: angle (deg) | each pour |")
    print("|---|---|---|---|---|")
    for g in kinds:
        cells = [f"{np.mean(runs[mu][g]):.1f} +- {np.std(runs[mu][g]):.1f} | "
                 f"{', '.join(f'{a:.1f}' for a in runs[mu][g])}" for mu in (0.8, 0.0)]  # fmt: skip
        print(f"| {g} | {' | '.join(cells)} |")
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for mu, mark in ((0.8, "o"), (0.0, "s")):
        m = [np.mean(runs[mu][g]) for g in kinds]
        sd = [np.std(runs[mu][g]) for g in kinds]
        ax.errorbar(range(3), m, yerr=sd, marker=mark, capsize=4, label=f"friction {mu:g}")
        for i, g in enumerate(kinds):
            ax.plot([i] * len(runs[mu][g]), runs[mu][g], ".", color="grey")
    ax.set_xticks(range(3), ["singles", "pairs", "triples (rods)"])
    ax.set(ylabel="angle of repose (deg)", title="Granularity follows pairs and triples")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "fluids-repose.png", dpi=90)


def main() -> None:
    if sys.argv[1:] == ["repose"]:
        repose()
        return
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
    repose()


if __name__ == "__main__":
    main()
