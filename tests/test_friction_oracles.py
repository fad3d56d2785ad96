"""The analytic oracles of friction (tests/friction_oracles.py; their full tables are in
docs/grasping.md): a block on a ramp of held atoms stays below atan(mu) and slides above it, to
within the lattice's offset; a block sliding on a held floor stops within 10 % of
tau v0^2 / (2 mu g); a force-limited two-finger squeeze holds when 2 mu F >= m g and lets go
below, within 15 %, monotone in F."""

from __future__ import annotations

import numpy as np
import pytest

from tests import friction_oracles as fo

# The measured critical angles (docs/grasping.md, 3000 rounds): a block of 5 x 5 x 2 atoms within
# 1.35 degrees of atan(mu) for mu in 0.1 .. 0.7, with a band of about 2 degrees below atan(mu)
# where the outcome depends on where on the floor's bumps the block is, and up to 8.5 degrees
# below for mu 0.8 .. 1.0; one atom within 1.5 degrees for every mu in 0.1 .. 1.0.
OFFSET = 1.5


@pytest.mark.parametrize(
    ("mu", "shape", "below"),
    [
        (0.2, fo.BLOCK, 2.5),
        (0.5, fo.BLOCK, 2.5),
        (1.0, fo.BLOCK, 9.0),
        (0.5, (1, 1, 1), OFFSET),
        (1.0, (1, 1, 1), OFFSET),
    ],
)
def test_a_block_on_a_ramp_stays_below_atan_mu_and_slides_above(mu, shape, below):
    settled = fo.bench(mu, shape=shape)
    critical = np.degrees(np.arctan(mu))
    stays = fo.ramp(mu, np.radians(critical - below), 3000, settled)
    slides = fo.ramp(mu, np.radians(critical + OFFSET), 3000, settled)
    assert not stays["slid"], stays
    assert slides["slid"], slides
    # Staying is creeping at a steady speed of order g_t a round (docs/grasping.md).
    g_t = fo.G * np.sin(np.radians(critical - below))
    assert stays["v_end"] < 60 * g_t, stays


@pytest.mark.parametrize(("mu", "v0"), [(0.2, 0.3), (0.5, 0.4), (1.0, 0.5)])
def test_a_sliding_block_stops_within_ten_percent_of_the_prediction(mu, v0):
    r = fo.slide(mu, v0)
    assert abs(r["distance"] / r["predicted"] - 1) < 0.10, r["distance"]


def test_a_squeeze_holds_from_2_mu_f_equal_to_m_g_and_is_monotone_in_f():
    mu = 0.5
    g = fo.grip(mu)
    predicted = g.weight / (2 * mu)
    factors = [0.5, 0.7, 0.85, 1.15, 1.5, 2.0]
    slipped = [fo.squeeze(mu, f * predicted, 2000, g)["slipped"] for f in factors]
    assert slipped == [True, True, True, False, False, False], dict(zip(factors, slipped))
