"""``spinrig``: the command line. Every SpinrigError becomes a one-line message and exit code 2."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Callable, Sequence

from rig_sim.errors import SpinrigError
from rig_sim.presets import PRESET_DESCRIPTIONS, load_config

from rig_analysis.cli import calibration as calibration_cli, flight as flight_cli, recordings as recording_cli
from rig_analysis.cli.batch import add_batch_options, batch_options
from rig_analysis.cli.common import JSON_HELP, emit, format_done, load_with_overrides
from rig_analysis.progress import ProgressLine, note

if TYPE_CHECKING:
    from rig_sim.config import RigConfig
    from rig_sim.study import CaseSummary, Row

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


# ---- simulate ------------------------------------------------------------------------------


def cmd_simulate(args: argparse.Namespace) -> int:
    from rig_sim.study import summarize

    config = load_with_overrides(args.config, args.set, args.duration)
    progress = ProgressLine(f"simulate {config.name}")
    summary = summarize(config, progress)
    progress.close()
    emit(summary.to_dict(), format_case(config, summary), args.json)
    return 0


def format_case(config: RigConfig, s: CaseSummary) -> str:
    """The lines of ``spinrig simulate``: T_nut (and the paper's), C, halves, fit window, equilibrium."""
    paper = s.paper_t_nut_s
    first, second = s.t_nut_half_s
    lines = [
        f"case            {config.name} ({config.run.environment}, {config.liquid.name}, "
        f"{config.run.spin_rps:g} rps, C*_a = {config.friction.cstar_a:.4g}, C*_s = {config.friction.cstar_s:.4g})",
        f"T_nut           {s.t_nut_s:.1f} s"
        + (f"   (paper {paper:g} s, ratio {s.t_nut_s / paper:.4f})" if paper else ""),
        f"C               {s.c_deg:.4f} deg",
        f"half-data T_nut {first:.1f} s / {second:.1f} s"
        + ("" if s.exponential else "   WARNING: halves disagree, growth not exponential"),
        f"fit window      {s.fit_window_s[0]:.1f} .. {s.fit_window_s[1]:.1f} s "
        f"(stopped by {s.stop_reason}, theta_nut = {s.final_nutation_deg:.2f} deg)",
        "equilibrium     " + ", ".join(f"q_{k}x = {q:.3f} deg" for k, q in enumerate(s.equilibrium_deg, start=2)),
        f"slosh frequency {s.slosh_hz:.3f} Hz",
    ]
    if config.is_space:
        lines.append(f"|H| drift       {s.h_drift_rel:.2e} (relative)")
    lines.append(f"wall time       {s.wall_s:.2f} s for {s.simulated_s:.0f} simulated s")
    return "\n".join(lines)


# ---- study ---------------------------------------------------------------------------------


def cmd_study(args: argparse.Namespace) -> int:
    from rig_sim.study import closed_form_rows, run_cases, simulated_rows, study_cases

    cases = study_cases()

    def on_done(name: str, summary: CaseSummary, done: int, total: int) -> None:
        note(f"[{done}/{total}] {name}: {format_done(summary)}")

    summaries = run_cases(cases, batch_options(args), on_done, lambda text: note(f"study paper: {text}"))
    rows = closed_form_rows() + simulated_rows(summaries)
    emit({"rows": [r.to_dict() for r in rows], "cases": {name: s.to_dict() for name, s in summaries.items()}},
         format_rows(rows), args.json)
    return 0


def format_rows(rows: list[Row]) -> str:
    """Markdown table: quantity | section | spinrig | paper | ratio."""
    out = ["| quantity | paper section | spinrig | paper | ratio |", "|---|---|---|---|---|"]
    for r in rows:
        unit = f" {r.unit}" if r.unit else ""
        out.append(f"| {r.quantity} | {r.section} | {r.value:.4g}{unit} | {r.paper:.4g}{unit} | {r.ratio:.4f} |")
    return "\n".join(out)


# ---- presets -------------------------------------------------------------------------------


def cmd_presets(args: argparse.Namespace) -> int:
    if args.show:
        print(load_config(args.show).to_toml(), end="")
        return 0
    width = max(map(len, PRESET_DESCRIPTIONS))
    for name, text in PRESET_DESCRIPTIONS.items():
        print(f"{name:<{width}}  {text}")
    return 0


# ---- params --------------------------------------------------------------------------------


def cmd_params(args: argparse.Namespace) -> int:
    from rig_sim.config import parameter_rows, plain_value

    config = load_config(args.config)
    print("| key | value | unit | range | description |\n|---|---|---|---|---|")
    for key, value, spec in parameter_rows(config):
        print(f"| `{key}` | {plain_value(value)} | {spec.unit} | {spec.range_text()} | {spec.doc} |")
    return 0


# ---- entry point ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spinrig",
        description="Nutation time constants of spinning bodies with sloshing liquid: simulate the paper's rig, "
                    "analyse and replay recordings, calibrate liquid friction and extrapolate to orbit.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(func=func)
        return p

    p = add("simulate", cmd_simulate, "simulate one case and fit T_nut")
    p.add_argument("config", metavar="PRESET_OR_TOML")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. friction.cstar_a=4e-3 (repeatable)")
    p.add_argument("--duration", type=float, metavar="S", help="longest simulated time [s]")
    p.add_argument("--json", action="store_true", help=JSON_HELP)

    p = add("study", cmd_study, "recompute every numerical result of the seed paper")
    p.add_argument("which", choices=["paper"])
    add_batch_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)

    recording_cli.register(add)
    calibration_cli.register(add)
    flight_cli.register(add)

    p = add("params", cmd_params, "print every configuration key with unit, range and description (Markdown)")
    p.add_argument("config", metavar="PRESET_OR_TOML", nargs="?", default="nominal")

    p = add("presets", cmd_presets, "list the named presets, or print one as TOML")
    p.add_argument("--show", metavar="PRESET", help="print this preset as a complete TOML file")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SpinrigError as exc:
        print(f"spinrig {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"spinrig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
