"""Batch decoding of the two high-rate message types from their CDR bytes, with NumPy.

Decoding 90 000 messages one by one with rclpy costs ~25 us each; these decoders read whole
columns at once. A recording's messages of one type normally share one length (the frame id and
joint names do not change), so the fields sit at fixed offsets; messages of another length are
parsed one by one. Only little-endian plain CDR (the ROS 2 default) is accepted.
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
    rotation_variance: np.ndarray
    """(N, 3) diagonal of the rotational covariance block [rad^2]."""


def _pose_layout(data: bytes) -> int:
    """Offset of pose.position.x in a PoseWithCovarianceStamped message."""
    cursor = _Cursor(data)
    _stamp(cursor)
    cursor.string()
    offset, _ = cursor.float64s(0)
    if len(data) != offset + 8 * (3 + 4 + 36):
        raise CdrError(f"{len(data)} bytes is not a PoseWithCovarianceStamped")
    return offset


def decode_pose_covariance(blobs: Sequence[bytes]) -> PoseCovarianceBatch:
    """Decode PoseWithCovarianceStamped messages; raises CdrError on malformed bytes."""
    n = len(blobs)
    stamps = np.empty(n, dtype=np.int64)
    values = np.empty((n, 43))
    by_length: dict[int, list[int]] = {}
    for i, blob in enumerate(blobs):
        by_length.setdefault(len(blob), []).append(i)
    for length, indices in by_length.items():
        offset = _pose_layout(blobs[indices[0]])
        raw = np.frombuffer(b"".join(blobs[i] for i in indices), dtype=np.uint8).reshape(len(indices), length)
        if np.any(raw[:, :2] != np.frombuffer(ENCAPSULATION, dtype=np.uint8)):
            raise CdrError("not little-endian CDR")
        sec = raw[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = raw[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
        stamps[indices] = sec * 1_000_000_000 + nsec
        values[indices] = raw[:, offset:offset + 8 * 43].copy().view("<f8")
    position_orientation, covariance = values[:, :7], values[:, 7:].reshape(n, 6, 6)
    quaternion = position_orientation[:, [6, 3, 4, 5]]  # ROS (x, y, z, w) -> (w, x, y, z)
    rotation_variance = covariance[:, [3, 4, 5], [3, 4, 5]]
    return PoseCovarianceBatch(stamps, quaternion, rotation_variance)


@dataclass(frozen=True)
class JointStateBatch:
    """Decoded sensor_msgs/JointState messages that share one list of names."""

    stamp_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    """(N, len(names))."""


def _joint_layout(data: bytes) -> tuple[tuple[str, ...], int]:
    cursor = _Cursor(data)
    _stamp(cursor)
    cursor.string()
    names = tuple(cursor.string() for _ in range(cursor.uint32()))
    count = cursor.uint32()
    if count != len(names):
        raise CdrError(f"JointState with {len(names)} names but {count} positions")
    offset, _ = cursor.float64s(count)
    return names, offset


def decode_joint_states(blobs: Sequence[bytes]) -> JointStateBatch:
    """Decode JointState messages; all must carry the names of the first one."""
    if not blobs:
        return JointStateBatch(np.empty(0, dtype=np.int64), (), np.empty((0, 0)))
    names, _ = _joint_layout(blobs[0])
    n = len(blobs)
    stamps = np.empty(n, dtype=np.int64)
    position = np.empty((n, len(names)))
    for i, blob in enumerate(blobs):
        if i == 0 or len(blob) != len(blobs[0]):
            these, offset = _joint_layout(blob)
            if these != names:
                raise CdrError(f"JointState names changed from {names} to {these}")
        cursor = _Cursor(blob)
        stamps[i] = _stamp(cursor)
        position[i] = np.frombuffer(blob, dtype="<f8", count=len(names), offset=offset)
    return JointStateBatch(stamps, names, position)
