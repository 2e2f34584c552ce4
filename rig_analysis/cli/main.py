"""``spinrig``: the command line. Every SpinrigError becomes a one-line message and its exit code: 2 for
bad input (as argparse's), 1 for a run that failed, 3 for a run with no result (:mod:`rig_sim.errors`);
0 only with a result."""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from rig_analysis.cli import calibration as calibration_cli
from rig_analysis.cli import flight as flight_cli
from rig_analysis.cli import identify as identify_cli
from rig_analysis.cli import recordings as recording_cli
from rig_analysis.cli.batch import add_batch_options, batch_options
from rig_analysis.cli.common import JSON_HELP, emit, format_done
from rig_analysis.progress import ProgressLine, note
from rig_sim.errors import EXIT_NO_RESULT, EXIT_RUN_FAILED, SpinrigError
from rig_sim.presets import PRESET_DESCRIPTIONS, load_config
from rig_sim.toml_input import parse_assignments

if TYPE_CHECKING:
    from rig_sim.config import RigConfig
    from rig_sim.study import CaseSummary, Row

EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141
"""Stdout closed by its reader: the shell's code for a process ended by SIGPIPE (128 + 13)."""
DISK_FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
"""Write errors of a full disk, a file size limit or a quota: for stdout (``> /dev/full``) and
scratch files; the command's own files fail as rig_analysis.outputs.WriteFailure."""


# ---- simulate ------------------------------------------------------------------------------


def cmd_simulate(args: argparse.Namespace) -> int:
    from rig_sim.study import summarize

    config = load_config(args.config, parse_assignments(args.set, args.duration))
    if args.identification:
        from rig_sim.identification_file import apply_identification

        config = apply_identification(config, args.identification, args.identification_model)
    progress = ProgressLine(f"simulate {config.name}")
    summary = summarize(config, progress)
    progress.close()
    emit(summary.to_dict(), format_case(config, summary), args.json)
    return 0


def format_case(config: RigConfig, s: CaseSummary) -> str:
    """The lines of ``spinrig simulate``: T_nut (and the paper's), C, halves, fit window, equilibrium."""
    from rig_sim.friction_models import effective_cstar

    paper = s.paper_t_nut_s
    first, second = s.t_nut_half_s
    friction = config.friction
    cstar = (f"C*_a = {friction.cstar_a:.4g}, C*_s = {friction.cstar_s:.4g}" if friction.model == "paper" else
             f"{friction.model}: c_b = {friction.boundary_gain:.4g}, c_i = {friction.internal_gain:.4g}, "
             f"C* = {effective_cstar(config, config.tanks[0])[1]:.4g}")
    lines = [
        f"case            {config.name} ({config.run.environment}, {config.liquid.name}, "
        f"{config.run.spin_rps:g} rps, {cstar})",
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
    from rig_analysis.studies.paper import run_cases
    from rig_sim.study import closed_form_rows, simulated_rows, study_cases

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


PARAMETERS_DOC = "docs/parameters.md"
REGENERATE = f"spinrig params > {PARAMETERS_DOC}"


def parameters_markdown(config_source: str = "nominal") -> str:
    """docs/parameters.md: every parameter of the configuration model (configuration keys, aliases,
    both nodes' ROS parameters), generated from its declarations; defaults from ``config_source``."""
    from rig_analysis.settings import AnalysisSettings
    from rig_sim.aliases import alias_table
    from rig_sim.config import OUTPUT_BYTES_MAX
    from rig_sim.parameter_tables import markdown_table
    from rig_sim.ros.settings import NodeSettings

    config = load_config(config_source)
    return f"""<!-- Generated from the configuration model by `{REGENERATE}`; do not edit. -->
# Parameters

Every parameter is declared once, in the configuration model (`rig_sim/config.py`,
`rig_sim/ros/settings.py`, `rig_analysis/settings.py`): its type, default, unit, admissible
range and description. TOML files, `--set`, the ROS parameters of both nodes (descriptors with
description, unit and range; `--help` of each node) and these tables come from those
declarations. Types are those of the ROS parameters; an integer is accepted for a double
(`-p time_scale:=20`, `ros2 param set /rig_node spin_up_s 2`, `--set run.spin_rps=3`) and stored as
a double; any other type is refused, and the parameter keeps its type. How files and `--set`
combine: [configuration](configuration.md); what the nodes do with theirs: [nodes and
topics](nodes-and-topics.md).

## Configuration keys

The rig: TOML tables (`[friction]`, `[tank2]`, ...), `--set section.key=value` on every `spinrig`
command, and parameters of the same name on `rig_node`. Tanks are `tank2`, `tank3`, ... (the
paper's bodies 2 and 3), as many as the configuration has; the defaults shown are the
`{config.name}` preset's. "runtime": `rig_node` accepts a change while running, taking effect at
its next `~/reset`; read-only keys are set at launch (`-p`, `--params-file`, `config_file`).

{markdown_table(config.entries())}

Cross-field rules: 0 < H < 2R; each tank off the spin axis; the main body inertia positive
definite and obeying the triangle rule; θ_nut(0) < stop angle; `sensor.rate_hz` > 2 `run.spin_rps`;
with `shape_functions = "paper"` a fill for which the printed s(H) is non-negative (H < 0.318 R)
is rejected with a hint to use `integrated`; the samples of one offline run (`run.duration_s` /
`run.sample_period_s`) must fit in {OUTPUT_BYTES_MAX / 2**30:g} GiB of results (the message gives the
estimate). Unknown keys are rejected with the closest known key. `name` (and every text value) is
one line: a name is also the stem of output files, so it has no `/` and is not `..`.

## Aliases

Keys that set several configuration keys from one number, in `--set` of every `spinrig` command
and as `spinrig sweep --key`. Plain keys are applied first, then the aliases in the order given.

{alias_table()}

## `rig_node`

Its own parameters; every configuration key above is a parameter too. "runtime": accepted while
running, taking effect at the next `~/reset`.

{markdown_table(NodeSettings().entries())}

## `analysis_node`

All read-only. rclpy's `use_sim_time` (follow `/clock`, which the rig publishes whenever its
`time_scale` ≠ 1) is set at start and read-only too: a change is refused with its reason, as
the recording keeps one clock.

{markdown_table(AnalysisSettings().entries())}

Invalid values at start-up: one error log line naming parameter, value and rule, exit code 2. So
is a `-p` or `--params-file` parameter that the node does not declare (with the closest declared
name; rclpy alone would ignore it); ROS's own (`use_sim_time`, `qos_overrides.*`) are accepted.
ROS ranges are inclusive: an exclusive bound (`> 0`) is advertised as its end and the model
refuses the end itself; a number without bounds has the range ±1.8e308 (any finite value).
"""


def cmd_params(args: argparse.Namespace) -> int:
    print(parameters_markdown(args.config), end="")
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
    p.add_argument("--identification", metavar="FILE", help="apply the friction identified by spinrig identify "
                                                            "(its best model at the posterior median)")
    p.add_argument("--identification-model", metavar="NAME", help="that file's model NAME instead of its best")
    p.add_argument("--json", action="store_true", help=JSON_HELP)

    p = add("study", cmd_study, "recompute every numerical result of the seed paper")
    p.add_argument("which", choices=["paper"])
    add_batch_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)

    recording_cli.register(add)
    calibration_cli.register(add)
    flight_cli.register(add)
    identify_cli.register(add)

    p = add("params", cmd_params, f"print every parameter with type, default, unit, range and description: the "
                                  f"Markdown of {PARAMETERS_DOC} (regenerate it with `{REGENERATE}`)")
    p.add_argument("config", metavar="PRESET_OR_TOML", nargs="?", default="nominal",
                   help="show this configuration's values as the defaults (default: nominal)")

    p = add("presets", cmd_presets, "list the named presets, or print one as TOML")
    p.add_argument("--show", metavar="PRESET", help="print this preset as a complete TOML file")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # here, not at the interpreter's exit, where a closed pipe is not caught
        return code
    except BrokenPipeError:  # the reader left (spinrig params | head): nothing more to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python flushes stdout again as it exits
        return EXIT_BROKEN_PIPE
    except OSError as exc:
        if exc.errno not in DISK_FULL:
            raise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # as above: stdout may be what is full
        print(f"spinrig {args.command}: error: cannot write {exc.filename or 'the output'}: {exc.strerror}",
              file=sys.stderr)
        return EXIT_RUN_FAILED
    except SpinrigError as exc:
        label = "no result" if exc.exit_code == EXIT_NO_RESULT else "error"
        print(f"spinrig {args.command}: {label}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"spinrig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
