"""MCAP recordings exactly as rosbag2 (Jazzy) writes them, and a reader that survives damage.

Writer: profile ``ros2``; one schema per type, encoding ``ros2msg``, with the full dependency
text (rosbag2's LocalMessageDefinitionSource layout); channels with message encoding ``cdr`` and
metadata ``offered_qos_profiles`` (YAML list) and ``topic_type_hash``; the ``rosbag2`` metadata
record (bag metadata version 9) at the start and, with final counts, at the end. Crash safety:
the open chunk is closed and handed to the OS at least every ``flush_period_s`` of wall time, so
a SIGKILL loses at most that much (rosbag2's default 768 KiB chunks would lose everything).
Chunks are zstd-compressed by default (as rosbag2's ``zstd_fast`` storage preset does).

Reader: streams the records in file order and stops at the first damaged one, so a truncated or
corrupt file gives back everything before the damage, with a message saying what happened.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from rig_analysis import __version__
from rig_analysis.recording.records import RawMessage, Recording, RecordingError

CHUNK_SIZE = 768 * 1024
"""rosbag2's default chunk size."""
COMPRESSION = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}
"""Chunk compression: rosbag2's default (none) or its zstd storage presets (3-4x smaller here)."""
FLUSH_PERIOD_S = 1.0
ROSBAG2_METADATA = "rosbag2"
SPINRIG_METADATA = "spinrig"
"""Metadata record holding the rig configuration (``config_toml``) and the analysis settings."""
NS_MAX = 9223372036854775807
"""rosbag2's 'not started yet' starting time."""
DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}
SCHEMA_SEPARATOR = "=" * 80 + "\n"
_TYPE_NAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}


# ---- message definitions ------------------------------------------------------------------


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    return [Path(p) / "share" for p in prefixes]


def _interface_file(package: str, name: str, suffix: str) -> Path:
    for share in _share_dirs():
        path = share / package / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    raise RecordingError(f"no definition of {package}/msg/{name} under {', '.join(map(str, _share_dirs()))}")


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` (e.g. ``geometry_msgs/msg/Pose``): its .msg
    file, then each dependency once, depth first in sorted order, after a '=' * 80 line and
    ``MSG: pkg/Type``, as rosbag2 writes it."""
    seen: set[str] = set()

    def text_of(name: str) -> str:
        match = _TYPE_NAME.match(name)
        if not match:
            raise RecordingError(f"type name {name!r} not understood")
        package, short = match.groups()
        text = _interface_file(package, short, ".msg").read_bytes().decode("utf-8")
        deps = sorted({t if "/" in t else f"{package}/{t}" for t in _FIELD_TYPE.findall(text) if t not in _PRIMITIVES})
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                text += "\n" + SCHEMA_SEPARATOR + "MSG: " + dep + "\n" + text_of(dep)
        return text

    return text_of(type_name)


def type_hash(type_name: str) -> str:
    """RIHS01 type hash from the installed type description (``""`` if unknown)."""
    package, _, name = type_name.split("/")
    try:
        hashes = json.loads(_interface_file(package, name, ".json").read_text())["type_hashes"]
    except RecordingError:
        return ""
    return next((h["hash_string"] for h in hashes if h["type_name"] == type_name), "")


# ---- rosbag2's YAML (yaml-cpp emitter style) ----------------------------------------------


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    text = str(value)
    plain = text and text[0] not in " ,[]{}#&*!|>'\"%@`-?:~" and ": " not in text and not text.endswith(":")
    return text if plain and text not in ("null", "Null", "NULL") else json.dumps(text)


def _yaml(node: Any, indent: int = 0) -> str:
    pad = " " * indent
    if isinstance(node, dict):
        lines = []
        for key, value in node.items():
            if isinstance(value, (dict, list)):
                empty = "[]" if isinstance(value, list) else "{}"
                body = _yaml(value, indent + 2) if value else " " * (indent + 2) + empty
                lines.append(f"{pad}{key}:\n{body}")
            else:
                lines.append(f"{pad}{key}: {_yaml_scalar(value)}")
        return "\n".join(lines)
    lines = []
    for item in node:
        if isinstance(item, (dict, list)) and item:
            lines.append(pad + "- " + _yaml(item, indent + 2)[indent + 2:])
        else:
            lines.append(pad + "- " + _yaml_scalar(item))
    return "\n".join(lines)


def qos_profile(reliability: str = "reliable", durability: str = "volatile", history: str = "unknown",
                depth: int = 0) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 stores it (history/depth are not discoverable: unknown/0)."""
    return {"history": history, "depth": depth, "reliability": reliability, "durability": durability,
            "deadline": DURATION_INFINITE, "lifespan": DURATION_INFINITE, "liveliness": "automatic",
            "liveliness_lease_duration": DURATION_INFINITE, "avoid_ros_namespace_conventions": False}


# ---- writer --------------------------------------------------------------------------------


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    count: int = 0


class Ros2McapWriter:
    """Write ROS 2 messages (already CDR-serialized) to a rosbag2-compatible MCAP file."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 flush_period_s: float = FLUSH_PERIOD_S, compression: str = "zstd") -> None:
        if compression not in COMPRESSION:
            raise RecordingError(f"compression {compression!r} must be one of {', '.join(COMPRESSION)}")
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 - the writer owns it until close()
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror}") from None
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=COMPRESSION[compression])
        self._writer.start(profile="ros2", library=f"spinrig {__version__}")
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()
        self._writer.add_metadata(ROSBAG2_METADATA, {"serialized_metadata": self._bag_metadata(initial=True)})
        for name, values in (metadata or {}).items():
            self._writer.add_metadata(name, values)
        self.closed = False

    def add_topic(self, name: str, type_name: str, qos: list[dict[str, Any]] | None = None) -> None:
        """Register a topic (idempotent). ``qos``: its publishers' offered profiles."""
        if name in self._topics:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode())
        profiles = qos or [qos_profile()]
        digest = type_hash(type_name)
        channel_id = self._writer.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": _yaml(profiles), "topic_type_hash": digest})
        self._topics[name] = _Topic(name, type_name, profiles, digest, channel_id)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one message; ``log_time`` is the receive time, ``publish_time`` the send time."""
        entry = self._topics[topic]
        self._writer.add_message(channel_id=entry.channel_id, log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence=0)
        entry.count += 1
        self._first_ns = log_time_ns if self._first_ns is None else min(self._first_ns, log_time_ns)
        self._last_ns = log_time_ns if self._last_ns is None else max(self._last_ns, log_time_ns)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if the last flush is older than ``flush_period_s`` (call it from a timer too)."""
        if time.monotonic() - self._last_flush >= self._flush_period_s:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand the bytes to the OS (they then survive a SIGKILL)."""
        self._writer.flush()
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Write the final rosbag2 metadata record, the summary and the footer."""
        if self.closed:
            return
        self._writer.flush()
        self._writer.add_metadata(ROSBAG2_METADATA, {"serialized_metadata": self._bag_metadata(initial=False)})
        self._writer.finish()
        self._file.close()
        self.closed = True

    def _bag_metadata(self, initial: bool) -> str:
        topics = [] if initial else list(self._topics.values())
        first, last = self._first_ns, self._last_ns  # set together by write
        start = NS_MAX if initial or first is None else first
        duration = 0 if initial or first is None or last is None else last - first
        count = sum(t.count for t in topics)
        file_name = self.path.name
        meta = {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type_name, "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos, "type_description_hash": t.type_hash},
                 "message_count": t.count}
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": None,
            "ros_distro": "jazzy",
        }
        return _yaml(meta)


# ---- reader --------------------------------------------------------------------------------


def read_recording(path: str | Path, topics: Iterable[str] | None = None) -> Recording:
    """Read an MCAP file; damage at any point ends the read there (``complete`` False)."""
    path = Path(path)
    try:
        handle: BinaryIO = open(path, "rb")  # noqa: SIM115 - closed by the `with handle:` below
    except OSError as exc:
        raise RecordingError(f"cannot open {path}: {exc.strerror}") from exc
    with handle:
        return read_stream(handle, path, topics)


def read_stream(handle: BinaryIO, path: Path, topics: Iterable[str] | None = None) -> Recording:
    """Read MCAP bytes from ``handle`` (``path`` names them in messages), as :func:`read_recording`."""
    wanted = set(topics) if topics is not None else None
    recording = Recording(path)
    channels: dict[int, str] = {}
    schemas: dict[int, str] = {}
    try:
        for record in StreamReader(handle, validate_crcs=True, record_size_limit=None).records:
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
                recording.topic_types[record.topic] = schemas.get(record.schema_id, "")
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id)
                if topic is not None and (wanted is None or topic in wanted):
                    recording.messages.setdefault(topic, []).append(
                        RawMessage(topic, record.log_time, record.publish_time, record.data))
            elif isinstance(record, Metadata):
                recording.metadata[record.name] = dict(record.metadata)
    except Exception as exc:
        recording.complete = False
        recording.problem = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if not channels and not recording.complete:
        raise RecordingError(f"{path} is not a readable MCAP file ({recording.problem})")
    return recording
