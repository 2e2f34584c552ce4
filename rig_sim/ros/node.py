"""``rig_node``: the gas-bearing rig on ROS 2, seen through its visual sensor.

A thin adapter around :class:`rig_sim.emulator.phases.RigRun`, with four threads:

- the executor (main thread): the services ``~/release`` and ``~/reset`` and parameter changes;
- the physics worker: produces frames (truth and sensor samples) in sim-time chunks ahead of the
  clock (``LEAD_WALL_S``) and queues them;
  and builds their messages (CDR bytes, :mod:`rig_ros.interface`);
- the publisher: sleeps until the next frame falls due and publishes its messages, with
  ``/clock`` and ``/diagnostics``. Nothing is integrated there. When it (or the physics) cannot
  keep up with time_scale, the sim clock slows down rather than let the frames pile up
  (:mod:`rig_sim.ros.sim_clock`): the node says so once and reports the time scale achieved;
- the kernel loader: loads the compiled kernels from Numba's cache (or compiles them, on a first
  start after an install) while the spin-up is already published; a release waits for it.

SIGINT, SIGTERM and SIGHUP only set a flag (:mod:`rig_ros.process`), which the executor's
loop checks every ``POLL_S``; then the threads are joined and the node destroyed (``main``).

Topics (names, types, QoS and frames: :mod:`rig_ros.interface`; relative to the node's namespace):
``rig/attitude`` (the measurement, sent latency_s after its exposure), ``rig/truth/attitude``,
``rig/truth/state`` (phi, psi, lambda, theta_nut, each tank's q_x, q_y, q_z [rad]),
``rig/truth/angular_momentum`` [N m s], ``rig/config`` (TOML, latched), ``/diagnostics``,
``clock`` (``/clock`` at the root). Stamps are exposure times (the attitude's plus the sensor's
``stamp_jitter_s``): sim time from 0 at node start when time_scale != 1 (the node then publishes
its clock), else the node's clock at start plus sim time.
"""

from __future__ import annotations

import dataclasses
import gc
import heapq
import math
import operator
import sys
import threading
import time
from collections import deque

import numpy as np
import rclpy
import rclpy.logging
import rclpy.utilities
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidHandle, InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from rig_ros import interface, wire
from rig_ros.dds import configure_dds
from rig_ros.interface import Level, Status, ns_from_s
from rig_ros.parameters import NodeParameters, help_text, wants_help
from rig_ros.process import POLL_S, Shutdown, clean_shm_requested, remove_dead_segments
from rig_sim.emulator.phases import (
    NORMAL_STOPS,
    FrameBatch,
    Kernels,
    PhaseError,
    RigRun,
    RigSetup,
    Timing,
    phase_at,
    release_time,
)
from rig_sim.errors import ConfigError, SpinrigError
from rig_sim.identification_file import apply_identification
from rig_sim.presets import load_config
from rig_sim.ros.settings import NodeSettings
from rig_sim.ros.sim_clock import SimClock

try:
    from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
except ImportError:  # other rclpy builds
    RCLError = UnknownROSArgsError = RuntimeError

NODE_NAME = "rig_node"
EXIT_CONFIG = 2
"""Exit code of an invalid configuration (as the spinrig CLI)."""
HELP_SUMMARY = ("The gas-bearing spin rig on ROS 2 (spin-up, release, nutation), seen through its visual attitude "
                "sensor.\nIts own parameters come first, then every configuration key (tankN: one set per tank of "
                "the configuration; the nominal preset's values shown). Parameters: docs/parameters.md.")

LEAD_WALL_S = 0.5
"""Frames are produced this much wall time ahead of the clock [s]."""
QUIET_GAP_WALL_S = 0.003
"""The worker computes a chunk (about 2 ms at 100 Hz) when no message falls due sooner than this
[s, wall], so that the computation does not delay a publication; it does not wait for such a gap
when frames are closer than two gaps, or when only half its lead is left."""
AFTER_PUBLISH_S = 0.0005
"""... otherwise it waits until this long after the next publication [s, wall]."""
CLOCK_PERIOD_WALL_S = 0.01
"""The publisher wakes at least this often [s, wall]: it publishes /clock (when time_scale != 1;
also with every batch of messages) and tells the sim clock what it has not sent yet
(:meth:`SimClock.keep_up_with`: the clock waits for a publisher or physics that falls behind)."""
BATCH_MAX = 100
"""Frames of each queue published per round of the publisher at most: a publisher that has fallen
behind sends /clock and /diagnostics between batches of a few ms, not after seconds of backlog."""
DIAGNOSTICS_PERIOD_S = 1.0
"""/diagnostics period [s, sim time] ..."""
DIAGNOSTICS_MIN_WALL_S = 0.1
"""... but at most 10 per wall second at high time_scale."""
SWITCH_INTERVAL_S = 5e-4
"""Python's thread switch interval: the publisher waits at most this long for the GIL while the
physics worker runs (the default 5 ms would dominate the publish jitter)."""
JOIN_TIMEOUT_S = 2.0
"""Longest wait for each thread at shutdown [s]; a chunk takes a few ms, so only a hung thread
(a daemon) is left behind, and the process exits anyway."""
EXECUTOR_SHUTDOWN_S = 1.0
WAIT_REASON = "Numba is compiling them (first start after an install; later starts load them from its cache)"
BEHIND_WARNING = ("this machine cannot publish at time_scale {scale:g}: the sim clock now runs slower, so that no "
                  "message waits more than {lag:g} s of wall time (the time scale achieved is in /diagnostics, "
                  "time_scale_achieved; a lower time_scale or sensor.rate_hz, or publish_truth:=false, keeps up)")


class Outbox:
    """Messages waiting for their due time (sim seconds), in two queues ordered by due time:
    truth (due at exposure) and measurements (due at exposure + latency; a reset may lower the
    latency, so not always in exposure order). Items are tuples (due_s, exposure_s, ...) with the
    messages' CDR bytes (see ``RigNode._items``); use under ``lock``."""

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

    def pop_due(self, t_s: float, limit: int = sys.maxsize) -> tuple[list, list]:
        """(truth items, measurement items) due at t_s, at most ``limit`` of each (the oldest)."""
        due = ([], [])
        for queue, items in zip((self.truth, self.sensor), due, strict=True):
            while queue and queue[0][0] <= t_s and len(items) < limit:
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
        base = load_config(settings.source)
        if settings.identification_file is not None:
            base = apply_identification(base, settings.identification_file, settings.identification_model or None)
        config = parameters.config(base)
        parameters.refuse_undeclared()
        self._publish_truth = settings.publish_truth
        self._config = self._pending_config = config
        self._pending_settings = settings
        self._config_keys = frozenset(entry.key for entry in config.entries())
        self._setting_keys = frozenset(entry.key for entry in settings.entries())
        self._kernels = Kernels(ready=False)
        self._run = RigRun(RigSetup.build(config), _timing(settings), kernels=self._kernels)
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

        frames_per_s = self._config.sensor.rate_hz * self._sim_clock.time_scale
        self._pub_attitude = wire.create_publisher(
            self, interface.with_frame_qos(interface.ATTITUDE, settings.qos, frames_per_s))
        self._pub_truth = [wire.create_publisher(self, interface.with_frame_qos(topic, settings.qos, frames_per_s))
                           for topic in interface.TRUTH_TOPICS if self._publish_truth]
        self._pub_config = wire.create_publisher(self, interface.CONFIG)
        self._pub_diagnostics = wire.create_publisher(self, interface.DIAGNOSTICS)
        self._pub_clock = wire.create_publisher(self, interface.CLOCK_TOPIC) if self._sim_mode else None
        wire.create_service(self, interface.RELEASE, self._on_release)
        wire.create_service(self, interface.RESET, self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._threads = [threading.Thread(target=self._produce_loop, name="rig-physics", daemon=True),
                         threading.Thread(target=self._publish_loop, name="rig-publish", daemon=True)]
        self._loader = threading.Thread(target=self._load_kernels, name="rig-kernels", daemon=True)
        """Not joined by ``close()``: a compilation cannot be interrupted, and it holds no ROS resource."""
        self._waiting_logged_s: float | None = None

    def start(self) -> None:
        """Load the compiled kernels (from Numba's cache; if they must be compiled, go on while the
        loader does so); then sim time 0 is now: publish the configuration, produce and publish."""
        self._loader.start()
        self._kernels.wait_unless_compiling()  # a warm start runs as before: kernels ready at t = 0
        gc.freeze()  # what start-up built lives on: keep it out of the collector's passes (shorter pauses)
        self._sim_clock.start()
        if self._pub_clock is not None:  # before the configuration: a sim-time subscriber has a time for it
            self._pub_clock.publish(interface.clock_message(max(1, self._stamp_ns(self._sim_clock.now()))))
        else:
            self._origin_ns = self.get_clock().now().nanoseconds
        self._pub_config.publish(interface.string_message(self._config.to_toml()))
        for thread in self._threads:
            thread.start()
        timing = self._run.timing
        auto = timing.release_delay_s >= 0
        release = f"release after {timing.release_delay_s:g} s" if auto else "release on ~/release"
        config = self._config
        self.get_logger().info(f"rig {config.name}: {interface.RIG_READY_MARK} {config.run.spin_rps:g} rps in "
                               f"{timing.spin_up_s:g} s, {release}, sensor at {config.sensor.rate_hz:g} Hz, "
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
                released = self._run.release(t)
            except PhaseError as exc:
                response.success, response.message = False, str(exc)
                return response
            if released:
                self._outbox.truncate_after(t)
        self._wake.set()
        response.success = True
        response.message = (f"released at t = {t:.3f} s (sim time)" if released else
                            f"release at t = {t:.3f} s (sim time) waits for the compiled kernels: {WAIT_REASON}")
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
            self._pub_config.publish(interface.string_message(config.to_toml()))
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
                    self._log_waiting_release()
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

    def _log_waiting_release(self) -> None:
        """One warning per release that waits for the compiled kernels (caller holds the run lock)."""
        due_s = self._run.waiting_release_s
        if due_s is not None and due_s != self._waiting_logged_s:
            self._waiting_logged_s = due_s
            self.get_logger().warning(f"the release due at t = {due_s:.3f} s (sim time) waits for the compiled "
                                      f"kernels: {WAIT_REASON}")

    def _load_kernels(self) -> None:
        """Loader thread: the compiled kernels, then wake the worker (a release may be waiting)."""
        try:
            result = self._kernels.load()
        except Exception as exc:
            with self._run_lock:
                self._run.stop(f"internal error: loading the compiled kernels: {type(exc).__name__}: {exc}")
            self.get_logger().error(f"rig stopped: loading the compiled kernels failed: {type(exc).__name__}: {exc}")
            return
        if result.compiled and not self._stop.is_set():
            self.get_logger().info(str(result))
        self._wake.set()

    def _enqueue(self, batch: FrameBatch) -> None:
        """Queue the frames of a batch for publication (caller holds the run lock)."""
        truth, sensor = self._items(batch)
        with self._outbox.lock:
            self._outbox.add(truth, sensor)
            self._outbox.lock.notify()

    def _items(self, batch: FrameBatch) -> tuple[list, list]:
        """Outbox items with their messages built here, in batches (a few bytes objects per
        frame: few live objects, so short garbage-collector pauses): truth (t, t, messages of
        the truth topics (none with publish_truth off), theta_deg, spin_rps) and measurements
        (publish time, t, attitude message)."""
        if not len(batch):
            return [], []
        m = batch.measurements
        stamp_ns = self._origin_ns + ns_from_s(batch.t_s)
        if self._publish_truth:
            names = interface.joint_names(number for number, _ in self._run.setup.config.numbered_tanks())
            positions = np.column_stack([batch.main_euler_rad, batch.theta_nut_rad,
                                         batch.liquid_euler_rad.reshape(len(batch), -1)])
            messages = interface.truth_messages(stamp_ns, batch.quat, names, positions, batch.h_inertial)
        else:
            messages = [()] * len(batch)
        t_s = batch.t_s.tolist()
        truth = [(t, t, msgs, theta, spin) for t, msgs, theta, spin in
                 zip(t_s, messages, np.degrees(batch.theta_nut_rad).tolist(), batch.spin_rps.tolist(), strict=True)]
        valid = m.valid
        covariance = interface.attitude_covariance(self._run.sensor.variance_rad2)
        frame_id = interface.WORLD_FRAME if self._run.sensor.camera_aligned else interface.CAMERA_FRAME
        attitude = interface.pose_covariance_messages(self._origin_ns + ns_from_s(m.stamp_s[valid]), m.quat[valid],
                                                      covariance, frame_id)
        sensor = list(zip(m.publish_s[valid].tolist(), batch.t_s[valid].tolist(), attitude, strict=True))
        return truth, sensor

    # ---- publisher ---------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        context, outbox, clock = self.context, self._outbox, self._sim_clock
        next_clock_wall = time.monotonic()
        next_diagnostics_s = 0.0
        behind_logged = False
        while not self._stop.is_set() and context.ok():
            with outbox.lock:
                # the oldest message not sent yet, or frame not produced: the clock waits for it
                clock.keep_up_with(min(outbox.next_due_s(), self._run.next_frame_s))
                now = time.monotonic()
                wake = min(clock.wall(outbox.next_due_s()), clock.wall(next_diagnostics_s), next_clock_wall)
                if wake > now:
                    outbox.lock.wait(wake - now)
                    continue
                t = clock.now()
                if clock.slowed and not behind_logged:
                    behind_logged = True
                    self.get_logger().warning(BEHIND_WARNING.format(scale=clock.time_scale,
                                                                    lag=clock.max_lag_s / clock.time_scale))
                truth, sensor = outbox.pop_due(t, BATCH_MAX)
            for items in (truth, sensor):
                if items:
                    self._delay_max_s = max(self._delay_max_s, now - clock.wall(items[0][0]))
            try:
                if self._pub_clock is not None:
                    self._pub_clock.publish(interface.clock_message(self._stamp_ns(t)))
                next_clock_wall = now + CLOCK_PERIOD_WALL_S
                for _, _, data in sensor:  # first: the sensor's timing is what it emulates
                    self._pub_attitude.publish(data)
                for _, _, messages, theta_deg, spin_rps in truth:
                    for publisher, data in zip(self._pub_truth, messages, strict=True):
                        publisher.publish(data)
                    self._status = (theta_deg, spin_rps)
                if t >= next_diagnostics_s:
                    self._pub_diagnostics.publish(self._diagnostics(t))
                    self._delay_max_s = 0.0
                    next_diagnostics_s = t + max(DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_MIN_WALL_S * clock.time_scale)
            except (RCLError, InvalidHandle):  # shutdown, or the node destroyed by close() (join timed out)
                if context.ok() and not self._stop.is_set():
                    raise
                break

    def _diagnostics(self, t_s: float) -> bytes:
        schedule = self._run.schedule
        segment = phase_at(schedule, t_s)
        released_s = release_time(schedule, t_s)
        theta_deg, spin_rps = self._status
        achieved = self._sim_clock.achieved_scale()
        values = {
            "phase": segment.phase.value,
            "sim_time_s": f"{t_s:.3f}",
            "spin_rps": f"{spin_rps:.4f}",
            "release_stamp": "" if released_s is None else interface.stamp_text(self._stamp_ns(released_s)),
            "theta_nut_deg": f"{theta_deg:.4f}",
            "config": self._config.name,
            "time_scale": f"{self._sim_clock.time_scale:g}",
            "time_scale_achieved": f"{achieved:.4g}",
            "stop_reason": segment.reason,
            "publish_delay_max_ms": f"{1e3 * self._delay_max_s:.3f}",
            "namespace": self.get_namespace(),
        }
        failed = bool(segment.reason) and segment.reason not in NORMAL_STOPS
        slowed = achieved < self._sim_clock.time_scale
        level = Level.ERROR if failed else Level.WARN if slowed else Level.OK
        message = segment.phase.value + (f": {segment.reason}" if segment.reason else "")
        if slowed:
            message += f" (slowed to time_scale {achieved:.4g}: this machine cannot keep up)"
        status = Status(name=interface.RIG_STATUS_NAME, level=level, message=message,
                        hardware_id=self.get_name(), values=values)
        return interface.diagnostics_message(self._stamp_ns(t_s), [status])

    def _stamp_ns(self, t_s: float) -> int:
        """ROS time [ns] of sim time t_s."""
        return self._origin_ns + ns_from_s(t_s)


def _timing(settings: NodeSettings) -> Timing:
    return Timing(spin_up_s=settings.spin_up_s, release_delay_s=settings.release_delay_s)


def main(args: list[str] | None = None, shutdown: Shutdown | None = None) -> int:
    """Console script ``rig_node``: run until SIGINT, SIGTERM or SIGHUP (exit 0); invalid
    configuration: exit 2; ``-h``/``--help``: print the parameters and exit 0. ``shutdown``: the
    signals' owner if the caller took them already (:func:`rig_sim.ros.rig_node`), else one is
    installed here. A signal at any moment, start-up included, ends the run the same way: the
    executor stops, the worker and publisher threads are joined, then the node is destroyed."""
    argv = sys.argv if args is None else args
    shutdown = shutdown or Shutdown.install()
    if wants_help(argv):
        settings = NodeSettings()
        print(help_text(NODE_NAME, HELP_SUMMARY, settings.entries() + load_config(settings.preset).entries()), end="")
        return 0
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    configure_dds(log=rclpy.logging.get_logger(NODE_NAME).info)
    logger = rclpy.logging.get_logger(NODE_NAME)
    if clean_shm_requested():
        remove_dead_segments(log=logger.info)
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except (RCLError, UnknownROSArgsError) as exc:
        print(f"[ERROR] [{NODE_NAME}]: invalid ROS arguments: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_CONFIG
    node = executor = None
    try:
        node = RigNode()
        if not shutdown.requested:
            node.start()
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while not shutdown.requested and rclpy.utilities.ok():
                executor.spin_once(timeout_sec=POLL_S)
    except (SpinrigError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        logger.error(f"invalid configuration: {exc}")
        return EXIT_CONFIG
    finally:
        shutdown.ignore_from_now()  # stopping: a further signal, to the exit, cannot cut it short
        if executor is not None:
            executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
        if node is not None:
            node.close()
        rclpy.utilities.try_shutdown()
    if shutdown.requested:
        logger.info(f"{shutdown.name}: stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
