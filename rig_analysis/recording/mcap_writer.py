"""MCAP recordings exactly as rosbag2 (Jazzy) writes them, flushed so that a crash loses little.

Profile ``ros2``; one schema per type, encoding ``ros2msg``, with the full dependency text
(rig_analysis.recording.message_definitions); channels with message encoding ``cdr`` and
metadata ``offered_qos_profiles`` (YAML list) and ``topic_type_hash``; the ``rosbag2`` metadata
record (rig_analysis.recording.mcap_metadata) at the start and, with final counts, at the end.
Crash safety: the open chunk is closed and handed to the OS at least every ``flush_period_s`` of
wall time, so a SIGKILL loses at most that much (rosbag2's default 768 KiB chunks would lose
everything). Chunks are zstd-compressed by default (as rosbag2's ``zstd_fast`` storage preset
does). The data section CRC and a CRC in each of spinrig's metadata records let the reader
(rig_analysis.recording.mcap_reader) report damage anywhere.

A write that fails (a full disk, ``ulimit -f``) ends the recording: the file keeps what reached
it (readable as after a SIGKILL), later writes are dropped, and the failure is reported once, to
``on_failure`` (the analysis node's error log) or else raised as a WriteFailure. The file streams,
so it is written in place, not through rig_analysis.outputs.atomic_output.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import suppress
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from rig_analysis import __version__
from rig_analysis.outputs import WriteFailure
from rig_analysis.recording.mcap_metadata import (
    METADATA_CRC_KEY,
    ROSBAG2_METADATA,
    TopicMetadata,
    bag_metadata,
    metadata_crc,
    qos_profile,
    to_yaml,
)
from rig_analysis.recording.message_definitions import message_definition, type_hash
from rig_analysis.recording.records import RecordingError

CHUNK_SIZE = 768 * 1024
"""rosbag2's default chunk size [bytes]."""
COMPRESSION = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}
"""Chunk compression: rosbag2's default (none) or its zstd storage presets (3-4x smaller here)."""
FLUSH_PERIOD_S = 1.0


class Ros2McapWriter:
    """Write ROS 2 messages (already CDR-serialized) to a rosbag2-compatible MCAP file."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 flush_period_s: float = FLUSH_PERIOD_S, compression: str = "zstd",
                 on_failure: Callable[[str], None] | None = None) -> None:
        self._on_failure = on_failure
        self.failure: str = ""
        """Why the recording ended early ('' while it runs)."""
        if compression not in COMPRESSION:
            raise RecordingError(f"compression {compression!r} must be one of {', '.join(COMPRESSION)}")
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 - the writer owns it until close()
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror}") from None
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=COMPRESSION[compression],
                              enable_data_crcs=True)
        self._writer.start(profile="ros2", library=f"spinrig {__version__}")
        self._topics: dict[str, TopicMetadata] = {}
        self._channels: dict[str, int] = {}
        """Topic -> MCAP channel id."""
        self._schemas: dict[str, int] = {}
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()
        self._write_bag_metadata(initial=True)
        for name, values in (metadata or {}).items():
            self.add_metadata(name, values)
        self.closed = False

    def _fail(self, exc: OSError) -> None:
        """A write failed: the recording ends (see the module's doc)."""
        self.closed = True
        with suppress(OSError):  # the buffer's flush fails again; the descriptor is closed anyway
            self._file.close()
        failure = WriteFailure(self.path, f"{exc.strerror or exc}; the recording ends here (the file holds "
                                          "what was written before)", kept=False)
        self.failure = str(failure)
        if self._on_failure is None:
            raise failure from None
        self._on_failure(self.failure)

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record, with spinrig's CRC over its values."""
        if self.failure:
            return
        try:
            self._writer.add_metadata(name, {**values, METADATA_CRC_KEY: metadata_crc(values)})
        except OSError as exc:
            self._fail(exc)

    def add_topic(self, name: str, type_name: str, qos: list[dict[str, Any]] | None = None) -> None:
        """Register a topic (idempotent). ``qos``: its publishers' offered profiles."""
        if name in self._topics or self.failure:
            return
        try:
            self._add_topic(name, type_name, qos)
        except OSError as exc:
            self._fail(exc)

    def _add_topic(self, name: str, type_name: str, qos: list[dict[str, Any]] | None) -> None:
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode())
        profiles = qos or [qos_profile()]
        digest = type_hash(type_name)
        self._channels[name] = self._writer.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": to_yaml(profiles), "topic_type_hash": digest})
        self._topics[name] = TopicMetadata(name, type_name, profiles, digest)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one message; ``log_time`` is the receive time, ``publish_time`` the send time."""
        if self.failure:
            return
        try:
            self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns, data=data,
                                     publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                     sequence=0)
        except OSError as exc:
            self._fail(exc)
            return
        self._topics[topic].count += 1
        self._first_ns = log_time_ns if self._first_ns is None else min(self._first_ns, log_time_ns)
        self._last_ns = log_time_ns if self._last_ns is None else max(self._last_ns, log_time_ns)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if the last flush is older than ``flush_period_s`` (call it from a timer too)."""
        if time.monotonic() - self._last_flush >= self._flush_period_s:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand the bytes to the OS (they then survive a SIGKILL)."""
        if self.failure:
            return
        try:
            self._writer.flush()
            self._file.flush()
        except OSError as exc:
            self._fail(exc)
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Write the final rosbag2 metadata record, the summary and the footer."""
        if self.closed:
            return
        try:
            self._writer.flush()
            self._write_bag_metadata(initial=False)
            self._writer.finish()
            self._file.close()
        except OSError as exc:
            self._fail(exc)
        self.closed = True

    def _write_bag_metadata(self, initial: bool) -> None:
        """rosbag2's metadata record: at open without topics or times, at close with the counts."""
        text = (bag_metadata(self.path.name, [], None, None) if initial
                else bag_metadata(self.path.name, self._topics.values(), self._first_ns, self._last_ns))
        self._writer.add_metadata(ROSBAG2_METADATA, {"serialized_metadata": text})
