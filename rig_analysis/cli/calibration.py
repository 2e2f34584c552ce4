"""``spinrig calibrate | extrapolate | sweep | report`` (issue: calibration and extrapolation)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from rig_analysis.cli.batch import DEFAULT_JOBS, add_batch_options, batch_options, jobs_count, report_failures
from rig_analysis.cli.common import JSON_HELP, add_overwrite, emit, format_done, input_paths
from rig_analysis.cli.recordings import add_input_arguments, input_options
from rig_analysis.outputs import OutputFolder, output_file, write_text
from rig_analysis.progress import ProgressLine, note
from rig_analysis.text import format_interval
from rig_sim.aliases import with_cstar
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.presets import load_config
from rig_sim.toml_input import parse_assignments

if TYPE_CHECKING:
    from rig_analysis.studies.calibration import Calibration
    from rig_analysis.studies.extrapolation import Extrapolation
    from rig_analysis.studies.runs import RunRecord
    from rig_analysis.studies.sweep import SweepResult
    from rig_sim.study import CaseSummary

# The command modules import SciPy, Numba and matplotlib; they load inside the commands so that
# every other `spinrig` command starts fast.


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
    p = add("calibrate", cmd_calibrate, "find the liquid friction C* that reproduces a measured ground T_nut")
    p.add_argument("config", metavar="GROUND_PRESET_OR_TOML")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--tnut", metavar="S|LO..HI", help="measured T_nut [s], or the interval it lies in")
    source.add_argument("--measurement", action="append", metavar="SPIN_RPS:TNUT[:SIGMA]",
                        help="a measurement at a spin rate, TNUT a number or LO..HI (repeatable; two or more "
                             "spin rates also fit k in C* ~ spin^-k, else Eq. 25's k = 1/2 is used)")
    source.add_argument("--recording", metavar="RECORDING",
                        help="the T_nut fit of a recorded ground test (a rosbag2 directory, .mcap, .db3, .csv or .tsv; "
                             "read as spinrig replay reads it)")
    p.add_argument("--tnut-sigma", type=float, metavar="S", help="standard deviation of --tnut [s]")
    p.add_argument("--cstar-range", metavar="LO:HI",
                   help="C* search range (default 1e-4:0.1, where T_nut falls monotonically with C* for N = 1)")
    p.add_argument("--out", metavar="FILE", help="write the calibration (JSON) for extrapolate --from-calibration")
    add_overwrite(p)
    _jobs(p, "processes for several measurements")
    _common(p)
    add_input_arguments(p)

    p = add("extrapolate", cmd_extrapolate,
            "predict T_nut of the calibrated system in free space or at another spin rate")
    p.add_argument("config", metavar="GROUND_PRESET_OR_TOML", nargs="?",
                   help="the ground case (optional with --from-calibration, which records it)")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--cstar", type=float, metavar="VALUE", help="C* of the ground case at its spin rate")
    source.add_argument("--from-calibration", metavar="FILE", help="a file written by calibrate --out")
    source.add_argument("--identification", metavar="FILE",
                        help="the friction identified from a campaign (identify --loo --out): the target's C* from "
                             "the model, its band with the posterior and the model error")
    p.add_argument("--identification-model", metavar="NAME", help="that file's model NAME instead of its best")
    p.add_argument("--to", choices=("space", "ground"), default="space", help="target (default %(default)s)")
    p.add_argument("--spin-rps", type=float, metavar="W", help="target spin rate [rev/s] (C* scaled by Eq. 25)")
    _jobs(p, "parallel simulations")
    _common(p)

    p = add("sweep", cmd_sweep, "simulate a case over the values of one configuration key or alias")
    p.add_argument("config", metavar="PRESET_OR_TOML")
    p.add_argument("--key", required=True, metavar="KEY",
                   help="a configuration key (spinrig params) or an alias: friction.cstar, friction.n, "
                        "tank.fill_height_m, tank.fill_ratio, tank.radius_m, tank.offset_m, run.spin_rps_eq25")
    values = p.add_mutually_exclusive_group(required=True)
    values.add_argument("--values", metavar="V1,V2,...", help="values; vectors in brackets: [0,-0.11,0.145],[...]")
    values.add_argument("--range", metavar="START:STOP:COUNT", help="COUNT evenly spaced values")
    p.add_argument("--log", action="store_true", help="with --range: geometric spacing and a log x axis")
    p.add_argument("--out-dir", default="out/sweep", metavar="DIR", help="CSV and PNG go here (default %(default)s)")
    add_overwrite(p)
    add_batch_options(p)
    _common(p)

    p = add("report", cmd_report, "PNG figures (Figs. 6-7, Table 2, calibration curve) and a Markdown summary")
    p.add_argument("--out-dir", default="out/report", metavar="DIR", help="default %(default)s")
    p.add_argument("--formats", default="png", metavar="png,svg,pdf",
                   help="the figures' file types (PNG always: report.md embeds them; default %(default)s)")
    add_overwrite(p)
    add_batch_options(p)
    p.add_argument("--duration", type=float, metavar="S", help="cap every run at S simulated seconds (quick look)")
    p.add_argument("--json", action="store_true", help=JSON_HELP)


def _jobs(p: argparse.ArgumentParser, text: str) -> None:
    p.add_argument("--jobs", type=jobs_count, default=DEFAULT_JOBS, metavar="N",
                   help=f"{text} (default %(default)s; at most one per run)")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter or an alias, e.g. friction.n=0.5 (repeatable)")
    p.add_argument("--duration", type=float, metavar="S", help="longest simulated time per run [s]")
    p.add_argument("--json", action="store_true", help=JSON_HELP)


# ---- calibrate -----------------------------------------------------------------------------


def cmd_calibrate(args: argparse.Namespace) -> int:
    from rig_analysis.studies.calibration import (
        CalibrationError,
        calibrate,
        measurement_from_recording,
        parse_cstar_range,
        parse_measurement,
        parse_tnut,
    )
    config = load_config(args.config, parse_assignments(args.set, args.duration))
    if args.tnut_sigma is not None and args.tnut is None:
        raise CalibrationError("--tnut-sigma goes with --tnut (--measurement takes SPIN_RPS:TNUT:SIGMA)")
    if args.recording:
        measurements = [measurement_from_recording(args.recording, config, input_options(args, config))]
    elif args.tnut is not None:
        measurements = [parse_tnut(args.tnut, args.tnut_sigma)]
    else:
        measurements = [parse_measurement(m) for m in args.measurement]
    out = (output_file(args.out, args.overwrite, "--out", inputs=input_paths(args))  # before the runs
           if args.out else None)
    progress = ProgressLine(f"calibrate {config.name}")

    def on_run(run: RunRecord) -> None:
        progress.close()
        note(f"run: {format_run(run)}")

    calibration = calibrate(config, measurements, parse_cstar_range(args.cstar_range), args.jobs, progress, on_run)
    progress.close()
    record = calibration.to_dict()
    if out is not None:
        write_text(out, json.dumps(record, indent=2, allow_nan=False) + "\n")
    emit(record, format_calibration(calibration, args.out), args.json)
    return 0


def format_run(run: RunRecord) -> str:
    """One line: role, environment, spin, C*, T_nut, simulated and wall time."""
    flag = "" if run.exponential else "  (halves disagree: not exponential)"
    return (f"{run.role:<8} {run.environment:<6} {run.spin_rps:g} rps  C* = {run.cstar:.4e}  "
            f"T_nut = {run.t_nut_s:8.2f} s  ({run.simulated_s:.0f} s simulated, {run.wall_s:.1f} s wall){flag}")


def format_calibration(calibration: Calibration, out: str | None) -> str:
    """The calibrated configuration, each measurement with its C* and simulated T_nut, the spin scaling, the runs."""
    f = calibration.config.friction
    ratio = f.cstar_a / f.cstar_s
    lines = [f"calibrated      {calibration.config.name} (ground, {calibration.config.liquid.name}, "
             f"N_a = {f.n_a:g}, N_s = {f.n_s:g}, C*_a/C*_s = {ratio:g})"]
    for p in calibration.points:
        m = p.measurement
        meaning = f" ({m.bounds_meaning})" if m.bounds_meaning else ""
        lines += [
            f"measured        T_nut = {format_interval(m.t_nut_s, m.bounds_s, '.1f')} s at {p.spin_rps:g} rps{meaning}",
            f"C*              {format_interval(p.cstar, p.cstar_interval, '.4e')}",
            f"simulated       T_nut = {format_interval(p.t_nut_s, p.t_nut_interval_s, '.1f')} s",
        ]
    k_interval = calibration.spin_exponent_interval
    scaling = (f"fitted k = {format_interval(calibration.spin_exponent, k_interval, '.3f')}"
               if calibration.fits_spin_exponent else "Eq. (25), k = 1/2")
    lines.append(f"spin scaling    C* ~ spin^-k: {scaling}")
    lines.append(f"runs            {len(calibration.runs)} simulations, "
                 f"{sum(r.wall_s for r in calibration.runs):.1f} s wall in total:")
    lines += [f"  {i:2d}  {format_run(r)}" for i, r in enumerate(calibration.runs, start=1)]
    if out:
        lines.append(f"written         {out}")
    return "\n".join(lines)


# ---- extrapolate ---------------------------------------------------------------------------


def cmd_extrapolate(args: argparse.Namespace) -> int:
    from rig_analysis.studies.calibration import CalibrationError, load_calibration, require_same_system
    from rig_analysis.studies.extrapolation import extrapolate

    if args.identification:
        return _extrapolate_identified(args)
    if args.identification_model:
        raise CalibrationError("--identification-model names a model of --identification FILE")
    if args.from_calibration:
        if args.set or args.duration is not None:
            raise CalibrationError("--set and --duration would change the calibrated system; calibrate again with "
                                   "them, or extrapolate a configuration with --cstar")
        source: Calibration | RigConfig = load_calibration(args.from_calibration)
        if args.config:
            require_same_system(load_config(args.config), source)
        label = f"calibration {args.from_calibration}"
    else:
        if not args.config:
            raise CalibrationError("--cstar needs the ground case GROUND_PRESET_OR_TOML")
        source = with_cstar(load_config(args.config, parse_assignments(args.set, args.duration)), args.cstar)
        label = f"C* = {args.cstar:.4e} given"
    result = extrapolate(source, args.to, args.spin_rps, args.jobs, lambda run: note(f"run: {format_run(run)}"))
    emit(result.to_dict(), format_extrapolation(result, label), args.json)
    return 0


def _extrapolate_identified(args: argparse.Namespace) -> int:
    """extrapolate --identification: the ground case in the target environment and spin, its C* from
    the identified model, as ``spinrig predict`` reports it."""
    from rig_analysis.cli.flight import format_prediction
    from rig_analysis.identification.identified_friction import IdentifiedFriction
    from rig_analysis.studies.batch import BatchOptions
    from rig_analysis.studies.calibration import CalibrationError, require_ground
    from rig_analysis.studies.predict import predict

    if not args.config:
        raise CalibrationError("--identification needs the ground case GROUND_PRESET_OR_TOML")
    ground = load_config(args.config, parse_assignments(args.set, args.duration))
    require_ground(ground)
    spin = args.spin_rps or ground.run.spin_rps
    if args.to == "ground" and spin == ground.run.spin_rps:
        raise CalibrationError(f"the target equals the ground case ({spin:g} rps): give --spin-rps for another spin "
                               "rate, or --to space")
    identified = IdentifiedFriction.from_file(args.identification, args.identification_model)
    target = ground.replace({"run.environment": args.to, "run.spin_rps": spin})
    result = predict(target, None, None, BatchOptions(jobs=args.jobs), lambda run: note(f"run: {format_run(run)}"),
                     note, identified=identified, orbit=False)
    emit(result.to_dict(), format_prediction(result), args.json)
    return 0


def format_extrapolation(result: Extrapolation, label: str) -> str:
    """Source, target with its C*, target and ground T_nut, their ratio, the runs."""
    run = result.target.run
    lines = [
        f"source          {label}",
        f"target          {result.target.name}: {run.environment}, {run.spin_rps:g} rps, "
        f"C* = {format_interval(result.cstar, result.cstar_interval, '.4e')}",
        f"T_nut           {format_interval(result.t_nut_s, result.t_nut_interval_s, '.1f')} s",
        f"ground T_nut    {format_interval(result.ground_t_nut_s, result.ground_t_nut_interval_s, '.1f')} s",
        f"ratio           {format_interval(result.ratio, result.ratio_interval, '.4f')}",
        f"runs            {len(result.runs)} simulations:",
    ]
    lines += [f"  {i:2d}  {format_run(r)}" for i, r in enumerate(result.runs, start=1)]
    return "\n".join(lines)


# ---- sweep ---------------------------------------------------------------------------------


def cmd_sweep(args: argparse.Namespace) -> int:
    from rig_analysis.studies.sweep import (
        SweepError,
        output_paths,
        parse_range,
        parse_values,
        run_sweep,
        sweep_configs,
        write_outputs,
    )

    if args.log and args.values is not None:
        raise SweepError("--log goes with --range (geometric spacing); --values are used as listed")
    config = load_config(args.config, parse_assignments(args.set, args.duration))
    values = parse_values(args.values) if args.values is not None else parse_range(args.range, args.log)
    sweep_configs(config, args.key, values)  # every value valid before anything runs or is written
    paths = output_paths(OutputFolder(args.out_dir, args.overwrite, inputs=input_paths(args)), args.key)

    def on_done(index: str, summary: CaseSummary, done: int, total: int) -> None:
        note(f"[{done}/{total}] {args.key} = {values[int(index)]}: {format_done(summary)}")

    result = run_sweep(config, args.key, values, batch_options(args), args.log, on_done, note)
    write_outputs(result, paths)
    csv_path, png_path = paths
    emit({**result.to_dict(), "csv": str(csv_path), "png": str(png_path)},
         f"{format_sweep(result)}\nwritten {csv_path}, {png_path}", args.json)
    return report_failures(result.failures, len(values))


def format_sweep(result: SweepResult) -> str:
    """Markdown table: value | T_nut | half-data T_nut | exponential."""
    lines = [f"| {result.key} | T_nut [s] | half-data T_nut [s] | exponential |", "|---|---|---|---|"]
    for value, s in zip(result.values, result.summaries, strict=True):
        first, second = s.t_nut_half_s
        lines.append(f"| {value} | {s.t_nut_s:.1f} | {first:.1f} / {second:.1f} | {'yes' if s.exponential else 'no'} |")
    return "\n".join(lines)


# ---- report --------------------------------------------------------------------------------


def cmd_report(args: argparse.Namespace) -> int:
    from rig_analysis.studies.report import FORMATS, collect, output_paths, summary_dict, write_report

    formats = tuple(dict.fromkeys(f.strip().lower() for f in args.formats.split(",") if f.strip()))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise SpinrigError(f"--formats {args.formats!r}: the types are {', '.join(FORMATS)}")
    paths = output_paths(OutputFolder(args.out_dir, args.overwrite), formats)
    data = collect(batch_options(args), args.duration, note)
    path = write_report(data, paths)
    emit(summary_dict(data, path), f"written {path} and its figures in {path.parent}", args.json)
    return 0
