"""Human text of results, one wording wherever it is shown: the T_nut lines of an analysis
(``spinrig replay``, ``spinrig pipeline`` and the Rerun summary panel) and value intervals.

Pure functions of result objects. They live here, not in ``rig_analysis.cli``, because the
session writes the Rerun panel's Markdown and ``studies.report`` its tables, and neither may
import the command line. A text is a list of (label, value) lines, rendered with :func:`plain`
(aligned columns) or :func:`markdown` (a bullet list).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import TYPE_CHECKING

from rig_analysis.log_clock import SIM

if TYPE_CHECKING:
    from rig_analysis.session import AnalysisSummary

Lines = list[tuple[str, str]]
"""(label, value) pairs."""
NO_FIT = "no fit: too few nutation windows"
REFUSED = ("refused_releases", "refused_configs")
"""InputCounts fields that count refused rig messages (releases, configurations)."""
NOT_DROPPED = ("attitude", "missing", *REFUSED)
"""InputCounts fields that count used messages, absent frames and refused rig messages, not
dropped attitude messages."""
REPORTED_GAP_S = 1.0
"""Gaps between accepted stamps at least this long [s] are listed in the text (all are in the JSON)."""
REPORTED_GAPS = 3


def format_interval(value: float, interval: Sequence[float] | None, fmt: str) -> str:
    """``value (lo to hi)``, or the value alone, each formatted with ``fmt``."""
    if interval is None:
        return format(value, fmt)
    return f"{value:{fmt}} ({interval[0]:{fmt}} to {interval[1]:{fmt}})"


def tnut_lines(summary: AnalysisSummary) -> Lines:
    """Estimated T_nut and its interval, verdict, C, fit window, halves and the truth fit."""
    fit = summary.fit
    if fit is None:
        return [("estimated T_nut", NO_FIT)]
    lo, hi = fit.interval_s
    lines = [
        ("estimated T_nut", f"{fit.t_nut_s:.1f} s, {100 * fit.confidence:.0f} % interval [{lo:.1f}, {hi:.1f}] s"),
        ("verdict", f"{fit.verdict} ({fit.message})"),
        ("C", f"{fit.c_deg:.4f} deg"),
        ("fit window", f"{fit.fit_start_s:.0f} .. {fit.fit_end_s:.0f} s after "
                       + ("release" if summary.release_stamp_s is not None else
                          f"the first sample (stamp {summary.first_sample_stamp_s:.3f} s; the release is unknown, "
                          "C is theta_nut there)")),
        ("half-window T_nut", f"{fit.t_nut_half_s[0]:.1f} s / {fit.t_nut_half_s[1]:.1f} s"),
    ]
    if summary.truth_t_nut_s is not None and summary.error_vs_truth is not None:
        lines.append(("truth fit", f"{summary.truth_t_nut_s:.1f} s over the same window "
                                   f"(error {100 * summary.error_vs_truth:+.2f} %)"))
    return lines


def gross_lines(summary: AnalysisSummary) -> Lines:
    """The gross frames left out of the fit, if any (rig_analysis.gross_frames)."""
    if not summary.gross_frames:
        return []
    return [("gross frames", f"{summary.gross_frames} left out of the fit (marker swaps, flips, tracking jumps: "
                             "their body rate jumps in and out)")]


def input_lines(summary: AnalysisSummary) -> Lines:
    """Attitude messages used and dropped by reason; frames missing against the sensor's dropouts;
    the rig messages refused, if any."""
    counts = summary.inputs
    dropped = ", ".join(f"{reason} {n}" for reason, n in dropped_counts(summary))
    lines = [("attitude messages", f"{counts.attitude} used, dropped: {dropped}")]
    if summary.missing_fraction is not None:
        drops = ("" if summary.sensor_dropout_prob is None
                 else f"; the sensor drops {100 * summary.sensor_dropout_prob:.1f} %")
        lines.append(("frames missing", f"{counts.missing} between stamps ({100 * summary.missing_fraction:.1f} %"
                                        f"{drops})"))
    lines += gross_lines(summary)
    refused = [f"{getattr(counts, name)} {name.removeprefix('refused_')}" for name in REFUSED
               if getattr(counts, name)]
    if refused:
        lines.append(("rig messages refused", f"{', '.join(refused)} (inconsistent with the data)"))
    long_gaps = [gap for gap in summary.longest_gaps if gap.length_s >= REPORTED_GAP_S][:REPORTED_GAPS]
    if long_gaps:
        lines.append(("longest gaps", ", ".join(f"{gap.length_s:.1f} s at {gap.start_s:.1f} s" for gap in long_gaps)))
    if summary.time_base not in (None, SIM):
        lines.append(("time base", f"{summary.time_base} (the recording's log times; stamps are the sensor's)"))
    return lines


def dropped_counts(summary: AnalysisSummary) -> list[tuple[str, int]]:
    """(reason, count) of every kind of dropped input, in InputCounts' order."""
    return [(f.name, getattr(summary.inputs, f.name)) for f in fields(summary.inputs) if f.name not in NOT_DROPPED]


def summary_markdown(summary: AnalysisSummary) -> str:
    """The Rerun summary panel: a title, the T_nut lines and the input counts."""
    title = f"# T_nut analysis: {summary.config_name or 'unknown rig'}"
    return f"{title}\n\n{markdown(tnut_lines(summary) + input_lines(summary))}"


def plain(lines: Lines, indent: str = "") -> str:
    """One line per pair, the values aligned after the longest label."""
    width = max(len(label) for label, _ in lines)
    return "\n".join(f"{indent}{label:<{width}}  {value}" for label, value in lines)


def markdown(lines: Lines) -> str:
    """A Markdown bullet list ``- label: value``, newline-terminated."""
    return "".join(f"- {label}: {value}\n" for label, value in lines)
