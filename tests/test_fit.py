"""Eq. (18) fit: recovers known constants; flags growth that is not exponential."""

import numpy as np
import pytest

from rig_sim.errors import FitError
from rig_sim.fit import fit_exponential


def test_recovers_a_noisy_exponential():
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 900.0, 0.1)
    theta = 1.8e-3 * np.exp(t / 310.0) * np.exp(rng.normal(scale=0.01, size=t.size))
    fit = fit_exponential(t, theta, start_s=20.0)
    assert fit.t_nut_s == pytest.approx(310.0, rel=2e-3)
    assert fit.c_rad == pytest.approx(1.8e-3, rel=5e-3)
    assert fit.exponential
    assert fit.window_s[0] >= 20.0
    assert abs(fit.t_nut_s - 310.0) < 4 * fit.t_nut_stderr_s


def test_flags_saturating_growth():
    t = np.arange(0.0, 900.0, 0.1)
    theta = np.tanh(1e-3 * np.exp(t / 100.0))  # exponential, then saturating
    fit = fit_exponential(t, theta)
    assert not fit.exponential
    assert fit.half_disagreement > 0.5


def test_needs_enough_data():
    with pytest.raises(FitError, match="usable samples"):
        fit_exponential(np.arange(5.0), np.ones(5), start_s=0.0)
    with pytest.raises(FitError):
        fit_exponential(np.arange(100.0), np.full(100, np.nan))
