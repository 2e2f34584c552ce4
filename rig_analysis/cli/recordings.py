"""``spinrig replay | play | view | pipeline``: recordings, the Rerun viewer and the live pipeline.

The heavy modules (rerun, rclpy) are imported inside the commands, so ``spinrig --help`` is fast."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig_analysis.cli.common import print_json
from rig_analysis.progress import ProgressLine, note
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_sim.errors import SpinrigError

EXIT_NOT_CONVERGED = 1


def cmd_replay(args: argparse.Namespace) -> int:
    from rig_analysis.replay import analyze_recording

    result = analyze_recording(args.recording, args.rrd)
    for warning in result.warnings:
        note(f"spinrig replay: warning: {warning}")
    if args.json:
        print_json({**result.summary, "recording": str(result.path), "recorded_fit": result.recorded_fit,
                    "rrd": args.rrd, "warnings": result.warnings})
        return 0
    fit = result.fit
    print(f"recording   {result.path} ({result.summary['inputs']['attitude']} attitude messages, "
          f"rig: {result.summary['config'] or 'unknown'})")
    if fit is None:
        print("T_nut       no fit: too few nutation windows")
        return 0
    lo, hi = fit.interval_s
    print(f"T_nut       {fit.t_nut_s:.1f} s, {100 * fit.confidence:.0f} % interval [{lo:.1f}, {hi:.1f}] s "
          f"({fit.verdict}: {fit.message})")
    print(f"C           {fit.c_deg:.4f} deg; fit window {fit.fit_start_s:.0f} .. {fit.fit_end_s:.0f} s after release; "
          f"halves {fit.t_nut_half_s[0]:.1f} / {fit.t_nut_half_s[1]:.1f} s")
    if result.summary["truth_t_nut_s"] is not None:
        print(f"truth       {result.summary['truth_t_nut_s']:.1f} s over the same window "
              f"(estimate error {100 * result.summary['error_vs_truth']:+.2f} %)")
    if result.recorded_fit:
        print(f"live node   T_nut {float(result.recorded_fit['t_nut_s']):.1f} s ({result.recorded_fit['verdict']})")
    if args.rrd:
        print(f"rerun       {args.rrd}   (open: spinrig view {args.rrd})")
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    from rig_analysis.ros.play import play

    progress = ProgressLine(f"play {Path(args.recording).name}")
    stats = play(args.recording, args.rate, args.topic or None, progress)
    progress.close()
    note(f"played {stats.messages} messages ({stats.duration_s:.1f} s recorded) in {stats.wall_s:.1f} s")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from rig_analysis import viewer

    if args.connect:
        viewer.push(args.rrd, args.connect)
        return 0
    return viewer.serve(args.rrd, web=args.web, grpc_port=args.grpc_port, web_port=args.port)


def cmd_pipeline(args: argparse.Namespace) -> int:
    from rig_analysis.ros.pipeline import run_pipeline

    if not 1e-4 <= args.target <= 0.5:
        raise SpinrigError(f"--target = {args.target:g} must lie in [0.0001, 0.5]")
    if not 0.01 <= args.time_scale <= 1000.0:
        raise SpinrigError(f"--time-scale = {args.time_scale:g} must lie in [0.01, 1000]")
    summary = run_pipeline(args.config, Path(args.out_dir), args.time_scale, args.timeout, args.set, args.target,
                           view=args.view)
    if args.json:
        print_json(summary)
    if not summary.get("fit") or summary["fit"]["verdict"] != "converged":
        note("spinrig pipeline: the T_nut fit did not converge")
        return EXIT_NOT_CONVERGED
    return 0


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
    p = add("replay", cmd_replay, "analyse an MCAP recording offline (no ROS graph needed)")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("--rrd", metavar="OUT.rrd", help="also write the analysis to a Rerun file")
    p.add_argument("--json", action="store_true")

    p = add("play", cmd_play, "publish a recording back onto its topics with /clock, like ros2 bag play")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("--rate", type=float, default=1.0, metavar="X", help="playback speed factor")
    p.add_argument("--topic", action="append", metavar="TOPIC", help="play only this topic (repeatable)")

    p = add("view", cmd_view, "open an .rrd file in a Rerun viewer of its own (bound to 127.0.0.1), or send it to one")
    p.add_argument("rrd", metavar="REC.rrd")
    p.add_argument("--web", action="store_true", help="serve the web viewer and print the link that opens the recording")
    p.add_argument("--port", type=int, metavar="P", help="web viewer HTTP port (default: a free one)")
    p.add_argument("--grpc-port", type=int, metavar="P", help="the viewer's gRPC port (default: a free one)")
    p.add_argument("--connect", metavar="ADDRESS",
                   help="send the recording to a running viewer instead, e.g. rerun+http://127.0.0.1:9876/proxy")

    p = add("pipeline", cmd_pipeline,
            "run the rig node and the analysis node (separate processes, localhost DDS) to T_nut convergence")
    p.add_argument("config", metavar="PRESET_OR_TOML", nargs="?", default="nominal")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="rig parameter override")
    p.add_argument("--time-scale", type=float, default=10.0, metavar="X",
                   help="simulated seconds per wall second (10: both nodes keep up on 2 cores, no message lost)")
    p.add_argument("--out-dir", default="out", metavar="DIR", help="where the .mcap, .rrd and summary go")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="give up after this many wall seconds")
    p.add_argument("--view", nargs="?", const="native", choices=["native", "web"],
                   help="watch the analysis live in a Rerun viewer of its own (web: print its link); it stays open")
    p.add_argument("--target", type=float, default=DEFAULT_TARGET_REL, metavar="REL",
                   help="converged when the T_nut interval half-width is below this fraction of T_nut")
    p.add_argument("--json", action="store_true")
