"""θ_nut from body rates alone, for an IMU that gives no orientation, with the rig's inertia.

The system's angular momentum in the body frame is taken as H_B = I_sys ω_B, with ω_B the
measured body rates and I_sys the inertia of the whole system frozen at equilibrium (about the
bearing point on the ground, about the system c.m. in space; :func:`rig_sim.model.rigid_inertia`
of the rig's configuration), and θ_nut = atan2(|H_xy|, H_z), the angle between H and Z_1 (Eq. 17).
This leaves out the liquids' motion relative to their tanks (their share of H); the truth θ_nut
includes it, so the two differ by a slowly varying factor close to 1, which does not move T_nut
beyond the 3 % the tests allow.

The IMU's axes must be the body's (X_1, Y_1, Z_1). A small tilt of the IMU is taken out: the rates
are turned so that their mean over every sample so far, the spin axis (the transverse rates average
out over the nutation cycles), is Z. A yaw of the IMU about Z_1 is not: it matters where the
system's transverse inertia is not axisymmetric (two tanks make it so).

Per window (contiguous, non-overlapping, like :class:`rig_analysis.nutation.NutationEstimator`):
θ from the window's mean |H_xy|² less the white noise's share of it (half the mean squared
difference of successive samples, which is 4 σ² for noise of variance σ² per axis, against the
2 σ² it adds to |H_xy|²), and the window's mean H_z; its 1-σ from the scatter of the samples' θ.
"""

from __future__ import annotations

import math

import numpy as np

from rig_analysis.nutation import DEFAULT_WINDOW_S, MIN_FILL, MIN_SAMPLES, NutationSample, WindowBuffer
from rig_sim.config import RigConfig

GAP_FACTOR = 1.5
"""Successive samples further apart than this many median spacings span a dropout: their
difference holds signal change, not only noise, and is left out of the noise estimate."""


def system_inertia(config: RigConfig) -> np.ndarray:
    """(3, 3) I_sys of ``config`` in the body frame [kg m^2] (the system frozen at equilibrium)."""
    from rig_sim.equilibrium import solve_equilibrium
    from rig_sim.model import build_model, rigid_inertia

    equilibrium = solve_equilibrium(config)
    return rigid_inertia(build_model(config, equilibrium), equilibrium)


def _to_z(axis: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking the unit vector ``axis`` to Z (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    cross, cos = np.cross(axis, z), float(axis @ z)
    sin = float(np.linalg.norm(cross))
    if sin < 1e-15:
        return np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    k = cross / sin
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * kx + (1.0 - cos) * kx @ kx


def window_theta(t_s: np.ndarray, h: np.ndarray) -> NutationSample | None:
    """θ_nut over one window from H_B (N, 3) at times ``t_s`` (N,) [s]; None with too few samples."""
    if len(t_s) < MIN_SAMPLES:
        return None
    h_xy = h[:, 0] + 1j * h[:, 1]
    step = np.diff(t_s)
    consecutive = step <= GAP_FACTOR * float(np.median(step))
    noise_power = 0.5 * float(np.mean(np.abs(np.diff(h_xy)[consecutive]) ** 2)) if consecutive.any() else 0.0
    signal = max(float(np.mean(np.abs(h_xy) ** 2)) - noise_power, 0.0)
    theta = math.atan2(math.sqrt(signal), float(np.mean(h[:, 2])))
    per_sample = np.arctan2(np.abs(h_xy), h[:, 2])
    sigma = float(np.std(per_sample)) / math.sqrt(len(t_s))
    phase = np.unwrap(np.angle(h_xy))
    rate = float(np.polyfit(t_s - t_s.mean(), phase, 1)[0])
    return NutationSample(float(t_s.mean()), theta, sigma, rate / (2.0 * math.pi), len(t_s))


class RateNutationEstimator:
    """Streaming θ_nut from body rates: feed rates in time order, collect one sample per window.

    The windows and the spin-axis estimate depend only on the samples, never on how they were
    batched (live == replay)."""

    def __init__(self, inertia_B: np.ndarray, window_s: float = DEFAULT_WINDOW_S, t0_s: float = 0.0) -> None:
        if not window_s > 0.0:
            raise ValueError(f"window_s = {window_s} must be > 0")
        self.inertia_B = np.asarray(inertia_B, dtype=float)
        self.window_s = window_s
        self.t0_s = t0_s
        self._windows = WindowBuffer(window_s, t0_s, 3)
        self._rate_sum = np.zeros(3)
        """Sum of the rates of every closed window [rad/s] (their mean direction: the spin axis)."""

    def add(self, t_s: np.ndarray, omega: np.ndarray) -> list[NutationSample]:
        """Add samples (times [s] ascending, rates (N, 3) [rad/s] in the IMU's frame); return the
        windows completed."""
        t_s = np.asarray(t_s, dtype=float)
        if not len(t_s):
            return []
        return self._samples(self._windows.add(t_s, np.asarray(omega, dtype=float)))

    def flush(self) -> list[NutationSample]:
        """Close the last, partial window (end of a recording)."""
        return self._samples(self._windows.flush())

    def _samples(self, windows: list[tuple[np.ndarray, np.ndarray]]) -> list[NutationSample]:
        return [sample for t_win, omega in windows if (sample := self._window_sample(t_win, omega)) is not None]

    def _window_sample(self, t_win: np.ndarray, omega: np.ndarray) -> NutationSample | None:
        self._rate_sum += omega.sum(axis=0)
        norm = float(np.linalg.norm(self._rate_sum))
        if len(t_win) < MIN_SAMPLES or norm == 0.0:
            return None
        if len(t_win) < MIN_FILL * self.window_s / float(np.median(np.diff(t_win))):
            return None
        aligned = omega @ _to_z(self._rate_sum / norm).T
        return window_theta(t_win, aligned @ self.inertia_B.T)
