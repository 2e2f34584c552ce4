"""``analysis_node``: T_nut from the rig's attitude stream, live, with MCAP and Rerun recording.

A thin rclpy adapter: subscriptions take the serialized bytes (``raw=True``), which go unchanged
into the MCAP file and into :class:`rig_analysis.replay.Batcher`, the same feeder ``spinrig
replay`` uses; a 10 Hz wall-clock timer flushes the batch into the session. Publishes
``analysis/nutation`` (one message per window) and ``analysis/tnut`` (the current fit). The
attitude may be any topic of an attitude-like type remapped onto ``rig/attitude``
(:mod:`rig_analysis.ros.attitude_input`); without the rig, the release is ``release_time_s``, or
``~/set_release``, or found in the data (the session's). Names
(:mod:`rig_ros.interface`) are relative to the node's namespace, so ``__ns:=/lab/rig_a`` follows
the rig of that namespace: of the global /diagnostics it records and reads only the arrays with
that rig's status, and with ``-r /clock:=clock`` (the launch files') its sim time is that rig's.
SIGINT, SIGTERM and SIGHUP finalize both files (see ``main``). The EventsExecutor (rclpy.experimental) takes ~3x the
message rate of the SingleThreadedExecutor here.
"""

from __future__ import annotations

import faulthandler
import json
import math
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import replace
from typing import Any

import numpy as np
import rclpy
import rclpy.logging
import rclpy.utilities
import scipy.optimize  # solve_equilibrium needs it on /rig/config: loaded before any callback runs
import scipy.stats  # noqa: F401 - estimate_tnut's lazy import, loaded here: no callback waits for an import
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from std_srvs.srv import Trigger

from rig_analysis.gaps import DEGRADED
from rig_analysis.log_clock import LogClock, stamp_mismatch
from rig_analysis.nutation import NutationSample
from rig_analysis.outputs import OutputError, WriteFailure, output_file, write_text
from rig_analysis.recording.mcap_metadata import CLOCK_METADATA, SPINRIG_METADATA, qos_profile
from rig_analysis.recording.mcap_writer import Ros2McapWriter
from rig_analysis.replay import Batcher
from rig_analysis.rerun_log import RerunLog
from rig_analysis.ros.attitude_input import (
    ATTITUDE_CLASSES,
    AttitudeInputError,
    discovered_type,
    given_type,
    requested_qos,
)
from rig_analysis.session import READY_MARK, AnalysisSession, ReleaseTime
from rig_analysis.settings import AnalysisSettings
from rig_ros import interface, wire
from rig_ros.cdr import CdrError
from rig_ros.dds import configure_dds
from rig_ros.interface import Level, Status, Topic, ns_from_s
from rig_ros.parameters import NodeParameters, help_text, wants_help
from rig_ros.process import FINALIZING_MARK, POLL_S, Shutdown, clean_shm_requested, remove_dead_segments
from rig_sim.errors import SpinrigError
from rig_sim.presets import load_config
from rig_sim.rotations import euler_xyz_series

try:
    from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
except ImportError:  # pragma: no cover - layout of other rclpy builds
    RCLError = UnknownROSArgsError = RuntimeError

NODE_NAME = "analysis_node"
EXIT_USAGE = 2
HELP_SUMMARY = ("The rig's instrument on ROS 2: records the rig's topics (MCAP, Rerun), estimates theta_nut from "
                "/rig/attitude (or the topic remapped onto it: -r rig/attitude:=/vicon/rig/pose) and fits T_nut "
                "live.\nAlso rclpy's use_sim_time (follow /clock). Parameters: docs/parameters.md.")
PROCESS_PERIOD_S = 0.1
"""Wall-clock period of the batch that moves received messages into the session."""
FLUSH_PERIOD_S = 0.5
EXECUTOR_SHUTDOWN_S = 1.0
LEVELS = {"converged": Level.OK, "not_yet": Level.WARN, DEGRADED: Level.WARN, "not_exponential": Level.ERROR}
OVERWRITE_HINT = "set -p overwrite:=true to replace it"
MATCHED_MARK = "publishers matched on"
"""Logged with the topic and count whenever the publishers matched by the node's readers on a
topic change: what it receives from then on (``spinrig play --start-paused`` waits for this)."""

SUBSCRIBED = (*(t for t in interface.RIG_TOPICS if t != interface.ATTITUDE), interface.DIAGNOSTICS,
              interface.TIME_SOURCE_CLOCK)
"""The rig's topics besides its attitude (rig_analysis.ros.attitude_input subscribes to that), and
the clock the node's time follows (``/clock``, or where a remap of it points)."""
USE_SIM_TIME = "use_sim_time"
SIM_TIME_READ_ONLY = ("use_sim_time is read-only once the node runs: its recording keeps one clock "
                      "(restart the node with the other value)")
SET_RELEASE_SERVICE = "~/set_release"
"""std_srvs/Trigger: "the release is now" (the latest attitude stamp); an exact stamp is the
release_time_s parameter (std_srvs has no service that carries a number)."""


def _policy_name(policy: Any) -> str:
    return policy.name.lower() if hasattr(policy, "name") else str(policy).lower()


class AnalysisNode(Node):
    """Subscribes to the rig, records, estimates theta_nut and T_nut."""

    def __init__(self, files: ExitStack) -> None:
        super().__init__(NODE_NAME)
        parameters = NodeParameters(self)
        p = parameters.section(AnalysisSettings)
        parameters.refuse_undeclared()
        check_outputs(p)
        given = load_config(str(p.rig_config)) if p.rig_config is not None else None
        release = ReleaseTime(p.release_time_s) if p.release_time_s >= 0.0 else None
        self.session = AnalysisSession(window_s=p.window_s, target_rel=p.target_rel, given_config=given,
                                       release_time=release)
        self.attitude_name = self.resolve_topic_name(interface.ATTITUDE.name)
        attitude_type = given_type(p.attitude_type)
        if attitude_type is None and self.attitude_name == interface.ATTITUDE.resolve(self.get_namespace()):
            attitude_type = interface.ATTITUDE.type_name  # the rig's own topic: its wire contract
        self.batcher = Batcher(self.session, namespace=self.get_namespace(), child_frame=p.child_frame or None)
        self.attitude_subscription: Subscription | None = None
        self._input_errors: set[str] = set()
        self._matched: dict[str, int] = {}
        self.exit_on_converged = p.exit_on_converged
        self.qos = p.qos
        self.summary_path = p.summary_path
        self.mcap: Ros2McapWriter | None = None
        if p.mcap_path is not None:
            self.mcap = Ros2McapWriter(p.mcap_path, compression=p.mcap_compression, metadata={SPINRIG_METADATA: {
                "window_s": repr(p.window_s), "target_rel": repr(p.target_rel)}}, on_failure=self._log_error)
            files.callback(self.mcap.close)
            self.get_logger().info(f"recording to {p.mcap_path}")
        if p.rerun_connect and p.rrd_path is None:
            raise SpinrigError(f"parameter rerun_connect = {p.rerun_connect!r} needs rrd_path "
                               "(the .rrd is written too)")
        if p.rrd_path is not None:
            self.session.rerun = RerunLog(p.rrd_path, recording_id=f"live:{p.rrd_path.stem}:{time.time_ns()}",
                                          connect=p.rerun_connect or None, manifest=False,
                                          on_failure=self._log_error)
            files.callback(self.session.rerun.close)
            euler_xyz_series(np.array([[1.0, 0.0, 0.0, 0.0]]))  # load its compiled kernel (~0.6 s) before callbacks
            self.get_logger().info(f"logging to {p.rrd_path}"
                                   + (f", streaming to {p.rerun_connect}" if p.rerun_connect else ""))
        self.done = False
        self.log_clock = LogClock(sim_time=bool(self.get_parameter(USE_SIM_TIME).value))
        self._stamp_warned = False
        self.add_on_set_parameters_callback(self._keep_sim_time)
        self.nutation_pub = wire.create_publisher(self, interface.NUTATION)
        self.fit_pub = wire.create_publisher(self, interface.FIT)
        if self.mcap is not None:
            for topic, publisher in ((interface.NUTATION, self.nutation_pub), (interface.FIT, self.fit_pub)):
                self.mcap.add_topic(publisher.topic_name, topic.type_name, [_recorded_qos(topic)])
        names = [self._subscribe(interface.with_frame_qos(topic, p.qos)) for topic in SUBSCRIBED]
        if attitude_type is not None:
            self._subscribe_attitude(attitude_type)
        self.create_service(Trigger, SET_RELEASE_SERVICE, self._on_set_release)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(PROCESS_PERIOD_S, self._process, clock=steady)
        if self.mcap is not None:
            self.create_timer(FLUSH_PERIOD_S, self.mcap.maybe_flush, clock=steady)
        attitude = (f"{self.attitude_name} ({attitude_type})" if attitude_type is not None
                    else f"{self.attitude_name} (type from its first publisher)")
        self.get_logger().info(f"{READY_MARK}: subscribed to {attitude}, {', '.join(names)}")

    def _keep_sim_time(self, parameters: list[Parameter]) -> SetParametersResult:
        """use_sim_time is read-only once the node runs: the recording keeps one clock."""
        for parameter in parameters:
            if parameter.name == USE_SIM_TIME and parameter.value != self.log_clock.sim_time:
                return SetParametersResult(successful=False, reason=SIM_TIME_READ_ONLY)
        return SetParametersResult(successful=True)

    def _subscribe(self, topic: Topic) -> str:
        """Subscribe to ``topic``; its resolved (and remapped) name, as recorded."""
        name = self.resolve_topic_name(topic.name)
        wire.create_raw_subscription(self, topic, self._handler(topic, name))
        return name

    def _subscribe_attitude(self, type_name: str) -> None:
        """Subscribe to the attitude topic as ``type_name`` (raw bytes, decoded by the batcher);
        best effort if a publisher offers only that."""
        topic = replace(interface.ATTITUDE, type_name=type_name)
        offered = [info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                   for info in self.get_publishers_info_by_topic(self.attitude_name)]
        self.batcher.attitude = topic
        self.attitude_subscription = self.create_subscription(
            ATTITUDE_CLASSES[type_name], topic.name, self._handler(topic, self.attitude_name),
            requested_qos(offered, self.qos), raw=True)

    def _discover_attitude(self) -> None:
        """Subscribe once the attitude topic has a publisher in the graph, with its type."""
        try:
            type_name = discovered_type(self.attitude_name, self.get_topic_names_and_types())
        except AttitudeInputError as exc:
            self._input_error(str(exc))
            return
        if type_name is not None:
            self._subscribe_attitude(type_name)
            self.get_logger().info(f"following {self.attitude_name} ({type_name})")

    def _log_error(self, message: str) -> None:
        """One error line in the node's log (a recording that failed: rig_analysis.outputs)."""
        self.get_logger().error(message)

    def _input_error(self, message: str) -> None:
        """Log an input problem once."""
        if message not in self._input_errors:
            self._input_errors.add(message)
            self.get_logger().error(message)

    def _on_set_release(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """``~/set_release``: the release is now, at the stamp of the latest attitude sample."""
        self._process()  # what has arrived counts
        release = float(self.session.last_sample_s)
        response.success = math.isfinite(release)
        if response.success:
            self.session.give_release(release)
            response.message = f"release at {release!r} s (latest attitude stamp)"
        else:
            response.message = f"no attitude sample on {self.attitude_name} yet"
        self.get_logger().info(f"~/set_release: {response.message}")
        return response

    def _handler(self, topic: Topic, name: str) -> Callable[[bytes], None]:
        registered = False
        foreign = self._foreign_diagnostics if topic == interface.DIAGNOSTICS else None

        def on_message(data: bytes) -> None:
            nonlocal registered
            if foreign is not None and foreign(data):
                return
            if self.mcap is not None:
                if not registered:
                    self.mcap.add_topic(name, topic.type_name, self._offered_qos(name))
                    registered = True
                self._record(self.mcap, name, data)
            self.batcher.on_message(topic, data)

        return on_message

    def _foreign_diagnostics(self, data: bytes) -> bool:
        """A /diagnostics array without the status of this node's rig (the rig node of its
        namespace; /diagnostics is global): another rig's, neither recorded nor read."""
        try:
            return interface.decode_status_values(data, interface.RIG_STATUS_NAME, self.get_namespace()) is None
        except CdrError:  # whose it is cannot be told: recorded, and counted as undecodable
            return False

    def _record(self, mcap: Ros2McapWriter, topic: str, data: bytes) -> None:
        """Write with the receive time on the recording's one time base (:class:`LogClock`)."""
        self._write(mcap, self.log_clock.stamp(topic, data, self.get_clock().now().nanoseconds))

    def _write(self, mcap: Ros2McapWriter, writes: list[tuple[str, bytes, int]]) -> None:
        for topic, data, log_time_ns in writes:
            mcap.write(topic, data, log_time_ns)
        for warning in self.log_clock.warnings:
            self.get_logger().warning(warning)
        self.log_clock.warnings.clear()

    def _check_clock(self) -> None:
        """Let out what the recording clock holds; warn once when the attitude stamps do not fit
        the node's clock (a use_sim_time / time_scale mismatch)."""
        now_ns = self.get_clock().now().nanoseconds
        if self.mcap is not None and not self.mcap.closed:
            self._write(self.mcap, self.log_clock.poll(now_ns))
        if not self._stamp_warned and math.isfinite(self.session.last_sample_s):
            problem = stamp_mismatch(float(self.session.last_sample_s), now_ns)
            if problem:
                self._stamp_warned = True
                self.get_logger().warning(problem)

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The publishers' offered QoS as rosbag2 records it."""
        profiles = [
            qos_profile(reliability=_policy_name(info.qos_profile.reliability),
                        durability=_policy_name(info.qos_profile.durability))
            for info in self.get_publishers_info_by_topic(topic)
        ]
        return profiles or [qos_profile()]

    def _report_matches(self) -> None:
        """Log each change in the publishers matched on a topic: the fewest that any of the node's
        readers on it (rclpy's /clock one too) counts. A reader's own count, not the graph's: a
        publisher's messages sent before the reader matched it never arrive (volatile topics)."""
        matched: dict[str, int] = {}
        for subscription in self.subscriptions:
            name = subscription.topic_name
            matched[name] = min(matched.get(name, sys.maxsize), subscription.get_publisher_count())
        for name, count in sorted(matched.items()):
            if count != self._matched.get(name, 0):
                self.get_logger().info(f"{MATCHED_MARK} {name}: {count}")
        self._matched = matched

    def _process(self) -> None:
        self._report_matches()
        self._check_clock()
        if self.attitude_subscription is None:
            self._discover_attitude()
        try:
            new = self.batcher.flush()
        except SpinrigError as exc:  # e.g. an IMU with rates only and no rig_config
            self._input_error(f"{self.attitude_name}: {exc}")
            return
        for sample in new:
            self._publish_sample(sample)
        if new and self.session.fit is not None:
            self._publish(self.fit_pub, self.fit_message(), flush=True)
            if self.exit_on_converged and self.session.fit.verdict == "converged" and not self.done:
                self.get_logger().info(f"T_nut converged: {self.session.fit.t_nut_s:.1f} s; shutting down")
                self.done = True

    def _publish_sample(self, sample: NutationSample) -> None:
        self._publish(self.nutation_pub, interface.nutation_message(
            ns_from_s(sample.t_s), sample.theta_rad, sample.sigma_rad, sample.coning_hz))

    def fit_message(self) -> bytes:
        """The analysis/tnut message of the current fit (CDR bytes)."""
        fit = self.session.fit
        if fit is None:
            status = Status(interface.FIT_STATUS_NAME, Level.WARN, "not enough data", self.get_name(), {})
        else:
            truth = self.session.truth_fit()
            values = {"verdict": fit.verdict, "t_nut_s": fit.t_nut_s, "interval_lo_s": fit.interval_s[0],
                      "interval_hi_s": fit.interval_s[1], "confidence": fit.confidence, "c_deg": fit.c_deg,
                      "fit_start_s": fit.fit_start_s, "fit_end_s": fit.fit_end_s,
                      "t_nut_half_1_s": fit.t_nut_half_s[0], "t_nut_half_2_s": fit.t_nut_half_s[1],
                      "n_windows": fit.n_windows, "chi2_red": fit.chi2_red,
                      "truth_t_nut_s": truth.t_nut_s if truth else None}
            status = Status(interface.FIT_STATUS_NAME, LEVELS[fit.verdict], f"{fit.verdict}: {fit.message}",
                            self.get_name(), values)
        return interface.diagnostics_message(self.get_clock().now().nanoseconds, [status])

    def _publish(self, publisher: Publisher, data: bytes, flush: bool = False) -> None:
        """Record, then publish: what a subscriber got is in the file. ``flush``: hand the file's
        bytes to the OS first (a fit: once anyone has seen it, it survives a SIGKILL)."""
        if self.mcap is not None and not self.mcap.closed:
            self._record(self.mcap, publisher.topic_name, data)
            if flush:
                self.mcap.flush()
        if self.context.ok():
            publisher.publish(data)

    def finish(self) -> None:
        """Last batch and window, the final fit published (while rclpy is up) and recorded, the
        fitted curve logged and the summary written. The files close after (see ``main``)."""
        self._process()
        self.session.finish()
        self._publish(self.fit_pub, self.fit_message())
        if self.mcap is not None and not self.mcap.closed:
            self._write(self.mcap, self.log_clock.flush())
            self.mcap.add_metadata(CLOCK_METADATA, {"time_base": self.log_clock.base})
        self.session.time_base = self.log_clock.base
        session, rerun, origin = self.session, self.session.rerun, self.session.fit_origin_s
        if rerun is not None and session.fit is not None and origin is not None:  # a fit has an origin
            rerun.log_final(session.fit, origin, session.summary_markdown())
        if self.summary_path is not None:
            try:  # whole or not at all: a kill or a full disk leaves the old summary or none
                write_text(self.summary_path, json.dumps(session.summary().to_dict(), indent=2, default=str) + "\n")
            except WriteFailure as exc:
                self.get_logger().error(str(exc))


def check_outputs(settings: AnalysisSettings) -> None:
    """Every file the node writes, before it starts (rig_analysis.outputs): three distinct files in
    writable folders, existing ones replaced only with ``overwrite``."""
    paths = {name: path for name, path in (("mcap_path", settings.mcap_path), ("rrd_path", settings.rrd_path),
                                           ("summary_path", settings.summary_path)) if path is not None}
    inputs = [settings.rig_config] if settings.rig_config is not None and settings.rig_config.exists() else []
    for name, path in paths.items():
        output_file(path, settings.overwrite, f"parameter {name}", OVERWRITE_HINT, inputs)
    resolved = [path.resolve() for path in paths.values()]
    if len(set(resolved)) < len(resolved):
        raise OutputError(f"{' and '.join(paths)} must name different files ({', '.join(map(str, paths.values()))})")


def _recorded_qos(topic: Topic) -> dict[str, Any]:
    """The QoS a topic's publishers offer, as rosbag2 records it."""
    return qos_profile(reliability=topic.qos.reliability.value, durability=topic.qos.durability.value)


def main(args: list[str] | None = None, shutdown: Shutdown | None = None) -> int:
    """Console script ``analysis_node``: run until SIGINT, SIGTERM, SIGHUP or convergence (exit 0);
    invalid parameters or unwritable files: an error log line, exit 2; ``-h``/``--help``: print
    the parameters and exit 0. ``shutdown``: the signals' owner if the caller took them already
    (:func:`rig_analysis.ros.analysis_node`), else one is installed here.

    The end, whatever the moment of the signal: the executor stops taking callbacks (no signal
    ever raises inside one), the last batch and window go into the session, the final fit is
    published and recorded and the summary written (:meth:`AnalysisNode.finish`), the MCAP and
    .rrd files are finalized, and only then is anything of ROS torn down (a crash there cannot
    cost the files)."""
    argv = sys.argv if args is None else args
    shutdown = shutdown or Shutdown.install()
    if wants_help(argv):
        print(help_text(NODE_NAME, HELP_SUMMARY, AnalysisSettings().entries()), end="")
        return 0
    faulthandler.enable()  # a crash in native code prints the Python stack
    configure_dds(log=rclpy.logging.get_logger(NODE_NAME).info)
    if clean_shm_requested():
        remove_dead_segments(log=rclpy.logging.get_logger(NODE_NAME).info)
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except (RCLError, UnknownROSArgsError) as exc:  # bad --ros-args, -p syntax or --params-file
        print(f"[ERROR] [{NODE_NAME}]: invalid ROS arguments: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    node = executor = None
    try:
        with ExitStack() as files:  # closes the MCAP and .rrd files once, whatever happens
            try:
                node = AnalysisNode(files)
            except (ParameterException, SpinrigError, OSError) as exc:
                rclpy.logging.get_logger(NODE_NAME).error(f"cannot start: {exc}")
                return EXIT_USAGE
            executor = EventsExecutor()
            executor.add_node(node)
            while not shutdown.requested and not node.done and rclpy.utilities.ok():
                executor.spin_once(timeout_sec=POLL_S)
            shutdown.ignore_from_now()  # finalizing: a stop signal from now on, to the exit, is ignored
            if shutdown.requested:
                node.get_logger().info(f"{shutdown.name}: {FINALIZING_MARK}")
            node.finish()
        if shutdown.requested:
            node.get_logger().info(f"{shutdown.name}: files finalized")
    finally:
        if executor is not None:
            if node is not None:
                executor.remove_node(node)
            executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
        if node is not None:
            node.destroy_node()
        rclpy.utilities.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
