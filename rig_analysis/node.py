"""``analysis_node``: T_nut from the rig's attitude stream, live, with MCAP and Rerun recording.

A thin rclpy adapter around :class:`rig_analysis.session.AnalysisSession`: subscriptions take the
serialized bytes (``raw=True``), which go unchanged into the MCAP file and, in batches on a
10 Hz wall-clock timer, into the session. Publishes ``/analysis/nutation`` (one message per
window) and ``/analysis/tnut`` (the current fit). SIGINT/SIGTERM finalize both files.
"""

from __future__ import annotations

import faulthandler
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, PoseStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rig_analysis.mcap_io import SPINRIG_METADATA, RecordingError, Ros2McapWriter, qos_profile
from rig_analysis.nutation import DEFAULT_WINDOW_S, NutationSample
from rig_analysis.replay import FIT_STATUS_NAME, FIT_TOPIC
from rig_analysis.rerun_log import RerunLog
from rig_analysis.session import (
    ATTITUDE_TOPIC,
    CONFIG_TOPIC,
    DIAGNOSTICS_TOPIC,
    READY_MARK,
    RIG_STATUS_NAME,
    TRUTH_ATTITUDE_TOPIC,
    TRUTH_MOMENTUM_TOPIC,
    TRUTH_STATE_TOPIC,
    AnalysisSession,
)
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_sim.ros_env import ensure_localhost_dds

try:
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - layout of other rclpy builds
    RCLError = RuntimeError

EXIT_USAGE = 2
NUTATION_TOPIC = "/analysis/nutation"
PROCESS_PERIOD_S = 0.1
"""Wall-clock period of the batch that moves received attitude into the session."""
FLUSH_PERIOD_S = 0.5
QUEUE_DEPTH = 1000
"""Subscription depth: 10 s of a 100 Hz sensor."""
LEVELS = {"converged": DiagnosticStatus.OK, "not_yet": DiagnosticStatus.WARN,
          "not_exponential": DiagnosticStatus.ERROR}

SUBSCRIBED: dict[str, type] = {
    ATTITUDE_TOPIC: PoseWithCovarianceStamped,
    TRUTH_STATE_TOPIC: JointState,
    TRUTH_ATTITUDE_TOPIC: PoseStamped,
    TRUTH_MOMENTUM_TOPIC: Vector3Stamped,
    DIAGNOSTICS_TOPIC: DiagnosticArray,
    CONFIG_TOPIC: String,
    "/clock": ClockMsg,
}


def _type_name(cls: type) -> str:
    module = cls.__module__.split(".")[0]
    return f"{module}/msg/{cls.__name__}"


def _policy_name(policy: Any) -> str:
    return policy.name.lower() if hasattr(policy, "name") else str(policy).lower()


class AnalysisNode(Node):
    """Subscribes to the rig, records, estimates theta_nut and T_nut."""

    def __init__(self) -> None:
        super().__init__("analysis_node")
        p = self._declare_parameters()
        self.session = AnalysisSession(window_s=p["window_s"], target_rel=p["target_rel"])
        self.exit_on_converged: bool = p["exit_on_converged"]
        self.summary_path = Path(p["summary_path"]) if p["summary_path"] else None
        self.mcap: Ros2McapWriter | None = None
        if p["mcap_path"]:
            self.mcap = Ros2McapWriter(p["mcap_path"], compression=p["mcap_compression"], metadata={SPINRIG_METADATA: {
                "window_s": repr(p["window_s"]), "target_rel": repr(p["target_rel"])}})
            self.get_logger().info(f"recording to {p['mcap_path']}")
        if p["rrd_path"]:
            self.session.rerun = RerunLog(p["rrd_path"], recording_id=f"live:{Path(p['rrd_path']).stem}:{time.time_ns()}")
            self.get_logger().info(f"logging to {p['rrd_path']}")
        self.done = False
        self._pending: dict[str, list[bytes]] = {ATTITUDE_TOPIC: [], TRUTH_STATE_TOPIC: [], TRUTH_MOMENTUM_TOPIC: []}
        self.nutation_pub = self.create_publisher(Vector3Stamped, NUTATION_TOPIC, 100)
        self.fit_pub = self.create_publisher(DiagnosticArray, FIT_TOPIC, 10)
        if self.mcap is not None:
            self.mcap.add_topic(NUTATION_TOPIC, _type_name(Vector3Stamped))
            self.mcap.add_topic(FIT_TOPIC, _type_name(DiagnosticArray))
        for topic, cls in SUBSCRIBED.items():
            self._subscribe(topic, cls)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(PROCESS_PERIOD_S, self._process, clock=steady)
        if self.mcap is not None:
            self.create_timer(FLUSH_PERIOD_S, self.mcap.maybe_flush, clock=steady)
        self.get_logger().info(f"{READY_MARK}: subscribed to {', '.join(SUBSCRIBED)}")

    def _declare_parameters(self) -> dict[str, Any]:
        def declare(name: str, default: Any, text: str, low: float | None = None, high: float | None = None) -> Any:
            descriptor = ParameterDescriptor(description=text, read_only=True)
            if low is not None:
                descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
            return self.declare_parameter(name, default, descriptor).value

        return {
            "mcap_path": declare("mcap_path", "", "MCAP file to record to ('' = no recording)"),
            "mcap_compression": declare("mcap_compression", "zstd", "MCAP chunk compression: zstd or none"),
            "rrd_path": declare("rrd_path", "", "Rerun .rrd file to log to ('' = none)"),
            "summary_path": declare("summary_path", "", "JSON summary written at exit ('' = none)"),
            "window_s": declare("window_s", DEFAULT_WINDOW_S, "nutation cone-fit window [s]", 0.5, 60.0),
            "target_rel": declare("target_rel", DEFAULT_TARGET_REL,
                                  "converged when the T_nut interval half-width is below this fraction", 1e-4, 0.5),
            "exit_on_converged": declare("exit_on_converged", False, "shut down once the fit has converged"),
        }

    def _subscribe(self, topic: str, cls: type) -> None:
        latched = topic == CONFIG_TOPIC
        qos = QoSProfile(depth=1 if latched else QUEUE_DEPTH,
                         reliability=ReliabilityPolicy.BEST_EFFORT if topic == "/clock" else ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        handler = self._handler(topic, cls)
        self.create_subscription(cls, topic, handler, qos, raw=True)

    def _handler(self, topic: str, cls: type) -> Callable[[bytes], None]:
        registered = False

        def on_message(data: bytes) -> None:
            nonlocal registered
            if self.mcap is not None:
                if not registered:
                    self.mcap.add_topic(topic, _type_name(cls), self._offered_qos(topic))
                    registered = True
                self.mcap.write(topic, data, self.get_clock().now().nanoseconds)
            if topic in self._pending:
                self._pending[topic].append(data)
            elif topic == CONFIG_TOPIC:
                self.session.on_config(deserialize_message(data, String).data)
            elif topic == DIAGNOSTICS_TOPIC:
                for status in deserialize_message(data, DiagnosticArray).status:
                    if status.name == RIG_STATUS_NAME:
                        self.session.on_rig_status({kv.key: kv.value for kv in status.values})

        return on_message

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The publishers' offered QoS as rosbag2 records it."""
        profiles = [
            qos_profile(reliability=_policy_name(info.qos_profile.reliability),
                        durability=_policy_name(info.qos_profile.durability))
            for info in self.get_publishers_info_by_topic(topic)
        ]
        return profiles or [qos_profile()]

    def _process(self) -> None:
        pending, self._pending = self._pending, {k: [] for k in self._pending}
        if pending[TRUTH_STATE_TOPIC]:
            self.session.on_truth_state(pending[TRUTH_STATE_TOPIC])
        if pending[TRUTH_MOMENTUM_TOPIC] and self.session.rerun is not None:
            decoded = [deserialize_message(d, Vector3Stamped) for d in pending[TRUTH_MOMENTUM_TOPIC]]
            self.session.on_truth_momentum([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in decoded],
                                           [[m.vector.x, m.vector.y, m.vector.z] for m in decoded])
        new = self.session.on_attitude(pending[ATTITUDE_TOPIC])
        for sample in new:
            self._publish_sample(sample)
        if new and self.session.fit is not None:
            self._publish_fit()
            if self.exit_on_converged and self.session.fit.verdict == "converged" and not self.done:
                self.get_logger().info(f"T_nut converged: {self.session.fit.t_nut_s:.1f} s; shutting down")
                self.done = True

    def _publish_sample(self, sample: NutationSample) -> None:
        msg = Vector3Stamped()
        msg.header.frame_id = "rig_world"
        msg.header.stamp.sec, nsec = divmod(int(round(sample.t_s * 1e9)), 1_000_000_000)
        msg.header.stamp.nanosec = nsec
        msg.vector.x, msg.vector.y, msg.vector.z = sample.theta_rad, sample.sigma_rad, sample.coning_hz
        self._publish(self.nutation_pub, NUTATION_TOPIC, msg)

    def fit_message(self) -> DiagnosticArray:
        fit = self.session.fit
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        status = DiagnosticStatus(name=FIT_STATUS_NAME, hardware_id=self.get_name())
        if fit is None:
            status.level, status.message = DiagnosticStatus.WARN, "not enough data"
        else:
            status.level, status.message = LEVELS[fit.verdict], f"{fit.verdict}: {fit.message}"
            truth = self.session.truth_fit()
            values = {"verdict": fit.verdict, "t_nut_s": fit.t_nut_s, "interval_lo_s": fit.interval_s[0],
                      "interval_hi_s": fit.interval_s[1], "confidence": fit.confidence, "c_deg": fit.c_deg,
                      "fit_start_s": fit.fit_start_s, "fit_end_s": fit.fit_end_s,
                      "t_nut_half_1_s": fit.t_nut_half_s[0], "t_nut_half_2_s": fit.t_nut_half_s[1],
                      "n_windows": fit.n_windows, "chi2_red": fit.chi2_red,
                      "truth_t_nut_s": truth.t_nut_s if truth else ""}
            status.values = [KeyValue(key=k, value=v if isinstance(v, str) else repr(v)) for k, v in values.items()]
        array.status = [status]
        return array

    def _publish_fit(self) -> None:
        self._publish(self.fit_pub, FIT_TOPIC, self.fit_message())

    def _publish(self, publisher: Any, topic: str, msg: Any) -> None:
        try:
            publisher.publish(msg)
        except RCLError:  # the context was shut down by a signal: keep recording, stop publishing
            if self.context.ok():
                raise
        if self.mcap is not None:
            self.mcap.write(topic, serialize_message(msg), self.get_clock().now().nanoseconds)

    def close(self) -> None:
        """Final fit, recorded; files finalized. Safe to call after a signal shut rclpy down."""
        self._process()
        self.session.finish()
        if self.mcap is not None:
            msg = self.fit_message()
            self.mcap.write(FIT_TOPIC, serialize_message(msg), self.get_clock().now().nanoseconds)
            self.mcap.close()
        rerun = self.session.rerun
        if rerun is not None:
            if self.session.fit is not None:
                release = self.session.release_s if self.session.release_s is not None else self.session.origin_s
                rerun.log_final(self.session.fit, release - self.session.origin_s, self.session.summary_markdown())
            rerun.close()
        if self.summary_path is not None:
            self.summary_path.parent.mkdir(parents=True, exist_ok=True)
            self.summary_path.write_text(json.dumps(self.session.summary(), indent=2, default=str) + "\n")


def main(args: list[str] | None = None) -> int:
    faulthandler.enable()  # a crash in native code prints the Python stack
    ensure_localhost_dds()
    rclpy.init(args=sys.argv if args is None else args)
    node = executor = None
    try:
        try:
            node = AnalysisNode()
        except (ParameterException, OSError, RecordingError) as exc:
            print(f"analysis_node: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
