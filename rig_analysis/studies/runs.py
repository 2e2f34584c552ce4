"""The simulations a calibration or an extrapolation makes: one record per run, and running a
list of them on the batch runner (rig_sim.batch). Each T_nut is the one ``spinrig simulate`` reports
(rig_sim.study.summarize) for the same configuration."""

from __future__ import annotations

from dataclasses import dataclass

from rig_sim.batch import BatchOptions, Task, run_tasks
from rig_sim.config import RigConfig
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


def simulate_run(config: RigConfig, role: str, progress: Progress | None = None) -> RunRecord:
    """Simulate ``config`` and fit T_nut (Eq. 18), as ``spinrig simulate`` does."""
    summary = summarize(config, progress)
    return RunRecord(role, summary.environment, config.run.spin_rps, config.friction.cstar_s,
                     float(summary.t_nut_s), summary.exponential, summary.simulated_s, summary.wall_s)


def run_all(cases: list[tuple[RigConfig, str]], jobs: int) -> list[RunRecord]:
    """simulate_run for each (config, role), in order, ``jobs`` workers at a time (rig_sim.batch);
    a failed run stops the others and raises BatchError."""
    tasks = {str(i): Task(simulate_run, (config, role), {"role": role, "environment": config.run.environment,
                                                         "spin_rps": config.run.spin_rps,
                                                         "cstar": config.friction.cstar_s})
             for i, (config, role) in enumerate(cases)}
    results = run_tasks(tasks, BatchOptions(jobs=jobs), stop_on_failure=True).results
    return [results[str(i)] for i in range(len(cases))]
