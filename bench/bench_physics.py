"""Physics-core benchmark: prints figures, asserts nothing (these machines are shared and noisy).

    python bench/bench_physics.py [--skip-study]

Nominal ground case over 900 simulated seconds: wall time, simulated seconds per wall second
and the T_nut error against a tight-tolerance run of the same code, for both integrators; the
cost of one right-hand side call; and the wall time of `spinrig study paper --jobs 2`.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from rig_sim.dynamics import derivatives
from rig_sim.presets import PRESETS
from rig_sim.simulation import prepare, simulate

DURATION_S = 900.0
TIGHT = {"solver.rtol": 1e-12, "solver.atol": 1e-14}
RHS_CALLS = 20_000
"""Right-hand side calls per timed batch."""
RHS_BATCHES = 7
"""Timed batches; the fastest one is reported (the slower ones carry other processes' load)."""


def timed_run(config):
    simulate(config.replace({"run.duration_s": 30.0}))  # warm-up: Numba cache load, first calls
    start = time.perf_counter()
    result = simulate(config)
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skip-study", action="store_true")
    args = parser.parse_args()

    base = PRESETS["nominal"].replace({"run.duration_s": DURATION_S})
    _, tight = timed_run(base.replace(TIGHT))
    t_ref = tight.fit().t_nut_s
    print(f"nominal ground case, {DURATION_S:.0f} s simulated; reference T_nut (rtol 1e-12) = {t_ref:.4f} s")
    print(f"{'integrator':<24}{'wall [s]':>10}{'sim s / wall s':>16}{'RHS calls':>11}{'T_nut error':>13}")
    for label, overrides in (("LSODA rtol 1e-8 (default)", {}), ("DOP853 rtol 1e-8", {"solver.method": "dop853"}),
                             ("LSODA rtol 1e-12", TIGHT)):
        wall, result = timed_run(base.replace(overrides))
        error = result.fit().t_nut_s / t_ref - 1.0
        print(f"{label:<24}{wall:>10.3f}{DURATION_S / wall:>16.0f}{result.n_rhs:>11d}{error:>13.2e}")

    _, model, y0 = prepare(base)
    derivatives(y0, model.packed)
    per_call = []
    for _ in range(RHS_BATCHES):
        start = time.perf_counter()
        for _ in range(RHS_CALLS):
            derivatives(y0, model.packed)
        per_call.append((time.perf_counter() - start) / RHS_CALLS)
    print(f"right-hand side: {min(per_call) * 1e6:.2f} us per call from Python, best of {RHS_BATCHES} batches "
          f"(median {sorted(per_call)[RHS_BATCHES // 2] * 1e6:.2f} us; Numba, 9 speeds, 2 liquids)")

    if not args.skip_study:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", "study", "paper", "--jobs", "2", "--json"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ)
        print(f"spinrig study paper --jobs 2: {time.perf_counter() - start:.1f} s wall "
              f"({os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
