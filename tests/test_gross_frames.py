"""Gross frames (marker swaps, flips, tracking jumps) are left out of the cone fits and counted
(rig_analysis.gross_frames; issue 24)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_nutation import noisy, rotate

from rig_analysis.gross_frames import gross_mask
from rig_analysis.nutation import estimate_series
from rig_sim.fit import fit_exponential
from rig_sim.presets import PRESETS
from rig_sim.simulation import simulate

N_SWAPS, N_FLIPS = 40, 10


@pytest.fixture(scope="module")
def nominal():
    return simulate(PRESETS["nominal"].replace({"run.sample_period_s": 0.01, "run.duration_s": 240.0}))


def with_gross_frames(q: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``q`` with N_SWAPS runs of 1-6 frames turned 15-40 deg about random axes (marker swaps,
    tracking jumps) and N_FLIPS pairs of frames flipped by 180 deg; (attitudes, injected mask)."""
    rng = np.random.default_rng(seed)
    bad, injected = q.copy(), np.zeros(len(q), bool)
    for start in rng.choice(len(q) - 10, size=N_SWAPS, replace=False):
        m, angle = int(rng.integers(1, 7)), math.radians(rng.uniform(15.0, 40.0))
        axis = rng.normal(size=3)
        bad[start:start + m] = rotate(bad[start:start + m], np.tile(angle * axis / np.linalg.norm(axis), (m, 1)))
        injected[start:start + m] = True
    for start in rng.choice(len(q) - 3, size=N_FLIPS, replace=False):
        bad[start:start + 2] = rotate(bad[start:start + 2], np.tile([math.pi, 0.0, 0.0], (2, 1)))
        injected[start:start + 2] = True
    return bad, injected


def test_every_gross_frame_is_found_and_clean_data_lose_none(nominal):
    t, q = noisy(nominal, seed=1)
    assert not gross_mask(t, q).any()
    bad, injected = with_gross_frames(q, seed=2)
    found = gross_mask(t, bad)
    assert np.all(found[injected])
    assert (found & ~injected).sum() <= 0.1 * injected.sum()  # a few good frames between close events


def test_gross_frames_do_not_move_t_nut(nominal):
    """Without the gate these frames moved T_nut by +122 %; with it the estimate is the clean one."""
    t, q = noisy(nominal, seed=1)
    bad, injected = with_gross_frames(q, seed=2)

    def t_nut(samples):
        return fit_exponential([s.t_s for s in samples], [s.theta_rad for s in samples], 20.0).t_nut_s

    clean, gated = estimate_series(t, q), estimate_series(t, bad)
    truth = fit_exponential(nominal.t_s, nominal.theta_nut_rad, 20.0).t_nut_s
    assert t_nut(gated) == pytest.approx(t_nut(clean), rel=2e-3)
    assert t_nut(gated) == pytest.approx(truth, rel=0.01)
    assert injected.sum() <= sum(s.n_gross for s in gated) <= 1.1 * injected.sum()
    assert sum(s.n_gross for s in clean) == 0
