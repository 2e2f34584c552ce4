"""Parameter sweeps: one configuration key or alias (rig_sim.aliases) over a list or a range of
values, simulated on the batch runner (rig_analysis.studies.batch), written as CSV and a PNG plot.
"""

from __future__ import annotations

import csv
import difflib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rig_analysis.outputs import OutputFolder, StagedOutputs
from rig_analysis.studies.batch import BatchOptions, Failure, Runner, Task
from rig_sim.aliases import ALIASES, apply_overrides
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.study import CaseSummary, summarize
from rig_sim.toml_input import parse_value

DPI = 110
"""Resolution of the PNG figures [dots per inch]."""
RANGE_DIGITS = 12
"""Significant digits kept of --range values (0.1 * 12 shows as 1.2, not 1.2000000000000002)."""


class SweepError(SpinrigError):
    """A sweep request that cannot be run (no values, bad range syntax, unknown key)."""


MAX_VALUES = 1000
"""Most values of one sweep: each is a simulation of seconds to minutes, so a thousand already
take hours on a workstation (a finer study is a --range over a narrower interval, or spinrig uq)."""


def parse_values(text: str) -> list[Any]:
    """``--values``: comma-separated numbers or words, vectors in brackets
    (``0.05,0.0975`` or ``[0,-0.11,0.145],[0,-0.155,0.145]``); one line, no TOML comment."""
    listed = parse_value(f"[{text}]", "--values")
    values = listed if isinstance(listed, list) else [parse_value(item, "--values") for item in text.split(",")
                                                      if item.strip()]
    if not values:
        raise SweepError(f"--values {text!r} gives no values; list them, e.g. --values 0.05,0.0975")
    _check_count(len(values), "--values")
    return values


def _check_count(count: int, option: str) -> None:
    if count > MAX_VALUES:
        raise SweepError(f"{option} gives {count} values, more than the {MAX_VALUES} a sweep runs "
                         f"(each value is a simulation)")


def parse_range(text: str, log: bool = False) -> list[float]:
    """``--range START:STOP:COUNT``: COUNT values evenly spaced (geometrically with ``log``)."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise SweepError(
            f"--range {text!r} must be START:STOP:COUNT with an integer COUNT, e.g. 0.05:0.15:11") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise SweepError(f"--range {text!r}: START and STOP must be finite")
    if count < 1:
        raise SweepError(f"--range {text!r} gives no values: COUNT must be >= 1")
    _check_count(count, f"--range {text!r}")
    if log and (start <= 0.0 or stop <= 0.0):
        raise SweepError(f"--range {text!r} --log needs START and STOP > 0")
    return [float(f"{v:.{RANGE_DIGITS}g}") for v in (np.geomspace if log else np.linspace)(start, stop, count)]


@dataclass(frozen=True)
class SweepResult:
    """T_nut and the other ``spinrig simulate`` outputs for each value of one key."""

    base: RigConfig
    key: str
    values: list[Any]
    """The values whose run succeeded, in the order given."""
    summaries: list[CaseSummary]
    """rig_sim.study.summarize() of each value, in the order of ``values``."""
    log: bool = False
    failures: tuple[Failure, ...] = ()
    """Runs that failed, with their value (``inputs``)."""

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.base.name, "key": self.key, "values": self.values,
                "points": [{"value": v, **s.to_dict()} for v, s in zip(self.values, self.summaries, strict=True)],
                "failures": [f.to_dict() for f in self.failures]}


CSV_COLUMNS = ("t_nut_s", "c_deg", "t_nut_half_s", "t_nut_stderr_s", "exponential", "stop_reason", "simulated_s",
               "final_nutation_deg", "equilibrium_deg", "slosh_hz", "wall_s")


def sweep_configs(base: RigConfig, key: str, values: Sequence[Any]) -> list[RigConfig]:
    """One validated configuration per value (an invalid value fails before anything runs)."""
    if key not in ALIASES and key not in base.flat():
        close = difflib.get_close_matches(key, [*ALIASES, *base.flat()], n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise SweepError(
            f"unknown key {key!r}{hint} (configuration keys: spinrig params; aliases: {', '.join(ALIASES)})")
    if not values:
        raise SweepError("the sweep has no values")
    return [apply_overrides(base, {key: v}) for v in values]


def run_sweep(base: RigConfig, key: str, values: Sequence[Any], options: BatchOptions, log: bool = False,
              on_done: Callable[[str, CaseSummary, int, int], None] | None = None,
              note: Callable[[str], None] | None = None) -> SweepResult:
    """Simulate ``base`` with ``key`` at each value on the batch runner; on_done(index as str,
    summary, done, total) after each. A failed run is kept in ``failures``; the others go on."""
    configs = sweep_configs(base, key, values)
    tasks = {str(i): Task(summarize, (c,), {key: v}) for i, (c, v) in enumerate(zip(configs, values, strict=True))}
    with Runner(options, len(tasks), note) as runner:
        if note is not None:
            note(f"sweep {base.name}: {key} over {len(values)} values on {runner.describe()}")
        batch = runner.run(tasks, on_done)
    done = [i for i in range(len(configs)) if str(i) in batch.results]
    return SweepResult(base, key, [values[i] for i in done], [batch.results[str(i)] for i in done], log,
                       batch.failures)


def write_csv(result: SweepResult, path: Path) -> None:
    """One row per value: the key's value, then CSV_COLUMNS (lists as JSON)."""
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow((result.key, *CSV_COLUMNS))
        for value, summary in zip(result.values, result.summaries, strict=True):
            writer.writerow([_cell(value), *(_cell(getattr(summary, c)) for c in CSV_COLUMNS)])


def plot_sweep(result: SweepResult, path: Path) -> None:
    """T_nut against the swept value (filled markers: exponential growth; hollow: halves disagree)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in result.values)
    x = list(result.values) if numeric else list(range(len(result.values)))
    t_nut = [s.t_nut_s for s in result.summaries]
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    ax.plot(x, t_nut, "-", color="tab:blue", lw=1)
    for xi, ti, s in zip(x, t_nut, result.summaries, strict=True):
        ax.plot(xi, ti, "o", color="tab:blue", mfc="tab:blue" if s.exponential else "white")
    if result.log:
        ax.set_xscale("log")
    if not numeric:
        ax.set_xticks(x, [_cell(v) for v in result.values], rotation=20)
    ax.set_xlabel(result.key + (f"  ({ALIASES[result.key].doc})" if result.key in ALIASES else ""), fontsize=8)
    ax.set_ylabel("T_nut [s]")
    ax.set_title(f"{result.base.name} ({result.base.run.environment}): T_nut against {result.key}")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


def output_paths(folder: OutputFolder, key: str) -> tuple[Path, Path]:
    """sweep_<key>.csv and sweep_<key>.png in the folder, checked before the runs (rig_analysis.outputs)."""
    stem = "sweep_" + key.replace(".", "_")
    return folder.file(f"{stem}.csv", "sweep key"), folder.file(f"{stem}.png", "sweep key")


def write_outputs(result: SweepResult, paths: tuple[Path, Path]) -> None:
    """The CSV and the PNG at ``paths`` (from :func:`output_paths`), both or neither
    (:class:`rig_analysis.outputs.StagedOutputs`: a write that fails leaves the old files)."""
    csv_path, png_path = paths
    with StagedOutputs() as out:
        with out.write(csv_path) as staged:
            write_csv(result, staged)
        with out.write(png_path) as staged:
            plot_sweep(result, staged)


def _cell(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)
