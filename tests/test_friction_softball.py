"""The issue's squeeze table redone with friction: two finger pads squeeze a 33-atom soft ball
resting on a held floor, each pushing with a constant force F (a force-limited squeeze: the
bounded actuator at its limit), and lift it 3 radii. With Coulomb friction mu between pads and
ball the grip holds when 2 mu F >= m g and slips below, monotone in F (docs/grasping.md has the
table: ``python tests/test_friction_softball.py 0.3 0.6 1.0``).

tau is 0.02, not 0.05: a held ball creeps down through the pads (static friction is approached
geometrically, docs/grasping.md), at a speed proportional to tau, and at 0.05 the creep over the
lift and hold (1.5-2.9 radii) is most of the lift and of the pads' overlap with the ball, so the
outcome measured the creep rather than Coulomb's cone (the threshold came out 1.11 times the
prediction at mu 0.6 and 1.33 at mu 1.0)."""

from __future__ import annotations

import numpy as np
import pytest

import previs
from previs import scene as S
from previs.control.arms import soft_ball

TAU = 0.02  # small enough that static friction's creep stays well below the lift (the module's doc)
G = 0.00245  # gravity on the ball, impulse a round an atom
LIFT, SQUEEZE, RISE, HOLD = 3.0, 300, 1500, 600  # radii; rounds of squeeze, of lift, of hold
FACE = round(3.2 / np.sqrt(2), 9)  # the ball's face, from its centre
SERVO = 0.5  # the pads' atoms are servoed to their (rising) home across the squeeze at this gain


def _scene(mu: float) -> S.Scene:
    sc = S.Scene(tau=TAU, rounds=SQUEEZE + RISE + HOLD)
    sc.add(S.plane("floor", (16, 16), 1.0, (0.0, 0.0, 0.0), bonds="none", held=True))
    # turned 45 degrees about z, so that each pad meets a flat face of 5 atoms (x + y = 3.2)
    sc.add(soft_ball("ball", (0.0, 0.0, 5.2), gravity=(0, 0, -G), damping=0.002, rotate=((0, 0, 1), 45.0)))
    for name, y in (("pad_l", FACE + 2), ("pad_r", -FACE - 2)):  # 5 x 5 atoms 1 apart, touching the ball
        sc.add(S.block(name, (5, 1, 5), 1.0, (0.0, y, 5.2), bonds="none"))
        sc.collide(name, "ball", friction=mu)
    sc.collide("ball", "floor")
    return sc


def lift(mu: float, force: float) -> dict:
    """Squeeze with ``force`` a pad for ``SQUEEZE`` rounds, lift the pads ``LIFT`` radii (smooth,
    over ``RISE`` rounds), hold ``HOLD`` rounds: how far the ball rose over ``LIFT``."""
    b = _scene(mu).build()
    w = previs.World(b.model, threads=1)
    ball, left, right = (np.asarray(b.names[k]) for k in ("ball", "pad_l", "pad_r"))
    pads = np.r_[left, right]
    home = w.positions[pads].copy()
    push = np.zeros((len(pads), 3))
    push[: len(left), 1] = -force / len(left)
    push[len(left) :, 1] = force / len(right)
    z0, v_half = float(w.positions[ball, 2].mean()), 0.0
    for n in range(SQUEEZE + RISE + HOLD):
        s = min(1.0, max(0.0, (n - SQUEEZE) / RISE))
        up, rate = LIFT * s * s * (3 - 2 * s), LIFT * 6 * s * (1 - s) / RISE  # smoothstep, radii a round
        p, v = w.positions[pads], w.velocities[pads]
        j = push.copy()
        target = home.copy()
        target[:, 2] += up
        vt = np.zeros(3)
        vt[2] = rate / TAU
        for a in (0, 2):  # home across the squeeze: cancel the speed, pull back by the servo gain
            j[:, a] -= v[:, a] - vt[a] + SERVO * (p[:, a] - target[:, a])
        for s_ in (slice(0, len(left)), slice(len(left), len(pads))):  # each pad: a rigid plate
            dev = p[s_, 1] - p[s_, 1].mean() - (home[s_, 1] - home[s_, 1].mean())
            j[s_, 1] -= v[s_, 1] - v[s_, 1].mean() + SERVO * dev + 0.02 * v[s_, 1].mean()
        w.add_impulse(pads, j)
        w.step(1)
        if n + 1 == SQUEEZE + RISE + HOLD // 2:
            v_half = -float(w.velocities[ball, 2].mean())
    rose = (float(w.positions[ball, 2].mean()) - z0) / LIFT
    v_end = -float(w.velocities[ball, 2].mean())
    # held: lifted off the floor and creeping down at a steady speed (static friction's creep:
    # docs/grasping.md), not accelerating out of the grip
    held = rose > 0.1 and v_end <= 1.5 * max(v_half, 0.0)
    return {"force": force, "rose": rose, "v_half": v_half, "v_end": v_end, "held": held}


WEIGHT = 33 * G  # m g of the ball


@pytest.mark.parametrize("mu", [0.6, 1.0])
def test_a_squeezed_soft_ball_is_lifted_iff_2_mu_f_reaches_m_g_within_15_percent(mu):
    predicted = WEIGHT / (2 * mu)
    factors = [0.7, 0.85, 1.15, 1.5]  # slips at 15 % below the prediction, holds at 15 % above
    runs = [lift(mu, f * predicted) for f in factors]
    assert [r["held"] for r in runs] == [False, False, True, True], dict(zip(factors, runs))
    rose = [r["rose"] for r in runs]
    assert all(a <= b + 1e-3 for a, b in zip(rose, rose[1:])), rose  # monotone in F


def critical_force(mu: float, lo: float = 0.5, hi: float = 2.0, steps: int = 6) -> float:
    """The squeeze below which the ball is not held, by bisection in units of the prediction."""
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if lift(mu, mid * WEIGHT / (2 * mu))["held"] else (mid, hi)
    return float(np.sqrt(lo * hi))


if __name__ == "__main__":
    import sys

    for mu in [float(m) for m in sys.argv[1:]] or [0.6]:
        pred = WEIGHT / (2 * mu)
        row = []
        for f in (0.5, 0.7, 0.85, 0.95, 1.05, 1.15, 1.3, 1.5, 2.0, 3.0):
            r = lift(mu, f * pred)
            row.append(f"{'holds' if r['held'] else 'slips'} ({r['rose']:.2f})")
            print(mu, f, r, flush=True)
        print(f"| {mu} | {pred:.4f} | {critical_force(mu):.3f} | " + " | ".join(row) + " |", flush=True)
