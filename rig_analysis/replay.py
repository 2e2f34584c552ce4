"""Offline analysis of an MCAP recording, with no ROS graph running (``spinrig replay``).

The recording's messages go through the same :class:`AnalysisSession` as in the live node, so
the fit equals the node's on the same data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig_analysis.mcap_io import SPINRIG_METADATA, Recording, RecordingError, read_recording
from rig_analysis.rerun_log import RerunLog
from rig_analysis.session import (
    ATTITUDE_TOPIC,
    CONFIG_TOPIC,
    DIAGNOSTICS_TOPIC,
    RIG_STATUS_NAME,
    TRUTH_MOMENTUM_TOPIC,
    TRUTH_STATE_TOPIC,
    AnalysisSession,
)
from rig_analysis.tnut import TnutEstimate
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError

FIT_TOPIC = "/analysis/tnut"
FIT_STATUS_NAME = "rig_analysis: T_nut"


class ReplayError(SpinrigError):
    """A recording that cannot be analysed (unreadable, or without attitude)."""


@dataclass(frozen=True)
class ReplayResult:
    """The analysis of one recording."""

    path: Path
    fit: TnutEstimate | None
    config: RigConfig | None
    summary: dict[str, Any]
    recorded_fit: dict[str, str] | None
    """The last fit the live node published into the recording (``/analysis/tnut``), if any."""
    warnings: list[str]


def deserialize(data: bytes, type_name: str) -> Any:
    """Decode one CDR message with rclpy's type support (no ROS graph needed)."""
    from rclpy.serialization import deserialize_message

    package, _, name = type_name.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return deserialize_message(data, getattr(module, name))


def status_values(data: bytes, name: str) -> dict[str, str] | None:
    """Key/values of the DiagnosticStatus called ``name`` in a DiagnosticArray message."""
    array = deserialize(data, "diagnostic_msgs/msg/DiagnosticArray")
    for status in array.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None


def replay_into(recording: Recording, session: AnalysisSession) -> dict[str, str] | None:
    """Feed a recording into a session; returns the last fit the live node recorded."""
    for message in recording.messages.get(CONFIG_TOPIC, [])[-1:]:
        session.on_config(deserialize(message.data, "std_msgs/msg/String").data)
    for message in recording.messages.get(DIAGNOSTICS_TOPIC, []):
        values = status_values(message.data, RIG_STATUS_NAME)
        if values:
            session.on_rig_status(values)
    attitude = [m.data for m in recording.messages.get(ATTITUDE_TOPIC, [])]
    session.on_attitude(attitude)
    truth = [m.data for m in recording.messages.get(TRUTH_STATE_TOPIC, [])]
    if truth:
        session.on_truth_state(truth)
    if session.rerun is not None and recording.messages.get(TRUTH_MOMENTUM_TOPIC):
        decoded = [deserialize(m.data, "geometry_msgs/msg/Vector3Stamped") for m in recording.messages[TRUTH_MOMENTUM_TOPIC]]
        t = np.array([d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec for d in decoded])
        session.on_truth_momentum(t, np.array([[d.vector.x, d.vector.y, d.vector.z] for d in decoded]))
    session.finish()
    recorded = recording.messages.get(FIT_TOPIC, [])
    return status_values(recorded[-1].data, FIT_STATUS_NAME) if recorded else None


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
            rerun.log_final(session.fit, (session.release_s or session.origin_s) - session.origin_s,
                            session.summary_markdown())
    finally:
        if rerun is not None:
            rerun.close()
    summary = session.summary()
    if session.counts.dropped:
        warnings.append(f"dropped {session.counts.dropped} attitude messages: " + ", ".join(
            f"{k} {v}" for k, v in summary["inputs"].items() if k != "attitude" and v))
    if session.fit is None:
        warnings.append("too few nutation windows for a T_nut fit")
    return ReplayResult(path, session.fit, session.config, summary, recorded, warnings)
