"""``spinrig predict | uq | sensitivity`` (issue: from the rig to your spacecraft; docs/flight.md).

The study modules load inside the commands: ``spinrig --help`` and the other commands do not pay
for SciPy, Numba, matplotlib or Dask.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from rig_analysis.cli.batch import add_batch_options, batch_options, report_failures
from rig_analysis.cli.common import JSON_HELP, add_overwrite, emit, input_paths
from rig_analysis.outputs import OutputFolder, atomic_output
from rig_analysis.progress import note
from rig_analysis.text import format_interval

if TYPE_CHECKING:
    from rig_analysis.identification.identified_friction import IdentifiedFriction
    from rig_analysis.studies.predict import Prediction
    from rig_analysis.studies.sensitivity import SensitivityResult
    from rig_analysis.studies.transfer import RigCstar, Transfer
    from rig_analysis.studies.uq import UQResult

RULE_HELP = ("how C* goes from the rig to the flight: direct (same liquid, tanks and spin), eq25 (C* ~ spin^-k; "
             "same liquid and tanks), plate_flow (ratio of Eq. 22 estimates; any liquid, tank, fill, spin)")


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
    p = add("predict", cmd_predict, "predict T_nut of a spacecraft in orbit, C* transferred from the rig by a rule")
    p.add_argument("config", metavar="FLIGHT_PRESET_OR_TOML", help="the spacecraft in free space")
    _cstar_source(p)
    _case_options(p)

    p = add("uq", cmd_uq, "Monte Carlo of T_nut over the [uncertainty] inputs and the C* interval")
    p.add_argument("config", metavar="PRESET_OR_TOML")
    p.add_argument("--samples", type=int, required=True, metavar="N", help="Latin hypercube samples")
    p.add_argument("--seed", type=int, default=1, metavar="S", help="random seed of the design (default %(default)s)")
    _cstar_source(p, required=False)
    p.add_argument("--out-dir", default="out/uq", metavar="DIR", help="CSV and PNGs go here (default %(default)s)")
    add_overwrite(p)
    _case_options(p)

    p = add("sensitivity", cmd_sensitivity, "d ln T_nut / d ln p for every numeric key, ranked, with a bar chart")
    p.add_argument("config", metavar="PRESET_OR_TOML")
    p.add_argument("--keys", metavar="K1,K2,...",
                   help="keys, vector components KEY[i] or aliases (default: every numeric physical key)")
    p.add_argument("--step", type=float, default=0.01, metavar="H", help="relative step (default %(default)s)")
    _cstar_source(p, required=False)
    p.add_argument("--out-dir", default="out/sensitivity", metavar="DIR", help="PNG goes here (default %(default)s)")
    add_overwrite(p)
    _case_options(p)


def _cstar_source(p: argparse.ArgumentParser, required: bool = True) -> None:
    source = p.add_mutually_exclusive_group(required=required)
    source.add_argument("--from-calibration", metavar="FILE", help="the rig's C* and its interval (calibrate --out)")
    source.add_argument("--cstar", metavar="C|LO..HI",
                        help="C* (or the interval it lies in, taken as bounds): the rig's with --rig, else the "
                             "flight's own")
    source.add_argument("--identification", metavar="FILE",
                        help="the friction model identified from a campaign (identify --loo --out): C* from the "
                             "flight's own tanks, liquid and spin, with the posterior and the model error; no rule")
    p.add_argument("--identification-model", metavar="NAME", help="that file's model NAME instead of its best")
    p.add_argument("--rig", metavar="GROUND_PRESET_OR_TOML", help="the ground rig of --cstar")
    p.add_argument("--rule", choices=("direct", "eq25", "plate_flow"), help=RULE_HELP)


def _case_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter or an alias of the case (repeatable)")
    p.add_argument("--duration", type=float, metavar="S", help="longest simulated time per run [s]")
    add_batch_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)


def parse_cstar(text: str) -> tuple[float, tuple[float, float] | None]:
    """``C`` or ``LO..HI`` (centre: the midpoint)."""
    from rig_analysis.studies.transfer import TransferError

    lo_text, sep, hi_text = text.partition("..")
    try:
        lo, hi = (float(lo_text), float(hi_text)) if sep else (float(text), float(text))
    except ValueError:
        raise TransferError(f"--cstar {text!r} must be a number (5.5e-3) or an interval LO..HI") from None
    if not all(math.isfinite(v) and v > 0.0 for v in (lo, hi)) or (sep and not lo < hi):
        raise TransferError(f"--cstar {text!r} must be positive (and LO < HI)")
    return (0.5 * (lo + hi), (lo, hi)) if sep else (lo, None)


def identified_source(args: argparse.Namespace) -> IdentifiedFriction | None:
    """The identified model of --identification (and --identification-model), or None."""
    from rig_analysis.identification.identified_friction import IdentifiedFriction
    from rig_analysis.studies.transfer import TransferError

    if args.identification is None:
        if args.identification_model is not None:
            raise TransferError("--identification-model names a model of --identification FILE")
        return None
    for flag, value in (("--rule", args.rule), ("--rig", args.rig)):
        if value is not None:
            raise TransferError(f"{flag}: an identified model gives the flight its C* from the flight's own tanks, "
                                "liquid and spin; no rule or rig applies")
    return IdentifiedFriction.from_file(args.identification, args.identification_model)


def rig_source(args: argparse.Namespace) -> tuple[RigCstar | None, tuple[float, tuple[float, float] | None] | None]:
    """(the rig's C*, or None; the flight's own --cstar without --rig, or None)."""
    from rig_analysis.studies.calibration import load_calibration
    from rig_analysis.studies.transfer import RigCstar, TransferError
    from rig_sim.presets import load_config

    if args.rig is not None and args.cstar is None:
        raise TransferError("--rig names the rig of --cstar; with --from-calibration the calibration records its rig")
    if args.rule is not None and args.from_calibration is None and args.rig is None:
        raise TransferError(f"--rule {args.rule} transfers C* from a rig: give --from-calibration, or --rig with "
                            "--cstar")
    if args.from_calibration:
        if args.rule is None:
            raise TransferError(f"--from-calibration needs --rule: {RULE_HELP}")
        return RigCstar.from_calibration(load_calibration(args.from_calibration),
                                         f"calibration {args.from_calibration}"), None
    if args.cstar is None:
        return None, None
    cstar, interval = parse_cstar(args.cstar)
    if args.rig is None:
        return None, (cstar, interval)
    if args.rule is None:
        raise TransferError(f"--rig needs --rule: {RULE_HELP}")
    return RigCstar.given(load_config(args.rig), cstar, interval), None


# ---- predict -------------------------------------------------------------------------------


def cmd_predict(args: argparse.Namespace) -> int:
    from rig_analysis.cli.calibration import format_run
    from rig_analysis.studies.calibration import with_cstar
    from rig_analysis.studies.predict import predict
    from rig_analysis.studies.uncertainty import load_case_with_uncertainty

    flight, _ = load_case_with_uncertainty(args.config, args.set, args.duration)  # [uncertainty] is for uq
    identified = identified_source(args)
    rig, own = rig_source(args)
    if own is not None:
        flight = with_cstar(flight, own[0])
    result = predict(flight, rig, args.rule, batch_options(args), lambda run: note(f"run: {format_run(run)}"), note,
                     own[1] if own else None, identified)
    emit(result.to_dict(), format_prediction(result), args.json)
    return 0


def format_transfer(t: Transfer, source: str | None) -> list[str]:
    """Rule, rig C*, flight C*, omega_p, assumptions, the campaign's error, caveat."""
    from rig_analysis.identification.identified_friction import RULE as IDENTIFIED

    if t.rule == IDENTIFIED:
        assert t.error is not None
        lines = [f"friction        {t.formula}  ({source})",
                 f"flight C*       {format_interval(t.cstar, t.cstar_interval, '.4e')}",
                 *(f"assumption      {a}" for a in t.assumptions),
                 f"model error     log-normal sigma {t.error.sigma:.3g} of C*_flight (x {math.exp(t.error.sigma):.3g} "
                 "at 1 sigma), from the campaign's leave-one-out residuals"]
        return [*lines, *(f"extrapolation   {n}" for n in t.error.extrapolations)]
    lines = []
    if source is not None and t.rig_cstar is not None:
        lines.append(f"rig C*          {format_interval(t.rig_cstar, t.rig_cstar_interval, '.4e')}  ({source})")
    lines += [f"rule            {t.rule}: {t.formula}",
              f"flight C*       {format_interval(t.cstar, t.cstar_interval, '.4e')}"
              + (f"  (x {t.factor:.4g})" if source is not None else "")]
    lines += [f"assumption      {a}" for a in t.assumptions]
    if t.error is not None:
        parts = ", ".join(f"{k} {v:.3g} (log distance {t.error.distance[k]:.3g})" for k, v in t.error.parts.items())
        lines.append(f"transfer error  log-normal sigma {t.error.sigma:.3g} of C*_flight "
                     f"(x {math.exp(t.error.sigma):.3g} at 1 sigma), the rule's leave-one-out error on the paper's "
                     "5 ground tests"
                     + (f": {parts}" if parts else ": rig and flight are the same system"))
        lines += [f"extrapolation   {n}" for n in t.error.extrapolations]
    lines.append(f"caveat          {t.caveat}")
    return lines


def format_time_constant(t_nut_s: float, interval: tuple[float, float] | None, label: str = "T_nut") -> str:
    """``T_nut X (lo to hi) s`` for growth; for a decay its time constant -T_nut with the interval's ends."""
    if t_nut_s > 0.0:
        return (f"{label:<16}{format_interval(t_nut_s, interval, '.1f')} s (growth: theta_nut ~ exp(t / T_nut))")
    flipped = None if interval is None else (-interval[1], -interval[0])
    return (f"decay time      {format_interval(-t_nut_s, flipped, '.1f')} s: the nutation decays, theta_nut ~ "
            "exp(-t / tau) (the liquid damps it; an oblate spinner is stable); tau = -T_nut")


def format_prediction(p: Prediction) -> str:
    f = p.flight
    radius, fill = f.tanks[0].radius_m, f.tanks[0].fill_height_m
    lines = [f"flight          {f.name}: {f.run.environment}, {f.liquid.name}, {f.run.spin_rps:g} rps, "
             f"{len(f.tanks)} tanks R = {radius:g} m, H/R = {fill / radius:.4g}, "
             f"I = {', '.join(f'{i:g}' for i in f.main_body.inertia_kgm2)} kg m^2",
             *format_transfer(p.transfer, p.rig_source),
             format_time_constant(p.t_nut_s, p.t_nut_interval_s, "T_nut in orbit")]
    if p.t_nut_interval_s is not None:
        shares = p.shares
        parts = ("the identified C*'s posterior and the model error" if p.share_names[0] == "identification" else
                 "the calibration's C* interval and the transfer error")
        lines.append(f"band            5-95 %: {parts}, log-normal sigmas "
                     f"{p.sigma_calibration or 0.0:.3g} and {p.sigma_transfer or 0.0:.3g} in quadrature; shares of the "
                     "variance of ln C*: " + ", ".join(f"{k} {v:.2f}" for k, v in shares.items())
                     + "; spinrig uq adds the other inputs")
    if p.t_nut_cstar_interval_s is not None:
        lo, hi = p.t_nut_cstar_interval_s
        t, ends, what = (-p.t_nut_s, (-hi, -lo), "decay time") if p.decays else (p.t_nut_s, (lo, hi), "T_nut")
        interval = "posterior's C* interval" if p.share_names[0] == "identification" else "calibration's C* interval"
        lines.append(f"C* interval     {what} {format_interval(t, ends, '.1f')} s at the {interval} ends alone")
    lines.append(f"runs            {len(p.runs)} simulations")
    return "\n".join(lines)


# ---- uq ------------------------------------------------------------------------------------


def cmd_uq(args: argparse.Namespace) -> int:
    from rig_analysis.studies.uncertainty import load_case_with_uncertainty
    from rig_analysis.studies.uq import output_paths, run_uq, write_outputs

    config, inputs = load_case_with_uncertainty(args.config, args.set, args.duration)
    identified = identified_source(args)
    rig, own = rig_source(args)
    planned = output_paths(OutputFolder(args.out_dir, args.overwrite, inputs=input_paths(args)))
    result = run_uq(config, inputs, args.samples, args.seed, rig, args.rule, own, batch_options(args), note,
                    identified)
    paths = write_outputs(result, planned)
    text = format_uq(result) + "\nwritten         " + ", ".join(str(p) for p in paths.values())
    emit({**result.to_dict(), "files": {k: str(v) for k, v in paths.items()}}, text, args.json)
    return report_failures(result.failures, len(result.samples) + 2 * len(result.inputs) + 1)


def format_uq(r: UQResult) -> str:
    import numpy as np

    run = r.config.run
    ok = len(r.t_nut_s)
    lines = [f"uq              {r.config.name} ({run.environment}, {r.config.liquid.name}, {run.spin_rps:g} rps): "
             f"{len(r.samples)} samples (Latin hypercube, seed {r.seed}), {len(r.failures)} failed"]
    if r.transfer is not None:
        lines += format_transfer(r.transfer, r.rig_source)
    if ok:
        lo, hi = r.band_s
        if r.regime == "decay":
            lines.append(f"decay time      median {-r.median_s:.1f} s, 90 % band {-hi:.1f} .. {-lo:.1f} s (5-95 %): "
                         "every sample decays, theta_nut ~ exp(-t / tau), tau = -T_nut (stable; the liquid damps it)")
        else:
            lines.append(f"T_nut           median {r.median_s:.1f} s, 90 % band {lo:.1f} .. {hi:.1f} s (5-95 %)"
                         + (f"; {int(np.sum(r.t_nut_s < 0.0))} of {ok} samples decay (T_nut < 0: tau = -T_nut)"
                            if r.regime == "mixed" else ""))
    if r.point_t_nut_s is not None:
        what = (f"decay time tau = {-r.point_t_nut_s:.1f} s" if r.point_t_nut_s < 0.0
                else f"T_nut = {r.point_t_nut_s:.1f} s")
        lines.append(f"point           {what} with every input at its median")
    shares, r2 = r.shares()
    if shares:
        of = "ln |T_nut|" if r.regime != "mixed" else "T_nut"
        lines.append(f"inputs          squared standardized regression coefficients (SRC^2) of {of} on the inputs, "
                     f"summing to the linear model's R^2 = {r2:.3f} (first-order variance shares where R^2 is near 1); "
                     "T_nut at the input's 5 % / 95 %:")
        swings = {w.key: w for w in r.swings}
        width = max(len(i.key) for i in r.inputs)
        for i in sorted(r.inputs, key=lambda i: -shares[i.key]):
            w = swings[i.key]
            ends = " / ".join("failed" if t is None else f"{t:.1f} s" for t in (w.t_nut_low_s, w.t_nut_high_s))
            lines.append(f"  {i.key:<{width}}  {shares[i.key]:6.3f}   {ends}   {i.distribution.describe()}")
    return "\n".join(lines)


# ---- sensitivity ---------------------------------------------------------------------------


def cmd_sensitivity(args: argparse.Namespace) -> int:
    from rig_analysis.studies.calibration import with_cstar
    from rig_analysis.studies.sensitivity import plot_sensitivity, sensitivity
    from rig_analysis.studies.uncertainty import load_case_with_uncertainty

    config, _ = load_case_with_uncertainty(args.config, args.set, args.duration)  # [uncertainty] is for uq
    identified = identified_source(args)
    rig, own = rig_source(args)
    if own is not None:
        config = with_cstar(config, own[0])
    keys = [k.strip() for k in args.keys.split(",") if k.strip()] if args.keys is not None else None
    folder = OutputFolder(args.out_dir, args.overwrite, inputs=input_paths(args))
    png = folder.file(f"sensitivity_{config.name}.png", "config name")
    result = sensitivity(config, keys, args.step, batch_options(args), note, rig, args.rule, identified)
    with atomic_output(png) as staged:
        plot_sensitivity(result, staged)
    emit({**result.to_dict(), "png": str(png)}, f"{format_sensitivity(result)}\nwritten {png}", args.json)
    return report_failures(result.failures, 2 * len(result.elasticities) + 1)


def format_sensitivity(r: SensitivityResult) -> str:
    """Markdown table, largest |d ln T_nut / d ln p| first (of the decay time tau = -T_nut for a decay)."""
    lines = format_transfer(r.transfer, r.rig_source) if r.transfer is not None else []
    if r.decays:
        lines += [f"{r.config.name} ({r.config.run.environment}): the nutation decays, decay time tau = "
                  f"{-r.t_nut_s:.1f} s (T_nut = {r.t_nut_s:.1f} s); steps +-{100 * r.step:g} %",
                  "| key | value | d ln tau / d ln p | T_nut at -h / +h [s] |", "|---|---|---|---|"]
    else:
        lines += [f"{r.config.name} ({r.config.run.environment}): T_nut = {r.t_nut_s:.1f} s; steps "
                  f"+-{100 * r.step:g} %", "| key | value | d ln T_nut / d ln p | T_nut at -h / +h [s] |",
                  "|---|---|---|---|"]
    for e in r.elasticities:
        value = "failed" if e.elasticity is None else f"{e.elasticity:+.4f}"
        ends = " / ".join("failed" if t is None else f"{t:.1f}" for t in (e.t_nut_minus_s, e.t_nut_plus_s))
        lines.append(f"| {e.key} | {e.value:.6g} | {value} | {ends} |")
    if r.skipped:
        lines.append("left out: " + ", ".join(f"{k} ({why})" for k, why in r.skipped))
    return "\n".join(lines)
