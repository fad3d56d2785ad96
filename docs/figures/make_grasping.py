"""The friction oracles' tables and figures of docs/grasping.md (``PYTHONPATH=. python
docs/figures/make_grasping.py`` from the repository root; about five minutes on one core).

Writes grasping-ramp.png, grasping-slide.png, grasping-squeeze.png and grasping.json here, and
prints the tables as markdown. The models are tests/friction_oracles.py's, as the tests use them.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))
from tests import friction_oracles as fo  # noqa: E402

MUS = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
SLIDES = [(0.1, 0.2), (0.2, 0.3), (0.5, 0.4), (1.0, 0.5)]
GRIPS = [0.3, 0.5, 1.0]
FACTORS = [0.5, 0.7, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 1.5, 2.0]


def ramp_table() -> list[dict]:
    rows = []
    for mu in MUS:
        theory = float(np.degrees(np.arctan(mu)))
        c = fo.critical_angle(mu, steps=8)
        one = fo.critical_angle(mu, steps=8, shape=(1, 1, 1))
        rows.append({"mu": mu, "atan_mu": theory, "critical": c, "offset": c - theory, "atom": one})
        print(f"ramp mu {mu}: block {c:.2f}, atom {one:.2f} vs {theory:.2f}", flush=True)
    return rows


def creep_table() -> list[dict]:
    rows = []
    mu = 1.0
    settled = fo.bench(mu)
    for deg in (10.0, 20.0, 30.0, 35.0):
        r = fo.ramp(mu, np.radians(deg), 3000, settled)
        g_t = fo.G * np.sin(np.radians(deg))
        rows.append({"mu": mu, "theta": deg, "g_t": g_t, "v": r["v_end"], "ratio": r["v_end"] / g_t})
    return rows


def slide_table() -> list[dict]:
    rows = []
    for mu, v0 in SLIDES:
        r = fo.slide(mu, v0)
        rows.append(
            {
                "mu": mu,
                "v0": v0,
                "predicted": r["predicted"],
                "distance": r["distance"],
                "error": r["distance"] / r["predicted"] - 1,
                "path": r["path"].tolist(),
            }
        )
        print(f"slide mu {mu} v0 {v0}: {r['distance']:.3f} vs {r['predicted']:.3f}", flush=True)
    return rows


def squeeze_table() -> list[dict]:
    rows = []
    for mu in GRIPS:
        g = fo.grip(mu)
        predicted = g.weight / (2 * mu)
        sweep = []
        for f in FACTORS:
            r = fo.squeeze(mu, f * predicted, 2000, g)
            sweep.append({"factor": f, "drop": r["drop"], "slipped": r["slipped"]})
        crit = fo.critical_force(mu, steps=7, rounds=2000)
        rows.append(
            {
                "mu": mu,
                "weight": g.weight,
                "predicted": predicted,
                "critical": crit,
                "ratio": crit / predicted,
                "sweep": sweep,
            }
        )
        print(f"squeeze mu {mu}: {crit:.4f} vs {predicted:.4f}", flush=True)
    return rows


def figures(data: dict) -> None:
    r = data["ramp"]
    fig, ax = plt.subplots(figsize=(5, 4))
    mus = np.linspace(0, 1.05, 100)
    ax.plot(mus, np.degrees(np.arctan(mus)), "k-", label="atan(mu)")
    ax.plot(
        [x["mu"] for x in r], [x["critical"] for x in r], "o", color="C3", label="block of 5 x 5 x 2 atoms"
    )
    ax.plot([x["mu"] for x in r], [x["atom"] for x in r], "s", color="C0", mfc="none", label="one atom")
    ax.set(xlabel="mu", ylabel="critical angle (degrees)", title="Block on a ramp of held atoms")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "grasping-ramp.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, s in enumerate(data["slide"]):
        p = np.array(s["path"])
        ax.plot(p[:, 0], p[:, 1], color=f"C{k}", label=f"mu {s['mu']}, v0 {s['v0']}")
        ax.axhline(s["predicted"], color=f"C{k}", ls="--", lw=0.8)
    ax.set(
        xlabel="round",
        ylabel="distance slid (radii)",
        title="Sliding block on a held floor (dashed: tau v0^2 / 2 mu g)",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "grasping-slide.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, s in enumerate(data["squeeze"]):
        f = [x["factor"] for x in s["sweep"]]
        d = [max(x["drop"], 1e-3) for x in s["sweep"]]
        ax.semilogy(f, d, "o-", color=f"C{k}", label=f"mu {s['mu']}")
    ax.axvline(1.0, color="k", ls="--", lw=0.8)
    ax.set(
        xlabel="squeeze force F / (m g / 2 mu)",
        ylabel="drop of the block (radii)",
        title="Two-finger squeeze, force-limited",
    )
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "grasping-squeeze.png", dpi=120)


def markdown(data: dict) -> str:
    out = [
        "| mu | atan(mu) (deg) | block (deg) | offset (deg) | one atom (deg) | offset (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for x in data["ramp"]:
        out.append(
            f"| {x['mu']:.1f} | {x['atan_mu']:.2f} | {x['critical']:.2f} | {x['offset']:+.2f} "
            f"| {x['atom']:.2f} | {x['atom'] - x['atan_mu']:+.2f} |"
        )
    out += ["", "| theta (deg) | g_t a round | creep speed | speed / g_t |", "|---|---|---|---|"]
    for x in data["creep"]:
        out.append(f"| {x['theta']:.0f} | {x['g_t']:.2e} | {x['v']:.2e} | {x['ratio']:.1f} |")
    out += ["", "| mu | v0 | predicted (radii) | measured (radii) | error |", "|---|---|---|---|---|"]
    for x in data["slide"]:
        out.append(
            f"| {x['mu']:.1f} | {x['v0']:.1f} | {x['predicted']:.2f} | {x['distance']:.2f} "
            f"| {100 * x['error']:+.1f} % |"
        )
    head = " | ".join(f"{f:g}" for f in FACTORS)
    out += ["", f"| mu | m g / 2 mu | measured F | ratio | {head} |", "|---" * (4 + len(FACTORS)) + "|"]
    for x in data["squeeze"]:
        cells = " | ".join("slips" if s["slipped"] else "holds" for s in x["sweep"])
        out.append(
            f"| {x['mu']:.1f} | {x['predicted']:.4f} | {x['critical']:.4f} | {x['ratio']:.3f} | {cells} |"
        )
    return "\n".join(out)


def main() -> None:
    t0 = time.time()
    path = HERE / "grasping.json"
    data = json.loads(path.read_text()) if "--figures-only" in sys.argv else None
    if data is None:
        data = {
            "ramp": ramp_table(),
            "creep": creep_table(),
            "slide": slide_table(),
            "squeeze": squeeze_table(),
        }
        path.write_text(json.dumps(data, indent=1))
    figures(data)
    print(markdown(data))
    print(f"{time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
