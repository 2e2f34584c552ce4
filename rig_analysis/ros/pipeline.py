"""``spinrig pipeline``: the rig node and the analysis node in separate processes on localhost
DDS, accelerated time, until the T_nut fit converges; then the summary of what was recorded
(printing it is the CLI's job)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig_analysis.outputs import OutputFolder
from rig_analysis.progress import note
from rig_analysis.session import READY_MARK, AnalysisSummary
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_sim.errors import SpinrigError
from rig_sim.presets import PRESETS, load_config
from rig_sim.ros.dds import configure_dds

READY_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0
POLL_S = 0.2


class PipelineError(SpinrigError):
    """The pipeline could not run to the end."""


def _ros_value(value: Any) -> str:
    """A config value as a ROS ``-p name:=value`` literal (floats keep a decimal point)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_ros_value(float(v)) for v in value) + "]"
    return str(value)


class _Child:
    """A node process whose log lines are echoed with a prefix and scanned for a marker."""

    def __init__(self, name: str, command: list[str], env: dict[str, str], marker: str | None = None) -> None:
        self.name = name
        self.ready = threading.Event()
        self.marker = marker
        self.stopping = False
        # a session of its own: a terminal Ctrl-C reaches only the pipeline, which signals each node once
        self.proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, start_new_session=True)
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None  # stdout=PIPE
        for line in self.proc.stdout:
            line = line.rstrip()
            note(f"[{self.name}] {line}")
            if self.marker and self.marker in line:
                self.ready.set()

    def wait_ready(self, timeout_s: float) -> bool:
        """True once the marker was logged; False if the process died or the time ran out."""
        deadline = time.monotonic() + timeout_s
        while not self.ready.wait(POLL_S):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return False
        return True

    def stop(self) -> int:
        """SIGINT (once), then SIGKILL after STOP_TIMEOUT_S; returns the exit code."""
        if self.proc.poll() is None and not self.stopping:
            self.stopping = True
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


@dataclass(frozen=True)
class PipelineResult:
    """The analysis node's summary of one pipeline run and the files it wrote."""

    summary: AnalysisSummary
    mcap: Path
    rrd: Path
    summary_path: Path
    """NAME-summary.json, written by the analysis node."""
    wall_s: float
    time_scale: float
    """Simulated seconds per wall second."""

    @property
    def converged(self) -> bool:
        return self.summary.fit is not None and self.summary.fit.verdict == "converged"

    def to_dict(self) -> dict[str, Any]:
        """The summary's keys, then ``mcap``, ``rrd``, ``summary`` (paths), ``wall_s``, ``time_scale``."""
        return {**self.summary.to_dict(), "mcap": str(self.mcap), "rrd": str(self.rrd),
                "summary": str(self.summary_path), "wall_s": self.wall_s, "time_scale": self.time_scale}


def run_pipeline(source: str, out_dir: Path, time_scale: float, timeout_s: float,
                 assignments: Sequence[str] = (), target_rel: float = DEFAULT_TARGET_REL,
                 rerun_connect: str = "", overwrite: bool = False) -> PipelineResult:
    """Run the whole rig session (node logs and progress on stderr); returns what it found and wrote.
    ``rerun_connect``: the analysis node also streams its Rerun log to this viewer (gRPC proxy URL).
    The files are ``<name>.mcap``, ``.rrd`` and ``-summary.json`` in ``out_dir``; existing ones are
    replaced only with ``overwrite`` (rig_analysis.outputs)."""
    base = load_config(source)
    config = load_config(source, assignments)  # validated here, before any process starts
    if config.is_space:
        raise PipelineError(f"{config.name} is a free-space case; the rig emulates the gas-bearing ground test")
    folder = OutputFolder(out_dir, overwrite)
    mcap, rrd, summary_path = (folder.file(f"{config.name}{suffix}", "config name")
                               for suffix in (".mcap", ".rrd", "-summary.json"))
    for path in (mcap, rrd, summary_path):  # replaced (overwrite): a stale summary must not pass for this run's
        path.unlink(missing_ok=True)
    env = dict(os.environ)
    configure_dds(env, log=lambda line: note(f"pipeline: {line}"))
    env.setdefault("ROS_LOG_DIR", str(out_dir / "ros-log"))
    rig_args = ["-p", f"preset:={source}"] if source in PRESETS else ["-p", f"config_file:={Path(source).resolve()}"]
    base_flat = base.flat()
    for key, value in config.flat().items():  # what --set changed (an alias changes several keys)
        if value != base_flat[key]:
            rig_args += ["-p", f"{key}:={_ros_value(value)}"]
    rig_args += ["-p", f"time_scale:={_ros_value(float(time_scale))}"]
    analysis = _Child("analysis", [sys.executable, "-m", "rig_analysis.ros.node", "--ros-args",
                                   "-p", "use_sim_time:=true", "-p", f"mcap_path:={mcap}", "-p", f"rrd_path:={rrd}",
                                   "-p", f"summary_path:={summary_path}", "-p", "exit_on_converged:=true",
                                   "-p", f"target_rel:={_ros_value(float(target_rel))}",
                                   *(["-p", f"rerun_connect:={rerun_connect}"] if rerun_connect else [])],
                      env, marker=READY_MARK)
    rig = None
    start = time.monotonic()
    try:
        if not analysis.wait_ready(READY_TIMEOUT_S):
            raise PipelineError("the analysis node did not come up (see its log above)")
        rig = _Child("rig", [sys.executable, "-m", "rig_sim.ros.node", "--ros-args", *rig_args], env)
        note(f"pipeline: {config.name} at time_scale {time_scale:g}; waiting for the T_nut fit to converge")
        while analysis.proc.poll() is None:
            if rig.proc.poll() is not None:
                note("pipeline: the rig node exited before the fit converged")
                break
            if time.monotonic() - start > timeout_s:
                note(f"pipeline: no convergence within {timeout_s:g} s; stopping")
                break
            time.sleep(POLL_S)
    finally:
        analysis_code = analysis.stop()
        rig_code = rig.stop() if rig is not None else 0
    if analysis_code != 0 or rig_code != 0:
        raise PipelineError(f"node exit codes: analysis {analysis_code}, rig {rig_code}")
    if not summary_path.is_file():
        raise PipelineError(f"the analysis node wrote no summary to {summary_path}")
    summary = AnalysisSummary.from_dict(json.loads(summary_path.read_text()))
    return PipelineResult(summary, mcap, rrd, summary_path, time.monotonic() - start, time_scale)
