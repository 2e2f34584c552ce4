"""The session's input side for data from any rig (issue 9): decoded samples, the sensor period
from the stamps, a release given as a stamp or after the first sample, body rates; every decision
the same whatever the batching (live == replay)."""

from __future__ import annotations

import numpy as np
import pytest

from rig_analysis.session import AnalysisSession, InputKind, ReleaseTime
from rig_sim.errors import SpinrigError
from rig_sim.presets import PRESETS

from recordings_factory import measured_attitude, measured_rates, simulate_for_sensor


@pytest.fixture(scope="module")
def run():
    return simulate_for_sensor(PRESETS["nominal"], 120.0)


def _fed(session: AnalysisSession, t, values, size: int, rates: bool = False) -> AnalysisSession:
    feed = session.on_body_rates if rates else session.on_attitude
    for k in range(0, len(t), size):
        feed(t[k:k + size], values[k:k + size])
    session.finish()
    return session


@pytest.mark.parametrize("size", [7, 1000])
def test_without_a_configuration_the_period_comes_from_the_stamps_whatever_the_batching(run, size):
    t, q = measured_attitude(run)
    whole = _fed(AnalysisSession(), t, q, len(t))
    batched = _fed(AnalysisSession(), t, q, size)
    assert whole.estimated_period_s == pytest.approx(1.0 / run.config.sensor.rate_hz)
    assert batched.counts == whole.counts and batched.counts.missing > 0
    assert batched.fit == whole.fit and batched.samples == whole.samples
    assert whole.summary().sensor_dropout_prob is None and whole.summary().config_name is None


def test_a_release_given_as_a_stamp_or_after_the_first_sample(run):
    t, q = measured_attitude(run)
    t_before = t[0] - 10.0 + np.arange(1000) * 0.01
    q_before = np.tile([1.0, 0.0, 0.0, 0.0], (1000, 1))
    t_all, q_all = np.concatenate([t_before, t]), np.concatenate([q_before, q])
    plain = _fed(AnalysisSession(), t, q, 500)
    for given in (ReleaseTime(float(t[0])), ReleaseTime.parse("+10")):
        session = _fed(AnalysisSession(release_time=given), t_all, q_all, 500)
        assert session.release_s == pytest.approx(t[0]) and session.segments == 1
        assert session.fit.t_nut_s == pytest.approx(plain.fit.t_nut_s, rel=1e-12)
    ignored = AnalysisSession(release_time=ReleaseTime(float(t[0])))
    ignored.on_rig_status({"release_stamp": "5.0"})
    assert ignored.release_s == pytest.approx(t[0]) and ignored.ignored_releases == 1


def test_release_time_text():
    assert ReleaseTime.parse("1712345678.25") == ReleaseTime(1712345678.25)
    assert ReleaseTime.parse(" +12.5") == ReleaseTime(12.5, after_first_sample=True)
    for bad in ("soon", "nan", "+-3"):
        with pytest.raises(SpinrigError, match="--release-time"):
            ReleaseTime.parse(bad)


def test_body_rates_need_the_rig_and_one_kind_per_session(run):
    t, omega = measured_rates(run, 0.0)
    with pytest.raises(SpinrigError, match="needs the rig's inertia"):
        AnalysisSession().on_body_rates(t, omega)
    session = _fed(AnalysisSession(given_config=PRESETS["nominal"]), t, omega, 333, rates=True)
    assert session.input_kind == InputKind.RATES and session.fit is not None
    assert session.summary().config_name == "nominal" and session.summary().sensor_dropout_prob is None
    with pytest.raises(SpinrigError, match="a session of rates samples was fed attitude"):
        session.on_attitude(t[:3], np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)))


def test_bad_samples_are_counted(run):
    t, q = measured_attitude(run)
    t, q = t[:500].copy(), q[:500].copy()
    t[10] = np.nan
    q[20] = 0.0
    q[30] = np.inf
    t[40] = t[39]
    t[50], t[51] = t[51], t[50]
    session = AnalysisSession()
    session.on_attitude(t, q)
    counts = session.counts
    assert (counts.non_finite, counts.duplicate, counts.out_of_order) == (3, 1, 1)
    assert counts.attitude == 500 - 5
