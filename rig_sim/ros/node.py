"""``rig_node``: the gas-bearing rig on ROS 2, seen through its visual sensor.

A thin adapter around :class:`rig_sim.emulator.phases.RigRun`, with three threads:

- the executor (main thread): the services ``~/release`` and ``~/reset`` and parameter changes;
- the physics worker: produces frames (truth and sensor samples) in sim-time chunks ahead of the
  clock (``LEAD_WALL_S``) and queues them;
- the publisher: sleeps until the next frame falls due, builds its messages and publishes them,
  with ``/clock`` and ``/diagnostics``. Nothing is integrated there.

Topics: ``rig/attitude`` (PoseWithCovarianceStamped, the measurement, sent latency_s after its
exposure), ``rig/truth/attitude`` (PoseStamped), ``rig/truth/state`` (JointState: phi, psi,
lambda, theta_nut, each tank's q_x, q_y, q_z [rad]), ``rig/truth/angular_momentum``
(Vector3Stamped [N m s]), ``rig/config`` (String, TOML, latched), ``/diagnostics``, ``/clock``.
Frame ``rig_world`` is inertial (Z up, against gravity; origin at the bearing); the attitude is
that of the main body (rig_body) in it. Stamps are exposure times: sim time from 0 at node start
when time_scale != 1 (the node then publishes /clock), else the node's clock at start plus sim time.
"""

from __future__ import annotations

import dataclasses
import gc
import heapq
import math
import operator
import signal
import sys
import threading
import time
from collections import deque

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidHandle, InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from rig_sim.config import RigConfig
from rig_sim.errors import ConfigError, SpinrigError
from rig_sim.presets import load_config
from rig_sim.emulator.phases import NORMAL_STOPS, FrameBatch, PhaseError, RigRun, RigSetup, Timing, phase_at, release_time
from rig_sim.emulator.settings import NodeSettings
from rig_sim.ros.dds import configure_dds
from rig_sim.ros.parameters import NodeParameters, help_text, wants_help

try:
    from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
except ImportError:  # other rclpy builds
    RCLError = UnknownROSArgsError = RuntimeError

NODE_NAME = "rig_node"
WORLD_FRAME = "rig_world"
DIAGNOSTIC_NAME = "rig_sim: rig"
EXIT_CONFIG = 2
"""Exit code of an invalid configuration (as the spinrig CLI)."""
HELP_SUMMARY = ("The gas-bearing spin rig on ROS 2 (spin-up, release, nutation), seen through its visual attitude "
                "sensor.\nIts own parameters come first, then every configuration key (tankN: one set per tank of "
                "the configuration; the nominal preset's values shown). Parameters: docs/parameters.md.")

SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""Attitude and truth topics: reliable, keep last 1000 (a subscriber that stalls for a moment, or a
burst at high time_scale, loses nothing)."""
CONFIG_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
"""Matches rclpy's best-effort /clock subscription and ordinary reliable subscribers."""

LEAD_WALL_S = 0.5
"""Frames are produced this much wall time ahead of the clock [s]."""
QUIET_GAP_WALL_S = 0.003
"""The worker computes a chunk (about 2 ms at 100 Hz) when no message falls due sooner than this
[s, wall], so that the computation does not delay a publication; it does not wait for such a gap
when frames are closer than two gaps, or when only half its lead is left."""
AFTER_PUBLISH_S = 0.0005
"""... otherwise it waits until this long after the next publication [s, wall]."""
CLOCK_PERIOD_WALL_S = 0.01
"""/clock is published at least this often [s, wall] (and with every batch of messages)."""
DIAGNOSTICS_PERIOD_S = 1.0
"""/diagnostics period [s, sim time] ..."""
DIAGNOSTICS_MIN_WALL_S = 0.1
"""... but at most 10 per wall second at high time_scale."""
POSITION_VARIANCE_M2 = 1.0e6
"""Position block of the attitude covariance: the position is not measured (large variance)."""
SWITCH_INTERVAL_S = 5e-4
"""Python's thread switch interval: the publisher waits at most this long for the GIL while the
physics worker runs (the default 5 ms would dominate the publish jitter)."""
JOIN_TIMEOUT_S = 2.0


class SimClock:
    """Sim time t = time_scale * (monotonic wall time since ``start()``) [s]."""

    def __init__(self, time_scale: float) -> None:
        self.time_scale = time_scale
        self._start = time.monotonic()

    def start(self) -> None:
        self._start = time.monotonic()

    def now(self) -> float:
        return self.time_scale * (time.monotonic() - self._start)

    def wall(self, t_s: float) -> float:
        """Monotonic wall time [s] at which sim time reaches t_s."""
        return self._start + t_s / self.time_scale


class Outbox:
    """Messages waiting for their due time (sim seconds), in two queues ordered by due time:
    truth (due at exposure) and measurements (due at exposure + latency; a reset may lower the
    latency, so not always in exposure order). Items are tuples (due_s, exposure_s, ...) of plain
    values (see ``RigNode._items``); use under ``lock``."""

    def __init__(self) -> None:
        self.lock = threading.Condition()
        self.truth: deque = deque()
        self.sensor: deque = deque()

    def add(self, truth: list, sensor: list) -> None:
        """Queue the items of consecutive frames (each list in due order)."""
        self.truth.extend(truth)
        if sensor and self.sensor and self.sensor[-1][0] > sensor[0][0]:  # the latency was lowered
            self.sensor = deque(heapq.merge(self.sensor, sensor, key=operator.itemgetter(0)))
        else:
            self.sensor.extend(sensor)

    def next_due_s(self) -> float:
        return min((q[0][0] for q in (self.truth, self.sensor) if q), default=math.inf)

    def pop_due(self, t_s: float) -> tuple[list, list]:
        """(truth items, measurement items) due at t_s."""
        due = ([], [])
        for queue, items in zip((self.truth, self.sensor), due, strict=True):
            while queue and queue[0][0] <= t_s:
                items.append(queue.popleft())
        return due

    def truncate_after(self, t_s: float) -> None:
        """Drop every item exposed after t_s (frames produced ahead of a release or reset)."""
        while self.truth and self.truth[-1][1] > t_s:
            self.truth.pop()
        self.sensor = deque(item for item in self.sensor if item[1] <= t_s)


class RigNode(Node):
    """The rig emulator node; ``start()`` starts the clock and the threads, ``close()`` stops them."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        parameters = NodeParameters(self)
        settings = parameters.section(NodeSettings)
        config = parameters.config(load_config(settings.source))
        self._publish_truth = settings.publish_truth
        self._config = self._pending_config = config
        self._pending_settings = settings
        self._config_keys = frozenset(entry.key for entry in config.entries())
        self._setting_keys = frozenset(entry.key for entry in settings.entries())
        self._run = RigRun(RigSetup.build(config), _timing(settings))
        self._sim_clock = SimClock(settings.time_scale)
        self._sim_mode = settings.time_scale != 1.0
        self._origin_ns = 0
        self._run_lock = threading.Lock()
        self._outbox = Outbox()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._status = (0.0, 0.0)
        """(theta_nut [deg], spin [rev/s]) of the last frame published."""
        self._delay_max_s = 0.0
        """Largest wall time a message waited past its due time since the last diagnostics [s]."""

        self._pub_attitude = self.create_publisher(PoseWithCovarianceStamped, "rig/attitude", SENSOR_QOS)
        self._pub_truth = self.create_publisher(PoseStamped, "rig/truth/attitude", SENSOR_QOS)
        self._pub_state = self.create_publisher(JointState, "rig/truth/state", SENSOR_QOS)
        self._pub_momentum = self.create_publisher(Vector3Stamped, "rig/truth/angular_momentum", SENSOR_QOS)
        self._pub_config = self.create_publisher(String, "rig/config", CONFIG_QOS)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._pub_clock = self.create_publisher(Clock, "/clock", CLOCK_QOS) if self._sim_mode else None
        self.create_service(Trigger, "~/release", self._on_release)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._threads = [threading.Thread(target=self._produce_loop, name="rig-physics", daemon=True),
                         threading.Thread(target=self._publish_loop, name="rig-publish", daemon=True)]

    def start(self) -> None:
        """Sim time 0 is now; publish the configuration and start producing and publishing."""
        gc.freeze()  # what start-up built lives on: keep it out of the collector's passes (shorter pauses)
        self._sim_clock.start()
        if not self._sim_mode:
            self._origin_ns = self.get_clock().now().nanoseconds
        self._pub_config.publish(String(data=self._config.to_toml()))
        for thread in self._threads:
            thread.start()
        timing = self._run.timing
        auto = timing.release_delay_s >= 0
        release = f"release after {timing.release_delay_s:g} s" if auto else "release on ~/release"
        self.get_logger().info(f"rig {self._config.name}: spin-up to {self._config.run.spin_rps:g} rps in "
                               f"{timing.spin_up_s:g} s, {release}, sensor at {self._config.sensor.rate_hz:g} Hz, "
                               f"time_scale {self._sim_clock.time_scale:g}")

    def close(self) -> None:
        """Stop and join the threads, then destroy the node."""
        self._stop.set()
        self._wake.set()
        with self._outbox.lock:
            self._outbox.lock.notify_all()
        for thread in self._threads:
            if thread.is_alive():
                thread.join(JOIN_TIMEOUT_S)
        self.destroy_node()

    # ---- services and parameters (executor thread) -------------------------------------------

    def _on_release(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._run_lock, self._outbox.lock:
            t = self._sim_clock.now()
            self._produce(catch_up_s=t)
            try:
                self._run.release(t)
            except PhaseError as exc:
                response.success, response.message = False, str(exc)
                return response
            self._outbox.truncate_after(t)
        self._wake.set()
        response.success, response.message = True, f"released at t = {t:.3f} s (sim time)"
        return response

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        config, timing = self._pending_config, _timing(self._pending_settings)
        try:
            setup = self._run.setup.with_config(config) if config != self._run.setup.config else None
        except SpinrigError as exc:
            response.success, response.message = False, f"reset refused: {exc}"
            return response
        with self._run_lock, self._outbox.lock:
            t = self._sim_clock.now()
            self._produce(catch_up_s=t)
            self._run.reset(t, setup, timing)
            self._outbox.truncate_after(t)
        self._wake.set()
        if config != self._config:
            self._config = config
            self._pub_config.publish(String(data=config.to_toml()))
        response.success, response.message = True, f"spin-up restarted at t = {t:.3f} s (sim time)"
        return response

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate changes with the config model; they take effect at the next ~/reset."""
        config_changes = {p.name: p.value for p in parameters if p.name in self._config_keys}
        setting_changes = {p.name: p.value for p in parameters if p.name in self._setting_keys}
        if not config_changes and not setting_changes:
            return SetParametersResult(successful=True)
        try:
            config = self._pending_config.replace(config_changes)
            settings = dataclasses.replace(self._pending_settings, **setting_changes)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending_config, self._pending_settings = config, settings
        names = ", ".join(sorted(config_changes | setting_changes))
        self.get_logger().info(f"{names} accepted; takes effect at ~/reset")
        return SetParametersResult(successful=True)

    # ---- physics worker ----------------------------------------------------------------------

    def _produce_loop(self) -> None:
        scale = self._sim_clock.time_scale
        lead_s, quiet_s = LEAD_WALL_S * scale, QUIET_GAP_WALL_S * scale
        while not self._stop.is_set():
            with self._run_lock:
                now_s = self._sim_clock.now()
                ahead_s = self._run.next_frame_s - now_s
                with self._outbox.lock:
                    gap_s = self._outbox.next_due_s() - now_s
                dense = self._run.sensor.params.rate_hz * quiet_s > 0.5  # frames closer than 2 quiet gaps
                if ahead_s <= lead_s and (gap_s >= quiet_s or dense or ahead_s <= lead_s / 2):
                    self._produce()
                    continue
            wait_s = ahead_s - lead_s if ahead_s > lead_s else max(gap_s, 0.0) + AFTER_PUBLISH_S * scale
            self._wake.wait(wait_s / scale)
            self._wake.clear()

    def _produce(self, catch_up_s: float | None = None) -> None:
        """Queue the next chunk of frames, or every frame exposed up to catch_up_s (caller holds
        the run lock). Any failure stops the run, which /diagnostics then reports as an error."""
        try:
            self._enqueue(self._run.produce() if catch_up_s is None else self._run.catch_up(catch_up_s))
        except Exception as exc:
            reason = f"internal error: {type(exc).__name__}: {exc}"
            self._run.stop(reason)
            self.get_logger().error(f"rig stopped at t = {self._run.schedule[-1].start_s:.3f} s (sim time): {reason}")
            if catch_up_s is not None:
                self._run.catch_up(catch_up_s)  # nothing left to compute once stopped

    def _enqueue(self, batch: FrameBatch) -> None:
        """Queue the frames of a batch for publication (caller holds the run lock)."""
        truth, sensor = self._items(batch)
        with self._outbox.lock:
            self._outbox.add(truth, sensor)
            self._outbox.lock.notify()

    def _items(self, batch: FrameBatch) -> tuple[list, list]:
        """Outbox items as plain floats (messages are built when due: fewer live objects, so
        shorter garbage-collector pauses): truth (t, t, quat, positions, h, theta_deg, spin_rps,
        names) and measurements (publish time, t, quat, covariance)."""
        if not len(batch):
            return [], []
        m = batch.measurements
        covariance = np.zeros((6, 6))
        covariance[[0, 1, 2], [0, 1, 2]] = POSITION_VARIANCE_M2
        covariance[[3, 4, 5], [3, 4, 5]] = self._run.sensor.variance_rad2
        covariance = covariance.ravel()
        names = _joint_names(self._run.setup.config)
        positions = np.column_stack([batch.main_euler_rad, batch.theta_nut_rad,
                                     batch.liquid_euler_rad.reshape(len(batch), -1)]).tolist()
        t_s, quat, h = batch.t_s.tolist(), batch.quat.tolist(), batch.h_inertial.tolist()
        truth = [(t, t, q, p, v, theta, spin, names) for t, q, p, v, theta, spin in
                 zip(t_s, quat, positions, h, np.degrees(batch.theta_nut_rad).tolist(), batch.spin_rps.tolist(),
                     strict=True)]
        sensor = [(due, t, q, covariance) for due, t, q, ok in
                  zip(m.publish_s.tolist(), t_s, m.quat.tolist(), m.valid.tolist(), strict=True) if ok]
        return truth, sensor

    # ---- publisher ---------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        context, outbox, clock = self.context, self._outbox, self._sim_clock
        next_clock_wall = time.monotonic() if self._sim_mode else math.inf
        next_diagnostics_s = 0.0
        while not self._stop.is_set() and context.ok():
            with outbox.lock:
                now = time.monotonic()
                wake = min(clock.wall(outbox.next_due_s()), clock.wall(next_diagnostics_s), next_clock_wall)
                if wake > now:
                    outbox.lock.wait(wake - now)
                    continue
                t = clock.now()
                truth, sensor = outbox.pop_due(t)
            for items in (truth, sensor):
                if items:
                    self._delay_max_s = max(self._delay_max_s, now - clock.wall(items[0][0]))
            try:
                if self._pub_clock is not None:
                    self._pub_clock.publish(Clock(clock=self._stamp(t)))
                    next_clock_wall = now + CLOCK_PERIOD_WALL_S
                for _, t_s, quat, covariance in sensor:  # first: the sensor's timing is what it emulates
                    self._pub_attitude.publish(_pose_covariance(self._stamp(t_s), quat, covariance))
                for _, t_s, quat, positions, h, theta_deg, spin_rps, names in truth:
                    if self._publish_truth:
                        stamp = self._stamp(t_s)
                        self._pub_truth.publish(_pose_stamped(stamp, quat))
                        self._pub_state.publish(JointState(header=Header(stamp=stamp), name=names, position=positions))
                        self._pub_momentum.publish(_vector_stamped(stamp, h))
                    self._status = (theta_deg, spin_rps)
                if t >= next_diagnostics_s:
                    self._pub_diagnostics.publish(self._diagnostics(t))
                    self._delay_max_s = 0.0
                    next_diagnostics_s = t + max(DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_MIN_WALL_S * clock.time_scale)
            except (RCLError, InvalidHandle):  # shutdown, or the node destroyed by close() (join timed out)
                if context.ok() and not self._stop.is_set():
                    raise
                break

    def _diagnostics(self, t_s: float) -> DiagnosticArray:
        schedule = self._run.schedule
        segment = phase_at(schedule, t_s)
        released_s = release_time(schedule, t_s)
        theta_deg, spin_rps = self._status
        values = {
            "phase": segment.phase.value,
            "sim_time_s": f"{t_s:.3f}",
            "spin_rps": f"{spin_rps:.4f}",
            "release_stamp": "" if released_s is None else _seconds(self._stamp(released_s)),
            "theta_nut_deg": f"{theta_deg:.4f}",
            "config": self._config.name,
            "time_scale": f"{self._sim_clock.time_scale:g}",
            "stop_reason": segment.reason,
            "publish_delay_max_ms": f"{1e3 * self._delay_max_s:.3f}",
        }
        failed = bool(segment.reason) and segment.reason not in NORMAL_STOPS
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK, name=DIAGNOSTIC_NAME,
            message=segment.phase.value + (f": {segment.reason}" if segment.reason else ""),
            hardware_id=self.get_name(), values=[KeyValue(key=k, value=v) for k, v in values.items()])
        return DiagnosticArray(header=Header(stamp=self._stamp(t_s)), status=[status])

    def _stamp(self, t_s: float) -> Time:
        ns = self._origin_ns + round(t_s * 1e9)
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _timing(settings: NodeSettings) -> Timing:
    return Timing(spin_up_s=settings.spin_up_s, release_delay_s=settings.release_delay_s)


def _joint_names(config: RigConfig) -> list[str]:
    """/rig/truth/state names: main body Euler angles, theta_nut, then each tank's liquid angles."""
    tanks = [f"tank{number}_{axis}" for number, _ in config.numbered_tanks() for axis in ("qx", "qy", "qz")]
    return ["phi", "psi", "lambda", "theta_nut", *tanks]


def _pose_stamped(stamp: Time, q: list[float]) -> PoseStamped:
    msg = PoseStamped(header=Header(stamp=stamp, frame_id=WORLD_FRAME))
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = q
    return msg


def _pose_covariance(stamp: Time, q: list[float], covariance: np.ndarray) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped(header=Header(stamp=stamp, frame_id=WORLD_FRAME))
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = q
    msg.pose.covariance = covariance
    return msg


def _vector_stamped(stamp: Time, v: list[float]) -> Vector3Stamped:
    msg = Vector3Stamped(header=Header(stamp=stamp, frame_id=WORLD_FRAME))
    msg.vector.x, msg.vector.y, msg.vector.z = v
    return msg


def _seconds(stamp: Time) -> str:
    """A ROS time as seconds, a decimal string with nanosecond digits."""
    return f"{stamp.sec}.{stamp.nanosec:09d}"


def main(args: list[str] | None = None) -> int:
    """Console script ``rig_node``: run until SIGINT/SIGTERM (exit 0); invalid configuration: exit 2;
    ``-h``/``--help``: print the parameters and exit 0."""
    argv = sys.argv if args is None else args
    if wants_help(argv):
        settings = NodeSettings()
        print(help_text(NODE_NAME, HELP_SUMMARY, settings.entries() + load_config(settings.preset).entries()), end="")
        return 0
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    configure_dds(log=rclpy.logging.get_logger(NODE_NAME).info)
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        rclpy.init(args=argv)
    except (RCLError, UnknownROSArgsError) as exc:
        print(f"[ERROR] [{NODE_NAME}]: invalid ROS arguments: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    node = executor = None
    try:
        node = RigNode()
        node.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (SpinrigError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        logger.error(f"invalid configuration: {exc}")
        return EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:  # a wait set invalidated by a signal's shutdown (ros2/rclpy#1166)
        if rclpy.ok():
            raise
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not interrupt the shutdown
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.close()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
