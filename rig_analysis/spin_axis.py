"""The body's spin axis in the marker frame, from the marker's measured attitude alone.

A marker (or IMU) is never mounted with its Z exactly on the body's spin axis, and a body with
products of inertia spins about its principal axis, not its geometric one. The axis is found
from the motion itself: for samples i, j a span Δt apart, the relative rotation
q_i^-1 (x) q_j (quaternions w, x, y, z, marker -> sensor) is the marker's own turn over the span,
in the marker frame at t_i, whatever the sensor frame; its rotation vector is ≈ ∫ω_M dt, the
body rate in the marker frame. Over whole body-frame nutation cycles the transverse rate averages
out and the mean rate lies along the axis the body spins about: the symmetry axis, or with
products of inertia the principal axis. A constant sensor error (bias, a tilted camera) cancels
in q_i^-1 (x) q_j exactly; white noise adds scatter of about sigma / (a quarter turn) per pair.

:func:`block_turn` takes the pairs a quarter turn apart in one block of samples (a direction
error of noise / angle, and no angle wrap: a quarter turn is far from pi); :class:`SpinAxis` sums
their rotation vectors over the blocks it is given, so its estimate depends only on those blocks,
never on how the samples were batched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig_sim.quaternion import quat_conjugate, quat_multiply, quat_to_rotvec

SPAN_TURNS = 0.25
"""Pair span as a fraction of a turn: long enough that white noise tilts a pair's axis little,
short enough that its rotation angle (pi / 2) is unambiguous."""
MAX_SPAN_FRACTION = 0.5
"""A pair span never exceeds this fraction of the block (a slow spin uses what it has)."""
MIN_BLOCK_TURN_RAD = math.pi / 2.0
"""A block that turns less than this (a rig at rest, the start of a spin-up) says nothing about
the axis and is skipped."""
RATE_TOLERANCE = 0.25
"""Pairs whose mean rate differs from the block's by more than this fraction are dropped (a pair
across a gap in the stamps, a glitch)."""
MAX_STEP_FACTOR = 3.0
"""Consecutive samples further apart than this many median steps do not measure the rate."""
MIN_PAIRS = 8
"""Fewest accepted pairs for a block to count."""


def turn_rate(t_s: np.ndarray, q: np.ndarray) -> float:
    """Median angular speed [rad/s] over consecutive samples (stamps t_s (N,) [s] ascending,
    unit quaternions q (N, 4)); 0 with fewer than two samples. Needs a sample rate above twice
    the turn rate (every turn between samples below pi)."""
    if len(t_s) < 2:
        return 0.0
    dt = np.diff(t_s)
    regular = (dt > 0.0) & (dt <= MAX_STEP_FACTOR * float(np.median(dt)))
    if not regular.any():
        return 0.0
    angle = np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(q[:-1][regular]), q[1:][regular])), axis=1)
    return float(np.median(angle / dt[regular]))


def relative_rotations(t_s: np.ndarray, q: np.ndarray, span_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(rotation vectors (M, 3) [rad] of q_i^-1 (x) q_j in the marker frame, durations (M,) [s]) for
    each sample i and the first sample j at least ``span_s`` later."""
    j = np.searchsorted(t_s, t_s + span_s)
    i = np.nonzero(j < len(t_s))[0]
    j = j[i]
    return quat_to_rotvec(quat_multiply(quat_conjugate(q[i]), q[j])), t_s[j] - t_s[i]


@dataclass(frozen=True)
class BlockTurn:
    """What one block of samples says about the spin axis."""

    rotvec_sum: np.ndarray
    """(3,) sum of the accepted pairs' rotation vectors, marker frame [rad]."""
    pairs: int
    rate_rad_s: float
    """The block's turn rate (:func:`turn_rate`) [rad/s]."""


def block_turn(t_s: np.ndarray, q: np.ndarray) -> BlockTurn:
    """The quarter-turn pairs of one block of samples (stamps [s] ascending, unit quaternions (N, 4));
    no pairs if the block turns less than MIN_BLOCK_TURN_RAD or too few pairs pass the rate check."""
    rate = turn_rate(t_s, q)
    duration = float(t_s[-1] - t_s[0]) if len(t_s) else 0.0
    none = BlockTurn(np.zeros(3), 0, rate)
    if rate * duration < MIN_BLOCK_TURN_RAD:
        return none
    span = min(SPAN_TURNS * 2.0 * math.pi / rate, MAX_SPAN_FRACTION * duration)
    rotvec, dt = relative_rotations(t_s, q, span)
    keep = np.abs(np.linalg.norm(rotvec, axis=1) / dt / rate - 1.0) <= RATE_TOLERANCE
    if keep.sum() < MIN_PAIRS:
        return none
    return BlockTurn(rotvec[keep].sum(axis=0), int(keep.sum()), rate)


class SpinAxis:
    """Running estimate of the spin axis in the marker frame (see the module docstring)."""

    def __init__(self) -> None:
        self._sum = np.zeros(3)
        self.pairs = 0
        """Pairs accepted so far."""

    def add(self, block: BlockTurn) -> None:
        self._sum = self._sum + block.rotvec_sum
        self.pairs += block.pairs

    def axis(self, block: BlockTurn | None = None) -> np.ndarray | None:
        """Unit spin axis (3,) in the marker frame, along the mean rate (right-handed about the
        spin), from the blocks added and ``block``; None before any pair."""
        total = self._sum + block.rotvec_sum if block is not None else self._sum
        norm = float(np.linalg.norm(total))
        pairs = self.pairs + (block.pairs if block is not None else 0)
        return total / norm if pairs and norm > 0.0 else None
