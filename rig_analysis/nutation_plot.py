"""A recording's nutation angle with its T_nut fit, for a report (``spinrig replay --plot FILE``).

The window estimates of theta_nut (their 1-sigma bars) against the time from the release (or
from the first sample used, when the release is unknown), on a log axis labelled in degrees;
the fit C exp(t / T_nut) over its window, with the band of T_nut's confidence interval about the
window's middle, the fit's numbers in the legend; the truth fit when the recording has one. The
file type follows the suffix (.png, .svg, .pdf); it is written whole or not at all.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rig_analysis.outputs import atomic_output

if TYPE_CHECKING:
    from rig_analysis.replay import ReplayResult

FORMATS = (".png", ".svg", ".pdf")
DPI = 150
"""PNG resolution [dots per inch] (a 7.5 x 4.5 in figure: 1125 x 675 pixels)."""
TICKS = (1.0, 1.2, 1.5, 2.0, 3.0, 5.0, 7.0)
"""Labelled values of each decade of the theta_nut axis."""
WINDOWS, FIT, BAND, TRUTH = "black", "#0072B2", "#56B4E9", "#E69F00"
"""Okabe-Ito colours: told apart under the common colour-vision deficiencies."""


def plot_nutation(result: ReplayResult, path: str | Path) -> None:
    """Draw ``result``'s theta_nut windows and fit to ``path`` (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fit, origin = result.fit, result.fit_origin_s
    figure = Figure(figsize=(7.5, 4.5))
    ax = figure.subplots()
    t = np.array([w.t_s for w in result.windows]) - (origin or 0.0)
    theta = np.degrees([w.theta_rad for w in result.windows])
    sigma = np.degrees([w.sigma_rad for w in result.windows])
    ax.errorbar(t, theta, yerr=sigma, fmt="o", ms=2.5, lw=0.8, color=WINDOWS,
                label="theta_nut, window estimates (1 sigma)")
    if fit is not None:
        lo, hi = fit.interval_s
        span = np.linspace(fit.fit_start_s, fit.fit_end_s, 200)
        middle = 0.5 * (fit.fit_start_s + fit.fit_end_s)
        at_middle = fit.c_deg * math.exp(middle / fit.t_nut_s)
        if math.isfinite(lo) and math.isfinite(hi) and lo > 0.0:
            ax.fill_between(span, at_middle * np.exp((span - middle) / hi), at_middle * np.exp((span - middle) / lo),
                            color=BAND, alpha=0.35, lw=0, label=f"{100 * fit.confidence:.0f} % interval of T_nut: "
                                                                 f"{lo:.1f} .. {hi:.1f} s")
        ax.plot(span, fit.c_deg * np.exp(span / fit.t_nut_s), color=FIT, lw=2.0,
                label=f"fit C exp(t / T_nut): T_nut = {fit.t_nut_s:.1f} s, C = {fit.c_deg:.4f}°  ({fit.verdict})")
        ax.axvspan(fit.fit_start_s, fit.fit_end_s, color="0.92", zorder=0)
        truth = result.summary.truth_t_nut_s
        if truth is not None:
            ax.plot(span, at_middle * np.exp((span - middle) / truth), color=TRUTH, lw=1.5, ls="--",
                    label=f"truth fit, same window: T_nut = {truth:.1f} s")
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=TICKS))  # labelled within a decade too
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}°"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    known = result.summary.release_stamp_s is not None
    ax.set_xlabel("t after release [s]" if known else "t after the first sample [s] (the release is unknown)")
    ax.set_ylabel("nutation angle theta_nut")
    ax.set_title(f"{result.path.name}: theta_nut and its T_nut fit", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    with atomic_output(path) as temporary, matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        figure.savefig(temporary, dpi=DPI, format=Path(path).suffix.lstrip("."))  # text stays text
