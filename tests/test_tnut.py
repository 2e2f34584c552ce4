"""T_nut fit with a data-chosen start, interval and verdict (issue 4)."""

import math

import numpy as np
import pytest

from rig_analysis.nutation import NutationSample
from rig_analysis.tnut import estimate_tnut


def windows(t_nut=310.0, c=1.8e-3, span=600.0, rel_noise=0.01, seed=0, window=4.0, shape=None):
    rng = np.random.default_rng(seed)
    t = np.arange(window / 2, span, window)
    theta = c * np.exp(t / t_nut) if shape is None else shape(t)
    theta = theta * (1.0 + rel_noise * rng.normal(size=t.size))
    return [NutationSample(float(a), float(b), float(rel_noise * b), 1.25, 400) for a, b in zip(t, theta, strict=True)]


def test_recovers_time_constant_with_honest_interval():
    hits = 0
    for seed in range(40):
        fit = estimate_tnut(windows(seed=seed), release_s=0.0)
        hits += fit.interval_s[0] <= 310.0 <= fit.interval_s[1]
        assert fit.verdict == "converged"
    assert 34 <= hits <= 40  # 95 % nominal: 38 expected


def test_not_yet_while_the_span_is_short():
    fit = estimate_tnut(windows(span=100.0), release_s=0.0)
    assert fit.verdict == "not_yet" and "spans" in fit.message


def test_too_few_windows_gives_no_fit():
    assert estimate_tnut(windows(span=30.0), release_s=0.0) is None


def test_saturating_growth_is_not_exponential():
    fit = estimate_tnut(windows(span=1200.0, shape=lambda t: np.tanh(2e-3 * np.exp(t / 150.0))), release_s=0.0)
    assert fit.verdict == "not_exponential"


def test_fit_starts_after_a_release_transient():
    """A decaying transient on top of the growth: the fit must start once it has died down to the
    noise (1 % per window): before 30 s the transient exceeds 4 % of theta."""
    fit = estimate_tnut(windows(shape=lambda t: 1.8e-3 * np.exp(t / 310.0) * (1 + 0.3 * np.exp(-t / 15.0))),
                        release_s=0.0)
    assert fit.fit_start_s >= 30.0
    assert fit.t_nut_s == pytest.approx(310.0, rel=0.01)


def test_times_are_relative_to_release():
    samples = windows()
    shifted = [NutationSample(s.t_s + 1000.0, s.theta_rad, s.sigma_rad, s.coning_hz, s.n_samples) for s in samples]
    a, b = estimate_tnut(samples, release_s=0.0), estimate_tnut(shifted, release_s=1000.0)
    assert a.t_nut_s == pytest.approx(b.t_nut_s, rel=1e-9)
    assert b.c_deg == pytest.approx(math.degrees(1.8e-3), rel=0.02)


def test_a_gap_after_the_transient_does_not_throw_away_the_data():
    samples = [s for s in windows(shape=lambda t: 1.8e-3 * np.exp(t / 310.0) * (1 + 0.3 * np.exp(-t / 15.0)))
               if not 50.0 < s.t_s < 90.0]
    fit = estimate_tnut(samples, release_s=0.0)
    assert 30.0 <= fit.fit_start_s <= 100.0
    assert fit.t_nut_s == pytest.approx(310.0, rel=0.01)


def test_decaying_nutation_gives_a_negative_time_constant():
    fit = estimate_tnut(windows(t_nut=-300.0, c=0.1), release_s=0.0)
    assert fit.t_nut_s == pytest.approx(-300.0, rel=0.01)
    assert fit.interval_s[0] < -300.0 < fit.interval_s[1] < 0.0
