"""theta_nut from attitude alone (issue 4): accuracy against the simulation's truth, robustness."""

import math

import numpy as np
import pytest

from rig_analysis.nutation import NutationEstimator, estimate_series, spin_axis
from rig_sim.fit import fit_exponential
from rig_sim.presets import PRESETS
from rig_sim.simulation import simulate

RATE_HZ = 100.0


@pytest.fixture(scope="module")
def nominal():
    config = PRESETS["nominal"].replace({"run.sample_period_s": 1.0 / RATE_HZ, "run.duration_s": 240.0})
    return simulate(config)


def rotate(q, rotvec):
    """exp(rotvec) * q for (N, 3) rotation vectors in the sensor frame."""
    angle = np.linalg.norm(rotvec, axis=1)
    half = 0.5 * angle
    scale = np.where(angle > 0, np.sin(half) / np.where(angle > 0, angle, 1.0), 0.5)
    w1, (x1, y1, z1) = np.cos(half), (scale[:, None] * rotvec).T
    w2, x2, y2, z2 = q.T
    return np.column_stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def noisy(result, seed=0, white_deg=0.02, bias_deg=(0.3, -0.2, 1.0), dropout=0.0, drift_deg=0.0):
    rng = np.random.default_rng(seed)
    n = len(result.t_s)
    error = rng.normal(scale=math.radians(white_deg), size=(n, 3)) + np.radians(bias_deg)
    if drift_deg:
        error += np.radians(drift_deg) * np.sin(2 * math.pi * result.t_s / 120.0)[:, None]
    keep = rng.random(n) >= dropout
    return result.t_s[keep], rotate(result.main_quaternion, error)[keep]


def test_spin_axis_of_identity_and_tilt():
    q = np.array([[1.0, 0, 0, 0], [math.cos(0.05), math.sin(0.05), 0, 0]])
    axes = spin_axis(q)
    assert axes[0] == pytest.approx([0, 0, 1])
    assert math.acos(axes[1, 2]) == pytest.approx(0.1)


def test_noise_free_estimate_tracks_truth_and_the_coning_rate(nominal):
    samples = estimate_series(nominal.t_s, nominal.main_quaternion)
    t = np.array([s.t_s for s in samples])
    theta = np.array([s.theta_rad for s in samples])
    truth = np.interp(t, nominal.t_s, nominal.theta_nut_rad)
    assert np.all(np.abs(theta / truth - 1.0) < 0.03)  # the cone angle of Z_1 about H
    coning = np.array([s.coning_hz for s in samples])
    assert np.all(np.abs(np.abs(coning) - 1.256) < 0.01)  # inertial nutation rate ~ spin * I_z / I_t


def test_t_nut_from_noisy_biased_attitude_matches_truth(nominal):
    t, q = noisy(nominal, white_deg=0.02, bias_deg=(0.5, -0.4, 2.0), dropout=0.05, drift_deg=0.05)
    samples = estimate_series(t, q)
    fit = fit_exponential([s.t_s for s in samples], [s.theta_rad for s in samples], 20.0)
    truth = fit_exponential(nominal.t_s, nominal.theta_nut_rad, 20.0)
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=0.01)


def test_gaps_drop_windows_but_not_the_estimate(nominal):
    t, q = nominal.t_s, nominal.main_quaternion
    gap = (t > 50.0) & (t < 70.0)
    samples = estimate_series(t[~gap], q[~gap])
    centres = np.array([s.t_s for s in samples])
    assert not np.any((centres > 52.0) & (centres < 68.0))
    assert len(samples) == pytest.approx(240 / 4 - 5, abs=1)
    full = {s.t_s: s.theta_rad for s in estimate_series(t, q)}
    for s in samples:  # windows untouched by the gap are the same as without it
        if s.t_s < 48.0 or s.t_s > 72.0:
            assert s.theta_rad == pytest.approx(full[s.t_s], rel=1e-12)


def test_a_jump_in_the_stamps_skips_ahead_in_one_step(nominal):
    t, q = nominal.t_s.copy(), nominal.main_quaternion
    t[t > 100.0] += 1e9  # e.g. a wall-clock stamp after sim-time stamps
    samples = estimate_series(t, q)
    assert len(samples) == pytest.approx(240 / 4, abs=2)
    assert samples[-1].t_s > 1e9


def test_streaming_equals_batch(nominal):
    t, q = noisy(nominal, seed=3)
    batch = estimate_series(t, q)
    estimator = NutationEstimator(t0_s=float(t[0]))
    rng = np.random.default_rng(0)
    cuts = np.sort(rng.choice(len(t), size=200, replace=False))
    streamed = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)], strict=True):
        streamed += estimator.add(t[a:b], q[a:b])
    streamed += estimator.flush()
    assert streamed == batch


def test_estimator_rejects_a_bad_window():
    with pytest.raises(ValueError):
        NutationEstimator(window_s=0.0)
