"""The measured statements of docs/fluids.md: tables printed, figures written beside this file.

    python docs/figures/make_fluid_figures.py            # all
    python docs/figures/make_fluid_figures.py repose     # the angle of repose only
    python docs/figures/make_fluid_figures.py robot      # robot-on-grains: seeds, variants, filmstrip
    python docs/figures/make_fluid_figures.py robot-figure   # ... its filmstrip only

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
from test_fluids import (  # noqa: E402
    ROBOT_ON_GRAINS,
    TAU,
    G,
    dam_break,
    repose_angle,
    robot_on_grains,
    settled_height,
)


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


def robot() -> None:
    """robot-on-grains.toml: the shipped sand and seven re-dealt beds, then the scene with one
    choice undone each (how far from the goal it got and how far the chassis tilted)."""
    from previs import scenefile

    head = (
        "sand seed | arrived (round) | closest to goal | sinkage: median, deepest tenth | lowest wheel | rut"
    )
    print(f"| {head} |\n|---|---|---|---|---|---|")
    for edits in ((), (("damping = 0.002", "damping = 0.01"),)):
        if edits:
            print("\nsand damping 0.01:")
        for seed in (None, 1, 2, 3, 4, 5, 6, 7)[: 4 if edits else 8]:
            m = robot_on_grains(seed, edits=edits)
            cells = (m["arrived"], m["closest"], m["sinkage"], m["sinkage_90"], m["lowest"], m["rut"])
            print(
                "| {} | {:.0f} | {:.2f} | {:.2f}, {:.2f} | {:.2f} | {:.2f} |".format(
                    seed or "shipped", *cells
                )
            )
            if seed is None:
                print("  the bed's level at round 1500 and at its arrival: {:.2f}, {:.2f}".format(*m["bed"]))
    text = ROBOT_ON_GRAINS.read_text()
    variants = {
        "as shipped": [],
        "chassis collides with the sand": [
            ('["chassis", "floor"]', '["chassis", "floor"], ["chassis", "sand"]'),
        ],
        "motor gain 0.02, limit 0.004 (the floor's)": [(", gain = 0.1, limit = 0.008", "")],
        "motor gain 0.05, limit 0.004": [("gain = 0.1, limit = 0.008", "gain = 0.05")],
    }
    print("\n| variant | arrived (round) | nearest the goal by then | largest chassis tilt (deg) |")
    print("|---|---|---|---|")
    for name, edits in variants.items():
        t = text
        for a, b in edits:
            assert a in t, a
            t = t.replace(a, b)
        sim = scenefile.loads(t, "variant.toml").simulation()
        steer = next(h.fn.target for h in sim.hooks if h.name == "steer")
        chassis, tilt = sim.atoms("chassis"), 0.0
        while sim.world.round < 6000 and steer.arrived is None:
            sim.run(100)
            c = sim.world.positions[chassis]
            up = c[1:20:2].mean(axis=0) - c[0:20:2].mean(axis=0)  # the block's bottom-to-top rungs
            tilt = max(tilt, math.degrees(math.acos(np.clip(up[2] / np.linalg.norm(up), -1, 1))))
        print(f"| {name} | {steer.arrived} | {steer.closest:.1f} | {tilt:.0f} |")


def robot_filmstrip(rounds=(600, 1200, 2000, 3000, 4000)) -> None:
    """fluids-robot-on-grains.png: the shipped scene at ``rounds``, its sand shaded by height (dark
    3 above the box's floor, light 8 above it), and the ground's cross-section along the robot's
    path once it has arrived (the measure of the test, ``robot_on_grains``)."""
    from previs import scenefile
    from previs.render import Camera, render_panels
    from previs.view import colours

    sim = scenefile.load(ROBOT_ON_GRAINS).simulation()
    sand = sim.atoms("sand")
    groups = np.zeros(sim.world.model.n_atoms, np.int64)
    for k, name in enumerate(("floor", "chassis", "hub_l", "wheel_l", "hub_r", "wheel_r")):
        groups[sim.atoms(name)] = k
    frames, cols = [], []
    for r in rounds:
        sim.run(r - sim.world.round)
        p = sim.world.positions.copy()
        c = colours.by_component(groups)
        shade = 0.25 + 0.75 * np.clip((p[sand, 2] - 3.0) / 5.0, 0, 1)
        c[sand] = (np.array([235, 120, 60]) * shade[:, None]).astype(np.uint8)
        frames.append(p)
        cols.append(c)
    cam = Camera(frames[1:], np.array([0.0, 0.0, 1.0]), elevation=55, turn=-80, margin=0.55)
    panels = render_panels(frames, cols, cam, size=(560, 400), quality="preview")
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.2 * (len(panels) + 1), 2.6))
    for ax, im, r in zip(axes, panels, rounds):
        ax.imshow(im)
        ax.set_title(f"round {r}", fontsize=9)
        ax.axis("off")
    m = robot_on_grains()
    d, height = m["section"]
    ax = axes[-1]
    ax.plot(d, height, "o-", ms=3)
    for side in (-1, 1):
        ax.axvspan(side * 4.5, side * 7.5, color="0.85")
    ax.set(xlabel="across the path (radii, left +)", ylabel="ground height (radii)")
    ax.set_title(f"after it passed: ruts {m['rut']:.2f} deep", fontsize=9)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(HERE / "fluids-robot-on-grains.png", dpi=120)


def main() -> None:
    if sys.argv[1:] == ["repose"]:
        repose()
        return
    if sys.argv[1:] == ["robot"]:
        robot()
        robot_filmstrip()
        return
    if sys.argv[1:] == ["robot-figure"]:
        robot_filmstrip()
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
