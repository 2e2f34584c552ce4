"""``spinrig report``: the figures a reader of the seed paper expects, and a Markdown summary.

Fig. 6/7 a: theta_nut(t) on a log scale with the fitted line, and the main body's tilt angles;
Fig. 6/7 b: the liquids' motions; Table 2 (ratios to the nominal case) beside the paper's
numerical and experimental values; the calibration curve T_nut(C*) on the ground and in space;
and what the experiment's measured T_nut values calibrate to and predict for orbit.
Figures use matplotlib's object API (``Figure``, Agg canvas; no pyplot state).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rig_analysis.outputs import OutputFolder, StagedOutputs
from rig_analysis.studies.batch import BatchOptions, Runner, Task
from rig_analysis.studies.calibration import Calibration, Measurement, calibrate
from rig_analysis.studies.extrapolation import Extrapolation, extrapolate
from rig_analysis.studies.sweep import DPI
from rig_analysis.text import format_interval
from rig_sim.aliases import with_cstar
from rig_sim.config import RigConfig
from rig_sim.presets import PAPER_TABLE2, PAPER_TNUT_S, PRESETS, paper_t_nut_s
from rig_sim.simulation import SimulationResult, simulate
from rig_sim.study import CaseSummary, summarize

GLYCERIN_ASSUMED_REL = 0.05
"""The paper gives "about 300 s" for glycerin without an interval (Sec. IV.A); we assume +-5 %,
between water's 1050-1120 s (+-3.2 %) and the glycerin tanks-inside range 190-230 s (+-9.5 %)."""
SMALL_TANKS_ASSUMED_REL = 0.10
""""T_nut ~ 1600 s" for the smaller tanks, "difficult to measure" (Sec. IV.B, V): +-10 % assumed."""
ZOOM_S = 10.0
"""Window of the liquid-motion close-up [s]: about 7 periods of the 0.75 Hz slosh."""
CSTAR_CURVE = tuple(float(c) for c in np.geomspace(2.75e-3, 1.1e-2, 7))
"""C* of the calibration curve: a factor 2 either side of the paper's glycerin value 5.5e-3."""


@dataclass(frozen=True)
class Experiment:
    """A measured T_nut of the paper's experiment and the preset of the same configuration."""

    label: str
    preset: str
    measurement: Measurement
    source: str


EXPERIMENTS = (
    Experiment("glycerin, nominal", "nominal", Measurement(300.0, sigma_s=GLYCERIN_ASSUMED_REL * 300.0),
               "Sec. IV.A: about 300 s (+-5 % assumed)"),
    Experiment("water, 2 rps", "water", Measurement.from_interval(1050.0, 1120.0), "Sec. IV.A: 1050-1120 s"),
    Experiment("water, 3 rps", "water_3rps", Measurement.from_interval(960.0, 998.0), "Sec. V: 960-998 s"),
    Experiment("glycerin, tanks 45 mm inside", "tanks_inside", Measurement.from_interval(190.0, 230.0),
               "Sec. IV.B: 190-230 s"),
    Experiment("glycerin, smaller tanks", "small_tanks", Measurement(1600.0, sigma_s=SMALL_TANKS_ASSUMED_REL * 1600.0),
               "Sec. IV.B: about 1600 s (+-10 % assumed)"),
)
SPIN_PAIR = ("water, 2 rps", "water, 3 rps")
"""The two experiments at different spin rates that fit C*'s spin exponent."""
CURVE_PRESETS = {"ground": "nominal", "space": "space"}
"""The calibration curve's cases."""
CASES = ("nominal", "space", "tanks_inside", "small_tanks", "space_small_tanks", "water", "water_3rps")


def experiment_chain(config: RigConfig, measurement: Measurement) -> tuple[Calibration, Extrapolation]:
    """Calibrate ground ``config`` to ``measurement`` and extrapolate to free space, same spin."""
    calibration = calibrate(config, [measurement])
    return calibration, extrapolate(calibration)


@dataclass(frozen=True)
class ReportData:
    """Everything the report shows."""

    ground: SimulationResult
    space: SimulationResult
    cases: dict[str, CaseSummary]
    """summarize() of each of CASES."""
    curve: dict[str, list[float]]
    """T_nut [s] at each CSTAR_CURVE value, for ``ground`` and ``space``."""
    experiments: list[tuple[Experiment, Calibration, Extrapolation]]
    duration_s: float | None = None
    """Cap on every run's simulated time, if one was given."""

    def spin_fit(self) -> Calibration:
        """The water calibrations at 2 and 3 rps combined: C* proportional to spin^-k."""
        cals = {e.label: c for e, c, _ in self.experiments}
        first, second = (cals[label] for label in SPIN_PAIR)
        return Calibration(first.config, first.points + second.points, first.runs + second.runs)


def collect(options: BatchOptions, duration_s: float | None = None,
            note: Callable[[str], None] | None = None) -> ReportData:
    """Run every simulation of the report on the batch runner (``duration_s`` > 0 caps each run;
    the configuration refuses others). The first failure cancels the others and raises BatchError."""

    def prepared(name: str) -> RigConfig:
        config = PRESETS[name]
        return config.replace({"run.duration_s": duration_s}) if duration_s is not None else config

    say = note or (lambda _msg: None)
    nominal = prepared("nominal")  # checks duration_s before anything runs
    tasks = {f"chain {e.label}": Task(experiment_chain, (prepared(e.preset), e.measurement), {"experiment": e.label})
             for e in EXPERIMENTS}
    tasks |= {f"case {n}": Task(summarize, (prepared(n),), {"case": n}) for n in CASES}
    tasks |= {f"curve {env} {c}": Task(summarize, (with_cstar(prepared(preset), c),), {"case": preset, "cstar": c})
              for env, preset in CURVE_PRESETS.items() for c in CSTAR_CURVE}
    with Runner(options, len(tasks), note) as runner:
        say(f"report: {len(EXPERIMENTS)} calibrations and {len(CASES) + 2 * len(CSTAR_CURVE)} simulations "
            f"on {runner.describe()}; Figs. 6 and 7 simulated meanwhile in this process")
        pending = runner.submit(tasks)
        ground, space = simulate(nominal), simulate(prepared("space"))

        def on_done(key: str, result: Any, _done: int, _total: int) -> None:
            if key.startswith("chain "):
                calibration, extrapolation = result
                say(f"calibrated {key.removeprefix('chain ')}: C* = {calibration.reference.cstar:.4g}, "
                    f"orbit T_nut = {extrapolation.t_nut_s:.1f} s")

        out = pending.wait(on_done, stop_on_failure=True).results
    return ReportData(
        ground, space, {n: out[f"case {n}"] for n in CASES},
        {env: [out[f"curve {env} {c}"].t_nut_s for c in CSTAR_CURVE] for env in CURVE_PRESETS},
        [(e, *out[f"chain {e.label}"]) for e in EXPERIMENTS], duration_s)


# ---- figures -------------------------------------------------------------------------------


def plot_nutation(result: SimulationResult, path: Path, title: str) -> None:
    """Fig. 6a/7a: theta_nut(t) (log scale) with the fitted C exp(t/T_nut) and the paper's T_nut;
    main body phi, psi."""
    fit = result.fit()
    t = result.t_s
    fig = Figure(figsize=(7.0, 6.0))
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.semilogy(t, np.degrees(result.theta_nut_rad), lw=0.8, label="θ_nut (simulated)")
    top.semilogy(t, fit.c_deg * np.exp(t / fit.t_nut_s), "--", color="tab:red",
                 label=f"C·exp(t/T_nut): C = {fit.c_deg:.3f}°, T_nut = {fit.t_nut_s:.1f} s")
    paper = paper_t_nut_s(result.config)
    if paper is not None:
        top.plot([], [], " ", label=f"the paper: T_nut = {paper:g} s")
    top.axvline(fit.window_s[0], color="grey", lw=0.6, ls=":")
    top.set_ylabel("θ_nut [deg]")
    top.legend(loc="lower right", fontsize=8)
    top.set_title(title)
    for column, name, style in ((1, "ψ", {"lw": 1.6, "alpha": 0.45}), (0, "φ", {"lw": 0.5})):  # φ drawn over ψ
        bottom.plot(t, np.degrees(result.main_euler_rad[:, column]), label=name, **style)
    bottom.set_ylabel("main body tilt [deg]")
    bottom.set_xlabel("t [s]")
    bottom.legend(loc="upper left", fontsize=8)
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    _save(fig, path)


def plot_liquids(result: SimulationResult, path: Path, title: str) -> None:
    """Fig. 6b/7b: vertical slosh q_ix, horizontal slosh q_iy and agitation q_iz (unwrapped) of
    each liquid, over the whole run and over its last ZOOM_S seconds."""
    t = result.t_s
    zoom = t >= t[-1] - ZOOM_S
    fig = Figure(figsize=(9.0, 7.0))
    axes = fig.subplots(3, 2, sharex="col", width_ratios=(3, 1))
    labels = ("q_x, vertical slosh", "q_y, horizontal slosh", "q_z, agitation")
    for column, label in enumerate(labels):
        for number in range(result.liquid_euler_rad.shape[1]):
            angle = np.degrees(np.unwrap(result.liquid_euler_rad[:, number, column]))
            for ax, keep in zip(axes[column], (slice(None), zoom), strict=True):  # mirror tanks coincide: dashed over
                ax.plot(t[keep], angle[keep], lw=0.4 if keep is not zoom else 0.8, label=f"liquid {number + 2}",
                        ls="-" if number == 0 else "--")
        axes[column, 0].set_ylabel(f"{label} [deg]", fontsize=8)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper left", fontsize=8)
    axes[0, 0].set_title(title)
    axes[0, 1].set_title(f"last {ZOOM_S:g} s", fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    _save(fig, path)


def table2_rows(cases: dict[str, CaseSummary]) -> list[tuple[str, float, float, float]]:
    """(case, spinrig ratio, paper numerical, paper experimental) of Table 2."""
    return [(label, cases[case].t_nut_s / cases[nominal].t_nut_s, paper, experiment)
            for label, case, nominal, paper, experiment in PAPER_TABLE2]


def plot_table2(cases: dict[str, CaseSummary], path: Path) -> None:
    """Table 2 as grouped bars: T_nut / T_nut(nominal), spinrig against the paper."""
    rows = table2_rows(cases)
    x = np.arange(len(rows))
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    for offset, (column, label) in zip((-0.27, 0.0, 0.27), ((1, "spinrig"), (2, "paper, numerical"),
                                                            (3, "paper, experimental")), strict=True):
        bars = ax.bar(x + offset, [r[column] for r in rows], 0.27, label=label)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(x, [r[0] for r in rows], fontsize=8)
    ax.set_ylabel("T_nut / T_nut(nominal)")
    ax.set_title("Table 2: nutation time constants relative to the nominal case")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    _save(fig, path)


def plot_calibration_curve(curve: dict[str, list[float]], calibration: Calibration, extrapolation: Extrapolation,
                           path: Path) -> None:
    """T_nut against C* on the ground and in space, with a measurement mapped through both."""
    ref = calibration.reference
    fig = Figure(figsize=(7.0, 4.8))
    ax = fig.subplots()
    ax.loglog(CSTAR_CURVE, curve["ground"], "o-", label="ground (gas bearing)")
    ax.loglog(CSTAR_CURVE, curve["space"], "s-", label="free space")
    if ref.measurement.bounds_s is not None:
        ax.axhspan(*ref.measurement.bounds_s, color="tab:blue", alpha=0.15, label="measured ground T_nut")
    if ref.cstar_interval is not None:
        ax.axvspan(*ref.cstar_interval, color="grey", alpha=0.2, label="calibrated C*")
    for x, x_interval, y, y_interval, style, label in (
            (ref.cstar, ref.cstar_interval, ref.t_nut_s, ref.t_nut_interval_s, "k*",
             f"calibrated: C* = {ref.cstar:.3g}"),
            (extrapolation.cstar, extrapolation.cstar_interval, extrapolation.t_nut_s, extrapolation.t_nut_interval_s,
             "r*", f"orbit prediction: T_nut = {extrapolation.t_nut_s:.0f} s")):
        ax.errorbar([x], [y], xerr=_error_bar(x, x_interval), yerr=_error_bar(y, y_interval), fmt=style, ms=10,
                    capsize=3, label=label)
    ax.set_xlabel("C* (C*_a = C*_s)")
    ax.set_ylabel("T_nut [s]")
    ax.set_title(f"Calibration curve, {calibration.config.name} ({calibration.config.liquid.name}, "
                 f"{ref.spin_rps:g} rps)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    _save(fig, path)


def _error_bar(value: float, interval: tuple[float, float] | None) -> list[list[float]] | None:
    """matplotlib's asymmetric error [[below], [above]] of an interval around value."""
    return None if interval is None else [[value - interval[0]], [interval[1] - value]]


def _save(fig: Figure, path: Path) -> None:
    """PNG at DPI, or SVG/PDF (by the suffix) with their text kept as text."""
    import matplotlib

    fig.tight_layout()
    with matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        fig.savefig(path, dpi=DPI)


# ---- Markdown ------------------------------------------------------------------------------

FIGURES = {
    "nutation_ground": "nutation_ground.png",
    "liquids_ground": "liquids_ground.png",
    "nutation_space": "nutation_space.png",
    "liquids_space": "liquids_space.png",
    "table2": "table2.png",
    "calibration_curve": "calibration_curve.png",
}


REPORT_NAME = "report.md"
FORMATS = ("png", "svg", "pdf")
"""The figures' file types: PNG always (report.md embeds them), SVG and PDF as well on request."""


def output_paths(folder: OutputFolder, formats: tuple[str, ...] = ("png",)) -> dict[str, Path]:
    """The figures (PNG, and each of ``formats`` besides) and report.md in the folder, checked
    before the runs (rig_analysis.outputs); a figure's other types are keyed ``name.svg`` etc."""
    paths = {k: folder.file(v) for k, v in {**FIGURES, "report": REPORT_NAME}.items()}
    for kind in formats:
        if kind != "png":
            paths |= {f"{name}.{kind}": folder.file(str(Path(file).with_suffix(f".{kind}"))) for name, file in
                      FIGURES.items()}
    return paths


def write_report(data: ReportData, paths: dict[str, Path]) -> Path:
    """Write the PNG figures and report.md (embedding them) at ``paths`` (from
    :func:`output_paths`), all or none (:class:`rig_analysis.outputs.StagedOutputs`: a write
    that fails leaves the old files); returns report.md."""
    glycerin = data.experiments[0]
    writers: dict[str, Callable[[Path], None]] = {
        "nutation_ground": lambda p: plot_nutation(data.ground, p, "Nominal rig on the gas bearing (cf. Fig. 6a)"),
        "liquids_ground": lambda p: plot_liquids(data.ground, p, "Liquid motions, ground (cf. Fig. 6b)"),
        "nutation_space": lambda p: plot_nutation(data.space, p, "Nominal system in free space (cf. Fig. 7a)"),
        "liquids_space": lambda p: plot_liquids(data.space, p, "Liquid motions, free space (cf. Fig. 7b)"),
        "table2": lambda p: plot_table2(data.cases, p),
        "calibration_curve": lambda p: plot_calibration_curve(data.curve, glycerin[1], glycerin[2], p),
        "report": lambda p: _write_markdown(p, data),
    }
    with StagedOutputs() as out:
        for key, path in paths.items():
            with out.write(path) as staged:
                writers[key.partition(".")[0]](staged)
    return paths["report"]


def _write_markdown(path: Path, data: ReportData) -> None:
    path.write_text(markdown(data), encoding="utf-8")


def markdown(data: ReportData) -> str:
    """The report's Markdown text; figures referenced by file name (same directory)."""
    c = data.cases
    run = data.ground.config.run
    lines = [
        "# spinrig report",
        "",
        "Generated by `spinrig report`. Each T_nut is a least-squares fit of θ_nut(t) ≈ C·exp(t/T_nut) "
        f"(Eq. 18) from {run.fit_start_s:g} s until θ_nut passes {run.stop_nutation_deg:g}°"
        + (f" or {data.duration_s:g} s have been simulated" if data.duration_s is not None else "")
        + ", as `spinrig simulate` reports it.",
        "",
        "## The nominal rig on the ground and in free space (Figs. 6, 7)",
        "",
        f"Ground: T_nut = {c['nominal'].t_nut_s:.1f} s (paper {PAPER_TNUT_S['nominal']:g} s); "
        f"free space: {c['space'].t_nut_s:.1f} s (paper {PAPER_TNUT_S['space']:g} s), "
        f"ratio {c['space'].t_nut_s / c['nominal'].t_nut_s:.3f} "
        f"(paper {PAPER_TNUT_S['space'] / PAPER_TNUT_S['nominal']:.3f}).",
        "",
        f"![theta_nut, ground]({FIGURES['nutation_ground']})",
        f"![liquids, ground]({FIGURES['liquids_ground']})",
        f"![theta_nut, space]({FIGURES['nutation_space']})",
        f"![liquids, space]({FIGURES['liquids_space']})",
        "",
        "## Table 2",
        "",
        "| case | spinrig | paper, numerical | paper, experimental |",
        "|---|---|---|---|",
        *(f"| {label} | {ours:.2f} | {paper:.2f} | {exp:.2f} |" for label, ours, paper, exp in table2_rows(c)),
        "",
        f"![Table 2]({FIGURES['table2']})",
        "",
        "## From a ground measurement to orbit",
        "",
        "Calibrate C* (C*_a = C*_s, N = 1) so that the simulated ground T_nut equals the measured one, "
        "map the measurement's interval through the inverse (T_nut falls as C* grows), and simulate the "
        "same system in free space at the calibrated C* and at the interval ends.",
        "",
        f"![calibration curve]({FIGURES['calibration_curve']})",
        "",
        *experiment_table(data.experiments),
        "",
        spin_fit_sentence(data.spin_fit()),
        "",
    ]
    return "\n".join(lines)


def experiment_table(experiments: list[tuple[Experiment, Calibration, Extrapolation]]) -> list[str]:
    """Markdown rows: measured ground T_nut -> calibrated C* -> orbit T_nut, with intervals."""
    lines = ["| experiment | measured ground T_nut | calibrated C* | orbit T_nut | orbit / ground |",
             "|---|---|---|---|---|"]
    for e, cal, ext in experiments:
        ref = cal.reference
        measured = format_interval(ref.measurement.t_nut_s, ref.measurement.bounds_s, ".0f")
        lines.append(f"| {e.label} ({e.source}) | {measured} s "
                     f"| {format_interval(ref.cstar, ref.cstar_interval, '.3g')} "
                     f"| {format_interval(ext.t_nut_s, ext.t_nut_interval_s, '.0f')} s "
                     f"| {format_interval(ext.ratio, ext.ratio_interval, '.3f')} |")
    return lines


def spin_fit_sentence(fit: Calibration) -> str:
    first, second = fit.points
    return (f"Water at {first.spin_rps:g} and {second.spin_rps:g} rps together give C* ∝ ω_sp^-k with "
            f"k = {format_interval(fit.spin_exponent, fit.spin_exponent_interval, '.2f')} over the measured "
            "intervals; Eq. (25) assumes k = 0.5.")


def summary_dict(data: ReportData, report_path: Path) -> dict[str, Any]:
    """JSON-ready summary of the report (``spinrig report --json``)."""
    fit = data.spin_fit()
    return {
        "report": str(report_path),
        "figures": [str(report_path.parent / name) for name in FIGURES.values()],
        "t_nut_s": {name: s.t_nut_s for name, s in data.cases.items()},
        "table2": [{"case": label, "spinrig": ours, "paper_numerical": paper, "paper_experimental": exp}
                   for label, ours, paper, exp in table2_rows(data.cases)],
        "calibration_curve": {"cstar": list(CSTAR_CURVE), **data.curve},
        "experiments": [
            {"label": e.label, "source": e.source, "measured_t_nut_s": cal.reference.measurement.t_nut_s,
             "measured_bounds_s": cal.reference.measurement.bounds_s, "cstar": cal.reference.cstar,
             "cstar_interval": cal.reference.cstar_interval, "orbit_t_nut_s": ext.t_nut_s,
             "orbit_t_nut_interval_s": ext.t_nut_interval_s, "ratio": ext.ratio, "ratio_interval": ext.ratio_interval}
            for e, cal, ext in data.experiments],
        "spin_exponent": fit.spin_exponent,
        "spin_exponent_interval": fit.spin_exponent_interval,
    }
