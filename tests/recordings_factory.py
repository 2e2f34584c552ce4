"""Build MCAP recordings in tests: what the rig node publishes, from a simulation (no ROS graph);
and the simulated truth that other writers (rosbags, mcap_ros2, csv) record in the input tests.

The rig's messages come from rig_ros.interface's builders, the rig node's own, so a change of the
wire format reaches the analysis tests."""

from __future__ import annotations

import numpy as np

from rig_analysis.recording.mcap_writer import Ros2McapWriter
from rig_ros import interface
from rig_ros.interface import Level, Status, ns_from_s
from rig_sim.config import RigConfig
from rig_sim.emulator.phases import FrameBatch, RigRun, RigSetup, Timing, release_time
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.fit import fit_exponential
from rig_sim.simulation import SimulationResult, simulate

T0_S = 100.0
"""Stamp of the release in the factory's recordings [s]."""


def rig_status(config: RigConfig, release_s: float, namespace: str = "/") -> Status:
    """The rig node's status right after a release at ``release_s`` [s]."""
    return Status(name=interface.RIG_STATUS_NAME, level=Level.OK, message="released", hardware_id="rig_node", values={
        "phase": "released", "sim_time_s": f"{release_s:.3f}", "spin_rps": f"{config.run.spin_rps:.4f}",
        "release_stamp": interface.stamp_text(ns_from_s(release_s)), "theta_nut_deg": "0.0000",
        "config": config.name, "time_scale": "1", "time_scale_achieved": "1", "stop_reason": "",
        "publish_delay_max_ms": "0.000", "namespace": namespace})


def simulate_for_sensor(config: RigConfig, duration_s: float) -> SimulationResult:
    return simulate(config.replace({"run.sample_period_s": 1.0 / config.sensor.rate_hz, "run.duration_s": duration_s}))


def rig_run_frames(config: RigConfig, duration_s: float, spin_up_s: float = 5.0,
                   release_delay_s: float = 10.0) -> tuple[FrameBatch, float | None]:
    """Every frame the rig node would produce from node start (sim time 0: spin-up, then the
    automatic release, none if ``release_delay_s`` < 0) to ``duration_s``, truth and measurements;
    and the release time [s]."""
    run = RigRun(RigSetup.build(config), Timing(spin_up_s, release_delay_s))
    batches = []
    while run.next_frame_s <= duration_s:
        batches.append(run.produce())
    return FrameBatch.concat(batches), release_time(run.schedule, duration_s)


def write_rig_recording(path, result: SimulationResult, attitude_hook=None, truth: bool = True,
                        namespace: str = "/", truth_attitude: bool = False, statuses=()) -> int:
    """The rig's topics (under ``namespace``) from release on (stamps T0_S + t); ``attitude_hook(t, q)``
    may edit the measured series (returns new t, q); ``truth_attitude`` adds rig/truth/attitude;
    ``statuses``: more (stamp [s], Status) on /diagnostics after the release's.
    Returns the number of attitude messages written."""
    config = result.config
    sensor = VisualSensor(config.sensor)
    m = sensor.measure(np.arange(len(result.t_s)), result.main_quaternion)
    t, q = m.exposure_s[m.valid] + T0_S, m.quat[m.valid]
    if attitude_hook is not None:
        t, q = attitude_hook(t, q)
    writer = Ros2McapWriter(path)
    config_topic = interface.CONFIG.resolve(namespace)
    writer.add_topic(config_topic, interface.CONFIG.type_name)
    writer.write(config_topic, interface.string_message(config.to_toml()), ns_from_s(T0_S) - 1)
    writer.add_topic(interface.DIAGNOSTICS.name, interface.DIAGNOSTICS.type_name)
    writer.write(interface.DIAGNOSTICS.name, interface.diagnostics_message(
        ns_from_s(T0_S), [rig_status(config, T0_S, namespace)]), ns_from_s(T0_S))
    for stamp_s, status in statuses:
        writer.write(interface.DIAGNOSTICS.name, interface.diagnostics_message(ns_from_s(stamp_s), [status]),
                     ns_from_s(stamp_s))
    attitude_topic = interface.ATTITUDE.resolve(namespace)
    writer.add_topic(attitude_topic, interface.ATTITUDE.type_name)
    covariance = interface.attitude_covariance(sensor.variance_rad2)
    for data, log_ns in zip(interface.pose_covariance_messages(ns_from_s(t), q, covariance),
                            ns_from_s(t + config.sensor.latency_s).tolist(), strict=True):
        writer.write(attitude_topic, data, log_ns)
    if truth_attitude:
        truth_topic = interface.TRUTH_ATTITUDE.resolve(namespace)
        writer.add_topic(truth_topic, interface.TRUTH_ATTITUDE.type_name)
        stamps = ns_from_s(result.t_s + T0_S)
        for data, log_ns in zip(interface.pose_messages(stamps, result.main_quaternion), stamps.tolist(), strict=True):
            writer.write(truth_topic, data, log_ns)
    if truth:
        state_topic = interface.TRUTH_STATE.resolve(namespace)
        writer.add_topic(state_topic, interface.TRUTH_STATE.type_name)
        names = interface.joint_names(n for n, _ in config.numbered_tanks())
        positions = np.column_stack([result.main_euler_rad, result.theta_nut_rad,
                                     result.liquid_euler_rad.reshape(len(result.t_s), -1)])
        stamps = ns_from_s(result.t_s + T0_S)
        for data, log_ns in zip(interface.joint_state_messages(stamps, names, positions), stamps.tolist(),
                                strict=True):
            writer.write(state_topic, data, log_ns)
    writer.close()
    return len(t)


def measured_attitude(result: SimulationResult, t0_s: float = T0_S) -> tuple[np.ndarray, np.ndarray]:
    """The visual sensor's samples of a run (stamps t0_s + exposure [s], quaternions (w, x, y, z)
    body -> rig_world), as the rig node measures them: noise, dropouts and all."""
    m = VisualSensor(result.config.sensor).measure(np.arange(len(result.t_s)), result.main_quaternion)
    return m.exposure_s[m.valid] + t0_s, m.quat[m.valid]


def measured_rates(result: SimulationResult, noise_rad_s: float, seed: int = 0,
                   t0_s: float = T0_S) -> tuple[np.ndarray, np.ndarray]:
    """A gyro's samples of a run: the main body's rates omega_1_B [rad/s] at the sensor's frames
    (the same stamps and dropouts as :func:`measured_attitude`) plus white noise of ``noise_rad_s``
    per axis."""
    m = VisualSensor(result.config.sensor).measure(np.arange(len(result.t_s)), result.main_quaternion)
    omega = result.states[:, result.model.state.omega_1_B][m.valid]
    return m.exposure_s[m.valid] + t0_s, omega + noise_rad_s * np.random.default_rng(seed).standard_normal(omega.shape)


def truth_t_nut(result: SimulationResult, fit) -> float:
    """T_nut of the truth theta_nut over a fit's window (the run starts at the release)."""
    return fit_exponential(result.t_s, result.theta_nut_rad, fit.fit_start_s, fit.fit_end_s).t_nut_s
