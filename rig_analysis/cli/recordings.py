"""``spinrig replay | play | view | pipeline``: recordings, the Rerun viewer and the live pipeline.

The heavy modules (rerun, rclpy) are imported inside the commands, so ``spinrig --help`` is fast."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path
from typing import TYPE_CHECKING

from rig_analysis.cli.common import (
    JSON_HELP,
    add_clean_shm,
    add_overwrite,
    bounded_float,
    bounded_int,
    emit,
    input_paths,
)
from rig_analysis.outputs import output_file
from rig_analysis.progress import ProgressLine, note
from rig_analysis.recording.table import ANGLE_UNITS, TIME_UNITS, TableFormat, parse_columns
from rig_analysis.text import gross_lines, plain, tnut_lines
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_ros.process import EXIT_INTERRUPTED
from rig_sim.errors import NoResult, SpinrigError
from rig_sim.presets import load_config

if TYPE_CHECKING:
    from rig_analysis.replay import InputOptions, ReplayResult
    from rig_analysis.ros.pipeline import PipelineResult
    from rig_sim.config import RigConfig

EXIT_NOT_CONVERGED = 1
RATE_MIN, RATE_MAX = 0.01, 1000.0
"""play --rate: the rig node's own time_scale range (below, a run takes days; above, no subscriber
keeps up)."""
TIMEOUT_MAX_S = 7 * 86400.0
"""pipeline --timeout: a week of wall time (a real-time nominal run converges in ~20 minutes)."""
PORT = bounded_int(1, 65535, "a TCP port")
PIPELINE_INDENT = "  "
"""The pipeline's lines sit under its title line."""


def cmd_replay(args: argparse.Namespace) -> int:
    from rig_analysis.replay import analyse_recording

    if args.rrd:
        output_file(args.rrd, args.overwrite, "--rrd", inputs=input_paths(args))  # before the analysis
    if args.plot:
        from rig_analysis.nutation_plot import FORMATS

        if Path(args.plot).suffix not in FORMATS:
            raise SpinrigError(f"--plot {args.plot}: the suffix gives the file type, one of {', '.join(FORMATS)}")
        output_file(args.plot, args.overwrite, "--plot", inputs=input_paths(args))
    rig = load_config(args.rig) if args.rig else None
    result = analyse_recording(args.recording, args.rrd, input_options(args, rig))
    if args.plot:
        from rig_analysis.nutation_plot import plot_nutation

        plot_nutation(result, args.plot)
    for warning in result.warnings:
        note(f"spinrig replay: warning: {warning}")
    emit({**result.to_dict(), "rrd": args.rrd, "plot": args.plot}, format_replay(result, args.rrd, args.plot),
         args.json)
    if result.fit is None:  # ran, no result: exit code 3 (the output above says what was read)
        raise NoResult(result.no_fit_reason)
    return 0


def format_replay(result: ReplayResult, rrd: str | None, plot: str | None = None) -> str:
    """The recording, its input, the release, the T_nut lines (rig_analysis.text), the live node's
    last fit, the .rrd written."""
    summary = result.summary
    rig = summary.config_name or "unknown"
    if summary.config_name and not result.config_recorded:
        rig += " (given)"
    lines = [("recording", f"{result.path} ({summary.inputs.attitude} attitude samples, rig: {rig})")]
    if result.source is not None:
        lines.append(("input", result.source.describe()))
    release, evidence = summary.release_stamp_s, summary.release_detection
    how = result.release
    if evidence:
        how += (f": onset noise-power ratio {evidence['onset_ratio']:.1f} against {evidence['threshold']:g} needed, "
                f"{evidence['quiet_ratio']:.2f} in the quiet windows before")
    lines.append(("release", f"{release:.3f} s ({how})" if release is not None
                  else "unknown: the fit starts at the first sample (--release-time gives it)"))
    lines += gross_lines(summary)
    lines += tnut_lines(summary)
    if result.recorded_fit:
        lines.append(("live node", f"T_nut {float(result.recorded_fit['t_nut_s']):.1f} s "
                                   f"({result.recorded_fit['verdict']})"))
    if rrd:
        lines.append(("rerun", f"{rrd}   (open: spinrig view {rrd})"))
    if plot:
        lines.append(("plot", plot))
    return plain(lines)


def add_input_arguments(p: argparse.ArgumentParser) -> None:
    """The options that say how to read a recording's attitude (replay, calibrate --recording)."""
    group = p.add_argument_group("reading the attitude (docs/recordings.md, 'Inputs')")
    group.add_argument("--topic", metavar="NAME", help="the attitude topic of a bag (default: the rig's, else the "
                                                       "only attitude-like topic)")
    group.add_argument("--child-frame", metavar="FRAME",
                       help="the child frame of a topic of transforms (tf2_msgs/TFMessage, TransformStamped, Odometry)")
    group.add_argument("--release-time", metavar="S|+S",
                       help="the release: a stamp [s], or +S seconds after the first sample (default: the rig's "
                            "diagnostics, else detected in the attitude, else unknown)")
    group.add_argument("--columns", metavar="ROLE=COLUMN,...",
                       help="columns of a CSV/TSV table, by name or #N (the N-th from 1); roles: time (or "
                            "time_sec, time_nanosec; or frame, subframe with --rate), qw qx qy qz, angle1 angle2 "
                            "angle3 (with --euler), rx ry rz (helical angles), wx wy wz (body rates), occluded or "
                            "valid; default: by their names")
    group.add_argument("--body", metavar="NAME",
                       help="the rigid body, segment or column group of the attitude (a lab export or a table with "
                            "several; default: the only one)")
    group.add_argument("--header-row", type=bounded_int(1, 10**6, "a line number"), metavar="N",
                       help="the line number (from 1) of a table's header row; the lines above are skipped")
    group.add_argument("--rate", type=bounded_float(1e-3, 1e4, " Hz"), metavar="HZ",
                       help="the frame rate of a table that counts frames instead of giving times: t = frame / rate")
    group.add_argument("--euler", metavar="SEQ", help="Euler sequence of angle1..angle3, SciPy's convention: "
                                                      "ZYX intrinsic, xyz extrinsic")
    group.add_argument("--time-unit", choices=TIME_UNITS, help="unit of a table's time column (default: its name's "
                                                                "suffix, else s)")
    group.add_argument("--angle-unit", choices=ANGLE_UNITS, help="unit of a table's angles and rates (default: "
                                                                  "their names' suffix, else rad)")
    group.add_argument("--delimiter", metavar="D", help="a table's delimiter: a character, or tab, comma, semicolon, "
                                                        "space (default: from the header line)")


def input_options(args: argparse.Namespace, rig: RigConfig | None) -> InputOptions:
    """InputOptions from the arguments of :func:`add_input_arguments`."""
    from rig_analysis.replay import InputOptions
    from rig_analysis.session import ReleaseTime

    table = TableFormat(parse_columns(args.columns or ""), args.euler, args.time_unit, args.angle_unit, args.delimiter,
                        args.header_row, args.body, args.rate)
    release = ReleaseTime.parse(args.release_time) if args.release_time is not None else None
    return InputOptions(args.topic, args.child_frame, table, rig, release)


def cmd_play(args: argparse.Namespace) -> int:
    from rig_analysis.ros.play import play

    progress = ProgressLine(f"play {Path(args.recording).name}")
    stats = play(args.recording, args.rate, args.topic or None, progress, start_paused=args.start_paused,
                 clean_shm=args.clean_shm)
    progress.close()
    retried = f", {stats.retries} publishes retried (a receiver fell behind)" if stats.retries else ""
    left = f", {stats.not_published} not published (stopped)" if stats.not_published else ""
    note(f"played {stats.messages} messages ({stats.duration_s:.1f} s recorded) in {stats.wall_s:.1f} s"
         f"{retried}{left}")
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
    if args.view is None:
        result = run_pipeline(args.config, Path(args.out_dir), args.time_scale, args.timeout, args.set, args.target,
                              overwrite=args.overwrite, clean_shm=args.clean_shm, identification=args.identification)
        emit(result.to_dict(), format_pipeline(result), args.json)
    else:
        result = _pipeline_with_viewer(args)
    if result.interrupted:
        note(f"spinrig pipeline: interrupted ({result.interrupted}); the files hold what was recorded")
        return EXIT_INTERRUPTED
    if not result.converged:
        note("spinrig pipeline: the T_nut fit did not converge")
        return EXIT_NOT_CONVERGED
    return 0


def _pipeline_with_viewer(args: argparse.Namespace) -> PipelineResult:
    """The pipeline streaming into a Rerun viewer of its own (``--view``); the result is printed
    when the fit is done, and the viewer stays open until it is closed, Ctrl-C or SIGTERM."""
    import signal

    from rig_analysis import viewer
    from rig_analysis.ros.pipeline import run_pipeline

    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        with viewer.start(None, web=args.view == "web") as watcher:
            watcher.wait_ready()
            note(f"pipeline: live Rerun viewer ({args.view}): {watcher.link}")
            result = run_pipeline(args.config, Path(args.out_dir), args.time_scale, args.timeout, args.set,
                                  args.target, viewer.proxy_url(watcher.grpc_port), args.overwrite, args.clean_shm,
                                  args.identification)
            emit(result.to_dict(), format_pipeline(result), args.json)
            if not result.interrupted:
                note(f"pipeline: done; the viewer stays open ({watcher.link}); Ctrl-C ends it")
                with contextlib.suppress(KeyboardInterrupt):
                    watcher.process.wait()
    finally:
        signal.signal(signal.SIGTERM, previous)
    return result


def format_pipeline(result: PipelineResult) -> str:
    """A title line, the T_nut lines (rig_analysis.text), then the files and how to open them."""
    title = (f"spinrig pipeline: {result.summary.config_name} (time_scale {result.time_scale:g}, "
             f"{result.wall_s:.0f} s wall)")
    lines = [*tnut_lines(result.summary),
             ("MCAP", f"{result.mcap}   (spinrig replay {result.mcap})"),
             ("Rerun", str(result.rrd)),
             ("open it with", f"spinrig view {result.rrd}   (or: rerun --bind 127.0.0.1 {result.rrd})")]
    return f"{title}\n{plain(lines, indent=PIPELINE_INDENT)}"


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
    p = add("replay", cmd_replay, "analyse a recording offline (no ROS graph needed): a rosbag2 directory, "
                                  ".mcap, .db3, or a CSV/TSV table of attitude samples")
    p.add_argument("recording", metavar="RECORDING", help="a rosbag2 directory, .mcap, .db3, .csv or .tsv")
    p.add_argument("--rig", metavar="PRESET_OR_TOML",
                   help="the rig's configuration, for data without spinrig's /rig/config (a rates-only IMU needs "
                        "its inertia)")
    add_input_arguments(p)
    p.add_argument("--rrd", metavar="OUT.rrd", help="also write the analysis to a Rerun file")
    p.add_argument("--plot", metavar="OUT.png|svg|pdf",
                   help="also draw theta_nut with its T_nut fit and interval (for a report; the type by the suffix)")
    add_overwrite(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)

    p = add("play", cmd_play, "publish a recording back onto its topics with /clock, like ros2 bag play")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("--rate", type=bounded_float(RATE_MIN, RATE_MAX), default=1.0, metavar="X",
                   help=f"playback speed factor ({RATE_MIN:g} to {RATE_MAX:g})")
    p.add_argument("--topic", action="append", metavar="TOPIC", help="play only this topic (repeatable)")
    p.add_argument("--start-paused", action="store_true",
                   help="publish nothing until /spinrig_play/resume (std_srvs/srv/Trigger) is called; call it once "
                        "the receivers have matched (the analysis node logs 'publishers matched on TOPIC: 1'), so "
                        "they miss none of the first messages; refused while a played topic has no subscriber")
    add_clean_shm(p)

    p = add("view", cmd_view, "open an .rrd file in a Rerun viewer of its own (bound to 127.0.0.1), or send it to one")
    p.add_argument("rrd", metavar="REC.rrd")
    p.add_argument("--web", action="store_true",
                   help="serve the web viewer and print the link that opens the recording")
    p.add_argument("--port", type=PORT, metavar="P", help="web viewer HTTP port (default: a free one)")
    p.add_argument("--grpc-port", type=PORT, metavar="P", help="the viewer's gRPC port (default: a free one)")
    p.add_argument("--connect", metavar="ADDRESS",
                   help="send the recording to a running viewer instead, e.g. rerun+http://127.0.0.1:9876/proxy")

    p = add("pipeline", cmd_pipeline,
            "run the rig node and the analysis node (separate processes, localhost DDS) to T_nut convergence")
    p.add_argument("config", metavar="PRESET_OR_TOML", nargs="?", default="nominal")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="rig parameter override")
    p.add_argument("--identification", metavar="FILE",
                   help="the rig runs the friction identified by spinrig identify (its best model, at the median)")
    p.add_argument("--time-scale", type=float, default=10.0, metavar="X",
                   help="simulated seconds per wall second (10: both nodes keep up on 2 cores, no message lost)")
    p.add_argument("--out-dir", default="out", metavar="DIR", help="where the .mcap, .rrd and summary go")
    add_overwrite(p)
    p.add_argument("--timeout", type=bounded_float(1.0, TIMEOUT_MAX_S), default=600.0, metavar="S",
                   help="give up after this many wall seconds")
    p.add_argument("--view", nargs="?", const="native", choices=["native", "web"],
                   help="watch the analysis live in a Rerun viewer of its own (web: print its link); it stays open")
    p.add_argument("--target", type=float, default=DEFAULT_TARGET_REL, metavar="REL",
                   help="converged when the T_nut interval half-width is below this fraction of T_nut")
    add_clean_shm(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)
