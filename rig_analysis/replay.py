"""Offline analysis of an MCAP recording, with no ROS graph running (``spinrig replay``).

The recording's messages go through the same :class:`AnalysisSession` as in the live node, in
log-time order: configuration and diagnostics as they come, the high-rate topics in batches of
``BATCH_S`` of log time (the live node batches on a wall-clock timer), so the fit equals the
node's on the same data.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig_analysis.recording.mcap import SPINRIG_METADATA, Recording, RecordingError, read_recording
from rig_analysis.rerun_log import RerunLog
from rig_analysis.session import (
    ATTITUDE_TOPIC,
    CONFIG_TOPIC,
    DIAGNOSTICS_TOPIC,
    FIT_STATUS_NAME,
    FIT_TOPIC,
    RIG_STATUS_NAME,
    TRUTH_MOMENTUM_TOPIC,
    TRUTH_STATE_TOPIC,
    AnalysisSession,
    AnalysisSummary,
)
from rig_analysis.text import dropped_counts
from rig_analysis.tnut import TnutEstimate
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError

BATCH_S = 1.0
"""Log time covered by one batch of high-rate messages [s]."""
LOSS_MARGIN = 0.005
"""Missing frames beyond the sensor's dropout rate plus this fraction mean messages were lost."""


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


def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``."""
    package, _, name = type_name.split("/")
    return getattr(__import__(f"{package}.msg", fromlist=[name]), name)


def deserialize(data: bytes, type_name: str) -> Any:
    """Decode one CDR message with rclpy's type support (no ROS graph needed)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, message_class(type_name))


def status_values(data: bytes, name: str) -> dict[str, str] | None:
    """Key/values of the DiagnosticStatus called ``name`` in a DiagnosticArray message."""
    array = deserialize(data, "diagnostic_msgs/msg/DiagnosticArray")
    for status in array.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None


def momentum_series(blobs: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s], H (N, 3)) of Vector3Stamped messages."""
    decoded = [deserialize(b, "geometry_msgs/msg/Vector3Stamped") for b in blobs]
    t = np.array([d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec for d in decoded])
    return t, np.array([[d.vector.x, d.vector.y, d.vector.z] for d in decoded]).reshape(-1, 3)


class Batcher:
    """High-rate messages held until the next batch, then fed in the live node's order."""

    def __init__(self, session: AnalysisSession) -> None:
        self.session = session
        self.pending: dict[str, list[bytes]] = {ATTITUDE_TOPIC: [], TRUTH_STATE_TOPIC: [], TRUTH_MOMENTUM_TOPIC: []}

    def flush(self) -> list:
        """Feed what is pending; returns the new nutation windows."""
        pending, self.pending = self.pending, {k: [] for k in self.pending}
        session = self.session
        session.on_truth_state(pending[TRUTH_STATE_TOPIC])
        if pending[TRUTH_MOMENTUM_TOPIC] and session.rerun is not None:
            try:
                session.on_truth_momentum(*momentum_series(pending[TRUTH_MOMENTUM_TOPIC]))
            except Exception:  # noqa: BLE001 - rclpy raises various errors on bad bytes
                session.counts.undecodable += len(pending[TRUTH_MOMENTUM_TOPIC])
        return session.on_attitude(pending[ATTITUDE_TOPIC])

    def on_message(self, topic: str, data: bytes) -> None:
        """Low-rate topics go to the session at once, high-rate ones wait for the batch."""
        if topic in self.pending:
            self.pending[topic].append(data)
            return
        try:
            if topic == CONFIG_TOPIC:
                self.session.on_config(deserialize(data, "std_msgs/msg/String").data)
            elif topic == DIAGNOSTICS_TOPIC:
                values = status_values(data, RIG_STATUS_NAME)
                if values:
                    self.session.on_rig_status(values)
        except Exception:  # noqa: BLE001 - rclpy raises various errors on bad bytes
            self.session.counts.undecodable += 1


def replay_into(recording: Recording, session: AnalysisSession) -> dict[str, str] | None:
    """Feed a recording into a session; returns the last fit the live node recorded."""
    topics = [t for t in (CONFIG_TOPIC, DIAGNOSTICS_TOPIC, ATTITUDE_TOPIC, TRUTH_STATE_TOPIC, TRUTH_MOMENTUM_TOPIC)
              if recording.messages.get(t)]
    batcher = Batcher(session)
    batch_end = None
    for message in heapq.merge(*(recording.messages[t] for t in topics), key=lambda m: m.log_time_ns):
        t = message.log_time_ns * 1e-9
        if batch_end is None:
            batch_end = t + BATCH_S
        elif t >= batch_end:
            batcher.flush()
            batch_end = t + BATCH_S
        batcher.on_message(message.topic, message.data)
    batcher.flush()
    session.finish()
    recorded = recording.messages.get(FIT_TOPIC, [])
    try:
        return status_values(recorded[-1].data, FIT_STATUS_NAME) if recorded else None
    except Exception:  # noqa: BLE001
        return None


def _live_settings(recording: Recording) -> dict[str, float]:
    """The live node's analysis settings stored in the recording, so replay repeats them."""
    stored = recording.metadata.get(SPINRIG_METADATA, {})
    return {key: float(stored[key]) for key in ("window_s", "target_rel") if key in stored}


def analyze_recording(path: str | Path, rrd_path: str | Path | None = None) -> ReplayResult:
    """Analyse a recording; optionally write the session to an .rrd file."""
    path = Path(path)
    try:
        recording = read_recording(path)
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    warnings = []
    if not recording.complete:
        warnings.append(f"{path} is damaged ({recording.problem or 'no footer'}): analysed the "
                        f"{recording.count(ATTITUDE_TOPIC)} attitude messages before the damage")
    if not recording.count(ATTITUDE_TOPIC):
        raise ReplayError(f"{path} has no {ATTITUDE_TOPIC} messages "
                          f"(topics: {', '.join(sorted(recording.topic_types)) or 'none'})")
    rerun = RerunLog(rrd_path, recording_id=f"replay:{path.name}") if rrd_path else None
    session = AnalysisSession(rerun=rerun, **_live_settings(recording))
    try:
        recorded = replay_into(recording, session)
        if rerun is not None and session.fit is not None:
            rerun.log_final(session.fit, session.fit_origin_s, session.summary_markdown())
    finally:
        if rerun is not None:
            rerun.close()
    summary = session.summary()
    if session.counts.dropped:
        warnings.append(f"dropped {session.counts.dropped} attitude messages: " + ", ".join(
            f"{reason} {n}" for reason, n in dropped_counts(summary) if n))
    if _lost_in_transport(session):
        warnings.append(f"{100 * session.missing_fraction:.1f} % of the sensor frames are missing, more than the "
                        f"sensor's {100 * session.config.sensor.dropout_prob:.1f} % dropouts: messages were lost")
    if session.fit is None:
        warnings.append("too few nutation windows for a T_nut fit")
    return ReplayResult(path, session.fit, session.config, summary, recorded, warnings)


def _lost_in_transport(session: AnalysisSession) -> bool:
    fraction = session.missing_fraction
    return fraction is not None and fraction > session.config.sensor.dropout_prob + LOSS_MARGIN
