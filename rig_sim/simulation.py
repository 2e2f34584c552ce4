"""Time integration of the rig after release, and the result object with the paper's outputs."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rig_sim.config import RigConfig
from rig_sim.dynamics import derivatives, invariants
from rig_sim.equilibrium import Equilibrium, solve_equilibrium
from rig_sim.errors import SimulationError
from rig_sim.fit import FitResult, fit_exponential
from rig_sim.model import RigModel, build_model, release_state
from rig_sim.rotations import euler_xyz_series

CHUNK_S = 50.0
"""Simulated time integrated per call when running offline (the stop check runs between chunks)."""
MAX_STEPS_PER_OUTPUT = 100_000
"""odeint's ``mxstep``: internal steps allowed between two output samples."""

Progress = Callable[[float, float], None]
"""Called as progress(t_done_s, t_total_s) after each chunk."""


def load_solver(method: str) -> Callable:
    """SciPy's integrator for ``solver.method``: odeint (``lsoda``) or solve_ivp (``dop853``).

    Imported on first use, not with this module: scipy.integrate takes ~0.4 s to import (it brings
    scipy.optimize, scipy.linalg and scipy.special along), which processes that only build models
    or read results should not pay. A real-time caller loads it before its loop (the rig node: in
    rig_sim.emulator.phases.load_kernels).
    """
    if method == "lsoda":
        from scipy.integrate import odeint

        return odeint
    from scipy.integrate import solve_ivp

    return solve_ivp


class Integrator:
    """Streams the rig's state forward in time; the offline run and the rig node both use it."""

    def __init__(self, config: RigConfig, model: RigModel, y0: np.ndarray, t0: float = 0.0) -> None:
        self.config = config
        self.model = model
        self.t = t0
        self.y = np.array(y0, dtype=float)
        self.n_rhs = 0

    def advance(self, times: np.ndarray) -> np.ndarray:
        """States (len(times), n_states) at ascending ``times`` >= self.t; the integrator then stands
        at times[-1]."""
        times = np.asarray(times, dtype=float)
        if times.size == 0:
            return np.empty((0, len(self.y)))
        if times[0] < self.t or np.any(np.diff(times) <= 0):
            raise SimulationError("output times must ascend from the integrator's current time")
        packed = self.model.packed
        solver = self.config.solver
        grid = np.concatenate([[self.t], times]) if times[0] > self.t else times
        solve = load_solver(solver.method)
        if solver.method == "lsoda":
            states, info = solve(lambda y, _t: derivatives(y, packed), self.y, grid, rtol=solver.rtol,
                                 atol=solver.atol, full_output=True, mxstep=MAX_STEPS_PER_OUTPUT)
            if info["message"] != "Integration successful.":
                raise SimulationError(f"LSODA failed at t = {self.t:g} s: {info['message']}")
            self.n_rhs += int(info["nfe"][-1])
        else:
            sol = solve(lambda _t, y: derivatives(y, packed), (grid[0], grid[-1]), self.y, method="DOP853",
                        t_eval=grid, rtol=solver.rtol, atol=solver.atol)
            if not sol.success:
                raise SimulationError(f"DOP853 failed at t = {self.t:g} s: {sol.message}")
            states = sol.y.T
            self.n_rhs += sol.nfev
        states = states[len(grid) - len(times):]
        if not np.all(np.isfinite(states)):
            raise SimulationError(f"the state became non-finite between {self.t:g} s and {times[-1]:g} s")
        self.t = float(times[-1])
        self.y = states[-1].copy()
        return states


def nutation_angle(h_body: np.ndarray) -> np.ndarray:
    """Eq. (17): angle between the angular momentum and Z_1 [rad], from H in the body frame (N, 3)."""
    return np.arctan2(np.hypot(h_body[:, 0], h_body[:, 1]), h_body[:, 2])


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run after release (SI units, angles in rad)."""

    config: RigConfig
    equilibrium: Equilibrium
    model: RigModel
    t_s: np.ndarray
    states: np.ndarray
    """(N, n_states) raw state, layout in :mod:`rig_sim.layout` (``model.state``)."""
    theta_nut_rad: np.ndarray
    energy_j: np.ndarray
    h_inertial: np.ndarray
    """(N, 3) system angular momentum, inertial frame [N m s]."""
    main_euler_rad: np.ndarray
    """(N, 3) main body (phi, psi, lambda), R = Rx(phi) Ry(psi) Rz(lambda); lambda unwrapped."""
    liquid_euler_rad: np.ndarray
    """(N, n_liquids, 3) each liquid's (q_x, q_y, q_z) relative to its reference frame L0."""
    stop_reason: str
    """``duration`` or ``nutation_limit``."""
    wall_s: float
    n_rhs: int

    @property
    def main_quaternion(self) -> np.ndarray:
        """(N, 4) main body attitude q_1 (w, x, y, z), B -> N, normalised."""
        q = self.states[:, self.model.state.q_1]
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    @property
    def h_drift_rel(self) -> float:
        """max |(|H(t)| - |H(0)|)| / |H(0)| over the run (conserved in space only)."""
        norm = np.linalg.norm(self.h_inertial, axis=1)
        return float(np.max(np.abs(norm - norm[0])) / norm[0])

    def slosh_frequency_hz(self) -> float:
        """Basic slosh frequency: spectral peak of the first liquid's q_x after run.fit_start_s."""
        keep = self.t_s >= self.config.run.fit_start_s
        return dominant_frequency_hz(self.liquid_euler_rad[keep, 0, 0], self.config.run.sample_period_s)

    def fit(self, start_s: float | None = None, end_s: float = math.inf) -> FitResult:
        """T_nut fit (Eq. 18) from ``run.fit_start_s`` (or ``start_s``) to the end of the run."""
        start = self.config.run.fit_start_s if start_s is None else start_s
        return fit_exponential(self.t_s, self.theta_nut_rad, start, end_s)


SPECTRUM_PAD = 1 << 18
"""FFT length (zero padded) for the spectral peak: 0.05 s samples give 7.6e-5 Hz bins."""


def dominant_frequency_hz(x: np.ndarray, period_s: float) -> float:
    """Frequency [Hz] of the largest peak of the Hann-windowed spectrum of x (mean removed)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 8:
        raise SimulationError("too few samples for a spectrum")
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), max(SPECTRUM_PAD, len(x))))
    freqs = np.fft.rfftfreq(max(SPECTRUM_PAD, len(x)), period_s)
    return float(freqs[1 + np.argmax(spectrum[1:])])


def series_from_states(model: RigModel, states: np.ndarray, compiled: bool = True) -> dict[str, np.ndarray]:
    """theta_nut, energy, inertial H and Euler angles of states (N, n_states). ``compiled=False``
    runs the kernels' Python source instead: the same numbers, bit for bit, at ~0.1 ms per state,
    without waiting for a compilation (the rig node's spin-up on a first start)."""
    kernel_invariants, kernel_euler = ((invariants, euler_xyz_series) if compiled
                                       else (invariants.py_func, euler_xyz_series.py_func))
    energy, h_inertial, h_body, _ = kernel_invariants(states, model.packed)
    state = model.state
    main = kernel_euler(states[:, state.q_1])
    main[:, 2] = np.unwrap(main[:, 2])
    liquids = np.stack([kernel_euler(states[:, state.q_L(k)]) for k in range(model.n_liquids)], axis=1)
    return {"theta_nut_rad": nutation_angle(h_body), "energy_j": energy, "h_inertial": h_inertial,
            "main_euler_rad": main, "liquid_euler_rad": liquids}


def prepare(config: RigConfig) -> tuple[Equilibrium, RigModel, np.ndarray]:
    """Equilibrium, numeric model and release state of a configuration."""
    equilibrium = solve_equilibrium(config)
    model = build_model(config, equilibrium)
    return equilibrium, model, release_state(config, model, equilibrium)


def simulate(config: RigConfig, progress: Progress | None = None) -> SimulationResult:
    """Run from release until ``run.duration_s`` or until theta_nut passes ``run.stop_nutation_deg``."""
    wall0 = time.perf_counter()
    equilibrium, model, y0 = prepare(config)
    run = config.run
    integrator = Integrator(config, model, y0)
    stop = math.radians(run.stop_nutation_deg)
    count = math.floor(run.duration_s / run.sample_period_s + 1e-9) + 1
    t_all = np.arange(count) * run.sample_period_s
    chunks = [y0[None, :]]
    stop_reason = "duration"
    per_chunk = max(1, round(CHUNK_S / run.sample_period_s))
    for first in range(1, count, per_chunk):
        times = t_all[first:first + per_chunk]
        states = integrator.advance(times)
        theta = nutation_angle(invariants(states, model.packed)[2])
        over = np.nonzero(theta > stop)[0]
        if over.size:
            chunks.append(states[: over[0] + 1])
            stop_reason = "nutation_limit"
            break
        chunks.append(states)
        if progress is not None:
            progress(float(times[-1]), run.duration_s)
    states = np.concatenate(chunks)
    series = series_from_states(model, states)
    return SimulationResult(
        config=config, equilibrium=equilibrium, model=model, t_s=t_all[: len(states)], states=states,
        stop_reason=stop_reason, wall_s=time.perf_counter() - wall0, n_rhs=integrator.n_rhs, **series,
    )
