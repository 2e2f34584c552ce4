"""The release, detected from the attitude alone: the onset of free coning after a spin-up.

During spin-up the rig's bearings hold the main body upright while it spins, so its spin axis
stays put in the sensor frame; at release it starts to cone about the angular momentum
(theta_nut(0) = ``run.initial_nutation_deg``, 0.1 deg on our rig). Two stages:

1. **Coarse: a noise-power ratio per 1 s window.** On a grid of DETECT_WINDOW_S windows from the
   first sample, the held spin axis (:mod:`rig_analysis.spin_axis`, from the quiet windows so
   far) is traced in the sensor frame and put on its tangent plane, s(t). The statistic is

       R = (power of s about its window mean)
           / (white-noise power of s, from its second differences: E|s[k+1] - 2 s[k] + s[k-1]|^2 / 6)

   A held axis leaves white noise only: R ≈ 1 (the sensor's slow drift moves it by ~0.002 deg in
   a window, nothing beside 0.02 deg of noise). A cone of half-angle theta adds up to theta^2 to
   the numerator (less the part of a slow cone that the mean takes up) and nothing to the
   second differences. A window is *quiet* if R < QUIET_RATIO
   and *coning* if R >= ONSET_RATIO. The onset window is a coning one right after at least
   MIN_QUIET_WINDOWS quiet ones (one window between them may be neither: it holds a release late
   in it), confirmed by the next window coning too: a release is a step, R jumps from ~1 to ~10
   (0.1 deg on the default sensor), where a cone growing out of the noise (data that begin after
   a release) climbs through the band between the thresholds for minutes. GIVE_UP_WINDOWS
   windows that are neither quiet nor part of an onset end the search: no release.
2. **Fine: a hinge fit.** Over the 2 s before the onset window's end, each sample time t_r is
   tried as the release in the model "axis held at P before t_r, free after"

       s(t) = P                                                          t < t_r
       s(t) = c + (P - c - D e^{iWt_r}) e^{iw(t - t_r)} + D e^{iWt} + v (t - t_r)    t >= t_r

   (a circle through P at the coning rate w, measured over the FREE_FIT_S after the onset window,
   a spin-rate wobble D and a slow drift v; P, c, D, v by linear least squares). The release is
   the t_r of the least squared residual over [onset - 2 s, onset + 1 s + FREE_FIT_S], t_r on a
   grid of the median sample spacing: a release during a dropout is still placed by when the
   circle left P (to within a nutation period if the gap is longer than one).

The detector needs the release disturbance above the noise: theta(0) >~ 3 sigma (sigma the
sensor's white noise per axis), 0.06 deg for the default sensor; a smaller cone is found only once
it has grown past that, too late. It finds the first release in the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig_analysis.nutation import DEFAULT_WINDOW_S, MIN_CONING_HZ, fit_window, spin_axis, tangent_signal
from rig_analysis.spin_axis import BlockTurn, SpinAxis, block_turn, turn_rate

DETECT_WINDOW_S = 1.0
"""Coarse window: two turns at 2 rps, and the release found to within a window before the fine fit."""
MIN_WINDOW_SAMPLES = 16
"""Fewest samples for a window's statistic (4 complex parameters and enough residuals)."""
QUIET_RATIO = 2.0
"""R below this: the axis is held (white noise gives R = 1 +- ~0.15 with 100 samples)."""
ONSET_RATIO = 4.0
"""R at or above this: the axis cones (the cone's power at least three times the noise's)."""
MIN_QUIET_WINDOWS = 3
"""Quiet windows needed before an onset counts (a spin-up seen, not the start of a free run)."""
GIVE_UP_WINDOWS = 30
"""Non-quiet windows outside any onset since the last quiet one (or the start) that end the search:
the motion was free from the start, or its cone grew out of the noise."""
FREE_FIT_S = DEFAULT_WINDOW_S
"""Data after the onset window from which the coning rate is measured [s] (one estimator window)."""
SEARCH_S = 2.0 * DETECT_WINDOW_S
"""The release is searched over this long before the onset window's end: the onset window and the
one before it, where a release late in a window may leave too small a cone to be seen [s]."""
HELD_S = DETECT_WINDOW_S
"""Held data before the search range in the hinge fit (they fix P) [s]."""


@dataclass(frozen=True)
class Release:
    """A release found in the attitude."""

    t_s: float
    """Release time [s] (stamp time base): the hinge fit's."""
    onset_window_s: float
    """Start of the coarse onset window [s]."""
    ratio: float
    """The onset window's noise-power ratio R."""
    quiet_ratio: float
    """Median R of the quiet windows before it."""
    coning_hz: float
    """Coning rate after release [Hz]: the hinge fit's w, measured over FREE_FIT_S after the onset."""


@dataclass(frozen=True)
class _Window:
    start_s: float
    ratio: float


def window_ratio(q: np.ndarray, axis: np.ndarray) -> float:
    """The noise-power ratio R of one window (see the module docstring): unit quaternions (N, 4),
    spin axis in the marker frame (3,)."""
    s = tangent_signal(spin_axis(q, axis))
    power = float(np.sum(np.abs(s - s.mean()) ** 2)) / (len(s) - 1)
    second = s[2:] - 2.0 * s[1:-1] + s[:-2]
    noise = float(np.sum(np.abs(second) ** 2)) / (6.0 * len(second))
    return power / noise if noise > 0.0 else math.inf


def onset_time(t_s: np.ndarray, s: np.ndarray, candidates: np.ndarray, omega: float, spin: float | None) -> float:
    """The hinge fit (module docstring): the candidate release time [s] with the least squared
    residual of signal ``s`` (complex, tangent plane) at stamps ``t_s``; coning rate ``omega`` and
    turn rate ``spin`` [rad/s] (None: no wobble term)."""
    t_ref = float(t_s[0])
    best, best_cost = float(candidates[0]), math.inf
    for t_r in candidates:
        free = t_s >= t_r
        tau = np.where(free, t_s - t_r, 0.0)
        rot = np.where(free, np.exp(1j * omega * tau), 1.0)
        columns = [rot, np.where(free, 1.0 - rot, 0.0), tau.astype(complex)]
        if spin is not None:
            columns.append(np.where(free, np.exp(1j * spin * (t_s - t_ref)) - np.exp(1j * spin * (t_r - t_ref)) * rot,
                                    0.0))
        design = np.column_stack(columns)
        coef, *_ = np.linalg.lstsq(design, s, rcond=None)
        cost = float(np.sum(np.abs(s - design @ coef) ** 2))
        if cost < best_cost:
            best, best_cost = float(t_r), cost
    return best


class ReleaseDetector:
    """Streaming release detector: feed attitude samples in time order (stamps [s] ascending,
    quaternions (N, 4) marker -> sensor); :meth:`add` returns the release once, when found. The
    windows lie on a grid from the first sample, so the result does not depend on the batching."""

    def __init__(self) -> None:
        self.window_s = DETECT_WINDOW_S
        self.release: Release | None = None
        self.done = False
        """True once a release was found or the search ended without one."""
        self._t0: float | None = None
        self._index = 0
        self._t = np.empty(0)
        self._q = np.empty((0, 4))
        self._axis = SpinAxis()
        """The held spin axis: from quiet windows (from every window before the first quiet one)."""
        self._quiet: list[float] = []
        """R of every quiet window."""
        self._quiet_run = 0
        """Quiet windows in a row, up to the last non-quiet ones (at most one: see _judge)."""
        self._since_quiet = 0
        self._busy = 0
        """Non-quiet windows outside any possible onset since the last quiet one."""
        self._onset: _Window | None = None
        self._confirmed = False

    def add(self, t_s: np.ndarray, quaternions: np.ndarray) -> Release | None:
        """Add samples; returns the release when this batch completes its detection."""
        if self.done or not len(t_s):
            return None
        q = np.asarray(quaternions, dtype=float)
        self._t = np.concatenate([self._t, np.asarray(t_s, dtype=float)])
        self._q = np.concatenate([self._q, q / np.linalg.norm(q, axis=1, keepdims=True)])
        if self._t0 is None:
            self._t0 = float(self._t[0])
        while not self.done and self._t[-1] >= self._end(self._index):
            if self._confirmed and self._onset is not None:
                if self._t[-1] < self._onset.start_s + self.window_s + FREE_FIT_S:
                    break
                self._fit_release()
            else:
                self._close_window()
        return self.release

    def finish(self) -> Release | None:
        """End of data: fit a confirmed onset with the data at hand."""
        if not self.done and self._confirmed:
            self._fit_release()
        return self.release

    def _end(self, index: int) -> float:
        if self._t0 is None:
            raise RuntimeError("window ends before the first sample")
        return self._t0 + (index + 1) * self.window_s

    def _close_window(self) -> None:
        start, end = self._end(self._index) - self.window_s, self._end(self._index)
        first, last = np.searchsorted(self._t, [start, end])
        t, q = self._t[first:last], self._q[first:last]
        self._index += 1
        if len(self._t) > last:  # skip empty windows after a gap in one step
            self._index = max(self._index, int((self._t[last] - self._end(-1)) // self.window_s))
        keep_from = (self._onset.start_s if self._onset is not None else end) - SEARCH_S - HELD_S
        trim = int(np.searchsorted(self._t, keep_from))
        self._t, self._q = self._t[trim:], self._q[trim:]
        if len(t) < MIN_WINDOW_SAMPLES:
            return
        turn = block_turn(t, q)
        axis = self._axis.axis(turn)
        if axis is None:
            return
        ratio = window_ratio(q, axis)
        self._judge(_Window(start, ratio), turn)

    def _judge(self, window: _Window, turn: BlockTurn) -> None:
        if window.ratio < QUIET_RATIO:
            self._axis.add(turn)
            self._quiet.append(window.ratio)
            self._quiet_run += 1
            self._since_quiet = self._busy = 0
            self._onset = None
            return
        if not self._quiet:
            self._axis.add(turn)  # no held axis seen yet: the best axis there is
        coning = window.ratio >= ONSET_RATIO
        if self._onset is not None:
            self._confirmed = coning
            if not coning:
                self._onset, self._quiet_run = None, 0
            return
        if coning and self._quiet_run >= MIN_QUIET_WINDOWS and self._since_quiet <= 1:
            self._onset = window
            return
        self._since_quiet += 1
        if self._since_quiet > 1:
            self._quiet_run = 0  # no abrupt onset: the cone grew out of the noise, or never was
        if self._quiet_run == 0:
            self._busy += 1
            self.done = self._busy >= GIVE_UP_WINDOWS

    def _fit_release(self) -> None:
        onset, axis = self._onset, self._axis.axis()
        if onset is None or axis is None:
            raise RuntimeError("a release fit needs a confirmed onset and a spin axis")
        onset_end = onset.start_s + self.window_s
        t, q = self._t, self._q
        after = (t >= onset_end) & (t < onset_end + FREE_FIT_S)
        span = (t >= onset_end - SEARCH_S - HELD_S) & (t < onset_end + FREE_FIT_S)
        self.done = True
        if after.sum() < MIN_WINDOW_SAMPLES:
            return
        spin = turn_rate(t[after], q[after])
        cone = fit_window(t[after], spin_axis(q[after], axis), spin)
        if cone is None:
            return
        omega = 2.0 * math.pi * cone.coning_hz
        t_span = t[span]
        s = tangent_signal(spin_axis(q[span], axis))
        step = float(np.median(np.diff(t_span)))  # on a grid, not at the samples: a release in a gap is found
        candidates = np.arange(onset_end - SEARCH_S, onset_end, step)
        wobble = spin if spin >= 2.0 * math.pi * MIN_CONING_HZ else None
        t_r = onset_time(t_span, s, candidates, omega, wobble)
        self.release = Release(t_r, onset.start_s, onset.ratio, float(np.median(self._quiet)),
                               cone.coning_hz)


def detect_release(t_s: np.ndarray, quaternions: np.ndarray) -> Release | None:
    """The first release in a whole recording (same path as the live session): stamps [s]
    ascending, quaternions (N, 4) marker -> sensor; None if there is none (no quiet spin-up, no
    abrupt onset, or the data end before a cone was confirmed)."""
    detector = ReleaseDetector()
    detector.add(np.asarray(t_s, dtype=float), quaternions)
    return detector.finish()
