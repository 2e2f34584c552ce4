"""``spinrig identify CAMPAIGN [--model NAME ...]``: every ground test of a campaign at once."""

from __future__ import annotations

import argparse
import json

from rig_analysis.cli.batch import add_batch_options, batch_options
from rig_analysis.cli.common import JSON_HELP, add_overwrite, emit, json_default
from rig_analysis.outputs import StagedOutputs, output_file
from rig_analysis.progress import ProgressLine, note

DEFAULT_OUT = "out/identify/{campaign}.json"


def register(add) -> None:
    """Add ``identify`` with ``add(name, func, help) -> ArgumentParser``."""
    from rig_sim.friction_models import FRICTION_MODELS  # the identified models are these (no NumPy at start-up)

    p = add("identify", cmd_identify, "fit liquid friction models to every test of a campaign at once "
                                      "(posterior on a surrogate of T_nut; the paper's model always included)")
    p.add_argument("campaign", metavar="CAMPAIGN", help="a campaign TOML file, or a shipped campaign (paper)")
    p.add_argument("--model", action="append", default=[], choices=[m for m in FRICTION_MODELS if m != "paper"],
                   help="a model beyond the paper's to fit too (repeatable)")
    p.add_argument("--loo", action="store_true", help="leave-one-out: predict each test from the others")
    p.add_argument("--no-evidence", action="store_true", help="skip dynesty's evidence (ln Z)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samplers and the check draws (default 0)")
    p.add_argument("--out", metavar="FILE", help=f"identification file (JSON; default {DEFAULT_OUT}); the corner "
                                                 "and measured-vs-predicted PNGs are written beside it")
    add_overwrite(p)
    add_batch_options(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)


def cmd_identify(args: argparse.Namespace) -> int:
    from rig_analysis.identification import report
    from rig_analysis.identification.campaign import load_campaign
    from rig_analysis.identification.identify import identify
    from rig_analysis.identification.models import build_models

    campaign = load_campaign(args.campaign)
    build_models(campaign, args.model)  # every check before any run or file
    out = output_file(args.out or DEFAULT_OUT.format(campaign=campaign.name), args.overwrite, "--out")
    pngs = {name: output_file(out.with_name(f"{out.stem}_{name}.png"), args.overwrite, "--out")
            for name in ["measured_vs_predicted", *[f"corner_{m}" for m in ["paper", *args.model]]]}
    bar = ProgressLine(f"identify {campaign.name}", unit="runs")
    result = identify(campaign, args.model, batch_options(args), loo=args.loo, evidence=not args.no_evidence,
                      seed=args.seed, on_progress=lambda label, done, total: bar(done, total),
                      note=lambda text: note(f"identify: {text}"))
    bar.close()
    rec = report.record(result)
    with StagedOutputs() as files:  # all or none: a write that fails leaves the old files
        with files.write(out) as staged:
            staged.write_text(json.dumps(rec, indent=1, default=json_default) + "\n", encoding="utf-8")
        for model_result in result.results:
            with files.write(pngs[f"corner_{model_result.model.name}"]) as staged:
                report.plot_corner(result, model_result, staged)
        with files.write(pngs["measured_vs_predicted"]) as staged:
            report.plot_measured_vs_predicted(rec, staged)
    written = ", ".join(str(p) for p in [out, *pngs.values()])
    emit({k: v for k, v in rec.items()}, report.text(rec) + f"\nwritten            {written}", args.json)
    return 0
