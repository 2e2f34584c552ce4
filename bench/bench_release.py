"""Release detection benchmark: how well the release is found from the attitude alone
(rig_analysis.release), measured on the rig emulator's frames from node start (spin-up, then the
automatic release). Prints figures, asserts nothing.

    python bench/bench_release.py [--seeds 10]

1. Detection error (detected - true release [s]) over seeds, presets and spin rates, with the
   release at a random time 8-14 s after node start (5 s spin-up), the default sensor, and again
   with a misaligned sensor (marker tilted up to 5 deg at a random yaw, camera tilted up to 20 deg)
   with stamp jitter and dropout bursts.
2. T_nut from the detected release against T_nut from the true release, same data.
3. Sensitivity: releases found for release disturbances theta(0) from 1 to 4 times the default
   sensor's white noise per axis (0.02 deg).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rig_analysis.nutation import estimate_series
from rig_analysis.release import detect_release
from rig_analysis.tnut import estimate_tnut
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.presets import PRESETS
from rig_sim.quaternion import quat_multiply, quat_to_rotvec, rotvec_to_quat

from recordings_factory import rig_run_frames

CASES = (("nominal", 1.0), ("nominal", 2.0), ("nominal", 3.0), ("nominal", 4.0), ("space", 2.0),
         ("cm_above", 2.0), ("cm_below", 2.0), ("tanks_inside", 2.0), ("small_tanks", 2.0), ("water_3rps", 3.0))
"""(preset, spin rate [rev/s]) pairs."""
DETECT_AFTER_S = 20.0
"""Frames recorded after the release for the detection figures [s]."""
TNUT_CASES = (("nominal", 420.0), ("cm_above", 400.0), ("space", 600.0))
"""(preset, run length [s]) for the T_nut comparison."""
DISTURBANCES_DEG = (0.02, 0.04, 0.05, 0.06, 0.08, 0.1)
"""run.initial_nutation_deg values of the sensitivity sweep."""


def misaligned(rng: np.random.Generator) -> dict[str, object]:
    """Sensor overrides: a marker tilted up to 5 deg at a random yaw, a camera tilted up to 20 deg,
    1 ms stamp jitter and dropout bursts (mean 20 frames, one every ~10 s)."""
    az, yaw, cam_az = rng.uniform(0.0, 2.0 * math.pi, 3)
    tilt = rotvec_to_quat(math.radians(rng.uniform(0.0, 5.0)) * np.array([math.cos(az), math.sin(az), 0.0]))
    marker = np.degrees(quat_to_rotvec(quat_multiply(tilt, rotvec_to_quat(np.array([0.0, 0.0, yaw])))))
    camera = rng.uniform(0.0, 20.0) * np.array([math.cos(cam_az), math.sin(cam_az), 0.0])
    return {"sensor.marker_rotation_deg": marker.tolist(), "sensor.camera_rotation_deg": camera.tolist(),
            "sensor.stamp_jitter_s": 0.001, "sensor.dropout_burst_prob": 1e-3, "sensor.dropout_burst_frames": 20.0}


def measured(config, frames):
    m = VisualSensor(config.sensor).measure(np.arange(len(frames.t_s)), frames.quat)
    return m.stamp_s[m.valid], m.quat[m.valid]


def bench_detection(seeds: int) -> None:
    print("detection error = detected - true release [s]")
    print(f"{'preset':>13} {'rps':>4} {'sensor':>10} {'found':>6} {'mean':>8} {'std':>7} {'max |err|':>9}")
    all_errors = []
    for preset, spin in CASES:
        for sensor in ("default", "misaligned"):
            errors, missed = [], 0
            for seed in range(seeds):
                rng = np.random.default_rng([seed, int(10 * spin), len(preset)])
                overrides = {"run.spin_rps": spin, "sensor.seed": seed}
                if sensor == "misaligned":
                    overrides |= misaligned(rng)
                config = PRESETS[preset].replace(overrides)
                delay = float(rng.uniform(8.0, 14.0))
                frames, release = rig_run_frames(config, delay + DETECT_AFTER_S, release_delay_s=delay)
                found = detect_release(*measured(config, frames))
                if found is None:
                    missed += 1
                else:
                    errors.append(found.t_s - release)
            e = np.array(errors)
            all_errors += errors
            print(f"{preset:>13} {spin:4.1f} {sensor:>10} {len(e):3d}/{seeds:<2d} {e.mean():+8.4f} {e.std():7.4f} "
                  f"{np.abs(e).max():9.4f}")
    e = np.abs(np.array(all_errors))
    print(f"all: {len(e)} releases found, |error| median {np.median(e):.3f} s, 95th percentile "
          f"{np.percentile(e, 95):.3f} s, max {e.max():.3f} s")


def bench_tnut(seeds: int) -> None:
    print("\nT_nut from the detected release vs from the true release (same frames)")
    diffs = []
    for preset, duration in TNUT_CASES:
        for seed in range(min(seeds, 3)):
            config = PRESETS[preset].replace({"sensor.seed": seed})
            frames, release = rig_run_frames(config, duration, release_delay_s=10.0 + 0.37 * seed)
            t, q = measured(config, frames)
            found = detect_release(t, q)
            given = estimate_tnut(estimate_series(t[t >= release], q[t >= release], t0_s=release), release)
            after = t >= found.t_s
            detected = estimate_tnut(estimate_series(t[after], q[after], t0_s=found.t_s), found.t_s)
            diffs.append(detected.t_nut_s / given.t_nut_s - 1.0)
            print(f"{preset:>13} seed {seed}: release {release:.2f} s, detected {found.t_s:.2f} s; T_nut "
                  f"{given.t_nut_s:.2f} s given, {detected.t_nut_s:.2f} s detected ({100 * diffs[-1]:+.3f} %), "
                  f"{detected.verdict}")
    print(f"largest |difference|: {100 * np.abs(diffs).max():.3f} %")


def bench_sensitivity(seeds: int) -> None:
    print("\nreleases found (and largest |error| [s]) by release disturbance, default sensor, nominal rig")
    sigma_deg = PRESETS["nominal"].sensor.noise_deg[0]
    for theta0 in DISTURBANCES_DEG:
        errors = []
        for seed in range(seeds):
            config = PRESETS["nominal"].replace({"run.initial_nutation_deg": theta0, "sensor.seed": seed})
            delay = 8.0 + 0.77 * seed
            frames, release = rig_run_frames(config, delay + DETECT_AFTER_S, release_delay_s=delay)
            found = detect_release(*measured(config, frames))
            if found is not None:
                errors.append(abs(found.t_s - release))
        worst = f", max |error| {max(errors):.3f} s" if errors else ""
        print(f"theta(0) = {theta0:.2f} deg ({theta0 / sigma_deg:.1f} sigma): {len(errors)}/{seeds} found{worst}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    start = time.perf_counter()
    bench_detection(args.seeds)
    bench_tnut(args.seeds)
    bench_sensitivity(args.seeds)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
