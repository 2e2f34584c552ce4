"""Offline analysis of any recording of a rig's attitude, with no ROS graph running (``spinrig replay``).

The recording is opened by what it is (:mod:`rig_analysis.recording.sources`: a rosbag2 bag
directory, MCAP, sqlite3, a CSV/TSV table). A bag's messages go through the same
:class:`AnalysisSession` as in the live node, in log-time order: configuration and diagnostics as
they come, the high-rate topics in batches of ``BATCH_S`` of log time (the live node batches on a
wall-clock timer), so the fit equals the node's on the same data. The attitude topic is the rig's
(``rig/attitude`` under the rig's namespace), or the one attitude-like topic, or the one named
(``--topic``); :class:`Batcher` decodes it by its type (:mod:`rig_analysis.recording.attitude_types`; the rig's
other topics with the interface's types, :mod:`rig_ros.interface`), never with a type named in the
file. A table's samples go into the session directly.
"""

from __future__ import annotations

import heapq
import math
import tomllib
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from rig_analysis.nutation import NutationSample
from rig_analysis.outputs import atomic_output
from rig_analysis.recording import attitude_types
from rig_analysis.recording.mcap_metadata import CLOCK_METADATA, SPINRIG_METADATA
from rig_analysis.recording.records import Recording, RecordingError
from rig_analysis.recording.sources import choose_attitude_topic, open_source
from rig_analysis.recording.table import Table, TableFormat
from rig_analysis.session import AnalysisSession, AnalysisSummary, InputKind, ReleaseTime
from rig_analysis.text import dropped_counts
from rig_analysis.tnut import MIN_WINDOWS, TnutEstimate
from rig_ros import interface
from rig_ros.interface import (
    CONFIG,
    DIAGNOSTICS,
    FIT,
    SENSOR_QOS,
    TRUTH_MOMENTUM,
    TRUTH_STATE,
    CdrError,
    Topic,
    s_from_ns,
)
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.presets import physical_differences

BATCH_S = 1.0
"""Log time covered by one batch of high-rate messages [s]."""
LOSS_MARGIN = 0.005
"""Missing frames beyond the sensor's dropout rate plus this fraction mean messages were lost."""
RIG_TOPICS = (CONFIG, DIAGNOSTICS, TRUTH_STATE, TRUTH_MOMENTUM)
"""The rig's topics fed into the session besides the attitude."""
NOT_COMPARED = ("friction.cstar_a", "friction.cstar_s", "run.spin_rps")
"""Keys a rig configuration given for a recording may differ in from the recorded one: the liquid
friction (what a calibration finds) and the spin rate (the recorded one is the test's)."""


class ReplayError(SpinrigError):
    """A recording that cannot be analysed (unreadable, no attitude, an ambiguous choice)."""


@dataclass(frozen=True)
class InputOptions:
    """How to read a recording's attitude (every field optional)."""

    topic: str | None = None
    """The attitude topic (``--topic``); default: the rig's, else the one attitude-like topic."""
    child_frame: str | None = None
    """The child frame of transforms (``--child-frame``); default: the only one."""
    table: TableFormat = field(default_factory=TableFormat)
    """Columns, units and delimiter of a CSV/TSV table."""
    rig: RigConfig | None = None
    """The rig's configuration for data without /rig/config (a rates-only IMU needs its inertia)."""
    release_time: ReleaseTime | None = None
    """The release (``--release-time``); default: the rig's diagnostics, else detected in the
    attitude, else unknown."""


@dataclass(frozen=True)
class InputSource:
    """Where the attitude of an analysis came from."""

    container: str
    """``MCAP``, ``sqlite3``, ``rosbag2 directory (mcap, 2 files)``, ``CSV table (quaternion)`` ..."""
    topic: str | None
    """None for a table."""
    type_name: str | None
    child_frame: str | None
    kind: InputKind
    columns: dict[str, str] | None = None
    """Role -> column of a table."""

    def describe(self) -> str:
        """``/vicon/rig/pose (geometry_msgs/msg/PoseStamped) in a rosbag2 directory (...)``."""
        if self.topic is None:
            return self.container  # a table's container says what its columns hold
        what = " body rates" if self.kind == InputKind.RATES else ""
        child = f" child frame {self.child_frame}" if self.child_frame else ""
        return f"{self.topic} ({self.type_name}{child}){what} in {self.container}"

    def to_dict(self) -> dict[str, Any]:
        return {"container": self.container, "topic": self.topic, "type": self.type_name,
                "child_frame": self.child_frame, "kind": self.kind, "columns": self.columns}


@dataclass(frozen=True)
class ReplayResult:
    """The analysis of one recording."""

    path: Path
    fit: TnutEstimate | None
    config: RigConfig | None
    """The rig's configuration: recorded (/rig/config), else the one given, else None."""
    summary: AnalysisSummary
    recorded_fit: dict[str, str] | None
    """The last fit the live node published into the recording (``/analysis/tnut``), if any."""
    warnings: list[str]
    source: InputSource | None = None
    config_recorded: bool = False
    """``config`` came from the recording."""
    release: str = ""
    """Where the release came from (AnalysisSession.release_source: ``given``, ``rig diagnostics``
    or ``detected``), or '' (unknown: the fit's t = 0 is the first sample)."""
    windows: tuple[NutationSample, ...] = field(default=(), repr=False)
    """The window estimates of theta_nut since the release in use (or the first sample)."""
    fit_origin_s: float | None = None
    """The fit's t = 0 (stamp time base) [s]: the release, else the first sample."""

    @property
    def no_fit_reason(self) -> str:
        """Why there is no T_nut fit ('' if there is one)."""
        if self.fit is not None:
            return ""
        return (f"no T_nut fit: {self.summary.n_windows} nutation windows in {self.summary.inputs.attitude} attitude "
                f"samples of {self.path.name}, too few (a fit needs {MIN_WINDOWS} after the release and its first "
                "transient: a longer recording of the spinning, nutating rig)")

    def to_dict(self) -> dict[str, Any]:
        """The analysis as JSON-ready values (``spinrig replay --json`` adds the .rrd written):
        the summary's keys (AnalysisSummary.to_dict), ``recording``, ``input``, ``release``
        (None if unknown), ``recorded_fit`` and ``warnings``."""
        return {**self.summary.to_dict(), "recording": str(self.path),
                "input": self.source.to_dict() if self.source else None, "release": self.release or None,
                "recorded_fit": self.recorded_fit, "warnings": self.warnings}


class Batcher:
    """High-rate messages held until the next batch, then fed in the live node's order. Only the
    rig status of the rig node in ``namespace`` is taken from /diagnostics. The attitude topic
    (default the rig's) is decoded by its type: orientations, or the body rates of an IMU that
    gives none (decided by its first sample); transforms of ``child_frame`` only, if given."""

    def __init__(self, session: AnalysisSession, namespace: str = "/", attitude: Topic = interface.ATTITUDE,
                 child_frame: str | None = None) -> None:
        self.session = session
        self.namespace = namespace
        self.attitude = attitude
        self.child_frame = child_frame
        self.rates: bool | None = None
        """The attitude topic carries body rates (None until its first sample)."""
        self.pending: dict[str, list[bytes]] = {attitude.name: [], TRUTH_STATE.name: [], TRUTH_MOMENTUM.name: []}
        """By topic name (a str: hashed once, this runs for every message)."""

    def flush(self) -> list:
        """Feed what is pending; returns the new nutation windows."""
        pending, self.pending = self.pending, {k: [] for k in self.pending}
        session = self.session
        session.on_truth_state(pending[TRUTH_STATE.name])
        momentum_blobs = pending[TRUTH_MOMENTUM.name]
        if momentum_blobs and session.rerun is not None:
            try:
                momentum = interface.decode_momentum(momentum_blobs)
            except CdrError:
                session.counts.undecodable += len(momentum_blobs)
            else:
                session.on_truth_momentum(s_from_ns(momentum.stamp_ns), momentum.vector)
        return self._attitude(pending[self.attitude.name])

    def _attitude(self, blobs: list[bytes]) -> list:
        if not blobs:
            return []
        batch, undecodable = attitude_types.decode(self.attitude.type_name, blobs)
        self.session.counts.undecodable += undecodable
        if self.child_frame is not None and batch.child_frame is not None:
            batch = batch.take(batch.child_frame == self.child_frame)
        if not len(batch):
            return []
        if self.rates is None:
            self.rates = batch.orientation_known is not None and not bool(batch.orientation_known[0])
        t = s_from_ns(batch.stamp_ns)
        if self.rates:
            assert batch.angular_velocity is not None, "a message type without orientation gives rates"
            return self.session.on_body_rates(t, batch.angular_velocity, batch.frame_id)
        return self.session.on_attitude(t, batch.quaternion, batch.frame_id)

    def on_message(self, topic: Topic, data: bytes) -> None:
        """Low-rate topics go to the session at once, high-rate ones wait for the batch."""
        pending = self.pending.get(topic.name)
        if pending is not None:
            pending.append(data)
            return
        try:
            if topic.name == CONFIG.name:
                self.session.on_config(interface.decode_string(data))
            elif topic.name == DIAGNOSTICS.name:
                values = interface.decode_status_values(data, interface.RIG_STATUS_NAME, self.namespace)
                if values:
                    self.session.on_rig_status(values)
        except CdrError:
            self.session.counts.undecodable += 1


def rig_namespace(recording: Recording, topic: str | None = None) -> str:
    """The namespace of the rig whose topics the recording holds ('/' at the root; '/' if none):
    that of ``topic`` if it is a rig's attitude topic. Raises ReplayError if it holds the topics of
    rigs in more than one namespace and ``topic`` does not say which."""
    if topic is not None and (found := interface.find_topic(topic, (interface.ATTITUDE,))) is not None:
        return found[1]
    namespaces = interface.namespaces(recording.topic_types)
    if len(namespaces) > 1:
        raise ReplayError(f"{recording.path} holds the topics of {len(namespaces)} rigs, in the namespaces "
                          f"{', '.join(namespaces)}; spinrig replay analyses one rig per recording: choose its "
                          "attitude topic with --topic")
    return namespaces[0] if namespaces else "/"


def replay_into(recording: Recording, session: AnalysisSession, attitude: Topic | None = None,
                child_frame: str | None = None) -> dict[str, str] | None:
    """Feed a recording into a session (the attitude from ``attitude``, default the rig's);
    returns the last fit the live node recorded."""
    namespace = rig_namespace(recording, attitude.name if attitude is not None else None)
    attitude = attitude or Topic(interface.ATTITUDE.resolve(namespace), interface.ATTITUDE.type_name, SENSOR_QOS)
    topic_of = {topic.resolve(namespace): topic for topic in RIG_TOPICS} | {attitude.name: attitude}
    batcher = Batcher(session, namespace, attitude, child_frame)
    batch_end = None
    streams = [recording.messages[name] for name in topic_of if recording.messages.get(name)]
    for message in heapq.merge(*streams, key=lambda m: m.log_time_ns):
        t = message.log_time_ns * 1e-9
        if batch_end is None:
            batch_end = t + BATCH_S
        elif t >= batch_end:
            batcher.flush()
            batch_end = t + BATCH_S
        batcher.on_message(topic_of[message.topic], message.data)
    batcher.flush()
    session.finish()
    recorded = recording.messages.get(FIT.resolve(namespace), [])
    try:
        return interface.decode_status_values(recorded[-1].data, interface.FIT_STATUS_NAME) if recorded else None
    except CdrError:
        return None


class _LiveSettings(TypedDict, total=False):
    """The AnalysisSession settings the live node stores in its recordings."""

    window_s: float
    target_rel: float


LIVE_SETTING_RANGES = {"window_s": (0.0, math.inf), "target_rel": (0.0, 1.0)}
"""Open ranges of the live node's settings read back from a recording's metadata (anyone can edit it)."""


def _live_settings(recording: Recording) -> _LiveSettings:
    """The live node's analysis settings stored in the recording, so replay repeats them."""
    stored = recording.metadata.get(SPINRIG_METADATA, {})
    settings = _LiveSettings()
    for key, (lo, hi) in LIVE_SETTING_RANGES.items():
        if key in stored:
            try:
                value = float(stored[key])
            except ValueError:
                value = math.nan
            if not lo < value < hi:
                raise ReplayError(f"{recording.path}: its {SPINRIG_METADATA} metadata {key} = {stored[key]!r} "
                                  f"must be a number in ({lo:g}, {hi:g})")
            settings[key] = value
    return settings


def recorded_config(recording: Recording, namespace: str) -> RigConfig | None:
    """The last valid rig configuration on the rig's rig/config, or None."""
    for message in reversed(recording.messages.get(CONFIG.resolve(namespace), [])):
        try:
            return RigConfig.from_dict(tomllib.loads(interface.decode_string(message.data)))
        except (CdrError, tomllib.TOMLDecodeError, SpinrigError):
            continue
    return None


def analyse_recording(path: str | Path, rrd_path: str | Path | None = None,
                      options: InputOptions | None = None) -> ReplayResult:
    """Analyse a recording (any kind :func:`open_source` reads); optionally write the session to
    an .rrd file."""
    path = Path(path)
    options = options or InputOptions()
    try:
        source = open_source(path, options.table)
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    with ExitStack() as stack:  # the .rrd is renamed into place only when written to its end
        rerun = None
        if rrd_path:
            from rig_analysis.rerun_log import RerunLog  # loads rerun: only when asked for an .rrd

            rerun = RerunLog(stack.enter_context(atomic_output(rrd_path)), recording_id=f"replay:{path.name}")
            stack.callback(rerun.close)
        if isinstance(source, Table):
            session, recorded_fit, described, warnings = _analyse_table(source, options, rerun)
        else:
            session, recorded_fit, described, warnings = _analyse_bag(source, options, rerun)
        origin = session.fit_origin_s
        if rerun is not None and session.fit is not None and origin is not None:  # a fit has an origin
            rerun.log_final(session.fit, origin, session.summary_markdown())
    return _result(path, session, recorded_fit, described, warnings)


def _analyse_bag(recording: Recording, options: InputOptions, rerun) -> tuple[AnalysisSession, dict | None,
                                                                               InputSource, list[str]]:
    path = recording.path
    namespace = rig_namespace(recording, options.topic)
    try:
        topic, type_name = choose_attitude_topic(recording, options.topic, interface.ATTITUDE.resolve(namespace))
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    _check_rig_types(recording, namespace, topic, type_name)
    warnings = []
    if not recording.complete:
        warnings.append(f"{path} is damaged ({recording.problem or 'no footer'}): analysed the "
                        f"{recording.count(topic)} attitude messages of its readable parts")
    if not recording.count(topic):
        raise ReplayError(f"{path} has no {topic} messages "
                          f"(topics: {', '.join(sorted(recording.topic_types)) or 'none'})")
    child = _child_frame(recording, topic, type_name, options.child_frame)
    recorded = recorded_config(recording, namespace)
    given = _given_rig(recorded, options.rig, path, warnings)
    kind = _kind_of(recording, topic, type_name)
    if kind == InputKind.RATES and recorded is None and given is None:
        raise ReplayError(f"{path}: {topic} ({type_name}) gives body rates only (no orientation): theta_nut from "
                          "rates needs the rig's inertia: give the rig's configuration (--rig PRESET_OR_TOML)")
    session = AnalysisSession(rerun=rerun, given_config=given, release_time=options.release_time,
                              time_base=recording.metadata.get(CLOCK_METADATA, {}).get("time_base"),
                              **_live_settings(recording))
    recorded_fit = replay_into(recording, session, Topic(topic, type_name, SENSOR_QOS), child)
    return session, recorded_fit, InputSource(recording.container, topic, type_name, child, kind), warnings


def _check_rig_types(recording: Recording, namespace: str, attitude: str, attitude_type: str) -> None:
    """The rig's topics must have the interface's types, the attitude an attitude-like one."""
    for topic in RIG_TOPICS:
        name = topic.resolve(namespace)
        recorded = recording.topic_types.get(name, topic.type_name)
        if attitude_types.normalize_type_name(recorded) != topic.type_name:
            raise ReplayError(f"{recording.path}: {name} has type {recorded!r}, not the interface's {topic.type_name}")
    if attitude_types.attitude_type(attitude_type) is None:
        raise ReplayError(f"{recording.path}: {attitude} has type {attitude_type!r}, not the interface's "
                          f"{interface.ATTITUDE.type_name} nor another attitude-like type")


def _child_frame(recording: Recording, topic: str, type_name: str, wanted: str | None) -> str | None:
    """The child frame to analyse of a topic of transforms: ``wanted``, or its only one."""
    kind = attitude_types.attitude_type(type_name)
    if kind is None or not kind.child_frame:
        if wanted is not None:
            raise ReplayError(f"--child-frame {wanted}: {topic} ({type_name}) has no child frames")
        return None
    batch, _ = attitude_types.decode(type_name, [m.data for m in recording.messages[topic]])
    children = batch.child_frame if batch.child_frame is not None else np.empty(0, dtype=str)
    frames, counts = np.unique(children.astype(str), return_counts=True) if len(children) else ([], [])
    listed = ", ".join(f"{f} ({c} samples)" for f, c in zip(frames, counts, strict=True)) or "none"
    if wanted is not None:
        if wanted not in frames:
            raise ReplayError(f"{recording.path}: {topic} has no child frame {wanted!r} (child frames: {listed})")
        return wanted
    if len(frames) != 1:
        raise ReplayError(f"{recording.path}: {topic} holds the transforms of {len(frames)} child frames: {listed}; "
                          "choose one with --child-frame")
    return str(frames[0])


def _kind_of(recording: Recording, topic: str, type_name: str) -> InputKind:
    """``rates`` for an IMU whose first decodable message gives no orientation, else ``attitude``."""
    kind = attitude_types.attitude_type(type_name)
    if kind is None or not kind.rates:
        return InputKind.ATTITUDE
    for message in recording.messages[topic]:
        batch, _ = attitude_types.decode(type_name, [message.data])
        if len(batch) and batch.orientation_known is not None:
            return InputKind.RATES if not batch.orientation_known[0] else InputKind.ATTITUDE
    return InputKind.ATTITUDE


def _given_rig(recorded: RigConfig | None, given: RigConfig | None, path: Path,
               warnings: list[str]) -> RigConfig | None:
    """The configuration given, unless the recording has its own (a warning if they differ)."""
    if given is None or recorded is None:
        return given
    differ = physical_differences(recorded, given, ignore=NOT_COMPARED)
    if differ:
        warnings.append(f"{path} carries its rig's configuration {recorded.name!r}, used instead of the one given "
                        f"({given.name!r}), which differs in {', '.join(differ)}")
    return None


def _analyse_table(table: Table, options: InputOptions, rerun) -> tuple[AnalysisSession, None, InputSource,
                                                                         list[str]]:
    if options.topic is not None or options.child_frame is not None:
        raise ReplayError(f"{table.path} is a table: --topic and --child-frame are for bags")
    kind = InputKind.RATES if table.rates is not None else InputKind.ATTITUDE
    if kind == InputKind.RATES and options.rig is None:
        raise ReplayError(f"{table.path} holds body rates only ({', '.join(table.columns.values())}): theta_nut from "
                          "rates needs the rig's inertia: give the rig's configuration (--rig PRESET_OR_TOML)")
    session = AnalysisSession(rerun=rerun, given_config=options.rig, release_time=options.release_time)
    session.counts.undecodable += table.bad_rows
    session.counts.add_invalid(table.invalid)
    if table.rates is not None:
        values, feed = table.rates, session.on_body_rates
    else:
        assert table.quaternion is not None, "a table holds rates or attitudes"
        values, feed = table.quaternion, session.on_attitude
    span = float(np.nanmax(table.t_s) - np.nanmin(table.t_s)) if len(table.t_s) else 0.0
    for rows in np.array_split(np.arange(len(table.t_s)), max(1, math.ceil(span / BATCH_S))):
        feed(table.t_s[rows], values[rows])
    session.finish()
    return session, None, InputSource(table.container, None, None, None, kind, table.columns), []


def _result(path: Path, session: AnalysisSession, recorded_fit: dict | None, source: InputSource,
            warnings: list[str]) -> ReplayResult:
    if not session.counts.attitude:
        raise ReplayError(f"{path}: no usable attitude sample ({source.describe()})")
    if session.release_time is not None and session.release_s is not None and session.release_s > session.last_sample_s:
        raise ReplayError(f"--release-time {session.release_time}: the release at {session.release_s:.3f} s is after "
                          f"the last sample ({session.last_sample_s:.3f} s)")
    summary = session.summary()
    unit = "rows" if source.topic is None else "attitude messages"
    if session.counts.dropped:
        warnings.append(f"dropped {session.counts.dropped} {unit}: " + ", ".join(
            f"{reason} {n}" for reason, n in dropped_counts(summary) if n))
    loss = _transport_loss(session)
    if loss is not None:
        warnings.append(loss)
    if session.ignored_releases:
        warnings.append("the release given replaces the rig's release on /diagnostics")
    if session.counts.refused_releases:
        warnings.append(f"refused {session.counts.refused_releases} release stamps on /diagnostics: ahead of the "
                        "attitude data, or without a spin-up before them")
    if session.counts.refused_configs:
        warnings.append(f"refused {session.counts.refused_configs} changed rig configurations (after attitude "
                        "samples were used with the first)")
    return ReplayResult(path, session.fit, session.rig, summary, recorded_fit, warnings, source,
                        session.config is not None, session.release_source or "", tuple(session.samples),
                        session.fit_origin_s)


def _transport_loss(session: AnalysisSession) -> str | None:
    """The warning when more sensor frames are missing than the sensor drops (messages were lost), else None."""
    fraction, config = session.missing_fraction, session.config
    if fraction is None or config is None or fraction <= config.sensor.dropout_prob + LOSS_MARGIN:
        return None
    return (f"{100 * fraction:.1f} % of the sensor frames are missing, more than the "
            f"sensor's {100 * config.sensor.dropout_prob:.1f} % dropouts: messages were lost")
