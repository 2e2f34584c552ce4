"""Visual sensor model (rig_sim.emulator.sensor): error statistics, drift, quantization, latency, dropouts,
and the same measurements bit for bit for the same seed, however the frames are requested."""

import math

import numpy as np
import pytest

from rig_sim.config import Sensor
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.quaternion import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat

QUIET = dict(noise_deg=(0.0, 0.0, 0.0), bias_deg=(0.0, 0.0, 0.0), drift_sigma_deg=0.0, quantization_deg=0.0,
             dropout_prob=0.0)


def spinning_truth(count: int, rate_hz: float = 100.0, spin_rps: float = 2.0) -> np.ndarray:
    """(count, 4) attitudes spinning about an axis tilted 20 deg from Z (every sign of w occurs)."""
    t = np.arange(count) / rate_hz
    axis = np.array([math.sin(math.radians(20.0)), 0.0, math.cos(math.radians(20.0))])
    return rotvec_to_quat(np.outer(2.0 * math.pi * spin_rps * t, axis))


def world_error_deg(q_meas: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Measurement minus truth as a rotation vector about world X, Y, Z [deg]."""
    return np.degrees(quat_to_rotvec(quat_multiply(q_meas, quat_conjugate(q_true))))


def test_rotation_vector_maps_are_inverse():
    r = np.array([[0.0, 0.0, 0.0], [1e-9, -2e-9, 3e-9], [0.3, -1.2, 0.4], [0.0, 0.0, 3.1]])
    q = rotvec_to_quat(r)
    assert np.linalg.norm(q, axis=1) == pytest.approx(1.0, abs=1e-15)
    assert quat_to_rotvec(q) == pytest.approx(r, abs=1e-14)
    assert quat_to_rotvec(-q) == pytest.approx(r, abs=1e-14)  # q and -q are the same rotation


def test_error_mean_is_the_bias_and_std_the_white_noise():
    params = Sensor(noise_deg=(0.05, 0.1, 0.2), bias_deg=(0.1, -0.2, 0.3), drift_sigma_deg=0.0,
                    quantization_deg=0.0, dropout_prob=0.0, seed=11)
    count = 20_000
    truth = spinning_truth(count)
    m = VisualSensor(params).measure(np.arange(count), truth)
    error = world_error_deg(m.quat, truth)
    noise, bias = np.array(params.noise_deg), np.array(params.bias_deg)
    assert error.mean(axis=0) == pytest.approx(bias, abs=5 * noise.max() / math.sqrt(count))
    assert error.std(axis=0) == pytest.approx(noise, rel=5 / math.sqrt(2 * count))
    assert np.degrees(m.error_rad) == pytest.approx(error, abs=1e-9)
    assert VisualSensor(params).variance_rad2 == pytest.approx(np.radians(noise) ** 2)


def test_drift_is_gauss_markov_with_the_configured_sigma_and_correlation_time():
    params = Sensor(**(QUIET | dict(drift_sigma_deg=0.5, drift_tau_s=2.0)), rate_hz=10.0, seed=5)
    drift = np.degrees(VisualSensor(params).errors(np.arange(200_000))[0])
    lag = round(params.drift_tau_s * params.rate_hz)
    decay = math.exp(-1.0 / (params.rate_hz * params.drift_tau_s))
    for axis in range(3):
        x = drift[:, axis]
        assert x.std() == pytest.approx(0.5, rel=0.05)
        assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)
        # exact discretisation: x_k = a x_(k-1) + innovation, a = exp(-dt / tau)
        assert np.dot(x[1:], x[:-1]) / np.dot(x[:-1], x[:-1]) == pytest.approx(decay, abs=0.003)


def test_quantization_rounds_each_rotation_vector_component():
    quantum = 0.01
    params = Sensor(noise_deg=(0.05, 0.05, 0.05), drift_sigma_deg=0.0, quantization_deg=quantum, dropout_prob=0.0)
    truth = spinning_truth(5_000)
    m = VisualSensor(params).measure(np.arange(5_000), truth)
    r = np.degrees(quat_to_rotvec(m.quat))
    interior = np.linalg.norm(r, axis=1) < 180.0 - 10 * quantum  # away from the angle = pi wrap
    steps = r[interior] / quantum
    assert interior.mean() > 0.9
    assert np.abs(steps - np.round(steps)).max() < 1e-6
    # rounding adds at most half a quantum per component on top of the white noise
    error = world_error_deg(m.quat, truth) - np.degrees(m.error_rad)
    assert np.abs(error).max() < 2 * quantum


def test_exposure_latency_and_frame_grid():
    params = Sensor(rate_hz=30.0, latency_s=0.045)
    sensor = VisualSensor(params)
    frames = np.arange(100, 200)
    m = sensor.measure(frames, spinning_truth(100))
    assert m.exposure_s == pytest.approx(frames / 30.0, abs=0.0)
    assert m.publish_s - m.exposure_s == pytest.approx(0.045, abs=1e-12)
    for t in (0.0, 1.0, 1.0 / 30.0, 12.345, 100.0):
        k = sensor.first_frame_after(t)
        assert k / 30.0 > t >= (k - 1) / 30.0


def test_dropouts_occur_at_the_configured_probability():
    params = Sensor(dropout_prob=0.2, seed=3)
    count = 20_000
    valid = VisualSensor(params).errors(np.arange(count))[1]
    p = params.dropout_prob
    assert 1.0 - valid.mean() == pytest.approx(p, abs=5 * math.sqrt(p * (1 - p) / count))
    assert VisualSensor(Sensor(dropout_prob=0.0)).errors(np.arange(count))[1].all()


def test_zero_error_sensor_reports_the_truth_in_its_hemisphere():
    truth = spinning_truth(1_000)
    assert (truth[:, 0] < 0).any()
    m = VisualSensor(Sensor(**QUIET)).measure(np.arange(1_000), truth)
    assert m.valid.all()
    assert m.quat == pytest.approx(truth, abs=1e-14)


def test_same_seed_same_measurements_bit_for_bit_in_any_chunking():
    params = Sensor(drift_tau_s=0.5, dropout_prob=0.1, seed=42)
    count = 5_000
    truth = spinning_truth(count)
    whole = VisualSensor(params).measure(np.arange(count), truth)

    sensor = VisualSensor(params)
    rng = np.random.default_rng(0)
    edges = np.unique(np.concatenate([[0, count], rng.integers(0, count, 12)]))
    chunks = list(zip(edges[:-1], edges[1:], strict=True))
    pieces = {a: sensor.measure(np.arange(a, b), truth[a:b]) for a, b in reversed(chunks)}  # out of order
    again = sensor.measure(np.arange(1_000, 1_200), truth[1_000:1_200])  # a rewind
    chunked = [pieces[a] for a, _ in chunks]

    assert np.array_equal(np.concatenate([p.quat for p in chunked]), whole.quat)
    assert np.array_equal(np.concatenate([p.valid for p in chunked]), whole.valid)
    assert np.array_equal(again.quat, whole.quat[1_000:1_200])
    other = VisualSensor(Sensor(drift_tau_s=0.5, dropout_prob=0.1, seed=43)).measure(np.arange(count), truth)
    assert not np.array_equal(other.quat, whole.quat)
    assert not np.array_equal(other.valid, whole.valid)


def test_negative_frames_are_rejected():
    with pytest.raises(ValueError, match="frame indices"):
        VisualSensor(Sensor()).errors(np.array([-1]))
