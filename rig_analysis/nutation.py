"""Nutation angle from measured attitude alone.

Between energy-dissipating events the spin axis Z_1 traces a cone about the angular momentum.
Over each window of ``window_s`` the axis direction (unit vector in the sensor frame) is
projected on the tangent plane of its mean direction and fitted, as a complex signal s(t), by

    s(t) = c0 + c1 (t - t_c) + A exp(i w (t - t_c)) + B exp(-i w (t - t_c))

with w the coning rate found from the window's own spectrum. theta_nut = asin|A| (the cone's
half-angle). The moving centre c0 + c1 t absorbs the slow precession on the ground and the sensor's
bias and drift (a constant or slow rotation moves the cone, not its half-angle); white noise is
orthogonal to the harmonic terms, so it adds scatter but (to first order) no bias. Gaps, dropouts
and irregular stamps are fine: the fit uses whatever samples the window holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_WINDOW_S = 4.0
"""Five nutation periods of the nominal rig (1.26 Hz in the inertial frame)."""
MIN_FILL = 0.5
"""A window is used only if it holds at least this fraction of the samples its length implies at
the window's own median sample spacing."""
MIN_SAMPLES = 24
"""Fewest samples per window: 9 real parameters and enough residual degrees of freedom."""
MIN_CONING_HZ = 0.2
"""Spectral peaks below this are the precession or the drift, not the nutation."""
SPECTRUM_LENGTH = 4096
"""Zero-padded FFT length for the coarse coning-rate search."""
REFINE_ITERATIONS = 40
"""Golden-section steps refining the coning rate (brackets shrink to ~1e-9 of their width)."""
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class NutationSample:
    """theta_nut estimated over one window."""

    t_s: float
    """Window centre [s] (stamp time base)."""
    theta_rad: float
    sigma_rad: float
    """1-sigma uncertainty of theta from the fit residuals [rad]."""
    coning_hz: float
    """Coning rate of the spin axis in the sensor frame (signed: + counter-clockwise about Z) [Hz]."""
    n_samples: int


def spin_axis(quaternions: np.ndarray) -> np.ndarray:
    """(N, 3) body Z axis in the sensor frame from body->sensor quaternions (N, 4) (w, x, y, z)."""
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def _tangent_signal(axes: np.ndarray) -> np.ndarray:
    """Complex coordinates of unit vectors on the tangent plane at their mean direction."""
    mean = axes.mean(axis=0)
    mean /= np.linalg.norm(mean)
    helper = np.array([1.0, 0.0, 0.0]) if abs(mean[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, mean)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mean, e1)
    return axes @ e1 + 1j * (axes @ e2)


def _design(tau: np.ndarray, omega: float) -> np.ndarray:
    rot = np.exp(1j * omega * tau)
    return np.column_stack([np.ones_like(rot), tau, rot, np.conj(rot)])


def _fit(tau: np.ndarray, signal: np.ndarray, omega: float) -> tuple[np.ndarray, np.ndarray]:
    design = _design(tau, omega)
    coef, *_ = np.linalg.lstsq(design, signal, rcond=None)
    return coef, signal - design @ coef


def _coarse_rate(tau: np.ndarray, signal: np.ndarray) -> float:
    """Coning rate [rad/s] at the largest spectral peak above MIN_CONING_HZ (uniform-grid FFT)."""
    period = float(np.median(np.diff(tau)))
    grid = np.arange(tau[0], tau[-1] + 0.5 * period, period)
    detrended = signal - np.polyval(np.polyfit(tau, signal, 1), tau)
    resampled = np.interp(grid, tau, detrended.real) + 1j * np.interp(grid, tau, detrended.imag)
    n = max(SPECTRUM_LENGTH, len(grid))
    spectrum = np.abs(np.fft.fft(resampled * np.hanning(len(grid)), n))
    freqs = np.fft.fftfreq(n, period)
    spectrum[np.abs(freqs) < MIN_CONING_HZ] = 0.0
    return 2.0 * math.pi * float(freqs[np.argmax(spectrum)])


def _refine_rate(tau: np.ndarray, signal: np.ndarray, omega: float, half_width: float) -> float:
    """Coning rate maximising |A| within omega +- half_width (golden-section search)."""
    def amplitude(w: float) -> float:
        return abs(_fit(tau, signal, w)[0][2])

    lo, hi = omega - half_width, omega + half_width
    a, b = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    fa, fb = amplitude(a), amplitude(b)
    for _ in range(REFINE_ITERATIONS):
        if fa > fb:
            hi, b, fb = b, a, fa
            a = hi - GOLDEN * (hi - lo)
            fa = amplitude(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + GOLDEN * (hi - lo)
            fb = amplitude(b)
    return 0.5 * (lo + hi)


def fit_window(t_s: np.ndarray, axes: np.ndarray) -> NutationSample | None:
    """Cone fit of spin-axis directions ``axes`` (N, 3) at times ``t_s`` (N,); None if too few."""
    if len(t_s) < MIN_SAMPLES:
        return None
    t_c = float(t_s.mean())
    tau = t_s - t_c
    signal = _tangent_signal(axes)
    coarse = _coarse_rate(tau, signal)
    span = float(tau[-1] - tau[0])
    omega = _refine_rate(tau, signal, coarse, half_width=2.0 * math.pi / span)
    coef, resid = _fit(tau, signal, omega)
    amplitude = abs(coef[2])
    if not 0.0 < amplitude < 1.0:
        return None
    dof = max(2 * len(tau) - 9, 1)  # 2 N real residuals, 4 complex coefficients and the rate
    noise = math.sqrt(float(np.sum(np.abs(resid) ** 2)) / dof)  # per real component
    # |A| moves with the radial noise component only: var |A| = noise^2 / N; d asin(x) = dx / sqrt(1 - x^2).
    sigma = noise / math.sqrt(len(tau)) / math.sqrt(1.0 - amplitude**2)
    return NutationSample(t_c, math.asin(amplitude), sigma, omega / (2.0 * math.pi), len(tau))


class NutationEstimator:
    """Streaming estimator: feed attitude samples in time order, collect one sample per window.

    Windows are contiguous and non-overlapping, ``[t0 + k W, t0 + (k+1) W)``, so their estimates
    have independent noise. The live node and offline replay both use this class.
    """

    def __init__(self, window_s: float = DEFAULT_WINDOW_S, t0_s: float = 0.0) -> None:
        if not window_s > 0.0:
            raise ValueError(f"window_s = {window_s} must be > 0")
        self.window_s = window_s
        self.t0_s = t0_s
        self._t = np.empty(0)
        self._axes = np.empty((0, 3))
        self._index = 0

    def add(self, t_s: np.ndarray, quaternions: np.ndarray) -> list[NutationSample]:
        """Add samples (stamps [s] ascending, quaternions (N, 4)); return windows completed."""
        t_s = np.asarray(t_s, dtype=float)
        if len(t_s) == 0:
            return []
        self._t = np.concatenate([self._t, t_s])
        self._axes = np.concatenate([self._axes, spin_axis(np.asarray(quaternions, dtype=float))])
        out = []
        while len(self._t) and self._t[-1] >= self._window_end():
            sample = self._close_window()
            if sample is not None:
                out.append(sample)
        return out

    def flush(self) -> list[NutationSample]:
        """Close the last, partial window (end of a recording)."""
        if not len(self._t):
            return []
        sample = self._close_window()
        return [sample] if sample is not None else []

    def _window_end(self) -> float:
        return self.t0_s + (self._index + 1) * self.window_s

    def _close_window(self) -> NutationSample | None:
        start, end = self._window_end() - self.window_s, self._window_end()
        first, last = np.searchsorted(self._t, [start, end])
        t_win, axes = self._t[first:last], self._axes[first:last]
        self._t, self._axes = self._t[last:], self._axes[last:]
        self._index += 1
        if len(self._t):  # skip empty windows after a gap in one step
            self._index = max(self._index, int((self._t[0] - self.t0_s) // self.window_s))
        if len(t_win) < MIN_SAMPLES:
            return None
        period = float(np.median(np.diff(t_win)))
        if len(t_win) < MIN_FILL * self.window_s / period:
            return None
        return fit_window(t_win, axes)


def estimate_series(t_s: np.ndarray, quaternions: np.ndarray, window_s: float = DEFAULT_WINDOW_S,
                    t0_s: float | None = None) -> list[NutationSample]:
    """All window estimates of a whole recording (same path as the live node)."""
    t_s = np.asarray(t_s, dtype=float)
    if len(t_s) == 0:
        return []
    estimator = NutationEstimator(window_s, float(t_s[0]) if t0_s is None else t0_s)
    return estimator.add(t_s, quaternions) + estimator.flush()
