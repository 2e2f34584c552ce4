"""Helpers shared by the ``spinrig`` subcommands: printing results, argument types. (Every
command loads its configuration with rig_sim.presets.load_config.)

Output rule of every command: stdout carries the result and nothing else, as text or, with
``--json``, as one JSON document; progress, notes, node logs and (with ``--json``) the human
text go to stderr."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rig_sim.study import CaseSummary

JSON_HELP = "print the result as one JSON document on stdout (its text goes to stderr)"


INPUT_ARGUMENTS = ("config", "recording", "rig", "from_calibration", "identification")
"""The arguments by which commands name files they read (a preset name is not a file)."""


def input_paths(args: argparse.Namespace) -> list[Path]:
    """The files a command reads, as its command line names them: never an output
    (rig_analysis.outputs.refuse_inputs)."""
    given = (getattr(args, name, None) for name in INPUT_ARGUMENTS)
    return [Path(value) for value in given if isinstance(value, str) and value and Path(value).exists()]


def emit(record: Any, text: str, as_json: bool) -> None:
    """A command's result: ``record`` as JSON on stdout and ``text`` on stderr (``--json``), or
    ``text`` on stdout."""
    if as_json:
        print(text, file=sys.stderr, flush=True)
        print(json.dumps(record, indent=2, default=json_default))
    else:
        print(text)


def format_done(summary: CaseSummary) -> str:
    """``T_nut = 310.5 s (616 s simulated in 0.6 s)``: one finished run of a study or sweep."""
    return f"T_nut = {summary.t_nut_s:.1f} s ({summary.simulated_s:.0f} s simulated in {summary.wall_s:.1f} s)"


def json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def bounded_int(low: int, high: int, why: str) -> Callable[[str], int]:
    """argparse type: an integer in [low, high]; ``why`` says what the upper limit protects."""
    def parse(text: str) -> int:
        value = positive_int(text) if low >= 1 else _int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} must lie in [{low}, {high}] ({why})")
        return value

    parse.__name__ = "integer"  # argparse names the type in its message
    return parse


def bounded_float(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """argparse type: a finite number in [low, high]."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{text} must be a finite number in [{low:g}, {high:g}]{unit}")
        return value

    parse.__name__ = "number"
    return parse


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


OVERWRITE_HELP = "replace output files that exist (default: refuse, before any work is done)"


def add_overwrite(p: argparse.ArgumentParser) -> None:
    """``--overwrite`` (rig_analysis.outputs)."""
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)


def add_clean_shm(p: argparse.ArgumentParser) -> None:
    """``--clean-shm`` (rig_ros.process.remove_dead_segments)."""
    p.add_argument("--clean-shm", action="store_true",
                   help="first delete the Fast DDS shared-memory files in /dev/shm of processes that are gone (as "
                        "`fastdds shm clean` does; the files may be another ROS 2 program's)")
