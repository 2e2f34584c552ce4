"""The analysis node's recording clock: the log time of every message it writes to its MCAP file,
all on one time base (no rclpy: the node passes its ROS time in).

On wall time (``use_sim_time`` false) the log time is the node's ROS time. On sim time the first
messages can arrive before any ``/clock`` (ROS time 0, which players read as 1970): they are held
and written at the first clock's time. A rig at ``time_scale`` 1 publishes no ``/clock`` at all, so
if none has come :data:`CLOCK_GRACE_S` after the first held message, the recording falls back to
wall time for good: the held messages are written with their wall receive times, and
:attr:`LogClock.warnings` says so once, with the fix. Nothing received is ever left unwritten.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

CLOCK_GRACE_S = 2.0
"""A node on sim time that has seen no /clock this long after its first message [s, steady]
records on wall time from then on."""
STAMP_CLOCK_TOLERANCE_S = 60.0
"""Attitude stamps farther than this from the node's clock [s] mean a time-base mismatch (sim
stamps from 0 against wall time, or a rig far behind its clock): warned once."""

SIM = "sim"
"""Time base: the node followed /clock (use_sim_time) from its first message."""
WALL = "wall"
"""Time base: the node's system clock (use_sim_time false)."""
WALL_NO_CLOCK = "wall (use_sim_time, but no /clock)"
"""Time base: use_sim_time was set but no /clock came; recorded on the system clock."""

FALLBACK_WARNING = (
    "use_sim_time is true but no /clock has arrived {grace:g} s after the first message: recording on wall "
    "time from now on. use_sim_time and the rig's time_scale go together: use_sim_time:=true only when the "
    "rig runs at time_scale != 1 (it publishes /clock then; a rig in a namespace publishes <ns>/clock, followed "
    "with -r /clock:=clock); at time_scale 1 set use_sim_time:=false")
LATE_CLOCK_WARNING = ("a /clock arrived after the recording fell back to wall time: the MCAP stays on wall "
                      "time (restart the node with use_sim_time:=false, or start it after the rig)")


@dataclass
class LogClock:
    """Log times [ns] for one recording. ``sim_time``: the node's ``use_sim_time``.
    ``wall_ns`` and ``steady_s`` are injectable for tests (defaults: time.time_ns, time.monotonic)."""

    sim_time: bool
    grace_s: float = CLOCK_GRACE_S
    wall_ns: Callable[[], int] = time.time_ns
    steady_s: Callable[[], float] = time.monotonic
    base: str = field(init=False)
    warnings: list[str] = field(init=False, default_factory=list)
    """Warnings to log, each once; the caller empties the list."""
    _held: list[tuple[str, bytes, int]] = field(init=False, default_factory=list)
    _first_held_s: float | None = field(init=False, default=None)
    _late_clock_warned: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self.base = SIM if self.sim_time else WALL

    @property
    def held(self) -> int:
        """Messages waiting for the first /clock."""
        return len(self._held)

    def stamp(self, topic: str, data: bytes, ros_now_ns: int) -> list[tuple[str, bytes, int]]:
        """The ``(topic, data, log time [ns])`` to write now for a message received at ROS time
        ``ros_now_ns``, held ones first; empty while waiting for the first /clock."""
        writes = self.poll(ros_now_ns)
        if self.base == WALL_NO_CLOCK:
            return [*writes, (topic, data, self.wall_ns())]
        if ros_now_ns == 0:  # sim time before the first /clock
            if self._first_held_s is None:
                self._first_held_s = self.steady_s()
            self._held.append((topic, data, self.wall_ns()))
            return writes
        return [*writes, (topic, data, ros_now_ns)]

    def poll(self, ros_now_ns: int) -> list[tuple[str, bytes, int]]:
        """What the clock's state lets out now (call it periodically): the held messages at the
        first /clock's time, or with their wall receive times once the grace has passed."""
        if self.base == WALL_NO_CLOCK:
            if ros_now_ns != 0 and not self._late_clock_warned:
                self._late_clock_warned = True
                self.warnings.append(LATE_CLOCK_WARNING)
            return []
        if not self._held:
            return []
        if ros_now_ns != 0:
            writes = [(topic, data, ros_now_ns) for topic, data, _wall in self._held]
            self._held.clear()
            return writes
        assert self._first_held_s is not None
        if self.steady_s() - self._first_held_s < self.grace_s:
            return []
        self.base = WALL_NO_CLOCK
        self.warnings.append(FALLBACK_WARNING.format(grace=self.grace_s))
        writes, self._held = self._held, []
        return writes

    def flush(self) -> list[tuple[str, bytes, int]]:
        """At the end: whatever is still held, with its wall receive time (never dropped)."""
        if self._held and self.base == SIM:
            self.base = WALL_NO_CLOCK
        writes, self._held = self._held, []
        return writes


def stamp_mismatch(stamp_s: float, ros_now_ns: int, tolerance_s: float = STAMP_CLOCK_TOLERANCE_S) -> str:
    """Why an attitude stamp [s] does not fit the node's clock ("" if it does, or before the clock
    runs): the fix names use_sim_time and time_scale."""
    if ros_now_ns == 0:
        return ""
    offset = stamp_s - ros_now_ns * 1e-9
    if abs(offset) <= tolerance_s:
        return ""
    return (f"attitude stamps are {offset:+.0f} s from this node's clock: its time base does not match the "
            "rig's. use_sim_time and the rig's time_scale go together: use_sim_time:=true when the rig runs "
            "at time_scale != 1 (it publishes /clock), false at time_scale 1 (or for a real rig)")
