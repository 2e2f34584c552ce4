"""Batch decoding of the two high-rate message types from their CDR bytes, with NumPy.

Decoding 90 000 messages one by one with rclpy costs ~25 us each; these decoders read whole
columns at once. Messages of one type and one length (the frame id and joint names do not
change) have their fields at fixed offsets, found from the first message of each length. Only
little-endian plain CDR (the ROS 2 default) is accepted.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

ENCAPSULATION = b"\x00\x01"
"""CDR_LE representation identifier."""
HEADER_SIZE = 4


class CdrError(ValueError):
    """Bytes that are not a message of the expected type."""


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


class _Cursor:
    """Minimal CDR reader; offsets are relative to the end of the encapsulation header."""

    def __init__(self, data: bytes) -> None:
        if len(data) < HEADER_SIZE or data[:2] != ENCAPSULATION:
            raise CdrError("not little-endian CDR")
        self.data = memoryview(data)[HEADER_SIZE:]
        self.pos = 0

    def _take(self, fmt: str, size: int):
        self.pos = _align(self.pos, size)
        try:
            value = struct.unpack_from(fmt, self.data, self.pos)
        except struct.error as exc:
            raise CdrError("message too short") from exc
        self.pos += struct.calcsize(fmt)
        return value

    def uint32(self) -> int:
        return self._take("<I", 4)[0]

    def int32(self) -> int:
        return self._take("<i", 4)[0]

    def string(self) -> str:
        length = self.uint32()
        raw = bytes(self.data[self.pos:self.pos + length])
        if len(raw) != length:
            raise CdrError("string runs past the end")
        self.pos += length
        return raw[:-1].decode("utf-8", errors="replace")

    def float64s(self, count: int) -> tuple[int, list[float]]:
        """Offset of the first value (from the start of the bytes) and the values."""
        self.pos = _align(self.pos, 8)
        start = self.pos
        values = list(self._take(f"<{count}d", 8)) if count else []
        return start + HEADER_SIZE, values


def _stamp(cursor: _Cursor) -> int:
    sec = cursor.int32()
    nsec = cursor.uint32()
    return sec * 1_000_000_000 + nsec


@dataclass(frozen=True)
class PoseCovarianceBatch:
    """Decoded geometry_msgs/PoseWithCovarianceStamped messages."""

    stamp_ns: np.ndarray
    quaternion: np.ndarray
    """(N, 4) orientation (w, x, y, z)."""


def _pose_layout(data: bytes) -> int:
    """Offset of pose.position.x in a PoseWithCovarianceStamped message."""
    cursor = _Cursor(data)
    _stamp(cursor)
    cursor.string()
    offset, _ = cursor.float64s(0)
    if len(data) != offset + 8 * (3 + 4 + 36):
        raise CdrError(f"{len(data)} bytes is not a PoseWithCovarianceStamped")
    return offset


def _by_length(blobs: Sequence[bytes]) -> dict[int, list[int]]:
    groups: dict[int, list[int]] = {}
    for i, blob in enumerate(blobs):
        groups.setdefault(len(blob), []).append(i)
    return groups


def _rows(blobs: Sequence[bytes], indices: list[int], length: int) -> np.ndarray:
    """(len(indices), length) uint8 rows of equal-length messages; checks the encapsulation."""
    raw = np.frombuffer(b"".join(blobs[i] for i in indices), dtype=np.uint8).reshape(len(indices), length)
    if np.any(raw[:, :2] != np.frombuffer(ENCAPSULATION, dtype=np.uint8)):
        raise CdrError("not little-endian CDR")
    return raw


def _stamps(raw: np.ndarray) -> np.ndarray:
    """header.stamp [ns] of each row."""
    sec = raw[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = raw[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


def decode_pose_covariance(blobs: Sequence[bytes]) -> PoseCovarianceBatch:
    """Decode PoseWithCovarianceStamped messages; raises CdrError on malformed bytes."""
    n = len(blobs)
    stamps = np.empty(n, dtype=np.int64)
    quaternion = np.empty((n, 4))
    for length, indices in _by_length(blobs).items():
        offset = _pose_layout(blobs[indices[0]])
        raw = _rows(blobs, indices, length)
        stamps[indices] = _stamps(raw)
        orientation = raw[:, offset + 24:offset + 56].copy().view("<f8")  # after position (3 doubles)
        quaternion[indices] = orientation[:, [3, 0, 1, 2]]  # ROS (x, y, z, w) -> (w, x, y, z)
    return PoseCovarianceBatch(stamps, quaternion)


@dataclass(frozen=True)
class JointStateBatch:
    """Decoded sensor_msgs/JointState messages that share one list of names."""

    stamp_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    """(N, len(names))."""


def _joint_layout(data: bytes) -> tuple[tuple[str, ...], int, list[tuple[int, int]]]:
    """(names, offset of the positions, byte ranges of the name strings with their lengths)."""
    cursor = _Cursor(data)
    _stamp(cursor)
    cursor.string()
    spans, names = [], []
    for _ in range(cursor.uint32()):
        start = _align(cursor.pos, 4) + HEADER_SIZE
        names.append(cursor.string())
        spans.append((start, cursor.pos + HEADER_SIZE))
    count = cursor.uint32()
    if count != len(names):
        raise CdrError(f"JointState with {len(names)} names but {count} positions")
    offset, _ = cursor.float64s(count)
    return tuple(names), offset, spans


def decode_joint_states(blobs: Sequence[bytes]) -> JointStateBatch:
    """Decode JointState messages; all must carry the names of the first one."""
    if not blobs:
        return JointStateBatch(np.empty(0, dtype=np.int64), (), np.empty((0, 0)))
    names = _joint_layout(blobs[0])[0]
    n = len(blobs)
    stamps = np.empty(n, dtype=np.int64)
    position = np.empty((n, len(names)))
    for length, indices in _by_length(blobs).items():
        these, offset, spans = _joint_layout(blobs[indices[0]])
        raw = _rows(blobs, indices, length)
        if these != names or any(np.any(raw[:, a:b] != raw[0, a:b]) for a, b in spans):
            raise CdrError(f"JointState names changed from {names}")
        stamps[indices] = _stamps(raw)
        position[indices] = raw[:, offset:offset + 8 * len(names)].copy().view("<f8")
    return JointStateBatch(stamps, names, position)
