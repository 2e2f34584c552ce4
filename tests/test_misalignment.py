"""Real sensor geometry (issue 9): the estimator finds the spin axis from the data, whatever the
marker's mount, the camera's tilt or the body's products of inertia; the sensor model's stamp
jitter and dropout bursts do not move T_nut."""

import math

import numpy as np
import pytest

from rig_analysis.nutation import NutationEstimator, estimate_series
from rig_analysis.tnut import estimate_tnut
from rig_sim.dynamics import invariants
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.fit import fit_exponential
from rig_sim.model import rigid_inertia
from rig_sim.presets import PRESETS
from rig_sim.quaternion import quat_conjugate, quat_multiply, quat_to_rotvec, rotate, rotvec_to_quat
from rig_sim.simulation import prepare

from recordings_factory import simulate_for_sensor

pytestmark = pytest.mark.slow
DURATION_S = 400.0
"""Long enough for a converged fit of the nominal rig (the fit spans > 0.5 T_nut)."""
TOLERANCE = 0.03
"""The issue's bound: T_nut within 3 % of the truth fit over the same window."""
AXIS_TOL_DEG = 0.01
"""The spin axis found in the marker frame is this close to the truth (noise: ~0.003 deg)."""
PRINCIPAL_TILT_DEG = 0.5
"""The products test: the principal axis 0.5 deg from the geometric one (the issue's case)."""
PROBE_IZX = 0.01
"""I_zx [kg m^2] of the probe run that scales the products to the wanted tilt (the tilt is
linear in I_zx to ~1e-5 at these sizes)."""


@pytest.fixture(scope="module")
def nominal():
    return simulate_for_sensor(PRESETS["nominal"], DURATION_S)


def principal_axis(config) -> np.ndarray:
    """Unit principal axis nearest Z_1 (body frame) of the whole system frozen at its equilibrium,
    about the bearing."""
    equilibrium, model, _ = prepare(config)
    _, vectors = np.linalg.eigh(rigid_inertia(model, equilibrium))
    axis = vectors[:, np.argmax(np.abs(vectors[2]))]
    return axis * np.sign(axis[2])


def products_config(tilt_deg: float):
    """The nominal rig with a product of inertia I_zx that tilts the principal axis by tilt_deg."""
    base = PRESETS["nominal"]
    probe = principal_axis(base.replace({"main_body.products_kgm2": [0.0, 0.0, PROBE_IZX]}))
    izx = PROBE_IZX * tilt_deg / math.degrees(math.acos(probe[2]))
    return base.replace({"main_body.products_kgm2": [0.0, 0.0, izx]})


@pytest.fixture(scope="module")
def products():
    config = products_config(PRINCIPAL_TILT_DEG)
    return simulate_for_sensor(config, DURATION_S), principal_axis(config)


def mount(tilt_deg: float, azimuth_rad: float, yaw_rad: float) -> list[float]:
    """marker_rotation_deg of a marker turned by yaw about the body's Z, then tilted by tilt_deg
    about a horizontal axis at azimuth (a rotation vector [deg])."""
    tilt = rotvec_to_quat(math.radians(tilt_deg) * np.array([math.cos(azimuth_rad), math.sin(azimuth_rad), 0.0]))
    return np.degrees(quat_to_rotvec(quat_multiply(tilt, rotvec_to_quat(np.array([0.0, 0.0, yaw_rad]))))).tolist()


def analyse(result, sensor_overrides, truth_theta=None):
    """(T_nut fit, truth fit over its window, spin axis found (marker frame)) of one sensor."""
    sensor = VisualSensor(result.config.replace(sensor_overrides).sensor)
    m = sensor.measure(np.arange(len(result.t_s)), result.main_quaternion)
    t, q = m.stamp_s[m.valid], m.quat[m.valid]
    estimator = NutationEstimator(t0_s=0.0)
    samples = estimator.add(t, q) + estimator.flush()
    fit = estimate_tnut(samples, release_s=0.0)
    theta = result.theta_nut_rad if truth_theta is None else truth_theta
    return fit, fit_exponential(result.t_s, theta, fit.fit_start_s, fit.fit_end_s), estimator.spin_axis.axis()


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, float(np.dot(a, b)) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


@pytest.mark.parametrize("tilt_deg", [0.5, 2.0, 5.0, 90.0])
def test_a_tilted_marker_at_a_random_yaw_gives_the_truth(nominal, tilt_deg):
    """The issue's case: a marker tilted 0.5 deg made the old estimator (marker Z as the spin axis)
    lock onto the spin-rate cone (T_nut ~ 180 000 s, not_yet). 90 deg: the marker on the side."""
    azimuth, yaw = np.random.default_rng(int(10 * tilt_deg)).uniform(0.0, 2.0 * math.pi, 2)
    rotation = mount(tilt_deg, azimuth, yaw)
    fit, truth, axis = analyse(nominal, {"sensor.marker_rotation_deg": rotation})
    assert fit.verdict == "converged"
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=TOLERANCE)
    body_z_in_marker = rotate(quat_conjugate(rotvec_to_quat(np.radians(rotation))), np.array([0.0, 0.0, 1.0]))
    assert angle_deg(axis, body_z_in_marker) < AXIS_TOL_DEG


def test_a_camera_frame_not_vertical_gives_the_truth(nominal):
    """The camera tilted 28 deg from rig_world: gravity, the precession axis and the cone are
    all tilted in the sensor frame; a marker misaligned too."""
    fit, truth, _ = analyse(nominal, {"sensor.camera_rotation_deg": [12.0, -25.0, 40.0],
                                      "sensor.marker_rotation_deg": mount(2.0, 1.0, 2.5)})
    assert fit.verdict == "converged"
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=TOLERANCE)


def test_products_of_inertia_give_the_principal_axis_cone(products):
    """Truth: the angle between H and the principal axis (the axis the body spins about, which the
    mean rotation axis finds), not Z_1: early on Z_1 circles the principal axis at the spin rate
    0.5 deg off it, so the angle between H and Z_1 is no cone half-angle (its fit over the same
    window is several % off)."""
    result, axis_b = products
    assert math.degrees(math.acos(axis_b[2])) == pytest.approx(PRINCIPAL_TILT_DEG, abs=1e-3)
    _, _, h_body, _ = invariants(result.states, result.model.packed)
    theta_principal = np.arccos(np.clip(h_body @ axis_b / np.linalg.norm(h_body, axis=1), -1.0, 1.0))
    fit, truth, axis = analyse(result, {"sensor.marker_rotation_deg": mount(2.0, 4.0, 0.7)}, theta_principal)
    assert fit.verdict == "converged"
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=TOLERANCE)
    # the data's axis is the principal axis (to the liquids' share of the mean rate: ~0.013 deg)
    marker = rotvec_to_quat(np.radians(mount(2.0, 4.0, 0.7)))
    assert angle_deg(rotate(marker, axis), axis_b) < 0.05
    z1_truth = fit_exponential(result.t_s, result.theta_nut_rad, fit.fit_start_s, fit.fit_end_s)
    assert abs(z1_truth.t_nut_s / truth.t_nut_s - 1.0) > TOLERANCE  # why the truth is the principal axis'


def test_stamp_jitter_and_dropout_bursts_do_not_move_t_nut(nominal):
    """2 ms stamp jitter (a fifth of the frame period) and bursts of 50 lost frames on average
    (one every ~20 s) on top of the independent dropouts."""
    fit, truth, _ = analyse(nominal, {"sensor.stamp_jitter_s": 0.002, "sensor.dropout_burst_prob": 5e-4,
                                      "sensor.dropout_burst_frames": 50.0})
    assert fit.verdict == "converged"
    assert fit.t_nut_s == pytest.approx(truth.t_nut_s, rel=TOLERANCE)


def test_streaming_equals_batch_with_a_tilted_marker(nominal):
    """Window k's axis depends only on the samples up to its end: the same windows, bit for bit,
    whatever the batching (live == replay)."""
    sensor = VisualSensor(nominal.config.replace({"sensor.marker_rotation_deg": mount(5.0, 0.3, 1.2)}).sensor)
    m = sensor.measure(np.arange(len(nominal.t_s)), nominal.main_quaternion)
    t, q = m.stamp_s[m.valid], m.quat[m.valid]
    batch = estimate_series(t, q, t0_s=0.0)
    estimator = NutationEstimator(t0_s=0.0)
    cuts = np.sort(np.random.default_rng(1).choice(len(t), size=300, replace=False))
    streamed = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)], strict=True):
        streamed += estimator.add(t[a:b], q[a:b])
    assert streamed + estimator.flush() == batch
