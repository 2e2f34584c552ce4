"""The simulations a calibration or an extrapolation makes: one record per run, and running a
list of them on the batch runner (rig_sim.batch). Each T_nut is the one ``spinrig simulate`` reports
(rig_sim.study.summarize) for the same configuration."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rig_sim.batch import BatchOptions, Task, run_tasks
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.simulation import Progress
from rig_sim.study import summarize


@dataclass(frozen=True)
class RunRecord:
    """One simulation made by a calibration or an extrapolation."""

    role: str
    """``search`` (towards the measured T_nut), ``interval`` (towards an interval end),
    ``ground`` or ``target`` (extrapolation)."""
    environment: str
    spin_rps: float
    cstar: float
    """C*_s of the run (C*_a follows with the configuration's ratio)."""
    t_nut_s: float
    exponential: bool
    """The two half-window fits agree (rig_sim.fit.HALF_AGREEMENT_TOL)."""
    simulated_s: float
    wall_s: float


MIN_E_FOLDS = 0.05
"""Least |fit window / T_nut| of a run whose T_nut is used: theta_nut must change by at least
5 % over the window. Below, the fitted slope is that of the integrator's tolerances, not the
liquid's (C* = 1e9 locks the liquid: T_nut = -2.2e7 s over 9000 s, a 0.04 % change).
Every calibration run of the default C* range changes theta_nut by a factor >= 1.5."""


class NoGrowthError(SpinrigError):
    """A run in which theta_nut neither grows nor decays measurably: it has no T_nut."""


def simulate_run(config: RigConfig, role: str, progress: Progress | None = None) -> RunRecord:
    """Simulate ``config`` and fit T_nut (Eq. 18), as ``spinrig simulate`` does; NoGrowthError if
    theta_nut changes by less than MIN_E_FOLDS over the fit window."""
    summary = summarize(config, progress)
    t_nut = float(summary.t_nut_s)
    span = summary.fit_window_s[1] - summary.fit_window_s[0]
    if not math.isfinite(t_nut) or abs(span / t_nut) < MIN_E_FOLDS:
        raise NoGrowthError(
            f"{config.name} ({config.run.environment}, C* = {config.friction.cstar_s:.4g}): theta_nut changes by "
            f"{100 * math.expm1(abs(span / t_nut)):.2g} % over the {span:.0f} s fit window (fitted T_nut = "
            f"{t_nut:.4g} s): no measurable growth or decay, hence no T_nut; C* or the run is far outside the "
            f"model's range (the default calibration range is C* = 1e-4 to 0.1)")
    return RunRecord(role, summary.environment, config.run.spin_rps, config.friction.cstar_s,
                     t_nut, summary.exponential, summary.simulated_s, summary.wall_s)


def run_all(cases: list[tuple[RigConfig, str]], jobs: int) -> list[RunRecord]:
    """simulate_run for each (config, role), in order, ``jobs`` workers at a time (rig_sim.batch);
    a failed run stops the others and raises BatchError."""
    tasks = {str(i): Task(simulate_run, (config, role), {"role": role, "environment": config.run.environment,
                                                         "spin_rps": config.run.spin_rps,
                                                         "cstar": config.friction.cstar_s})
             for i, (config, role) in enumerate(cases)}
    results = run_tasks(tasks, BatchOptions(jobs=jobs), stop_on_failure=True).results
    return [results[str(i)] for i in range(len(cases))]
