"""spinrig from Python in four steps: simulate, analyse a recording, calibrate, extrapolate to orbit.

    python examples/quickstart.py [RECORDING.mcap]

1. Simulate the nominal rig (glycerin, 2 rps, gas bearing; Sec. IV.A) and fit T_nut (Eq. 18).
2. Analyse a ground test recorded by ``spinrig pipeline`` (default: the shipped
   recordings/nominal.mcap), as ``spinrig replay`` does: T_nut from the noisy attitude alone.
3. Calibrate the liquid friction C* so that the simulated rig gives that measured T_nut.
4. Extrapolate the calibrated system to free space (Sec. IV.C).

Every simulation runs until θ_nut passes 15° (about 1500 s simulated for the nominal rig, about a
second of wall time each); the whole script takes about 10 s. ``tests/test_examples.py`` runs it
and checks the numbers it prints.
"""

from __future__ import annotations

import sys
from pathlib import Path

import rig_analysis
import rig_sim

RECORDING = Path(__file__).resolve().parent.parent / "recordings" / "nominal.mcap"
"""The shipped sample recording of the nominal rig (see recordings/README.md)."""


def main(recording: Path = RECORDING) -> None:
    # 1. The physics core: one run of the nominal preset.
    result = rig_sim.simulate("nominal")
    fit = result.fit()
    paper = rig_sim.PAPER_TNUT_S["nominal"]
    print(f"simulate     nominal: T_nut = {fit.t_nut_s:.1f} s (paper {paper:.1f} s), C = {fit.c_deg:.4f} deg, "
          f"{result.t_s[-1]:.0f} s simulated in {result.wall_s:.1f} s")

    # 2. A recorded ground test, analysed offline exactly as the live analysis node did.
    replay = rig_analysis.analyse(recording)
    measured = replay.fit
    if measured is None or replay.config is None:
        raise SystemExit(f"{recording}: no T_nut fit or no rig configuration in the recording")
    lo, hi = measured.interval_s
    print(f"analyse      {recording.name}: T_nut = {measured.t_nut_s:.1f} s ({lo:.1f} to {hi:.1f} s, "
          f"{100 * measured.confidence:.0f} %), {measured.verdict}")

    # 3. The friction C* for which the simulated rig reproduces that measurement.
    measurement = rig_analysis.Measurement(measured.t_nut_s, interval_s=measured.interval_s,
                                           spin_rps=replay.config.run.spin_rps, confidence=measured.confidence)
    calibration = rig_analysis.calibrate(replay.config, measurement)
    point = calibration.reference
    c_lo, c_hi = point.cstar_interval
    print(f"calibrate    C* = {point.cstar:.4e} ({c_lo:.4e} to {c_hi:.4e}), simulated T_nut = {point.t_nut_s:.1f} s, "
          f"{len(calibration.runs)} runs")

    # 4. The same system in free space: no bearing, no gravity.
    orbit = rig_analysis.extrapolate(calibration, to="space")
    t_lo, t_hi = orbit.t_nut_interval_s
    print(f"extrapolate  space: T_nut = {orbit.t_nut_s:.1f} s ({t_lo:.1f} to {t_hi:.1f} s), "
          f"ratio to ground {orbit.ratio:.4f}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else RECORDING)
