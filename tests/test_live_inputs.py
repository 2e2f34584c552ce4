"""analysis_node without our rig (issue 9, "Inputs, live" and "Release time without our rig").

A plain rclpy publisher in the test publishes geometry_msgs/PoseStamped on /vicon/rig/pose (no
rig node: no /rig/config, no /diagnostics), the sensor's samples of a simulated run from spin-up
on; the node, remapped there, finds the type in the graph, the release in the data (or takes it
from its parameter) and the sensor period from the stamps, and converges within 3 % of the truth
fit. The publisher waits for the node's subscription and publishes at PUBLISH_RATE times the
stamps' pace; the test then waits for the node to exit on convergence (data, not time).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from rig_analysis.replay import analyze_recording
from rig_analysis.ros.attitude_input import (ATTITUDE_CLASSES, AttitudeInputError, discovered_type, given_type,
                                             requested_qos)
from rig_analysis.session import READY_MARK
from rig_sim import attitude_types, interface
from rig_sim.attitude_types import ATTITUDE_TYPES
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.fit import fit_exponential
from rig_sim.presets import PRESETS

from recordings_factory import rig_run_frames
from ros_helpers import NodeProcess, RosProbe, module_command, wait_until

TOPIC = "/vicon/rig/pose"
DURATION_S = 300.0
"""From node start: 5 s of spin-up, the release, then free motion long enough to converge."""
RELEASE_DELAY_S = 10.37
"""The release this long after the start (off the detector's 1 s grid) [s]."""
TARGET_REL = 0.05
"""Converged once the interval half-width is below 5 % of T_nut (reached within DURATION_S)."""
TRUTH_REL = 0.03
"""The issue's bound: T_nut within 3 % of the truth fit."""
DETECTION_TOL_S = 0.1
"""The detected release (tests/test_release_detection.py: |error| <= 0.032 s measured)."""
PUBLISH_RATE = 20.0
"""Data seconds per wall second (2000 msg/s: the node takes 16 000, docs/nodes-and-topics.md)."""
CHUNK = 100
SAMPLE_MAX_BYTES = 1_500_000
"""Each sample under recordings/foreign/ stays small (the repository ships it)."""
START_TIMEOUT_S = 60.0
MATCH_TIMEOUT_S = 30.0
EXIT_TIMEOUT_S = 120.0
FOREIGN = Path(__file__).resolve().parent.parent / "recordings" / "foreign"
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)


# ---- type discovery (no ROS graph) ----------------------------------------------------------

def test_the_type_comes_from_the_graph():
    graph = [("/rig/config", ["std_msgs/msg/String"]), (TOPIC, ["geometry_msgs/msg/PoseStamped"]),
             ("/imu/data", ["sensor_msgs/Imu"]), ("/chatter", ["std_msgs/msg/String"]),
             ("/tf", ["tf2_msgs/msg/TFMessage"]), ("/two", ["geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry"])]
    assert discovered_type(TOPIC, graph) == attitude_types.POSE_STAMPED
    assert discovered_type("/imu/data", graph) == attitude_types.IMU  # ROS 1 spelling, normalized
    assert discovered_type("/vicon/other", graph) is None  # no publisher yet: wait
    with pytest.raises(AttitudeInputError, match="carries std_msgs/msg/String, not an attitude-like type"):
        discovered_type("/chatter", graph)
    with pytest.raises(AttitudeInputError, match="read offline only"):
        discovered_type("/tf", graph)
    with pytest.raises(AttitudeInputError, match="announced with 2 types"):
        discovered_type("/two", graph)


def test_the_type_given_and_the_qos_offered():
    assert given_type("") is None
    assert given_type("geometry_msgs/QuaternionStamped") == attitude_types.QUATERNION_STAMPED
    with pytest.raises(AttitudeInputError, match="attitude_type = 'geometry_msgs/msg/Pose' must be one of"):
        given_type("geometry_msgs/msg/Pose")
    assert set(ATTITUDE_CLASSES) == set(ATTITUDE_TYPES) - {attitude_types.TF_MESSAGE}
    for type_name, cls in ATTITUDE_CLASSES.items():  # the class is the type named
        assert f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}" == type_name
    assert requested_qos([]).reliability == ReliabilityPolicy.RELIABLE
    assert requested_qos([True, True]).reliability == ReliabilityPolicy.RELIABLE
    assert requested_qos([True, False]).reliability == ReliabilityPolicy.BEST_EFFORT
    assert requested_qos([True]).depth == interface.SENSOR_QOS.depth


# ---- live: a foreign publisher, no rig node --------------------------------------------------

@pytest.fixture(scope="module")
def run():
    """The nominal rig from node start, its sensor's samples (stamps [s], quaternions) and the true
    release [s]."""
    config = PRESETS["nominal"]
    frames, release = rig_run_frames(config, DURATION_S, release_delay_s=RELEASE_DELAY_S)
    m = VisualSensor(config.sensor).measure(np.arange(len(frames.t_s)), frames.quat)
    return frames, m.stamp_s[m.valid], m.quat[m.valid], release


def pose_message(stamp_s: float, q: np.ndarray) -> PoseStamped:
    msg = PoseStamped()
    ns = int(round(stamp_s * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
    msg.header.frame_id = "vicon_world"
    msg.pose.orientation.w, msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z = map(float, q)
    return msg


def follow(tmp_path, ros_env, t, q, *parameters):
    """Start analysis_node on TOPIC, publish the samples until it exits converged (or they end:
    then stop it); its summary."""
    summary = tmp_path / "summary.json"
    command = module_command("rig_analysis.ros.node", "-r", f"{interface.ATTITUDE.name}:={TOPIC}",
                             "-p", f"summary_path:={summary}", "-p", "exit_on_converged:=true",
                             "-p", f"target_rel:={TARGET_REL}", *parameters)
    messages = [pose_message(s, qk) for s, qk in zip(t, q, strict=True)]
    with NodeProcess(command, ros_env, tmp_path / "node.log") as node, RosProbe("vicon") as probe:
        assert wait_until(lambda: READY_MARK in node.output(), START_TIMEOUT_S), node.output()
        publisher = probe.node.create_publisher(PoseStamped, TOPIC, QOS)
        assert wait_until(lambda: publisher.get_subscription_count() > 0, MATCH_TIMEOUT_S), node.output()
        start = time.monotonic()
        for k in range(0, len(messages), CHUNK):
            if not node.running():
                break
            due = (t[k] - t[0]) / PUBLISH_RATE - (time.monotonic() - start)
            if due > 0:
                time.sleep(due)  # pacing only: the assertions wait for the node's result
            for msg in messages[k:k + CHUNK]:
                publisher.publish(msg)
        if not wait_until(lambda: not node.running(), EXIT_TIMEOUT_S):  # not converged: the summary says why
            node.stop()
        output = node.output()
        assert node.process.returncode == 0, output
    assert "Traceback" not in output, output
    assert f"following {TOPIC} ({attitude_types.POSE_STAMPED})" in output, output
    return json.loads(summary.read_text()), output


def truth_t_nut(frames, release_s: float, fit: dict) -> float:
    """T_nut of the truth theta_nut over the fit's window (times after ``release_s``)."""
    return fit_exponential(frames.t_s - release_s, frames.theta_nut_rad, fit["fit_start_s"], fit["fit_end_s"]).t_nut_s


@pytest.mark.slow
def test_a_foreign_pose_topic_converges_with_the_release_from_the_data(tmp_path, ros_env, run):
    frames, t, q, release = run
    summary, output = follow(tmp_path, ros_env, t, q)
    fit = summary["fit"]
    assert fit is not None and fit["verdict"] == "converged", output
    assert summary["config"] is None and summary["segments"] == 1
    assert summary["release_stamp_s"] == pytest.approx(release, abs=DETECTION_TOL_S)
    assert fit["t_nut_s"] == pytest.approx(truth_t_nut(frames, release, fit), rel=TRUTH_REL)
    assert summary["missing_fraction"] is not None  # the sensor period from the stamps
    assert summary["inputs"]["attitude"] > 0 and summary["inputs"]["undecodable"] == 0


@pytest.mark.slow
def test_the_release_given_by_parameter(tmp_path, ros_env, run):
    """The release given (a stamp): the fit starts there, with no detection; data before it are
    the spin-up."""
    frames, t, q, release = run
    summary, output = follow(tmp_path, ros_env, t, q, "-p", f"release_time_s:={release!r}")
    fit = summary["fit"]
    assert fit is not None and fit["verdict"] == "converged", output
    assert summary["release_stamp_s"] == release
    assert fit["t_nut_s"] == pytest.approx(truth_t_nut(frames, release, fit), rel=TRUTH_REL)


# ---- the README's samples: made by scripts/make_foreign_samples.py, not by spinrig's writer -----

@pytest.mark.parametrize("name", ["vicon_pose_bag", "camera.csv"])
def test_the_foreign_samples_replay_to_their_truth(name):
    """recordings/foreign/: a rosbag2 directory written by rosbags and a camera's CSV, with no rig
    configuration nor diagnostics: the release from the data, T_nut within 3 % of the truth."""
    truth = json.loads((FOREIGN / "truth.json").read_text())[name]
    path = FOREIGN / name
    assert sum(f.stat().st_size for f in (path.iterdir() if path.is_dir() else [path])) < SAMPLE_MAX_BYTES
    result = analyze_recording(path)
    assert result.config is None and result.release == "detected"
    assert result.summary.release_stamp_s == pytest.approx(truth["release_s"], abs=DETECTION_TOL_S)
    assert result.summary.inputs.attitude == truth["samples"]
    assert result.fit.t_nut_s == pytest.approx(truth["truth_t_nut_s"], rel=TRUTH_REL)
