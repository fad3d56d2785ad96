"""Measuring the paper's claims from a trajectory: plain numpy, no engine needed.

Every function here takes positions recorded over rounds and the atom indices of components, and
returns numbers in the paper's units: lengths in atom radii (an atom's radius is 1, contact at
distance 2), time in rounds, velocities in atom radii per round (a displacement per round; the
engine's velocity ``v`` is this divided by ``tau``), angles in radians unless a name says degrees.

Shapes used throughout:

- ``P``: ``(F, N, 3)`` float, positions of every atom at F recorded frames;
- ``t``: ``(F,)`` the round number of each frame (increasing);
- ``atoms``, ``a``, ``b``, ...: ``(k,)`` int indices of a component's atoms (as in
  ``Scene.build().names``).

:func:`record` makes ``t`` and ``P`` from anything with ``step(n)``, ``positions`` and ``round``
(a :class:`previs.World`). The claims and the functions that measure them:

=====================================  ===================================================
claim (paper)                          measure
=====================================  ===================================================
rods bounce back                       :func:`rebound`
rods vibrate after the impact          :func:`strain`, :func:`vibration`
a thread wraps around a rod            :func:`wrap`
two threads entangle                   :func:`contacts`, :func:`linking`, :func:`entanglement`
balls bounce                           :func:`bounces`
ripples reach far atoms later          :func:`arrival`, :func:`ripple`
the surface caves in under a load      :func:`cave_in`, :func:`dent`
the surface tilts                      :func:`tilt`
balls slide off                        :func:`footprint`
the ring rolls                         :func:`spin`, :func:`rolling`
the elastic ring deforms, recovers     :func:`roundness`
the ring falls sideways                :func:`normal_tilt`
=====================================  ===================================================
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "record",
    "centres",
    "rate",
    "contacts",
    "rebound",
    "strain",
    "vibration",
    "crossings",
    "wrap",
    "linking",
    "entanglement",
    "bounces",
    "arrival",
    "ripple",
    "plane_fit",
    "cave_in",
    "dent",
    "tilt",
    "footprint",
    "spin",
    "rolling",
    "roundness",
    "normal_tilt",
]


def record(world: Any, rounds: int, every: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Run ``world`` for ``rounds`` rounds, keeping a frame every ``every`` rounds.

    Returns ``t`` ``(F,)`` int64 rounds (the current round first) and ``P`` ``(F, N, 3)`` positions,
    ``F = rounds // every + 1``.
    """
    t, P = [world.round], [world.positions]
    for _ in range(int(rounds) // int(every)):
        world.step(int(every))
        t.append(world.round)
        P.append(world.positions)
    return np.asarray(t, np.int64), np.asarray(P)


def centres(P: np.ndarray, atoms: Any) -> np.ndarray:
    """``(F, 3)`` centre (of mass: unit masses) of ``atoms`` at every frame."""
    return np.asarray(P)[:, np.asarray(atoms)].mean(axis=1)


def rate(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time derivative of ``x`` (``(F, ...)``) per round, by central differences over ``t``."""
    return np.gradient(np.asarray(x, float), np.asarray(t, float), axis=0)


def _pair_dist(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.linalg.norm(A[..., :, None, :] - B[..., None, :, :], axis=-1)


def contacts(P: np.ndarray, a: Any, b: Any, cutoff: float = 2.0) -> np.ndarray:
    """``(F,)`` int: pairs (one atom of ``a``, one of ``b``) closer than ``cutoff`` at each frame."""
    P = np.asarray(P)
    a, b = np.asarray(a), np.asarray(b)
    return np.array([(_pair_dist(p[a], p[b]) < cutoff).sum() for p in P], np.int64)


def rebound(P: np.ndarray, t: np.ndarray, a: Any, b: Any) -> dict[str, float]:
    """Do two components bounce back? Relative velocity of their centres along their initial line.

    ``n`` = unit vector from the centre of ``a`` to that of ``b`` at frame 0; ``w = (dc_b/dt -
    dc_a/dt) . n`` (atom radii per round; negative = closing). Returns ``approach`` (w at the first
    frames), ``separation`` (w at the last frames), ``restitution`` = ``-separation / approach``
    (1: elastic rebound, 0: they stick, < 0: they pass through), ``gap0`` and ``gap_end`` (centre
    distance along ``n``), ``closest`` (smallest centre distance) and ``closest_round``.
    """
    ca, cb = centres(P, a), centres(P, b)
    d = cb - ca
    n = d[0] / np.linalg.norm(d[0])
    w = rate(d @ n, t)
    k = max(1, min(3, len(t) // 10))
    approach, sep = float(w[:k].mean()), float(w[-k:].mean())
    dist = np.linalg.norm(d, axis=1)
    i = int(np.argmin(dist))
    return {
        "approach": approach,
        "separation": sep,
        "restitution": -sep / approach if approach else float("nan"),
        "gap0": float(d[0] @ n),
        "gap_end": float(d[-1] @ n),
        "closest": float(dist[i]),
        "closest_round": float(t[i]),
    }


def strain(P: np.ndarray, atoms: Any, ref: int = 0) -> np.ndarray:
    """``(F,)`` RMS change of every pairwise distance within ``atoms`` from frame ``ref`` (atom radii).

    Zero for a rigid motion (translation and rotation); it measures the component's change of shape.
    """
    X = np.asarray(P)[:, np.asarray(atoms)]
    i, k = np.triu_indices(X.shape[1], 1)
    d = np.linalg.norm(X[:, i] - X[:, k], axis=-1)
    return np.sqrt(((d - d[ref]) ** 2).mean(axis=1))


def crossings(x: np.ndarray) -> int:
    """How many times the series ``x`` (``(F,)``) crosses its own mean (twice per oscillation)."""
    s = np.sign(np.asarray(x, float) - np.mean(x))
    s = s[s != 0]
    return int((s[1:] != s[:-1]).sum())


def vibration(P: np.ndarray, t: np.ndarray, atoms: Any, after: float) -> dict[str, float]:
    """Internal vibration of a component after round ``after`` (say, when its contact ended).

    Returns ``before``: the largest :func:`strain` (relative to frame 0) before ``after``;
    ``amplitude``: the RMS strain over the frames from ``after`` on; ``peak``: its largest value
    there; ``crossings``: how often the distance between the component's first and last atoms
    crosses its mean from ``after`` on (an undamped vibration: many times); ``period``: rounds per
    oscillation of that distance, from the crossings; ``ends_range``: that distance's max - min.
    """
    t = np.asarray(t)
    s = strain(P, atoms)
    late = t >= after
    if late.sum() < 2:
        raise ValueError(f"vibration needs frames after round {after}; the last is round {t[-1]}")
    X = np.asarray(P)[:, np.asarray(atoms)]
    ends = np.linalg.norm(X[:, -1] - X[:, 0], axis=1)[late]
    c = crossings(ends)
    span = float(t[late][-1] - t[late][0]) if late.sum() > 1 else 0.0
    return {
        "before": float(s[~late].max()) if (~late).any() else 0.0,
        "amplitude": float(np.sqrt((s[late] ** 2).mean())),
        "peak": float(s[late].max()),
        "crossings": float(c),
        "period": 2 * span / c if c else float("inf"),
        "ends_range": float(ends.max() - ends.min()),
    }


def _axis(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and unit principal direction of points ``X`` (k, 3)."""
    c = X.mean(axis=0)
    return c, np.linalg.svd(X - c)[2][0]


def wrap(p: np.ndarray, rod: Any, thread: Any, near: float = 3.0) -> dict[str, float]:
    """How far a thread wraps around a rod, at one frame ``p`` ``(N, 3)``.

    The rod's axis is the principal line of its atoms. ``near``: fraction of thread atoms within
    ``near`` of that axis (contact with the rod's atoms is at 2). ``angle``: how far the near thread
    atoms go around the axis, in radians (the angle of each about the axis, unwrapped in thread
    order, max minus min: 0 for a thread that touches at a point, pi for a U around the rod, 2 pi
    for a full loop). ``end_to_end``: distance between the thread's two end atoms over its initial
    length is left to the caller (it needs frame 0).
    """
    p = np.asarray(p)
    c, e = _axis(p[np.asarray(rod)])
    X = p[np.asarray(thread)] - c
    along = X @ e
    radial = X - along[:, None] * e
    r = np.linalg.norm(radial, axis=1)
    close = r < near
    out = {"near": float(close.mean()), "angle": 0.0, "min_distance": float(r.min())}
    if close.sum() >= 2:
        u = np.cross(e, [1.0, 0.0, 0.0])
        if np.linalg.norm(u) < 0.1:
            u = np.cross(e, [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(e, u)
        ang = np.unwrap(np.arctan2(radial[close] @ v, radial[close] @ u))
        out["angle"] = float(ang.max() - ang.min())
    return out


def linking(A: np.ndarray, B: np.ndarray) -> float:
    """Gauss linking integral of two open polylines ``A`` (n, 3) and ``B`` (m, 3) (atoms in order).

    Each pair of segments adds its signed solid angle over 4 pi (the exact discrete formula of
    Klenin and Langowski, 2000). Two straight crossing strings give less than 0.5 in size; strings
    wound around each other give about one half per half turn. Returns the signed sum.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    p1, p2 = A[:-1, None, :], A[1:, None, :]
    p3, p4 = B[None, :-1, :], B[None, 1:, :]
    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2
    faces = [(r13, r14), (r14, r24), (r24, r23), (r23, r13)]
    n = []
    for x, y in faces:
        c = np.cross(x, y)
        ln = np.linalg.norm(c, axis=-1, keepdims=True)
        n.append(np.divide(c, ln, out=np.zeros_like(c), where=ln > 1e-12))
    omega = np.zeros(r13.shape[:2])
    for j in range(4):
        omega += np.arcsin(np.clip((n[j] * n[(j + 1) % 4]).sum(-1), -1.0, 1.0))
    sign = np.sign((np.cross(p4 - p3, p2 - p1) * r13).sum(-1))
    return float((omega * sign).sum() / (4 * np.pi))


def entanglement(P: np.ndarray, t: np.ndarray, a: Any, b: Any, after: float) -> dict[str, float]:
    """Do two components stay together after round ``after`` (say, their first contact)?

    ``touching``: fraction of frames after ``after`` with at least one contact (pairs closer than
    2); ``max_gap``: the largest distance between the two centres after ``after``; ``final_gap``;
    ``linking``: :func:`linking` of the two atom chains at the last frame; ``max_linking``: its
    largest size over the frames after ``after``.
    """
    t = np.asarray(t)
    late = t >= after
    Q = np.asarray(P)[late]
    con = contacts(Q, a, b)
    gap = np.linalg.norm(centres(Q, b) - centres(Q, a), axis=1)
    a, b = np.asarray(a), np.asarray(b)
    lk = np.array([linking(q[a], q[b]) for q in Q[:: max(1, len(Q) // 50)]])
    return {
        "touching": float((con > 0).mean()),
        "max_gap": float(gap.max()),
        "final_gap": float(gap[-1]),
        "linking": float(linking(Q[-1][a], Q[-1][b])),
        "max_linking": float(np.abs(lk).max()),
    }


def bounces(z: np.ndarray, t: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """Rounds at which a height ``z`` ``(F,)`` turns from falling to rising (bounces).

    The vertical velocity (per round) must go below ``-eps`` and then above ``+eps``; the round
    reported is that of the lowest point between. ``(B,)`` float.
    """
    z, t = np.asarray(z, float), np.asarray(t, float)
    v = rate(z, t)
    out, falling, low = [], False, 0
    for i in range(len(v)):
        if v[i] < -eps:
            if not falling:
                low = i
            falling = True
            if z[i] < z[low]:
                low = i
        elif v[i] > eps and falling:
            lo = low + int(np.argmin(z[low : i + 1]))
            out.append(t[lo])
            falling = False
    return np.asarray(out, float)


def arrival(P: np.ndarray, t: np.ndarray, atoms: Any, threshold: float, since: int = 0) -> np.ndarray:
    """``(k,)`` first round at which each atom has moved more than ``threshold`` from where it was
    at frame ``since`` (inf where it never does)."""
    X = np.asarray(P)[:, np.asarray(atoms)]
    moved = np.linalg.norm(X - X[since], axis=-1) > threshold
    first = np.argmax(moved, axis=0)
    out = np.asarray(t, float)[first]
    out[~moved.any(axis=0)] = np.inf
    return out


def ripple(
    P: np.ndarray, t: np.ndarray, surface: Any, impact: Any, threshold: float, since: int = 0
) -> dict[str, float]:
    """Does a disturbance spread out from an impact point? Arrival time against distance.

    ``impact``: (3,) point, or (k, 3) points for several impacts (say, each ball's position at its
    first contact; only x and y matter: the surface's own plane at rest). For every surface atom:
    its in-plane distance ``r`` from the nearest impact at frame ``since``, and its :func:`arrival`
    time. Returns ``near`` and
    ``far``: median arrival round of the atoms with ``r < 4`` and with ``r > 12``; ``speed``: the
    least-squares slope of ``r`` against arrival (atom radii per round) over atoms that moved;
    ``correlation``: rank correlation of ``r`` and arrival (1: strictly later further out);
    ``reached``: fraction of surface atoms that moved at all.
    """
    surface = np.asarray(surface)
    arr = arrival(P, t, surface, threshold, since)
    xy = np.asarray(P)[since][surface, :2]
    hit = np.atleast_2d(np.asarray(impact, float))[:, :2]
    r = np.linalg.norm(xy[:, None, :] - hit[None], axis=2).min(axis=1)
    ok = np.isfinite(arr)
    res = {"reached": float(ok.mean()), "near": float("nan"), "far": float("nan")}
    for key, m in (("near", r < 4), ("far", r > 12)):
        if (m & ok).any():
            res[key] = float(np.median(arr[m & ok]))
    if ok.sum() > 3:
        ra, rr = np.argsort(np.argsort(arr[ok])), np.argsort(np.argsort(r[ok]))
        res["correlation"] = float(np.corrcoef(ra, rr)[0, 1])
        res["speed"] = float(np.polyfit(arr[ok], r[ok], 1)[0])
    return res


def plane_fit(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and unit normal of the least-squares plane through points ``X`` (k, 3); the normal
    points to +z where it can (else +y)."""
    X = np.asarray(X, float)
    c = X.mean(axis=0)
    n = np.linalg.svd(X - c)[2][2]
    if n[2] < 0 or (n[2] == 0 and n[1] < 0):
        n = -n
    return c, n


def cave_in(p: np.ndarray, surface: Any, load: Any, radius: float = 1.5, up: Any = (0, 0, 1)) -> float:
    """How deep the surface is pressed in under a load, at one frame ``p`` ``(N, 3)``.

    Height is along ``up``. The surface atoms within ``radius`` (measured across ``up``) of the
    load's centre are compared with the median height of the whole surface: returns that median
    minus their mean height (atom radii; positive = a dent under the load; NaN if no atom is under
    it).
    """
    p = np.asarray(p)
    up = np.asarray(up, float) / np.linalg.norm(up)
    S = p[np.asarray(surface)]
    L = p[np.asarray(load)].mean(axis=0)
    h = S @ up
    across = (S - L) - np.outer((S - L) @ up, up)
    under = np.linalg.norm(across, axis=1) < radius
    if not under.any():
        return float("nan")
    return float(np.median(h) - h[under].mean())


def dent(P: np.ndarray, surface: Any, up: Any = (0, 0, 1), moved: float = 0.1) -> dict[str, np.ndarray]:
    """How a surface is pressed in, frame by frame, against its own frame 0 (for a surface that
    does not drift as a whole, such as the paper's soft ground of unbonded, damped atoms).

    Returns ``depth`` ``(F,)``: the largest downward displacement (along ``up``) of any surface
    atom since frame 0 (atom radii), and ``count`` ``(F,)``: how many surface atoms have moved
    more than ``moved`` from where they were at frame 0 (a local dent moves few of them).
    """
    X = np.asarray(P)[:, np.asarray(surface)]
    up = np.asarray(up, float) / np.linalg.norm(up)
    down = (X[0] - X) @ up
    return {
        "depth": down.max(axis=1),
        "count": (np.linalg.norm(X - X[0], axis=-1) > moved).sum(axis=1),
    }


def tilt(p: np.ndarray, surface: Any, ref: Any = (0, 0, 1)) -> float:
    """Angle in degrees between the surface's least-squares plane and its initial normal ``ref``."""
    n = plane_fit(np.asarray(p)[np.asarray(surface)])[1]
    ref = np.asarray(ref, float) / np.linalg.norm(ref)
    return float(np.degrees(np.arccos(min(1.0, abs(n @ ref)))))


def footprint(p: np.ndarray, surface: Any, atom: Any, up: Any = (0, 0, 1)) -> dict[str, float]:
    """Is a point over the surface, at one frame ``p``? In the surface's initial frame of axes.

    The surface atoms and the point (an atom index, or the centre of several) are projected across
    ``up``; ``inside`` = how far the point lies inside the smallest rectangle (aligned with the two
    in-plane axes x, y) holding the surface atoms (atom radii; negative: outside, off the surface);
    ``below``: how far the point is below the surface's lowest atom (positive: it fell past it).
    """
    p = np.asarray(p)
    up = np.asarray(up, float) / np.linalg.norm(up)
    S = p[np.asarray(surface)]
    q = p[np.atleast_1d(np.asarray(atom))].mean(axis=0)
    u = np.cross(up, [0.0, 1.0, 0.0]) if abs(up[1]) < 0.9 else np.cross(up, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(up, u)
    su, sv, qu, qv = S @ u, S @ v, q @ u, q @ v
    inside = min(qu - su.min(), su.max() - qu, qv - sv.min(), sv.max() - qv)
    return {"inside": float(inside), "below": float((S @ up).min() - q @ up)}


def spin(P: np.ndarray, atoms: Any, axis: Any = (0, 0, 1)) -> np.ndarray:
    """``(F,)`` rotation angle (radians, counter-clockwise about ``axis``) of a component about its
    own centre, relative to frame 0: the mean of its atoms' angle changes, unwrapped over frames
    (frames must be close enough that it turns less than pi between two)."""
    X = np.asarray(P)[:, np.asarray(atoms)]
    X = X - X.mean(axis=1, keepdims=True)
    ax = np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(ax, [1.0, 0.0, 0.0]) if abs(ax[0]) < 0.9 else np.cross(ax, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(ax, u)
    a = np.arctan2(X @ v, X @ u)
    step = np.angle(np.exp(1j * (a - a[0])).mean(axis=1))
    return np.unwrap(step)


def rolling(
    P: np.ndarray,
    t: np.ndarray,
    atoms: Any,
    radius: float,
    direction: Any,
    axis: Any = (0, 0, 1),
    down: Any = (0, -1, 0),
    start: float = 1.0,
    stop: float | None = None,
) -> dict[str, float]:
    """Does a ring roll? Its travel against ``radius`` times its spin angle.

    ``direction``: (3,) the way down the slope; travel = displacement of the centre along it.
    ``axis``: the ring's normal; ``down``: from the ring's centre towards the surface it rolls on
    (the defaults are the paper's ring: in the x-y plane, y up). Rolling without slipping along
    ``direction`` turns the ring by ``travel / radius``, in the sense of ``direction x down``; the
    angle is counted positive in that sense, so rolling gives a positive ratio. The window starts
    at the first frame with travel >= ``start`` and ends at the first frame with travel >=
    ``stop`` (default: the last frame). Returns ``travel`` and
    ``turn`` = radius x angle over the window, ``ratio`` = turn / travel (1: rolling; 0: sliding
    without turning), ``monotone``: fraction of 100-round steps in the window where the ring turns
    in the rolling sense, ``start_round``, ``stop_round``, and ``total_travel``, ``total_turn``
    from frame 0 to the window's end.
    """
    t = np.asarray(t, float)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    ax = np.asarray(axis, float) / np.linalg.norm(axis)
    c = centres(P, atoms)
    trav = (c - c[0]) @ d
    # the contact point stays put: v + omega x (R down) = 0, so omega points along d x down
    sense = np.sign(np.cross(d, np.asarray(down, float)) @ ax)
    ang = sense * spin(P, atoms, ax)
    nan = float("nan")
    if not (trav >= start).any():
        return {"travel": float(trav.max()), "turn": nan, "ratio": nan, "monotone": nan,
                "start_round": nan, "stop_round": nan, "total_travel": float(trav[-1]),
                "total_turn": float(radius * ang[-1])}  # fmt: skip
    i1 = int(np.argmax(trav >= start))
    i2 = len(t) - 1
    if stop is not None and (trav >= stop).any():
        i2 = int(np.argmax(trav >= stop))
    tr, tu = trav[i2] - trav[i1], radius * (ang[i2] - ang[i1])
    stride = max(1, int(round(100 / max(1.0, np.median(np.diff(t))))))
    a = ang[i1 : i2 + 1 : stride]
    mono = float((np.diff(a) > 0).mean()) if len(a) > 1 else nan
    return {
        "travel": float(tr),
        "turn": float(tu),
        "ratio": float(tu / tr) if tr else nan,
        "monotone": mono,
        "start_round": float(t[i1]),
        "stop_round": float(t[i2]),
        "total_travel": float(trav[i2]),
        "total_turn": float(radius * ang[i2]),
    }


def roundness(P: np.ndarray, atoms: Any) -> np.ndarray:
    """``(F,)`` deviation of a ring from a circle: the RMS of its atoms' distances from their centre
    minus their mean, over that mean (0 for a perfect circle; a 10 % flattening gives ~0.05)."""
    X = np.asarray(P)[:, np.asarray(atoms)]
    r = np.linalg.norm(X - X.mean(axis=1, keepdims=True), axis=-1)
    return r.std(axis=1) / r.mean(axis=1)


def normal_tilt(P: np.ndarray, atoms: Any, ref: Any = None) -> np.ndarray:
    """``(F,)`` angle in degrees between a flat component's plane normal and ``ref`` (default: the
    normal of the ring's intended plane, z; pass frame 0's own normal to measure from the start)."""
    X = np.asarray(P)[:, np.asarray(atoms)]
    ref = np.array([0.0, 0.0, 1.0]) if ref is None else np.asarray(ref, float) / np.linalg.norm(ref)
    out = []
    for x in X:
        n = np.linalg.svd(x - x.mean(axis=0))[2][2]
        out.append(np.degrees(np.arccos(min(1.0, abs(n @ ref)))))
    return np.asarray(out)
