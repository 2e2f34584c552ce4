"""Gross frames of a measured attitude: marker swaps, flips and tracking jumps of a few frames.

A motion-capture system that swaps or flips a marker for 1-6 frames reports attitudes 15-180 deg
off; the cone fit of a window (rig_analysis.nutation) takes them as motion, and a few dozen such
frames in a recording moved T_nut by +120 % here. They show in the body rate between frames,
r_k = rotvec(q_k^-1 q_{k+1}) / dt_k (rad/s, marker frame): the spin, nutation and noise change it
smoothly from step to step, a gross frame makes it jump on the way in and on the way out.

A step is *bad* when r_k is further than GATE robust standard deviations (1.4826 x the median
deviation, over the data given) from the running median of RUNNING_STEPS steps about it. Bad
steps at most MAX_RUN steps apart form one event, and the frames inside an event are gross: a
frame between a jump in and a jump out (whatever happens between, a constant offset included).
Within MAX_RUN steps of either end of the data (a window's edge cuts an event in two) the frames
between an event and that end are gross too. A lone bad step elsewhere (the data's own
discontinuity) marks nothing.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import median_filter

GATE = 10.0
"""Robust standard deviations beyond which a step's body rate is bad."""
RUNNING_STEPS = 11
"""Steps of the running median the rates are compared with (0.11 s at 100 Hz: it follows the
spin-up and the nutation, not a jump of a few frames)."""
MAX_RUN = 8
"""Longest run of gross frames recognised [frames]."""
MIN_STEPS = 3 * RUNNING_STEPS
"""Fewest steps for a robust scale; shorter data are not gated."""


def step_rates(t_s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N-1, 3) body rates between consecutive unit quaternions (w, x, y, z) [rad/s]."""
    w1, v1 = q[:-1, 0], q[:-1, 1:]
    w2, v2 = q[1:, 0], q[1:, 1:]
    dw = w1 * w2 + np.sum(v1 * v2, axis=1)  # q1^-1 q2: conj(q1) * q2
    dv = w1[:, None] * v2 - w2[:, None] * v1 - np.cross(v1, v2)
    sign = np.where(dw < 0.0, -1.0, 1.0)  # q and -q are one attitude: the shorter rotation
    dw, dv = dw * sign, dv * sign[:, None]
    norm = np.linalg.norm(dv, axis=1)
    angle = 2.0 * np.arctan2(norm, dw)
    scale = np.where(norm > 0.0, angle / np.where(norm > 0.0, norm, 1.0), 2.0)
    dt = np.diff(t_s)
    return scale[:, None] * dv / np.where(dt > 0.0, dt, np.inf)[:, None]


def gross_mask(t_s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N,) True for the gross frames of unit quaternions ``q`` (N, 4) at stamps ``t_s`` (module
    docstring)."""
    n = len(t_s)
    gross = np.zeros(n, bool)
    if n - 1 < MIN_STEPS:
        return gross
    rates = step_rates(t_s, q)
    reference = median_filter(rates, size=(RUNNING_STEPS, 1), mode="mirror")  # no edge copies
    deviation = np.linalg.norm(rates - reference, axis=1)
    scale = 1.4826 * float(np.median(deviation))
    if not scale > 0.0:
        return gross
    bad = np.flatnonzero(deviation > GATE * scale)
    if len(bad) == 0:
        return gross
    events = np.split(bad, np.flatnonzero(np.diff(bad) > MAX_RUN) + 1)
    for steps in events:
        first, last = int(steps[0]), int(steps[-1])
        gross[first + 1:last + 1] = True  # step k leads from frame k to frame k + 1 (none if lone)
        if first < MAX_RUN:
            gross[:first + 1] = True
        if last >= n - 1 - MAX_RUN:
            gross[last + 1:] = True
    return gross
