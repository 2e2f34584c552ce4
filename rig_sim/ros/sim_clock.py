"""The rig node's sim clock, which slows down rather than run away from what the rig has sent.

Sim time runs at ``time_scale`` sim seconds per wall second from ``start()``. The node produces
frames ahead of it and publishes each message when the clock reaches its due time; when the
machine cannot keep up (the publisher, or the physics, slower than ``time_scale`` asks), the
messages would fall ever further behind the clock and pile up in memory. Instead the publisher
calls :meth:`SimClock.keep_up_with`, at least every few milliseconds, with the due time of the
oldest message not yet sent (or the exposure of the oldest frame not yet produced): the clock
then runs no more than ``max_lag_wall_s`` of wall time (times ``time_scale`` in sim time) ahead
of it, waiting there if need be, and on at ``time_scale`` once the messages have caught up. So
nothing waits longer than that, the frames queued are bounded (the physics produces only a lead
ahead of the clock), stamps stay within that lag of ``/clock``, and
:meth:`SimClock.achieved_scale` tells the time scale the machine achieved. No ROS here.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

MAX_LAG_WALL_S = 0.5
"""Longest a message may wait past its due time [s, wall] before the clock is slowed: longer than
a collector's or the scheduler's pause on a loaded machine."""


class SimClock:
    """Sim time t [s] = t0 + time_scale * (monotonic wall time - wall0), never decreasing, never
    past its ceiling (set by :meth:`keep_up_with`): there it waits, and (t0, wall0) move on with
    it. Thread-safe. ``monotonic``: injectable for tests (default time.monotonic)."""

    def __init__(self, time_scale: float, max_lag_wall_s: float = MAX_LAG_WALL_S,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.time_scale = time_scale
        """Asked for: sim seconds per wall second."""
        self.max_lag_s = max_lag_wall_s * time_scale
        """Longest the clock runs ahead of the oldest message not sent [s, sim time]."""
        self.slowed = False
        """Whether the clock has waited at its ceiling yet."""
        self._monotonic = monotonic
        self._lock = threading.Lock()
        self._t0 = self._last = 0.0
        self._wall0 = monotonic()
        self._ceiling = math.inf
        self._mark = (0.0, self._wall0)
        """(sim time, wall time) of the last :meth:`achieved_scale`."""
        self._held_since_mark = False

    def start(self) -> None:
        """Sim time 0 is now."""
        with self._lock:
            self._t0 = self._last = 0.0
            self._wall0 = self._monotonic()
            self._ceiling = math.inf
            self._mark, self._held_since_mark = (0.0, self._wall0), False

    def now(self) -> float:
        with self._lock:
            return self._now(self._monotonic())

    def wall(self, t_s: float) -> float:
        """Monotonic wall time [s] at which sim time reaches t_s (if its ceiling allows)."""
        with self._lock:
            return self._wall0 + (t_s - self._t0) / self.time_scale

    def keep_up_with(self, frontier_s: float) -> None:
        """Let the clock run at most ``max_lag_s`` ahead of ``frontier_s`` [s, sim time], the due
        time of the oldest message not yet sent (or frame not yet produced), from now until the
        next call (it waits there; never back: no lower than its last reading)."""
        with self._lock:
            wall = self._monotonic()
            self._now(wall)  # up to now, under the ceiling it had
            self._ceiling = max(frontier_s + self.max_lag_s, self._last)

    def achieved_scale(self) -> float:
        """Sim seconds per wall second since the last call (or ``start()``): ``time_scale`` exactly
        unless the clock waited at its ceiling meanwhile, then less."""
        with self._lock:
            wall = self._monotonic()
            t = self._now(wall)
            (t_mark, wall_mark), self._mark = self._mark, (t, wall)
            held, self._held_since_mark = self._held_since_mark, False
        return (t - t_mark) / (wall - wall_mark) if held and wall > wall_mark else self.time_scale

    def _now(self, wall: float) -> float:
        t = self._t0 + self.time_scale * (wall - self._wall0)
        if t > self._ceiling:  # wait there: from here on it runs from (ceiling, now)
            self._t0, self._wall0, t = self._ceiling, wall, self._ceiling
            self.slowed = self._held_since_mark = True
        self._last = max(self._last, t)
        return self._last
