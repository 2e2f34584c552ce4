"""Helpers shared by the ``spinrig`` subcommands: loading configurations and printing JSON."""

from __future__ import annotations

import argparse
import json
from typing import Any, Sequence

from rig_sim.config import RigConfig, parse_assignment
from rig_sim.presets import load_config


def load_with_overrides(source: str, assignments: Sequence[str] = (), duration_s: float | None = None) -> RigConfig:
    """Preset or TOML file, then ``--set key=value`` overrides, then ``--duration``."""
    overrides = dict(parse_assignment(a) for a in assignments)
    if duration_s is not None:
        overrides["run.duration_s"] = duration_s
    return load_config(source).replace(overrides)


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, default=json_default))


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
