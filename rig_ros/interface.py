"""spinrig's ROS 2 wire contract: topic names, message types, QoS, frames, status names and keys,
joint names, time conversions, message builders (CDR bytes) and decoders.

Both nodes, ``spinrig play``, ``spinrig replay`` and the tests' data factory use this module, so
a change of format shows everywhere at once. No rclpy here (:mod:`rig_ros.wire` turns these
specs into rclpy objects): messages are built and decoded with rosbags' Jazzy type store, and the
high-rate topics (one message per frame) in batches with NumPy (:mod:`rig_ros.cdr`, built on
templates that rosbags serialized, so the bytes are the same).

Names: the rig's and the analysis node's topics are relative to the node's namespace
(``rig/attitude`` is ``/rig/attitude`` at the root, ``/lab/rig_a/rig/attitude`` under
``__ns:=/lab/rig_a``). So is the rig's sim clock, ``clock``: ``/clock`` at the root, where rclpy's
use_sim_time nodes read it, and ``/lab/rig_a/clock`` in a namespace, so that two rigs keep two
clocks (a node there follows its rig with the remap :data:`CLOCK_REMAP`). ``/diagnostics`` is
global, per ROS convention, so the rig status carries its node's namespace (key ``namespace``).
Frame ``rig_world`` is inertial (Z up, against gravity; origin at the bearing); attitudes are the
main body's (rig_body) in it.
Quaternions are (w, x, y, z) in every function here. Stamps are integer nanoseconds of ROS time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import IntEnum, StrEnum
from typing import Any, overload

import numpy as np
from rosbags.typesys import Stores, get_typestore

from rig_ros import cdr
from rig_ros.cdr import AttitudeBatch, CdrError, JointStateBatch, Vector3Batch
from rig_sim.errors import SpinrigError

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types


class InterfaceError(SpinrigError):
    """A message type or topic that is not part of spinrig's interface."""


# ---- message and service types ---------------------------------------------------------------

POSE_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"
MESSAGE_TYPES = (POSE_COVARIANCE_STAMPED, POSE_STAMPED, JOINT_STATE, VECTOR3_STAMPED, STRING, DIAGNOSTIC_ARRAY,
                 CLOCK)
"""Every message type spinrig publishes, subscribes, records or plays; nothing else is decoded here
(the attitude-like types spinrig reads from other publishers: :mod:`rig_analysis.recording.attitude_types`)."""
TRIGGER = "std_srvs/srv/Trigger"
SERVICE_TYPES = (TRIGGER,)


# ---- QoS, topics and services ----------------------------------------------------------------


class Reliability(StrEnum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(StrEnum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


class History(StrEnum):
    KEEP_LAST = "keep_last"
    KEEP_ALL = "keep_all"


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile (values named as rosbag2 records them)."""

    reliability: Reliability
    durability: Durability
    depth: int
    """Keep-last depth [messages] (unused with KEEP_ALL)."""
    history: History = History.KEEP_LAST


SENSOR_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 1000)
"""Per-frame topics: reliable, keep last 1000 (10 s at 100 Hz: a subscriber that stalls for a
moment loses nothing); the rig node keeps STALL_S of wall time (:func:`with_frame_qos`)."""
STALL_S = 10.0
"""A reliable frame publisher keeps this much wall time of frames for a receiver that stalls [s]."""
MAX_DEPTH = 100_000
"""... up to this many (10 s of 100 Hz frames at time_scale 100)."""
RECEIVER_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, SENSOR_QOS.depth, History.KEEP_ALL)
"""Requested on the per-frame topics: reliable, keep all. A subscriber holds every frame that
arrived until it takes it and acknowledges none it could not hold, so one that falls behind slows
a keep-all publisher (``spinrig play``) instead of losing frames, and loses from the rig's
keep-last publisher only beyond its 1000 (with keep last 1000 here, a node that fell behind under
load lost frames played at 10x)."""
SENSOR_DATA_QOS = QosSpec(Reliability.BEST_EFFORT, Durability.VOLATILE, 5)
"""rclpy's ``qos_profile_sensor_data`` (best effort, keep last 5): what camera drivers offer; a
frame lost on the link is not resent (a RELIABLE subscriber gets nothing from such a publisher)."""
FRAME_QOS = {"reliable": SENSOR_QOS, "sensor_data": SENSOR_DATA_QOS}
"""The choices of both nodes' ``qos`` parameter: the QoS offered on the per-frame (100 Hz) topics ..."""
FRAME_REQUESTED_QOS = {"reliable": RECEIVER_QOS, "sensor_data": SENSOR_DATA_QOS}
"""... and requested on them."""
LATCHED_QOS = QosSpec(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
"""The configuration: a late subscriber gets the last one."""
DIAGNOSTICS_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 100)
"""10 s of the rig's diagnostics at their highest rate (10 per wall second)."""
CLOCK_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 1)
"""Offered /clock: matches rclpy's best-effort /clock subscription and reliable subscribers."""
CLOCK_SUBSCRIBER_QOS = QosSpec(Reliability.BEST_EFFORT, Durability.VOLATILE, SENSOR_QOS.depth)
"""Requested /clock (to record it): best effort matches any /clock publisher."""
NUTATION_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 100)
FIT_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 10)
SERVICE_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 1000)
"""Requests a service holds until the node takes them, and its replies until they are delivered:
with rclpy's default depth of 10, 104 calls at once got 11 replies."""


@dataclass(frozen=True)
class Topic:
    """A topic of the interface: its name, message type and QoS."""

    name: str
    """Relative to the node's namespace (``rig/attitude``), or global (``/clock``)."""
    type_name: str
    qos: QosSpec
    """Offered by the publishers and requested by the subscribers ..."""
    subscriber_qos: QosSpec | None = None
    """... unless the subscribers request this."""

    def resolve(self, namespace: str = "/") -> str:
        """The absolute name under ``namespace`` (e.g. ``/lab/rig_a``; ``/`` is the root)."""
        return resolve(self.name, namespace)

    @property
    def requested_qos(self) -> QosSpec:
        return self.subscriber_qos or self.qos


ATTITUDE = Topic("rig/attitude", POSE_COVARIANCE_STAMPED, SENSOR_QOS, subscriber_qos=RECEIVER_QOS)
"""The visual sensor's measurement, sent ``sensor.latency_s`` after its exposure (its stamp)."""
TRUTH_ATTITUDE = Topic("rig/truth/attitude", POSE_STAMPED, SENSOR_QOS, subscriber_qos=RECEIVER_QOS)
TRUTH_STATE = Topic("rig/truth/state", JOINT_STATE, SENSOR_QOS, subscriber_qos=RECEIVER_QOS)
"""Positions [rad] named by :func:`joint_names`."""
TRUTH_MOMENTUM = Topic("rig/truth/angular_momentum", VECTOR3_STAMPED, SENSOR_QOS, subscriber_qos=RECEIVER_QOS)
"""System angular momentum in rig_world [N m s]."""
CONFIG = Topic("rig/config", STRING, LATCHED_QOS)
"""The active configuration, TOML."""
DIAGNOSTICS = Topic("/diagnostics", DIAGNOSTIC_ARRAY, DIAGNOSTICS_QOS)
CLOCK_TOPIC = Topic("clock", CLOCK, CLOCK_QOS, subscriber_qos=CLOCK_SUBSCRIBER_QOS)
"""The rig's sim clock (published when time_scale != 1) and ``spinrig play``'s: relative, so
``/clock`` at the root and ``<ns>/clock`` under a namespace."""
TIME_SOURCE_CLOCK = replace(CLOCK_TOPIC, name="/clock")
"""What rclpy's TimeSource of a use_sim_time node reads (a remap of ``/clock`` moves it): the
analysis node records this name, so its MCAP holds the clock its log times follow."""
CLOCK_REMAP = f"{TIME_SOURCE_CLOCK.name}:={CLOCK_TOPIC.name}"
"""``-r /clock:=clock``: a node on sim time follows the clock of the rig in its own namespace
(nothing changes at the root)."""
NUTATION = Topic("analysis/nutation", VECTOR3_STAMPED, NUTATION_QOS)
"""One message per window: x = theta_nut [rad], y = its 1-sigma [rad], z = coning rate [Hz]."""
FIT = Topic("analysis/tnut", DIAGNOSTIC_ARRAY, FIT_QOS)
"""The current T_nut fit, status :data:`FIT_STATUS_NAME`."""

RIG_TOPICS = (ATTITUDE, TRUTH_ATTITUDE, TRUTH_STATE, TRUTH_MOMENTUM, CONFIG)
"""The rig node's topics under its namespace (it also publishes /diagnostics and, when time_scale
!= 1, ``clock``)."""
TRUTH_TOPICS = (TRUTH_ATTITUDE, TRUTH_STATE, TRUTH_MOMENTUM)
"""In the order of :func:`truth_messages`."""
FRAME_TOPICS = (ATTITUDE, *TRUTH_TOPICS)
"""One message per frame (100 Hz): their QoS is the nodes' ``qos`` parameter (:data:`FRAME_QOS`)."""
ANALYSIS_TOPICS = (NUTATION, FIT)
"""The analysis node's outputs under its namespace."""
TOPICS = (*RIG_TOPICS, DIAGNOSTICS, CLOCK_TOPIC, *ANALYSIS_TOPICS)


@dataclass(frozen=True)
class Service:
    name: str
    """``~/`` names are private to the node (``/rig_node/release`` for a node ``rig_node`` at the root)."""
    type_name: str
    qos: QosSpec = SERVICE_QOS


RELEASE = Service("~/release", TRIGGER)
RESET = Service("~/reset", TRIGGER)
RESUME = Service("~/resume", TRIGGER)
"""``spinrig play --start-paused``: start publishing (``/spinrig_play/resume``)."""


def with_frame_qos(topic: Topic, qos: str, frames_per_s: float = 0.0) -> Topic:
    """``topic`` offered with ``FRAME_QOS[qos]`` and requested with ``FRAME_REQUESTED_QOS[qos]``
    if it is one of the :data:`FRAME_TOPICS`; any other topic as it is. ``frames_per_s``: the
    publisher's frames per wall second (sensor rate x time_scale); a reliable one keeps STALL_S of
    them (at least its depth, at most MAX_DEPTH): at 10x, 10 000 frames instead of 1 s of them."""
    if topic not in FRAME_TOPICS:
        return topic
    offered = FRAME_QOS[qos]
    if offered.reliability == Reliability.RELIABLE:
        offered = replace(offered, depth=min(MAX_DEPTH, max(offered.depth, math.ceil(STALL_S * frames_per_s))))
    return replace(topic, qos=offered, subscriber_qos=FRAME_REQUESTED_QOS[qos])


def resolve(name: str, namespace: str = "/") -> str:
    """The absolute name of a relative ``name`` under ``namespace``; absolute names unchanged."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def find_topic(absolute: str, topics: Sequence[Topic] = TOPICS) -> tuple[Topic, str] | None:
    """(topic, namespace) whose resolved name is ``absolute``, or None."""
    for topic in topics:
        if topic.name.startswith("/"):
            if absolute == topic.name:
                return topic, "/"
        elif absolute.endswith("/" + topic.name):
            return topic, absolute[:-len(topic.name) - 1] or "/"
    return None


def namespaces(absolute_names: Iterable[str], topics: Sequence[Topic] = RIG_TOPICS) -> list[str]:
    """The namespaces (sorted) under which any of ``topics`` appears among ``absolute_names``."""
    return sorted({found[1] for name in absolute_names if (found := find_topic(name, topics)) is not None})


# ---- frames, joints and status ---------------------------------------------------------------

WORLD_FRAME = "rig_world"
CAMERA_FRAME = "rig_camera"
"""Frame of the measured attitude when the sensor's camera is turned from rig_world
(``sensor.camera_rotation_deg``)."""
THETA_NUT_JOINT = "theta_nut"
MAIN_BODY_JOINTS = ("phi", "psi", "lambda", THETA_NUT_JOINT)
"""The paper's main-body Euler angles (lambda continuous) and theta_nut (Eq. 17) [rad]."""
LIQUID_AXES = ("qx", "qy", "qz")


def joint_names(tank_numbers: Iterable[int]) -> list[str]:
    """rig/truth/state names: the main body's, then each tank's liquid angles (``tank2_qx`` ...)."""
    return [*MAIN_BODY_JOINTS, *(f"tank{n}_{axis}" for n in tank_numbers for axis in LIQUID_AXES)]


RIG_STATUS_NAME = "rig_sim: rig"
FIT_STATUS_NAME = "rig_analysis: T_nut"
RIG_READY_MARK = "spin-up to"
"""In the rig node's log line once it runs (``rig nominal: spin-up to 2 rps in 5 s, ...``)."""
RIG_STATUS_KEYS = {
    "phase": "spin_up, released or stopped",
    "sim_time_s": "sim time of the report [s]",
    "spin_rps": "spin rate [rev/s]",
    "release_stamp": "ROS time of the release [s] (decimal, nanosecond digits); '' before it",
    "theta_nut_deg": "theta_nut [deg]",
    "config": "the configuration's name",
    "time_scale": "sim seconds per wall second asked for",
    "time_scale_achieved": "sim seconds per wall second since the last report: less than time_scale when the rig "
                           "could not keep up and slowed its clock (the status is then WARN)",
    "stop_reason": "why the run stopped ('' while running)",
    "publish_delay_max_ms": "largest delay of a message past its due time since the last report [ms]",
    "namespace": "the rig node's namespace ('/' at the root)",
}
"""Keys of the rig's status on /diagnostics (every report carries all of them)."""
RELEASE_STAMP_KEY = "release_stamp"
NAMESPACE_KEY = "namespace"
FIT_STATUS_KEYS = {
    "verdict": "converged, not_yet or not_exponential",
    "t_nut_s": "T_nut [s]",
    "interval_lo_s": "confidence interval of T_nut, low end [s]",
    "interval_hi_s": "... high end [s]",
    "confidence": "of the interval (0.95)",
    "c_deg": "fitted theta_nut at the release [deg]",
    "fit_start_s": "fit window start after the release [s]",
    "fit_end_s": "fit window end after the release [s]",
    "t_nut_half_1_s": "T_nut of the window's first half [s]",
    "t_nut_half_2_s": "T_nut of the second half [s]",
    "n_windows": "nutation windows fitted (integer)",
    "chi2_red": "reduced chi-square of the fit",
    "truth_t_nut_s": "truth theta_nut fitted over the same window [s]; '' without truth",
}
"""Keys of the analysis node's fit status (a status without a fit carries none)."""


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


StatusValue = str | int | float | None


@dataclass(frozen=True)
class Status:
    """One diagnostic_msgs/DiagnosticStatus; values are written as numbers (integers as integers,
    floats with every digit: repr) or text, None as ''."""

    name: str
    level: Level
    message: str
    hardware_id: str
    values: Mapping[str, StatusValue]

    def __post_init__(self) -> None:
        expected = {RIG_STATUS_NAME: RIG_STATUS_KEYS, FIT_STATUS_NAME: FIT_STATUS_KEYS}.get(self.name)
        if expected is not None and self.values and set(self.values) != set(expected):
            raise InterfaceError(f"status {self.name!r} has keys {sorted(self.values)}; "
                                 f"the interface's are {sorted(expected)}")


def value_text(value: StatusValue) -> str:
    """A status value as KeyValue text: ints as integers, floats as repr, None as ''."""
    if value is None:
        return ""
    if isinstance(value, bool):
        raise InterfaceError(f"status value {value!r}: booleans are not part of the interface")
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


# ---- time ------------------------------------------------------------------------------------

NS_PER_S = cdr.NS_PER_S


@overload
def ns_from_s(t_s: float) -> int: ...


@overload
def ns_from_s(t_s: np.ndarray) -> np.ndarray: ...


def ns_from_s(t_s: float | np.ndarray) -> int | np.ndarray:
    """Seconds -> integer nanoseconds (rounded to the nearest; arrays give int64 arrays)."""
    if np.ndim(t_s) == 0:
        return round(float(t_s) * 1e9)
    return np.round(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64)


def s_from_ns(ns):
    """Nanoseconds (int or array) -> seconds."""
    return ns * 1e-9


def stamp_from_ns(ns: int) -> tuple[int, int]:
    """Nanoseconds -> builtin_interfaces/Time (sec, nanosec)."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def ns_from_stamp(sec: int, nanosec: int) -> int:
    return sec * NS_PER_S + nanosec


def stamp_text(ns: int) -> str:
    """A ROS time as seconds, a decimal string with nanosecond digits (``40.000000000``)."""
    sec, nanosec = stamp_from_ns(ns)
    return f"{sec}.{nanosec:09d}"


# ---- builders (rosbags) ----------------------------------------------------------------------

POSITION_VARIANCE_M2 = 1.0e6
"""Position block of the attitude covariance: the position is not measured (large variance)."""


def attitude_covariance(variance_rad2: Sequence[float] | np.ndarray) -> np.ndarray:
    """(36,) row-major 6x6 covariance of rig/attitude: position (not measured), then the rotation
    about world X, Y, Z [rad^2]."""
    return np.diag([POSITION_VARIANCE_M2] * 3 + [float(v) for v in variance_rad2]).ravel()


def _serialize(msg: Any, type_name: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, type_name))


def _time(ns: int) -> Any:
    sec, nanosec = stamp_from_ns(ns)
    return _T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return _T["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame_id)


def _pose(q: Sequence[float]) -> Any:
    w, x, y, z = (float(v) for v in q)
    return _T["geometry_msgs/msg/Pose"](position=_T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                        orientation=_T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))


def pose_covariance_message(stamp_ns: int, q: Sequence[float], covariance: Sequence[float] | np.ndarray,
                            frame_id: str = WORLD_FRAME) -> bytes:
    """PoseWithCovarianceStamped: orientation q (w, x, y, z), position 0, covariance (36,)."""
    pose = _T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(q), covariance=np.asarray(covariance, dtype=float))
    msg = _T[POSE_COVARIANCE_STAMPED](header=_header(stamp_ns, frame_id), pose=pose)
    return _serialize(msg, POSE_COVARIANCE_STAMPED)


def pose_message(stamp_ns: int, q: Sequence[float]) -> bytes:
    """PoseStamped: orientation q (w, x, y, z), position 0."""
    return _serialize(_T[POSE_STAMPED](header=_header(stamp_ns, WORLD_FRAME), pose=_pose(q)), POSE_STAMPED)


def vector3_message(stamp_ns: int, v: Sequence[float]) -> bytes:
    """Vector3Stamped in rig_world."""
    x, y, z = (float(c) for c in v)
    vector = _T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)
    msg = _T[VECTOR3_STAMPED](header=_header(stamp_ns, WORLD_FRAME), vector=vector)
    return _serialize(msg, VECTOR3_STAMPED)


def joint_state_message(stamp_ns: int, names: Sequence[str], position: Sequence[float] | np.ndarray) -> bytes:
    """JointState: positions only (no velocity, no effort), no frame."""
    empty = np.empty(0)
    msg = _T[JOINT_STATE](header=_header(stamp_ns, ""), name=list(names), position=np.asarray(position, dtype=float),
                          velocity=empty, effort=empty)
    return _serialize(msg, JOINT_STATE)


def nutation_message(stamp_ns: int, theta_rad: float, sigma_rad: float, coning_hz: float) -> bytes:
    """One analysis/nutation window (stamped at its centre)."""
    return vector3_message(stamp_ns, (theta_rad, sigma_rad, coning_hz))


def string_message(text: str) -> bytes:
    return _serialize(_T[STRING](data=text), STRING)


def clock_message(ns: int) -> bytes:
    return _serialize(_T[CLOCK](clock=_time(ns)), CLOCK)


def diagnostics_message(stamp_ns: int, statuses: Sequence[Status]) -> bytes:
    key_value = _T["diagnostic_msgs/msg/KeyValue"]
    status: list[Any] = [_T["diagnostic_msgs/msg/DiagnosticStatus"](  # rosbags: list[Msg], invariant
        level=int(s.level), name=s.name, message=s.message, hardware_id=s.hardware_id,
        values=[key_value(key=k, value=value_text(v)) for k, v in s.values.items()]) for s in statuses]
    return _serialize(_T[DIAGNOSTIC_ARRAY](header=_header(stamp_ns, ""), status=status), DIAGNOSTIC_ARRAY)


# ---- batch builders (NumPy, on rosbags' templates) -------------------------------------------

_IDENTITY = (1.0, 0.0, 0.0, 0.0)


def pose_covariance_messages(stamp_ns: np.ndarray, quaternion: np.ndarray, covariance: Sequence[float] | np.ndarray,
                             frame_id: str = WORLD_FRAME) -> list[bytes]:
    """:func:`pose_covariance_message` of each stamp [ns] and row of ``quaternion`` (N, 4), one covariance."""
    template = pose_covariance_message(0, _IDENTITY, np.zeros(36), frame_id)
    return cdr.encode_pose_covariance(template, stamp_ns, quaternion, np.asarray(covariance, dtype=float))


def pose_messages(stamp_ns: np.ndarray, quaternion: np.ndarray) -> list[bytes]:
    """:func:`pose_message` of each stamp [ns] and row of ``quaternion`` (N, 4)."""
    return cdr.encode_pose(pose_message(0, _IDENTITY), stamp_ns, quaternion)


def vector3_messages(stamp_ns: np.ndarray, vector: np.ndarray) -> list[bytes]:
    """:func:`vector3_message` of each stamp [ns] and row of ``vector`` (N, 3)."""
    return cdr.encode_vector3_stamped(vector3_message(0, (0.0, 0.0, 0.0)), stamp_ns, vector)


def joint_state_messages(stamp_ns: np.ndarray, names: Sequence[str], position: np.ndarray) -> list[bytes]:
    """:func:`joint_state_message` of each stamp [ns] and row of ``position`` (N, len(names))."""
    return cdr.encode_joint_states(joint_state_message(0, names, np.zeros(len(names))), stamp_ns, position)


def truth_messages(stamp_ns: np.ndarray, quaternion: np.ndarray, names: Sequence[str], position: np.ndarray,
                   momentum: np.ndarray) -> list[tuple[bytes, bytes, bytes]]:
    """Per frame, the messages of :data:`TRUTH_TOPICS`: attitude (w, x, y, z), joint positions
    [rad] and angular momentum [N m s]."""
    return list(zip(pose_messages(stamp_ns, quaternion), joint_state_messages(stamp_ns, names, position),
                    vector3_messages(stamp_ns, momentum), strict=True))


# ---- decoders --------------------------------------------------------------------------------


def decode(data: bytes, type_name: str) -> Any:
    """One message of the interface's types, decoded by rosbags (fields as in ROS; quaternions
    x, y, z, w). Raises InterfaceError for other types, CdrError for bytes that are not one."""
    if type_name not in MESSAGE_TYPES:
        raise InterfaceError(f"{type_name!r} is not one of spinrig's message types ({', '.join(MESSAGE_TYPES)})")
    try:
        return TYPESTORE.deserialize_cdr(data, type_name)
    except Exception as exc:
        raise CdrError(f"not a {type_name}: {type(exc).__name__}: {exc}") from None


def decode_string(data: bytes) -> str:
    return decode(data, STRING).data


def decode_status_values(data: bytes, name: str, namespace: str | None = None) -> dict[str, str] | None:
    """Key/values of the first status called ``name`` in a DiagnosticArray, or None; with
    ``namespace``, of the first whose ``namespace`` value is that (a status without one: the root)."""
    for status in decode(data, DIAGNOSTIC_ARRAY).status:
        values = {kv.key: kv.value for kv in status.values}
        if status.name == name and (namespace is None or values.get(NAMESPACE_KEY, "/") == namespace):
            return values
    return None


def decode_attitude(blobs: Sequence[bytes]) -> AttitudeBatch:
    """rig/attitude messages, batch-decoded (stamps [ns], quaternions (w, x, y, z)); CdrError on bad bytes."""
    return cdr.decode_pose_covariance(blobs)


def decode_truth_state(blobs: Sequence[bytes]) -> JointStateBatch:
    """rig/truth/state messages sharing one list of names, batch-decoded; CdrError on bad bytes."""
    return cdr.decode_joint_states(blobs)


def decode_momentum(blobs: Sequence[bytes]) -> Vector3Batch:
    """rig/truth/angular_momentum messages, batch-decoded [N m s]; CdrError on bad bytes."""
    return cdr.decode_vector3_stamped(blobs)
