"""The rig's sim clock slows down rather than let a slow publisher's backlog grow (issue 21, item 3).

Before, the rig node's clock ran at time_scale whatever was sent: at ``preset:=water
time_scale:=20`` on a loaded machine the frames waiting to be published grew without bound (RSS
0.96 -> 1.2 GB in 3 min) and the stamps fell thousands of sim seconds behind /clock. Here the
node's loop is played on a fake wall clock (no ROS, no real time): a physics worker that produces
a lead ahead of the clock, as the node's does, and a publisher that sends at most so many messages
per wall second."""

from __future__ import annotations

import math
import signal
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from rig_ros.interface import RIG_STATUS_NAME
from rig_sim.ros.node import BEHIND_WARNING
from rig_sim.ros.sim_clock import SimClock

from ros_helpers import NodeProcess, RosProbe, module_command, wait_until

RATE_HZ = 100.0
"""Frames per sim second (one message each)."""
LEAD_S = 0.5
"""The worker produces this much wall time ahead of the clock (the node's LEAD_WALL_S)."""
STEP_S = 0.01
"""Wall time per step of the loop [s]."""
LAG_WALL_S = 0.5
UNREACHABLE_SCALE = 1000.0
"""100 000 frames per wall second asked of the rig node: no machine keeps up."""
ARRIVAL_TIMEOUT_S = 120.0


class FakeWall:
    """A monotonic wall clock moved by hand."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@dataclass
class Run:
    clock_s: list[float] = field(default_factory=list)
    """The clock's reading at each step's publication [s, sim]."""
    queued: list[int] = field(default_factory=list)
    """Frames produced and not yet published, after each step."""
    lag_s: list[float] = field(default_factory=list)
    """How far the clock was ahead of the oldest unpublished frame after each step [s, sim]."""
    published: int = 0
    slowed: bool = False
    achieved: list[float] = field(default_factory=list)
    """The achieved scale of each wall second."""


def run(time_scale: float, messages_per_s: float, wall_s: float) -> Run:
    """The worker and the publisher for ``wall_s`` of fake wall time."""
    wall = FakeWall()
    clock = SimClock(time_scale, max_lag_wall_s=LAG_WALL_S, monotonic=wall)
    clock.start()
    outbox: deque[float] = deque()
    next_frame = 0
    result = Run()
    budget = 0.0
    steps_per_s = round(1.0 / STEP_S)
    for step in range(round(wall_s / STEP_S)):
        wall.t += STEP_S
        while next_frame / RATE_HZ <= clock.now() + LEAD_S * time_scale:  # the physics worker
            outbox.append(next_frame / RATE_HZ)
            next_frame += 1
        frontier = min(outbox[0] if outbox else math.inf, next_frame / RATE_HZ)
        clock.keep_up_with(frontier)
        t = clock.now()
        budget = min(budget + messages_per_s * STEP_S, messages_per_s * STEP_S)
        while outbox and outbox[0] <= t and budget >= 1.0:  # the publisher: what is due, as far as it can
            outbox.popleft()
            budget -= 1.0
            result.published += 1
        result.clock_s.append(t)
        result.queued.append(len(outbox))
        result.lag_s.append(t - min(outbox[0] if outbox else math.inf, next_frame / RATE_HZ))
        if (step + 1) % steps_per_s == 0:
            result.achieved.append(clock.achieved_scale())
    result.slowed = clock.slowed
    return result


def test_a_publisher_that_keeps_up_leaves_the_clock_alone():
    result = run(time_scale=20.0, messages_per_s=4000.0, wall_s=20.0)
    assert not result.slowed and result.achieved == [20.0] * 20
    assert result.clock_s[-1] == pytest.approx(20.0 * 20.0)
    assert max(result.lag_s) <= 0.0  # nothing waits past its due time


def test_a_slow_publisher_slows_the_clock_and_its_backlog_stays_bounded():
    """2000 frames per wall second asked for, 1200 sent: the backlog and the lag stop growing, the
    clock runs at the scale the publisher achieves (1200 / 100 Hz = 12), never backwards."""
    result = run(time_scale=20.0, messages_per_s=1200.0, wall_s=60.0)
    clock = np.array(result.clock_s)
    assert np.all(np.diff(clock) >= 0.0)
    assert result.slowed
    assert max(result.lag_s) <= LAG_WALL_S * 20.0 + 1e-9  # stamps within 0.5 s of wall time of the clock
    bound = (LAG_WALL_S + LEAD_S) * 20.0 * RATE_HZ + 1
    assert max(result.queued) <= bound
    first, last = result.queued[: len(result.queued) // 2], result.queued[len(result.queued) // 2:]
    assert max(last) <= max(first)  # not growing
    assert result.achieved[5:] == pytest.approx([12.0] * (len(result.achieved) - 5), rel=0.02)
    assert clock[-1] == pytest.approx(result.published / RATE_HZ, abs=LAG_WALL_S * 20.0)


def test_a_slow_physics_worker_slows_the_clock_too():
    """Frames not produced yet count as waiting: a worker that falls behind holds the clock."""
    wall = FakeWall()
    clock = SimClock(10.0, max_lag_wall_s=LAG_WALL_S, monotonic=wall)
    clock.start()
    produced_s = 0.0
    for step in range(1000):
        wall.t += STEP_S
        produced_s += 5.0 * STEP_S  # the physics: 5 sim seconds per wall second
        clock.keep_up_with(produced_s)
        assert clock.now() - produced_s <= LAG_WALL_S * 10.0 + 1e-9
        if step == 499:
            clock.achieved_scale()  # from here on: held all the time
    assert clock.slowed and clock.achieved_scale() == pytest.approx(5.0, rel=1e-6)


def test_the_clock_waits_at_its_ceiling_never_goes_back_and_maps_to_wall_time():
    wall = FakeWall()
    clock = SimClock(4.0, max_lag_wall_s=0.25, monotonic=wall)
    clock.start()
    wall.t += 10.0
    assert clock.now() == pytest.approx(40.0)
    clock.keep_up_with(39.5)  # within 0.25 s x 4 of it: runs on, up to 40.5
    assert not clock.slowed
    wall.t += 1.0
    assert clock.now() == pytest.approx(40.5) and clock.slowed  # it waited there
    clock.keep_up_with(20.0)
    wall.t += 1.0
    assert clock.now() == pytest.approx(40.5)  # held at its last reading
    wall.t += 1.0
    clock.keep_up_with(100.0)  # caught up: on from 40.5, at 4x
    assert clock.now() == pytest.approx(40.5)
    wall.t += 1.0
    assert clock.now() == pytest.approx(44.5) and clock.wall(48.5) == pytest.approx(wall.t + 1.0)
    assert clock.achieved_scale() == pytest.approx(44.5 / 14.0)
    wall.t += 1.0
    assert clock.achieved_scale() == 4.0  # not held since


def test_a_rig_node_that_cannot_keep_up_slows_its_clock_and_says_so(tmp_path, ros_env):
    """The node at time_scale 1000: its reports keep coming, WARN with the scale achieved, and
    its log says so once (before: nothing said, the reports late behind an ever longer queue)."""
    with RosProbe("behind") as probe:
        reports = probe.record(DiagnosticArray, "/diagnostics")

        def slowed() -> list[DiagnosticStatus]:
            return [s for m in reports.messages() for s in m.status
                    if s.name == RIG_STATUS_NAME and s.level == DiagnosticStatus.WARN]

        command = module_command("rig_sim.ros.node", "-p", f"time_scale:={UNREACHABLE_SCALE}")
        with NodeProcess(command, ros_env, tmp_path / "rig.log") as rig:
            assert wait_until(lambda: len(slowed()) >= 2 or not rig.running(), ARRIVAL_TIMEOUT_S), rig.output()
            end = rig.stop(signal.SIGINT)
    assert end.returncode == 0, end.output
    assert end.output.count(BEHIND_WARNING.split("{")[0]) == 1, end.output
    for status in slowed():
        values = {kv.key: kv.value for kv in status.values}
        assert float(values["time_scale"]) == UNREACHABLE_SCALE
        assert 0.0 <= float(values["time_scale_achieved"]) < UNREACHABLE_SCALE
        assert "slowed to time_scale" in status.message
