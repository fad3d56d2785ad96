"""The paper's claims as sweep measures: what ``docs/paper.md`` measures, one function per scene.

Each takes the recorded run (``t`` rounds, ``P`` positions, ``names`` component -> atoms) and the
components' names, and returns a table of numbers (NaN where a thing did not happen). The 0/1
entries (``turning``, ``no_slip``, ``stuck``, ...) average over seeds to the fractions the paper
states ("87 % of 40 drops roll").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .. import measure as M

__all__ = ["CLAIMS", "ring_rolls", "strings_collide", "balls_on_surface", "ring_falls_sideways"]

NAN = float("nan")
DOWNHILL = np.array([-2.6, -0.1, 0.0]) / np.hypot(2.6, 0.1)  # the paper's ring surface: 2.6 along x, 0.1 rise


def _first(mask: np.ndarray, t: np.ndarray) -> float:
    return float(t[int(np.argmax(mask))]) if mask.any() else NAN


def ring_rolls(t, P, names, ring: str = "ring", surface: str = "surface") -> dict[str, float]:
    """Does the dropped ring roll (section 5 (a), (b))? turn / travel from 1 atom radius of travel
    to the surface's low edge (``ratio``: 1 rolling without slip, 0 sliding; NaN: stuck), and the
    paper's thresholds as 0/1: ``turning`` (> 0.2), ``no_slip`` (> 0.8), ``stuck``."""
    r, s = names[ring], names[surface]
    c = M.centres(P, r)
    edge = P[0][s][:, 0].min()
    out = M.rolling(P, t, r, 4.0, DOWNHILL, start=1.0, stop=(c[0, 0] - edge) / -DOWNHILL[0])
    ratio = out["ratio"]
    ok = np.isfinite(ratio)
    return {
        "ratio": ratio,
        "turning": float(ok and ratio > 0.2),
        "no_slip": float(ok and ratio > 0.8),
        "stuck": float(not ok),
        "monotone": out["monotone"],
        "stop_round": out["stop_round"],
        "travel": out["travel"],
    }


def strings_collide(t, P, names, a: str = "a", b: str = "b") -> dict[str, float]:
    """Two strings hit (section 3): ``restitution`` (rods bounce: > 0.6; rod on thread < 0.5), the
    thread's largest ``wrap`` angle round the rod (radians), the largest ``linking`` of the two
    chains (threads entangle: ~1), the centres' ``gap_end`` and the ``first_contact`` round."""
    A, B = names[a], names[b]
    r = M.rebound(P, t, A, B)
    con = M.contacts(P, A, B)
    wrap = max(M.wrap(p, A, B)["angle"] for p in P[::5])
    link = max(abs(M.linking(p[A], p[B])) for p in P[::10])
    return {
        "restitution": r["restitution"],
        "wrap": float(wrap),
        "linking": float(link),
        "gap_end": r["gap_end"],
        "first_contact": _first(con > 0, t),
    }


def balls_on_surface(t, P, names, balls: tuple = ("ball_a", "ball_b"), surface: str = "surface") -> dict:
    """Balls dropped on the elastic surface (section 4): per ball its ``contact`` round, bounces
    before round 1000, the surface caving in under it at rounds 450 and 700, the round it leaves
    the surface's footprint (``off``); the ``ripple`` (median arrival near and far, rank
    correlation with distance) and the surface's ``tilt`` (degrees) at rounds 1000, 2000, 3000."""
    s = names[surface]
    out: dict[str, float] = {}
    hits = []

    def at(rnd: int) -> int:
        return min(int(np.searchsorted(t, rnd)), len(t) - 1)

    for key in balls:
        b = names[key]
        con = M.contacts(P, b, s)
        i0 = int(np.argmax(con > 0)) if con.any() else None
        hits.append(P[i0 if i0 is not None else 0, b[0]])
        bo = M.bounces(P[:, b[0], 2], t)
        inside = np.array([M.footprint(p, s, b)["inside"] for p in P])
        t0 = float(t[i0]) if i0 is not None else NAN
        out[f"{key}.contact"] = t0
        out[f"{key}.bounces_before_1000"] = float(((bo >= t0) & (bo < 1000)).sum()) if i0 is not None else 0.0
        out[f"{key}.cave_in_450"] = M.cave_in(P[at(450)], s, b)
        out[f"{key}.cave_in_700"] = M.cave_in(P[at(700)], s, b)
        out[f"{key}.off"] = _first(inside < 0, t)
    rp = M.ripple(P, t, s, np.array(hits), threshold=0.02)
    out.update({f"ripple.{k}": float(v) for k, v in rp.items() if np.ndim(v) == 0})
    for rnd in (1000, 2000, 3000):
        out[f"tilt_{rnd}"] = M.tilt(P[at(rnd)], s) if t[-1] >= rnd else NAN
    return out


def ring_falls_sideways(t, P, names, ring: str = "ring", surface: str = "surface") -> dict[str, float]:
    """The ring on the soft surface (section 5 (c)): its plane's tilt from the start (degrees) at
    the end and at most, the round it passes 45 degrees, the round its centre falls below y = -3
    (through the ground; NaN: never) and the deepest ``dent`` of the ground."""
    r = names[ring]
    nt = M.normal_tilt(P, r)
    c = M.centres(P, r)
    return {
        "tilt_end": float(nt[-1]),
        "tilt_max": float(nt.max()),
        "round_45": _first(nt > 45, t),
        "fell_through": _first(c[:, 1] < -3, t),
        "dent": float(M.dent(P, names[surface], up=(0, 1, 0))["depth"].max()),
    }


# name -> claim: (t, P, names, **params) -> its figures
CLAIMS: dict[str, Callable[..., dict[str, Any]]] = {
    "ring_rolls": ring_rolls,
    "strings_collide": strings_collide,
    "balls_on_surface": balls_on_surface,
    "ring_falls_sideways": ring_falls_sideways,
}
