"""Sweep the free parameters of the paper's scenes and measure their claims (docs/paper.md).

Usage (from the repository root, after ``make build``)::

    .venv/bin/python scripts/sweep_paper.py strings     # velocity and offset of the strings
    .venv/bin/python scripts/sweep_paper.py balls       # gravity on the balls
    .venv/bin/python scripts/sweep_paper.py rings       # tau x gravity, each over shifted drops
    .venv/bin/python scripts/sweep_paper.py soft        # gravity x symmetry break, soft ground
    .venv/bin/python scripts/sweep_paper.py claims      # every claim of the shipped scenes

Every run starts from a shipped scene file (scenes/paper/) with some values replaced, so what is
swept is exactly what ships. Options: ``--drops K`` (shifted drops per ring setting, default 8),
``--quick`` (fewer settings). A full ``rings`` sweep is a few minutes on one core.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from previs import measure as M
from previs import scenefile

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper"
DOWNHILL = np.array([-2.6, -0.1, 0.0]) / np.hypot(2.6, 0.1)


def scene(name: str):
    return scenefile.load(PAPER / f"{name}.toml")


def run(sc, rounds: int, every: int = 10):
    sim = sc.simulation()
    t, P = M.record(sim.world, rounds, every)
    return t, P, sim.names


def first_contact(P, a, b):
    con = M.contacts(P, a, b)
    return (int(np.argmax(con > 0)) if con.any() else None), con


def ring_roll(t, P, n):
    ring, s = n["ring"], n["surface"]
    c = M.centres(P, ring)
    edge = P[0][s][:, 0].min()
    return M.rolling(P, t, ring, 4.0, DOWNHILL, start=1.0, stop=(c[0, 0] - edge) / -DOWNHILL[0])


# ---- strings ----------------------------------------------------------------------------------


def strings(args):
    print("case           v     dy   restitution  max wrap angle  max |linking|  gap at end")
    for name in ("rod-rod", "rod-thread", "thread-thread"):
        for v in (0.25, 0.5, 1.0) if not args.quick else (0.5,):
            for dy in (0.0, 1.5, 3.0) if not args.quick else (1.5,):
                sc = scene(name)
                a = sc["a"]
                start = list(a.params["start"])
                start[1] = -8.625 + dy
                sc.replace(a.copy(params={**a.params, "start": start}, velocity=(v, 0, 0)))
                sc.replace(sc["b"].copy(velocity=(-v, 0, 0)))
                rounds = int(4000 * 0.5 / v)
                t, P, n = run(sc, rounds, 20)
                r = M.rebound(P, t, n["a"], n["b"])
                wrap = max(M.wrap(p, n["a"], n["b"])["angle"] for p in P[::5])
                lk = max(abs(M.linking(p[n["a"]], p[n["b"]])) for p in P[::10])
                print(
                    f"{name:14s} {v:4.2f} {dy:5.1f}   {r['restitution']:8.3f}     {wrap:8.2f}"
                    f"        {lk:8.2f}    {r['gap_end']:8.2f}",
                    flush=True,
                )


# ---- balls ------------------------------------------------------------------------------------


def balls_once(g: float, rounds: int = 5000):
    sc = scene("balls-on-surface")
    for b in ("ball_a", "ball_b"):
        sc.replace(sc[b].copy(gravity=(0, 0, -g)))
    t, P, n = run(sc, rounds)
    s = n["surface"]
    out = {"g": g}
    hits = []
    for key in ("ball_a", "ball_b"):
        b = n[key]
        i0, _ = first_contact(P, b, s)
        hits.append(P[i0, b[0]])
        bo = M.bounces(P[:, b[0], 2], t)
        inside = np.array([M.footprint(p, s, b)["inside"] for p in P])
        off = np.nonzero(inside < 0)[0]
        out[key] = {
            "contact": int(t[i0]),
            "bounces<1000": int(((bo >= t[i0]) & (bo < 1000)).sum()),
            "cave450": M.cave_in(P[np.searchsorted(t, 450)], s, b),
            "cave700": M.cave_in(P[np.searchsorted(t, 700)], s, b),
            "off": int(t[off[0]]) if len(off) else None,
        }
    out["ripple"] = M.ripple(P, t, s, np.array(hits), threshold=0.02)
    out["tilt"] = [M.tilt(P[np.searchsorted(t, r)], s) for r in (1000, 2000, 3000)]
    return out


def balls(args):
    gs = (0.002, 0.004, 0.006, 0.007, 0.008, 0.009, 0.01) if not args.quick else (0.002, 0.008)
    for g in gs:
        o = balls_once(g)
        rp = o["ripple"]
        print(
            f"g {g:6.4f}: ripple near {rp['near']:.0f} far {rp['far']:.0f} corr {rp['correlation']:.2f};"
            f" tilt 1000/2000/3000 {np.round(o['tilt'], 1).tolist()}",
            flush=True,
        )
        for key in ("ball_a", "ball_b"):
            b = o[key]
            print(
                f"    {key}: contact {b['contact']} bounces(<1000) {b['bounces<1000']} cave 450 "
                f"{b['cave450']:.2f} 700 {b['cave700']:.2f} off the surface at {b['off']}"
            )


# ---- rings on the held surface ----------------------------------------------------------------


def ring_drops(name: str, tau: float, g: float, drops: int, rounds: int = 8000):
    ratios, stops = [], []
    for k in range(drops):
        sc = scene(name)
        sc.tau = tau
        sc.replace(sc["ring"].copy(gravity=(0, -g, 0), offset=(0.001 * k, 0, 0)))
        r = ring_roll(*run(sc, rounds))
        ratios.append(r["ratio"])
        stops.append(r["stop_round"])
    return np.array(ratios), np.array(stops)


def rings(args):
    taus = (0.02, 0.05, 0.08) if not args.quick else (0.05,)
    gs = (0.0005, 0.001, 0.0015, 0.003, 0.005) if not args.quick else (0.0015, 0.005)
    print("turn / travel over the run down the surface (1: rolling without slip, 0: sliding);")
    print(f"drop k is shifted by k x 0.001 along x, k = 0 .. {args.drops - 1} (k = 0: the shipped drop)")
    for name in ("ring-inelastic", "ring-elastic"):
        for tau in taus + ((0.1,) if name == "ring-elastic" else ()):
            for g in gs:
                rat, stop = ring_drops(name, tau, g, args.drops)
                ok = np.isfinite(rat)
                print(
                    f"{name:14s} tau {tau:5.3f} g {g:7.5f}: turning {np.mean(rat > 0.2):4.0%} "
                    f"no-slip {np.mean(rat > 0.8):4.0%} stuck {np.mean(~ok):4.0%} median "
                    f"{np.nanmedian(rat) if ok.any() else np.nan:5.2f}  k=0 {rat[0]:5.2f}  "
                    f"median end {np.nanmedian(stop) if ok.any() else np.nan:5.0f}",
                    flush=True,
                )


# ---- ring on the soft surface -----------------------------------------------------------------


def soft_once(g: float, tau: float, tilt: float, rounds: int = 15000):
    sc = scene("ring-soft")
    sc.tau = tau
    sc.replace(sc["ring"].copy(gravity=(0, -g, 0), rotate=((1.0, 0.0, 0.0), tilt)))
    sim = sc.simulation()
    ring = sim.names["ring"]
    t, P, fell_through = [], [], None
    while sim.world.round <= rounds:
        p = sim.world.positions
        t.append(sim.world.round)
        P.append(p)
        if p[ring, 1].mean() < -3:
            fell_through = sim.world.round
            break
        sim.world.step(50)
    t, P = np.array(t), np.array(P)
    nt = M.normal_tilt(P, ring)
    i45 = int(np.argmax(nt > 45)) if (nt > 45).any() else None
    return {
        "tilt_end": nt[-1],
        "tilt_max": nt.max(),
        "round45": None if i45 is None else int(t[i45]),
        "fell_through": fell_through,
        "dent": M.dent(P, sim.names["surface"], up=(0, 1, 0))["depth"].max(),
    }


def soft(args):
    gs = (0.0015, 0.0002, 0.00005, 0.00003, 0.00002) if not args.quick else (0.0015, 0.00002)
    for g in gs:
        for tilt in (0.2, 1.0, 3.0) if not args.quick else (0.2,):
            o = soft_once(g, 0.05, tilt)
            print(
                f"g {g:8.5f} tilt {tilt:3.1f}: past 45 degrees at {o['round45']}, fell through the "
                f"ground at {o['fell_through']}, tilt max {o['tilt_max']:5.1f} end {o['tilt_end']:5.1f},"
                f" deepest dent {o['dent']:.2f}",
                flush=True,
            )


# ---- the shipped scenes' claims ---------------------------------------------------------------


def claims(args):
    t0 = time.perf_counter()
    for name in ("rod-rod", "rod-thread", "thread-thread"):
        t, P, n = run(scene(name), 4000)
        a, b = n["a"], n["b"]
        i0, con = first_contact(P, a, b)
        last = t[np.nonzero(con)[0][-1]]
        r = M.rebound(P, t, a, b)
        after = min(last + 10, t[-2])  # two threads touch to the end
        va, vb = M.vibration(P, t, a, after=after), M.vibration(P, t, b, after=after)
        wr = [M.wrap(p, a, b) for p in P]
        k = int(np.argmax([w["angle"] for w in wr]))
        e = M.entanglement(P, t, a, b, after=t[i0])
        ends = np.linalg.norm(P[:, b[-1]] - P[:, b[0]], axis=1)
        print(
            f"{name}: first contact {t[i0]}, last {last}; restitution {r['restitution']:.3f}; "
            f"strain a {va['amplitude']:.4f} ({va['crossings']:.0f} crossings, period "
            f"{va['period']:.0f}), b {vb['amplitude']:.4f}; wrap {wr[k]['angle']:.2f} rad at {t[k]} "
            f"(near {wr[k]['near']:.2f}); b's ends {ends.min():.2f} of {ends[0]:.2f}; touching "
            f"{e['touching']:.2f}, max gap {e['max_gap']:.2f}, max |linking| {e['max_linking']:.2f}"
        )
    o = balls_once(float(-scene("balls-on-surface")["ball_a"].gravity[2]), 4500)
    print(f"balls-on-surface: {o}")
    for name, rounds in (("ring-inelastic", 6000), ("ring-elastic", 4500)):
        t, P, n = run(scene(name), rounds)
        r = ring_roll(t, P, n)
        rd = M.roundness(P, n["ring"])
        print(f"{name}: { ({k: round(v, 3) for k, v in r.items()}) }; roundness max {rd.max():.4f}")
    t, P, n = run(scene("ring-soft"), 12000)
    nt = M.normal_tilt(P, n["ring"])
    d = M.dent(P, n["surface"], up=(0, 1, 0))
    k10, k45 = int(np.argmax(nt > 10)), int(np.argmax(nt > 45))
    print(
        f"ring-soft: tilt {nt[0]:.2f} -> {nt[-1]:.1f} degrees; past 10 at {t[k10]} (dent "
        f"{d['depth'][k10]:.2f}), past 45 at {t[k45]}; deepest dent {d['depth'].max():.2f}, "
        f"{d['count'].max()} atoms moved; centre height at the end "
        f"{M.centres(P, n['ring'])[-1, 1]:.2f}"
    )
    print(f"({time.perf_counter() - t0:.1f} s)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["strings", "balls", "rings", "soft", "claims"])
    ap.add_argument("--drops", type=int, default=8)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    globals()[args.what](args)


if __name__ == "__main__":
    sys.exit(main())
