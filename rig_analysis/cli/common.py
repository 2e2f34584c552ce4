"""Helpers shared by the ``spinrig`` subcommands: printing results, argument types. (Every
command loads its configuration with rig_sim.presets.load_config.)

Output rule of every command: stdout carries the result and nothing else, as text or, with
``--json``, as one JSON document; progress, notes, node logs and (with ``--json``) the human
text go to stderr."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rig_sim.study import CaseSummary

JSON_HELP = "print the result as one JSON document on stdout (its text goes to stderr)"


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
