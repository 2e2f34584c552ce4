"""T_nut from the visual sensor's attitude alone against the simulation's truth (issue 4)."""

import numpy as np
import pytest

from rig_analysis.nutation import estimate_series
from rig_analysis.tnut import estimate_tnut
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.fit import fit_exponential
from rig_sim.presets import PRESETS
from rig_sim.simulation import simulate

pytestmark = pytest.mark.slow
SEEDS = range(20)


@pytest.fixture(scope="module")
def nominal():
    config = PRESETS["nominal"]
    return simulate(config.replace({"run.sample_period_s": 1.0 / config.sensor.rate_hz, "run.duration_s": 400.0}))


def analyse(result, seed):
    """What the analysis sees of one seed of the default sensor, and the truth fit over its window."""
    sensor = VisualSensor(result.config.replace({"sensor.seed": seed}).sensor)
    frames = np.arange(len(result.t_s))
    m = sensor.measure(frames, result.main_quaternion)
    fit = estimate_tnut(estimate_series(m.exposure_s[m.valid], m.quat[m.valid]), release_s=0.0)
    truth = fit_exponential(result.t_s, result.theta_nut_rad, fit.fit_start_s, fit.fit_end_s)
    return fit, truth


def test_default_sensor_noise_within_3_percent_of_truth(nominal):
    fit, truth = analyse(nominal, seed=0)
    assert fit.verdict == "converged"
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=0.03)


def test_interval_covers_the_truth_at_its_nominal_rate(nominal):
    """95 % intervals over 20 seeds: 19 expected; fewer than 16 would be a < 2 % event."""
    results = [analyse(nominal, seed) for seed in SEEDS]
    covered = sum(fit.interval_s[0] <= truth.t_nut_s <= fit.interval_s[1] for fit, truth in results)
    assert covered >= 16
    estimates = np.array([fit.t_nut_s for fit, _ in results])
    half_widths = np.array([(fit.interval_s[1] - fit.interval_s[0]) / 2 for fit, _ in results])
    # the interval is not inflated either: its half-width is ~1.96 sigma of the seed-to-seed spread
    assert np.mean(half_widths) == pytest.approx(1.96 * estimates.std(ddof=1), rel=0.5)
