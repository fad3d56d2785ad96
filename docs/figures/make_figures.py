"""Reproduce the paper's Figures 1-3 in docs/figures/ from the shipped scenes (``make figures``).

Each figure is one ``previs render`` call; the rounds of each row are chosen where the paper's
caption says something happens in these scenes (their parameters and timelines are in the scene
files' comments). Ray-traced with OVITO's Tachyon renderer; writes figure-N.png and prints the
seconds each took.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from previs.cli import main

HERE = Path(__file__).resolve().parent
S = HERE.parent.parent / "scenes" / "paper"

FIGURES = {
    # Figure 1: rod-rod bounces apart with minute vibrations; a thread wraps around a rod; two
    # threads entangle. Same initial configuration in every row; seen from the side of the x motion.
    "figure-1.png": [
        *(
            "--scene",
            f"{S}/rod-rod.toml",
            "--scene",
            f"{S}/rod-thread.toml",
            "--scene",
            f"{S}/thread-thread.toml",
        ),
        *("--label", "two rods", "--label", "rod and thread", "--label", "two threads"),
        *("--rounds", "0,400,600,800,1200,2000,4000", "--same-camera", "--turn", "70", "--elevation", "15"),
    ],
    # Figure 2: the balls bounce and ripples spread (250, 350), the surface caves in under a resting
    # ball (450, 700), it tilts and the balls slide (2000, 3500) and fall off (4100). Height shading shows the
    # ripples: darker where the surface sank since round 0, lighter where it rose.
    "figure-2.png": [
        f"{S}/balls-on-surface.toml",
        *(
            "--rounds",
            "0,250,350,450,700,2000,3500,4100",
            "--colour-by",
            "height",
            "--elevation",
            "18",
            "--zoom",
            "1.35",
        ),
        "--follow",  # the surface sinks as it takes the balls' momentum: each panel framed on it
    ],
    # Figure 3: inelastic ring rolls on the held surface; the elastic ring rolls and stays elastic;
    # on the soft surface the ring falls sideways. Two ring atoms drawn black show the turning.
    "figure-3.png": [
        *(
            "--scene",
            f"{S}/ring-inelastic.toml",
            "--scene",
            f"{S}/ring-elastic.toml",
            "--scene",
            f"{S}/ring-soft.toml",
        ),
        *("--label", "inelastic ring, held surface", "--label", "elastic ring, held surface"),
        *("--label", "inelastic ring, soft surface"),
        *("--rounds", "0,1000,2000,3000,4000,4800", "--rounds", "0,1000,2000,3000,3500,4000"),
        *("--rounds", "0,3000,6000,9200,10500,12000"),
        *(
            "--mark",
            "0",
            "--mark",
            "5",
            "--same-camera",
            "--turn",
            "75",
            "--elevation",
            "15",
            "--zoom",
            "1.5",
        ),
    ],
}


def run(quality: str = "final") -> int:
    for name, args in FIGURES.items():
        t = time.perf_counter()
        rc = main(["render", *args, "--quality", quality, "--out", str(HERE / name)])
        if rc:
            return rc
        print(f"{name}: {time.perf_counter() - t:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1] if len(sys.argv) > 1 else "final"))
