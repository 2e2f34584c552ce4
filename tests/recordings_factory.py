"""Build MCAP recordings in tests: what the rig node publishes, from a simulation (no ROS graph)."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String

from rig_analysis.recording.mcap import Ros2McapWriter
from rig_sim.config import RigConfig
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.simulation import SimulationResult, simulate

T0_S = 100.0
"""Stamp of the release in the factory's recordings [s]."""
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def stamp(msg, t_s: float) -> None:
    sec, nsec = divmod(int(round(t_s * 1e9)), 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec


def attitude_message(t_s: float, q: np.ndarray, variance: np.ndarray) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = "rig_world"
    stamp(msg, t_s)
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in q)
    for i, v in enumerate(variance):
        msg.pose.covariance[(3 + i) * 6 + 3 + i] = float(v)
    return msg


def joint_state_cdr(t_s: float, names: list[str], position: np.ndarray) -> bytes:
    """JointState CDR bytes as DDS carries them. (rclpy's serialize_message appends 8 stray bytes
    to messages with double sequences, which strict readers such as rosbags reject.)"""
    sec, nsec = divmod(int(round(t_s * 1e9)), 1_000_000_000)
    types = TYPESTORE.types
    msg = types["sensor_msgs/msg/JointState"](
        header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                            frame_id=""),
        name=names, position=np.asarray(position, dtype=np.float64), velocity=np.empty(0), effort=np.empty(0))
    return bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def simulate_for_sensor(config: RigConfig, duration_s: float) -> SimulationResult:
    return simulate(config.replace({"run.sample_period_s": 1.0 / config.sensor.rate_hz, "run.duration_s": duration_s}))


def write_rig_recording(path, result: SimulationResult, attitude_hook=None, truth: bool = True) -> int:
    """The rig's topics from release on (stamps T0_S + t); ``attitude_hook(t, q)`` may edit the
    measured series (returns new t, q). Returns the number of attitude messages written."""
    config = result.config
    sensor = VisualSensor(config.sensor)
    m = sensor.measure(np.arange(len(result.t_s)), result.main_quaternion)
    t, q = m.exposure_s[m.valid] + T0_S, m.quat[m.valid]
    if attitude_hook is not None:
        t, q = attitude_hook(t, q)
    writer = Ros2McapWriter(path)
    writer.add_topic("/rig/config", "std_msgs/msg/String")
    writer.write("/rig/config", serialize_message(String(data=config.to_toml())), int(T0_S * 1e9) - 1)
    status = DiagnosticStatus(name="rig_sim: rig", level=DiagnosticStatus.OK,
                              values=[KeyValue(key="phase", value="released"),
                                      KeyValue(key="release_stamp", value=repr(T0_S))])
    writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
    writer.write("/diagnostics", serialize_message(DiagnosticArray(status=[status])), int(T0_S * 1e9))
    writer.add_topic("/rig/attitude", "geometry_msgs/msg/PoseWithCovarianceStamped")
    for ti, qi in zip(t, q):
        writer.write("/rig/attitude", serialize_message(attitude_message(ti, qi, sensor.variance_rad2)),
                     int(round((ti + config.sensor.latency_s) * 1e9)))
    if truth:
        writer.add_topic("/rig/truth/state", "sensor_msgs/msg/JointState")
        names = ["phi", "psi", "lambda", "theta_nut"] + [
            f"tank{n}_q{a}" for n, _ in config.numbered_tanks() for a in "xyz"]
        positions = np.column_stack([result.main_euler_rad, result.theta_nut_rad,
                                     result.liquid_euler_rad.reshape(len(result.t_s), -1)])
        for ti, position in zip(result.t_s, positions):
            writer.write("/rig/truth/state", joint_state_cdr(ti + T0_S, names, position),
                         int(round((ti + T0_S) * 1e9)))
    writer.close()
    return len(t)
