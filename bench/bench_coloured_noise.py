"""Coverage of the T_nut interval under white and coloured (AR(1)) attitude noise: prints figures,
asserts nothing.

    python bench/bench_coloured_noise.py [--recordings N] [--sigma DEG] [--tau S ...]

Each recording is an analytic cone, not a spinrig simulation: the spin axis at
theta_nut = C exp(t / T_nut) (C = 0.1 deg, T_nut = 300 s) from the angular momentum, coning at
1.256 Hz about it, the body spinning at 2 rps about that axis, 300 s at 100 Hz, seen through a
sensor whose rotation error (sensor frame, per axis) is an AR(1) process of standard deviation
``--sigma`` and correlation time ``--tau`` (0: white), e_k = phi e_{k-1} + sqrt(1 - phi^2) sigma n_k,
phi = exp(-dt / tau), as camera systems have. Per noise: how many of the 95 % intervals of
``estimate_tnut`` (release known at t = 0) hold the true 300 s, and the mean and spread of the
relative error.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.spatial.transform import Rotation

from rig_analysis.nutation import estimate_series
from rig_analysis.tnut import estimate_tnut

T_NUT_S = 300.0
C_DEG = 0.1
DURATION_S = 300.0
RATE_HZ = 100.0
SPIN_HZ = 2.0
CONING_HZ = 1.256


def recording(seed: int, sigma_deg: float, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s], marker -> sensor quaternions (w, x, y, z)) of one noisy cone."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, DURATION_S, 1.0 / RATE_HZ)
    theta = np.radians(C_DEG) * np.exp(t / T_NUT_S)
    cone = (Rotation.from_euler("z", (2.0 * np.pi * CONING_HZ * t)[:, None])
            * Rotation.from_euler("x", theta[:, None]) * Rotation.from_euler("z", (2.0 * np.pi * SPIN_HZ * t)[:, None]))
    sigma = math.radians(sigma_deg)
    if tau_s > 0.0:
        phi = math.exp(-1.0 / (RATE_HZ * tau_s))
        kicks = rng.standard_normal((len(t), 3)) * sigma * math.sqrt(1.0 - phi * phi)
        error = np.empty_like(kicks)
        error[0] = rng.standard_normal(3) * sigma
        for k in range(1, len(t)):
            error[k] = phi * error[k - 1] + kicks[k]
    else:
        error = rng.standard_normal((len(t), 3)) * sigma
    return t, (Rotation.from_rotvec(error) * cone).as_quat()[:, [3, 0, 1, 2]]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recordings", type=int, default=60)
    parser.add_argument("--sigma", type=float, default=0.04, help="noise per axis [deg]")
    parser.add_argument("--tau", type=float, nargs="+", default=[0.0, 0.08], help="correlation times [s] (0: white)")
    args = parser.parse_args()
    for tau in args.tau:
        start = time.process_time()
        inside, errors = 0, []
        for seed in range(args.recordings):
            fit = estimate_tnut(estimate_series(*recording(seed, args.sigma, tau)), 0.0)
            assert fit is not None
            inside += fit.interval_s[0] <= T_NUT_S <= fit.interval_s[1]
            errors.append(fit.t_nut_s / T_NUT_S - 1.0)
        e = 100.0 * np.array(errors)
        print(f"sigma {args.sigma:g} deg, tau {tau:g} s: {inside}/{args.recordings} intervals hold the truth; error "
              f"{e.mean():+.2f} % +- {e.std() / math.sqrt(len(e)):.2f} % (mean), spread {e.std():.2f} %; "
              f"{time.process_time() - start:.1f} s CPU")


if __name__ == "__main__":
    main()
