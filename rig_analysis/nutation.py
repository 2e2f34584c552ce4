"""Nutation angle from measured attitude alone.

Between energy-dissipating events the body's spin axis traces a cone about the angular momentum.
The axis is not assumed to be the sensor's Z: :mod:`rig_analysis.spin_axis` finds it in the
marker frame from the motion (the mean rotation axis; with products of inertia the principal
axis), window by window over the first AXIS_SPAN_S of turning data, then holds it (it is fixed in
the body): window k's axis depends only on the samples up to its end, and a gap later on changes
no other window. Over each window of ``window_s``
that axis, turned into the sensor frame by the measured attitude, is projected on the tangent
plane of its mean direction and fitted, as a complex signal s(t), by

    s(t) = c0 + c1 (t - t_c) + A exp(i w (t - t_c)) + B exp(-i w (t - t_c))
           + D exp(i W (t - t_c)) + E exp(-i W (t - t_c))

with w the coning rate found from the window's own spectrum (away from the spin rate) and W the
window's turn rate (:func:`rig_analysis.spin_axis.turn_rate`). theta_nut = asin|A| (the cone's
half-angle). The D, E terms take up what is left of the marker's spin-rate wobble: an axis
estimate off by delta makes the traced vector circle at the spin rate with radius delta. The
moving centre c0 + c1 t absorbs the slow precession on the ground and the sensor's bias and drift
(a constant or slow rotation of the sensor frame moves the cone, not its half-angle); white noise
is orthogonal to the harmonic terms, so it adds scatter but (to first order) no bias. Gaps,
dropouts and irregular stamps are fine: the fit uses whatever samples the window holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rig_analysis.gross_frames import gross_mask
from rig_analysis.spin_axis import SpinAxis, block_turn
from rig_sim.quaternion import rotate

DEFAULT_WINDOW_S = 4.0
"""Five nutation periods of the nominal rig (1.26 Hz in the inertial frame)."""
MIN_FILL = 0.5
"""A window is used only if it holds at least this fraction of the samples its length implies at
the window's own median sample spacing."""
MIN_SAMPLES = 24
"""Fewest samples per window: 14 real parameters and enough residual degrees of freedom."""
MIN_CONING_HZ = 0.2
"""Spectral peaks below this are the precession or the drift, not the nutation."""
SPIN_GUARD_BINS = 2.0
"""The coning-rate search skips +-this many 1/window bins about +-the turn rate (the Hann
window's main lobe): the spin-rate wobble is not the cone."""
SPECTRUM_LENGTH = 4096
"""Zero-padded FFT length for the coarse coning-rate search."""
REFINE_ITERATIONS = 40
"""Golden-section steps refining the coning rate (brackets shrink to ~1e-9 of their width)."""
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
AXIS_SPAN_S = 20.0
"""Turning data the spin axis is estimated from [s]: ~8000 quarter-turn pairs at 100 Hz, which pin
it to ~0.003 deg with the default sensor (the wobble that leaves is 1/30 of the smallest cone)."""
BODY_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class NutationSample:
    """theta_nut estimated over one window."""

    t_s: float
    """Window centre [s] (stamp time base)."""
    theta_rad: float
    sigma_rad: float
    """1-sigma uncertainty of theta from the fit residuals [rad]."""
    coning_hz: float
    """Coning rate of the spin axis in the sensor frame (signed: + counter-clockwise about the
    spin's own direction, the mean rate) [Hz]."""
    n_samples: int
    n_gross: int = 0
    """Gross frames of the window left out of the fit (rig_analysis.gross_frames)."""


def spin_axis(quaternions: np.ndarray, axis_m: np.ndarray = BODY_Z) -> np.ndarray:
    """(N, 3) the unit vector ``axis_m`` of the marker frame (default its Z) in the sensor frame,
    from marker -> sensor quaternions (N, 4) (w, x, y, z)."""
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    return rotate(q, np.broadcast_to(axis_m, (len(q), 3)))


def tangent_signal(axes: np.ndarray) -> np.ndarray:
    """Complex coordinates of unit vectors on the tangent plane at their mean direction."""
    mean = axes.mean(axis=0)
    mean /= np.linalg.norm(mean)
    helper = np.array([1.0, 0.0, 0.0]) if abs(mean[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, mean)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mean, e1)
    return axes @ e1 + 1j * (axes @ e2)


class _WindowModel:
    """Least squares of one window's signal on the cone model at trial coning rates: the fixed
    columns (centre, drift, spin wobble) are set up once, each trial adds exp(+-i w tau)."""

    def __init__(self, tau: np.ndarray, signal: np.ndarray, spin_rad_s: float | None) -> None:
        fixed = [np.ones(len(tau), dtype=complex), tau.astype(complex)]
        if spin_rad_s is not None:
            wobble = np.exp(1j * spin_rad_s * tau)
            fixed += [wobble, np.conj(wobble)]
        self.tau, self.signal = tau, signal
        self.fixed = np.column_stack(fixed)
        self._gram_fixed = self.fixed.conj().T @ self.fixed
        self._rhs_fixed = self.fixed.conj().T @ signal

    @property
    def n_params(self) -> int:
        """Real parameters: two per complex coefficient, and the coning rate."""
        return 2 * (self.fixed.shape[1] + 2) + 1

    def fit(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """(coefficients: A, B, then the fixed columns', residuals) at coning rate omega [rad/s]."""
        rot = np.exp(1j * omega * self.tau)
        cone = np.column_stack([rot, np.conj(rot)])
        cross = self.fixed.conj().T @ cone
        gram = np.block([[cone.conj().T @ cone, cross.conj().T], [cross, self._gram_fixed]])
        rhs = np.concatenate([cone.conj().T @ self.signal, self._rhs_fixed])
        coef = np.linalg.solve(gram, rhs)
        return coef, self.signal - cone @ coef[:2] - self.fixed @ coef[2:]

    def amplitude(self, omega: float) -> float:
        return abs(self.fit(omega)[0][0])


def _coarse_rate(tau: np.ndarray, signal: np.ndarray, spin_rad_s: float | None) -> float:
    """Coning rate [rad/s] at the largest spectral peak above MIN_CONING_HZ and away from +-the
    turn rate (uniform-grid FFT)."""
    period = float(np.median(np.diff(tau)))
    grid = np.arange(tau[0], tau[-1] + 0.5 * period, period)
    detrended = signal - np.polyval(np.polyfit(tau, signal, 1), tau)
    resampled = np.interp(grid, tau, detrended.real) + 1j * np.interp(grid, tau, detrended.imag)
    n = max(SPECTRUM_LENGTH, len(grid))
    spectrum = np.abs(np.fft.fft(resampled * np.hanning(len(grid)), n))
    freqs = np.fft.fftfreq(n, period)
    spectrum[np.abs(freqs) < MIN_CONING_HZ] = 0.0
    if spin_rad_s is not None:
        guard = SPIN_GUARD_BINS / float(tau[-1] - tau[0])
        spin_hz = spin_rad_s / (2.0 * math.pi)
        spectrum[(np.abs(freqs - spin_hz) < guard) | (np.abs(freqs + spin_hz) < guard)] = 0.0
    return 2.0 * math.pi * float(freqs[np.argmax(spectrum)])


def _refine_rate(model: _WindowModel, omega: float, half_width: float) -> float:
    """Coning rate maximising |A| within omega +- half_width (golden-section search)."""
    lo, hi = omega - half_width, omega + half_width
    a, b = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    fa, fb = model.amplitude(a), model.amplitude(b)
    for _ in range(REFINE_ITERATIONS):
        if fa > fb:
            hi, b, fb = b, a, fa
            a = hi - GOLDEN * (hi - lo)
            fa = model.amplitude(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + GOLDEN * (hi - lo)
            fb = model.amplitude(b)
    return 0.5 * (lo + hi)


def fit_window(t_s: np.ndarray, axes: np.ndarray, spin_rad_s: float | None = None) -> NutationSample | None:
    """Cone fit of spin-axis directions ``axes`` (N, 3) at times ``t_s`` (N,); None if too few.
    ``spin_rad_s``: the turn rate [rad/s] whose wobble the model takes up (None: no wobble terms,
    nor below the spectral floor MIN_CONING_HZ, where they would duplicate the moving centre)."""
    if len(t_s) < MIN_SAMPLES:
        return None
    t_c = float(t_s.mean())
    tau = t_s - t_c
    span = float(tau[-1] - tau[0])
    if spin_rad_s is not None and abs(spin_rad_s) < 2.0 * math.pi * MIN_CONING_HZ:
        spin_rad_s = None
    signal = tangent_signal(axes)
    model = _WindowModel(tau, signal, spin_rad_s)
    omega = _refine_rate(model, _coarse_rate(tau, signal, spin_rad_s), half_width=2.0 * math.pi / span)
    coef, resid = model.fit(omega)
    amplitude = abs(coef[0])
    if not 0.0 < amplitude < 1.0:
        return None
    dof = max(2 * len(tau) - model.n_params, 1)  # 2 N real residuals
    noise = math.sqrt(float(np.sum(np.abs(resid) ** 2)) / dof)  # per real component
    # |A| moves with the radial noise component only: var |A| = noise^2 / N; d asin(x) = dx / sqrt(1 - x^2).
    sigma = noise / math.sqrt(len(tau)) / math.sqrt(1.0 - amplitude**2)
    return NutationSample(t_c, math.asin(amplitude), sigma, omega / (2.0 * math.pi), len(tau))


class WindowBuffer:
    """Samples (stamps [s] ascending, values (N, width)) cut into the contiguous windows
    ``[t0 + k W, t0 + (k+1) W)``; a window is handed out once a later sample shows it complete,
    whatever the batching. Empty windows after a gap are skipped."""

    def __init__(self, window_s: float, t0_s: float, width: int) -> None:
        self.window_s, self.t0_s = window_s, t0_s
        self._t = np.empty(0)
        self._v = np.empty((0, width))
        self._index = 0

    def add(self, t_s: np.ndarray, values: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Append samples; the (stamps, values) of every window they complete."""
        self._t = np.concatenate([self._t, t_s])
        self._v = np.concatenate([self._v, values])
        out = []
        while len(self._t) and self._t[-1] >= self._window_end():
            out.append(self._close_window())
        return out

    def flush(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The last, partial window (end of a recording), if it holds samples."""
        return [self._close_window()] if len(self._t) else []

    def _window_end(self) -> float:
        return self.t0_s + (self._index + 1) * self.window_s

    def _close_window(self) -> tuple[np.ndarray, np.ndarray]:
        start, end = self._window_end() - self.window_s, self._window_end()
        first, last = np.searchsorted(self._t, [start, end])
        window = self._t[first:last], self._v[first:last]
        self._t, self._v = self._t[last:], self._v[last:]
        self._index += 1
        if len(self._t):  # skip empty windows after a gap in one step
            self._index = max(self._index, int((self._t[0] - self.t0_s) // self.window_s))
        return window


class NutationEstimator:
    """Streaming estimator: feed attitude samples in time order, collect one sample per window.

    Windows are contiguous and non-overlapping, ``[t0 + k W, t0 + (k+1) W)``, so their estimates
    have independent noise. Window k's spin axis comes from the samples of windows 0..k (the
    first AXIS_SPAN_S of them), so the estimates do not depend on how the samples are batched.
    The live node and offline replay both use this class.
    """

    def __init__(self, window_s: float = DEFAULT_WINDOW_S, t0_s: float = 0.0) -> None:
        if not window_s > 0.0:
            raise ValueError(f"window_s = {window_s} must be > 0")
        self.window_s = window_s
        self.t0_s = t0_s
        self.spin_axis = SpinAxis()
        """The spin axis in the marker frame, from the first AXIS_SPAN_S of turning data."""
        self._axis_span_s = 0.0
        self._windows = WindowBuffer(window_s, t0_s, 4)

    def add(self, t_s: np.ndarray, quaternions: np.ndarray) -> list[NutationSample]:
        """Add samples (stamps [s] ascending, quaternions (N, 4), marker -> sensor); return windows
        completed."""
        t_s = np.asarray(t_s, dtype=float)
        if len(t_s) == 0:
            return []
        q = np.asarray(quaternions, dtype=float)
        return self._samples(self._windows.add(t_s, q / np.linalg.norm(q, axis=1, keepdims=True)))

    def flush(self) -> list[NutationSample]:
        """Close the last, partial window (end of a recording)."""
        return self._samples(self._windows.flush())

    def _samples(self, windows: list[tuple[np.ndarray, np.ndarray]]) -> list[NutationSample]:
        return [sample for t_win, q_win in windows if (sample := self._window_sample(t_win, q_win)) is not None]

    def _window_sample(self, t_win: np.ndarray, q_win: np.ndarray) -> NutationSample | None:
        gross = gross_mask(t_win, q_win)
        if gross.any():
            t_win, q_win = t_win[~gross], q_win[~gross]
        turn = block_turn(t_win, q_win)
        if turn.pairs and self._axis_span_s < AXIS_SPAN_S:
            self.spin_axis.add(turn)
            self._axis_span_s += float(t_win[-1] - t_win[0])
        axis = self.spin_axis.axis()
        if len(t_win) < MIN_SAMPLES or axis is None:
            return None
        period = float(np.median(np.diff(t_win)))
        if len(t_win) < MIN_FILL * self.window_s / period:
            return None
        sample = fit_window(t_win, spin_axis(q_win, axis), turn.rate_rad_s)
        return sample if sample is None or not gross.any() else replace(sample, n_gross=int(gross.sum()))


def estimate_series(t_s: np.ndarray, quaternions: np.ndarray, window_s: float = DEFAULT_WINDOW_S,
                    t0_s: float | None = None) -> list[NutationSample]:
    """All window estimates of a whole recording (same path as the live node)."""
    t_s = np.asarray(t_s, dtype=float)
    if len(t_s) == 0:
        return []
    estimator = NutationEstimator(window_s, float(t_s[0]) if t0_s is None else t0_s)
    return estimator.add(t_s, quaternions) + estimator.flush()
