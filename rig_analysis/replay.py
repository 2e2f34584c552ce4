"""Offline analysis of an MCAP recording, with no ROS graph running (``spinrig replay``).

The recording's messages go through the same :class:`AnalysisSession` as in the live node, in
log-time order: configuration and diagnostics as they come, the high-rate topics in batches of
``BATCH_S`` of log time (the live node batches on a wall-clock timer), so the fit equals the
node's on the same data. The rig's topics are found by their names relative to one namespace
(``/lab/rig_a/rig/attitude`` is the rig of ``/lab/rig_a``) and decoded with the interface's
types (:mod:`rig_sim.interface`), never with a type named in the file.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

from rig_analysis.recording.mcap import SPINRIG_METADATA, Recording, RecordingError, read_recording
from rig_analysis.session import AnalysisSession, AnalysisSummary
from rig_analysis.text import dropped_counts
from rig_analysis.tnut import TnutEstimate
from rig_sim import interface
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.interface import ATTITUDE, CONFIG, DIAGNOSTICS, FIT, TRUTH_MOMENTUM, TRUTH_STATE, CdrError, Topic

BATCH_S = 1.0
"""Log time covered by one batch of high-rate messages [s]."""
LOSS_MARGIN = 0.005
"""Missing frames beyond the sensor's dropout rate plus this fraction mean messages were lost."""
REPLAYED = (CONFIG, DIAGNOSTICS, ATTITUDE, TRUTH_STATE, TRUTH_MOMENTUM)
"""The topics fed into the session."""


class ReplayError(SpinrigError):
    """A recording that cannot be analysed (unreadable, or without attitude)."""


@dataclass(frozen=True)
class ReplayResult:
    """The analysis of one recording."""

    path: Path
    fit: TnutEstimate | None
    config: RigConfig | None
    summary: AnalysisSummary
    recorded_fit: dict[str, str] | None
    """The last fit the live node published into the recording (``/analysis/tnut``), if any."""
    warnings: list[str]


class Batcher:
    """High-rate messages held until the next batch, then fed in the live node's order. Only the
    rig status of the rig node in ``namespace`` is taken from /diagnostics."""

    def __init__(self, session: AnalysisSession, namespace: str = "/") -> None:
        self.session = session
        self.namespace = namespace
        self.pending: dict[str, list[bytes]] = {ATTITUDE.name: [], TRUTH_STATE.name: [], TRUTH_MOMENTUM.name: []}
        """By relative topic name (a str: hashed once, this runs for every message)."""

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
                session.on_truth_momentum(interface.s_from_ns(momentum.stamp_ns), momentum.vector)
        return session.on_attitude(pending[ATTITUDE.name])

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


def rig_namespace(recording: Recording) -> str:
    """The namespace of the rig whose topics the recording holds ('/' at the root; '/' if none).
    Raises ReplayError if it holds the topics of rigs in more than one namespace."""
    found = interface.namespaces(recording.topic_types)
    if len(found) > 1:
        raise ReplayError(f"{recording.path} holds the topics of {len(found)} rigs, in the namespaces "
                          f"{', '.join(found)}; spinrig replay analyses one rig per recording")
    return found[0] if found else "/"


def replay_into(recording: Recording, session: AnalysisSession) -> dict[str, str] | None:
    """Feed a recording into a session; returns the last fit the live node recorded."""
    namespace = rig_namespace(recording)
    topic_of = {topic.resolve(namespace): topic for topic in REPLAYED}
    batcher = Batcher(session, namespace)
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


def analyze_recording(path: str | Path, rrd_path: str | Path | None = None) -> ReplayResult:
    """Analyse a recording; optionally write the session to an .rrd file."""
    path = Path(path)
    try:
        recording = read_recording(path)
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    namespace = rig_namespace(recording)
    attitude = ATTITUDE.resolve(namespace)
    for topic in REPLAYED:
        recorded_type = recording.topic_types.get(topic.resolve(namespace), topic.type_name)
        if recorded_type != topic.type_name:
            raise ReplayError(f"{path}: {topic.resolve(namespace)} has type {recorded_type!r}, "
                              f"not the interface's {topic.type_name}")
    warnings = []
    if not recording.complete:
        warnings.append(f"{path} is damaged ({recording.problem or 'no footer'}): analysed the "
                        f"{recording.count(attitude)} attitude messages before the damage")
    if not recording.count(attitude):
        raise ReplayError(f"{path} has no {attitude} messages "
                          f"(topics: {', '.join(sorted(recording.topic_types)) or 'none'})")
    from rig_analysis.rerun_log import RerunLog  # loads rerun: only when asked for an .rrd

    rerun = RerunLog(rrd_path, recording_id=f"replay:{path.name}") if rrd_path else None
    session = AnalysisSession(rerun=rerun, **_live_settings(recording))
    try:
        recorded = replay_into(recording, session)
        origin = session.fit_origin_s
        if rerun is not None and session.fit is not None and origin is not None:  # a fit has an origin
            rerun.log_final(session.fit, origin, session.summary_markdown())
    finally:
        if rerun is not None:
            rerun.close()
    summary = session.summary()
    if session.counts.dropped:
        warnings.append(f"dropped {session.counts.dropped} attitude messages: " + ", ".join(
            f"{reason} {n}" for reason, n in dropped_counts(summary) if n))
    loss = _transport_loss(session)
    if loss is not None:
        warnings.append(loss)
    if session.fit is None:
        warnings.append("too few nutation windows for a T_nut fit")
    return ReplayResult(path, session.fit, session.config, summary, recorded, warnings)


def _transport_loss(session: AnalysisSession) -> str | None:
    """The warning when more sensor frames are missing than the sensor drops (messages were lost), else None."""
    fraction, config = session.missing_fraction, session.config
    if fraction is None or config is None or fraction <= config.sensor.dropout_prob + LOSS_MARGIN:
        return None
    return (f"{100 * fraction:.1f} % of the sensor frames are missing, more than the "
            f"sensor's {100 * config.sensor.dropout_prob:.1f} % dropouts: messages were lost")
