"""``spinrig pipeline``: the rig node and the analysis node in separate processes on localhost
DDS, accelerated time, until the T_nut fit converges; then the summary of what was recorded
(printing it is the CLI's job).

No node outlives the pipeline: each runs in a process group of its own with
``PR_SET_PDEATHSIG`` (SIGTERM if the pipeline dies, SIGKILL included); a SIGINT, SIGTERM or
SIGHUP to the pipeline is forwarded to both nodes, which finalize their files, and the pipeline
returns the summary as far as it got (:attr:`PipelineResult.interrupted` names the signal); a
node that does not stop within ``STOP_TIMEOUT_S`` is killed."""

from __future__ import annotations

import contextlib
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
from rig_ros import interface
from rig_ros.dds import configure_dds
from rig_ros.process import CLEAN_SHM_ENV, Shutdown, clean_shm_requested, die_with_parent, remove_dead_segments
from rig_sim.errors import RunFailure, SpinrigError
from rig_sim.presets import PRESETS, load_config
from rig_sim.toml_input import parse_assignments

READY_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0
"""A running node still running this long after its stop signal is killed (a clean stop takes
~1 s); one still starting up gets READY_TIMEOUT_S: it stops once started (beside a test suite,
a CPU burner and a soak, an analysis node took over 10 s to start)."""
PUMP_JOIN_S = 5.0
"""Longest wait for a node's log lines after it exited (its pipe then holds at most a few lines)."""
POLL_S = 0.2
NODE_MODULES = {"analysis": "rig_analysis.ros", "rig": "rig_sim.ros"}
"""``python -m`` of each node: its console-script entry, which owns the signals before the imports."""


class PipelineError(SpinrigError):
    """The pipeline could not run to the end."""


class PipelineFailure(RunFailure, PipelineError):
    """A node did not come up, failed, or wrote no summary (exit code 1)."""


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
    """A node process whose log lines are echoed with a prefix and scanned for a marker.

    It runs in a session (and process group) of its own, so a terminal's Ctrl-C reaches only the
    pipeline, which signals each node once; it gets SIGTERM when the pipeline dies, however it
    dies (``PR_SET_PDEATHSIG``), so no node outlives the pipeline. It starts with the stop signals
    held until its console-script entry has taken them (:func:`die_with_parent`), so a stop sent
    while it starts up is handled, not a KeyboardInterrupt in an import."""

    def __init__(self, name: str, command: list[str], env: dict[str, str], marker: str | None = None) -> None:
        self.name = name
        self.ready = threading.Event()
        self.marker = marker
        self.stopping = False
        self.proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, bufsize=1, start_new_session=True,
                                     preexec_fn=die_with_parent(hold_stop_signals=True))
        self._pump_thread = threading.Thread(target=self._pump, name=f"pipeline-{name}-log", daemon=True)
        self._pump_thread.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None  # stdout=PIPE
        for line in self.proc.stdout:
            line = line.rstrip()
            note(f"[{self.name}] {line}")
            if self.marker and self.marker in line:
                self.ready.set()

    def wait_ready(self, timeout_s: float, shutdown: Shutdown) -> bool:
        """True once the marker was logged; False if the process died, the time ran out or a stop
        was requested."""
        deadline = time.monotonic() + timeout_s
        while not self.ready.wait(POLL_S):
            if self.proc.poll() is not None or time.monotonic() > deadline or shutdown.requested:
                return False
        return True

    def send(self, signum: int) -> None:
        """Send ``signum`` to the node's process group, once (later calls do nothing)."""
        if self.proc.poll() is None and not self.stopping:
            self.stopping = True
            with contextlib.suppress(ProcessLookupError):  # it exited meanwhile
                os.killpg(self.proc.pid, signum)

    def stop(self, signum: int = signal.SIGINT) -> int:
        """Signal (see :meth:`send`), wait, SIGKILL after STOP_TIMEOUT_S (READY_TIMEOUT_S while it
        starts up); the exit code, once the node's last log line is echoed."""
        self.send(signum)
        timeout_s = STOP_TIMEOUT_S if self.ready.is_set() else READY_TIMEOUT_S
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            note(f"pipeline: the {self.name} node did not stop within {timeout_s:g} s; killing it")
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._pump_thread.join(PUMP_JOIN_S)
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
    interrupted: str | None = None
    """The signal that ended the run early (``SIGINT``, ``SIGTERM``, ``SIGHUP``), else None."""

    @property
    def converged(self) -> bool:
        return self.summary.fit is not None and self.summary.fit.verdict == "converged"

    def to_dict(self) -> dict[str, Any]:
        """The summary's keys, then ``mcap``, ``rrd``, ``summary`` (paths), ``wall_s``, ``time_scale``,
        ``interrupted``."""
        return {**self.summary.to_dict(), "mcap": str(self.mcap), "rrd": str(self.rrd),
                "summary": str(self.summary_path), "wall_s": self.wall_s, "time_scale": self.time_scale,
                "interrupted": self.interrupted}


def run_pipeline(source: str, out_dir: Path, time_scale: float, timeout_s: float,
                 assignments: Sequence[str] = (), target_rel: float = DEFAULT_TARGET_REL,
                 rerun_connect: str = "", overwrite: bool = False, clean_shm: bool = False,
                 identification: str | None = None) -> PipelineResult:
    """Run the whole rig session (node logs and progress on stderr); returns what it found and wrote.
    ``rerun_connect``: the analysis node also streams its Rerun log to this viewer (gRPC proxy URL).
    The files are ``<name>.mcap``, ``.rrd`` and ``-summary.json`` in ``out_dir``; existing ones are
    replaced only with ``overwrite`` (rig_analysis.outputs). ``clean_shm`` (or SPINRIG_CLEAN_SHM):
    the nodes delete the Fast DDS shared-memory files of dead processes before they start, and the
    pipeline after they exit (:func:`~rig_ros.process.remove_dead_segments`)."""
    base = load_config(source)
    config = load_config(source, parse_assignments(assignments))  # validated here, before any process starts
    if config.is_space:
        raise PipelineError(f"{config.name} is a free-space case; the rig emulates the gas-bearing ground test")
    folder = OutputFolder(out_dir, overwrite, inputs=[p for p in (source, identification) if p and Path(p).exists()])
    mcap, rrd, summary_path = (folder.file(f"{config.name}{suffix}", "config name")
                               for suffix in (".mcap", ".rrd", "-summary.json"))
    for path in (mcap, rrd, summary_path):  # replaced (overwrite): a stale summary must not pass for this run's
        path.unlink(missing_ok=True)
    env = dict(os.environ)
    configure_dds(env, log=lambda line: note(f"pipeline: {line}"))
    env.setdefault("ROS_LOG_DIR", str(out_dir / "ros-log"))
    clean_shm = clean_shm or clean_shm_requested(env)
    if clean_shm:
        env[CLEAN_SHM_ENV] = "1"
    rig_args = ["-p", f"preset:={source}"] if source in PRESETS else ["-p", f"config_file:={Path(source).resolve()}"]
    base_flat = base.flat()
    for key, value in config.flat().items():  # what --set changed (an alias changes several keys)
        if value != base_flat[key]:
            rig_args += ["-p", f"{key}:={_ros_value(value)}"]
    if identification is not None:
        rig_args += ["-p", f"identification_file:={Path(identification).resolve()}"]
    rig_args += ["-p", f"time_scale:={_ros_value(float(time_scale))}"]
    # the rig publishes its clock only at time_scale != 1: the analysis follows it exactly then
    analysis_args = ["-r", interface.CLOCK_REMAP,  # the rig's clock, where the rig publishes it
                     "-p", f"use_sim_time:={_ros_value(float(time_scale) != 1.0)}",
                     "-p", f"mcap_path:={mcap}", "-p", f"rrd_path:={rrd}",
                     "-p", f"summary_path:={summary_path}", "-p", "exit_on_converged:=true",
                     "-p", f"target_rel:={_ros_value(float(target_rel))}",
                     *(["-p", f"rerun_connect:={rerun_connect}"] if rerun_connect else [])]
    start = time.monotonic()
    with Shutdown.install() as shutdown:  # SIGINT, SIGTERM, SIGHUP: forwarded to the nodes, once
        nodes = {"analysis": _Child("analysis", _node_command("analysis", analysis_args), env, marker=READY_MARK)}
        try:
            if not nodes["analysis"].wait_ready(READY_TIMEOUT_S, shutdown):
                if not shutdown.requested:
                    raise PipelineFailure("the analysis node did not come up (see its log above)")
            else:
                nodes["rig"] = _Child("rig", _node_command("rig", rig_args), env, marker=interface.RIG_READY_MARK)
                note(f"pipeline: {config.name} at time_scale {time_scale:g}; waiting for the T_nut fit to converge")
                _watch(nodes["analysis"], nodes["rig"], start + timeout_s, shutdown)
        finally:
            signum = shutdown.signum or signal.SIGINT
            for node in nodes.values():  # both at once: each finalizes in parallel
                node.send(signum)
            codes = {name: node.stop(signum) for name, node in nodes.items()}
            if clean_shm:  # a node killed after the timeout leaves its segments
                remove_dead_segments(log=lambda line: note(f"pipeline: {line}"))
        interrupted = shutdown.name
    if interrupted is not None:
        note(f"pipeline: {interrupted}: both nodes stopped (exit codes {codes})")
        if not summary_path.is_file():
            raise KeyboardInterrupt  # nothing to show: the CLI's "interrupted", exit 130
    elif any(codes.values()):
        raise PipelineFailure("node exit codes: " + ", ".join(f"{name} {code}" for name, code in codes.items()))
    if not summary_path.is_file():
        raise PipelineFailure(f"the analysis node wrote no summary to {summary_path}")
    summary = AnalysisSummary.from_dict(json.loads(summary_path.read_text()))
    return PipelineResult(summary, mcap, rrd, summary_path, time.monotonic() - start, time_scale, interrupted)


def _node_command(name: str, ros_args: list[str]) -> list[str]:
    return [sys.executable, "-m", NODE_MODULES[name], "--ros-args", *ros_args]


def _watch(analysis: _Child, rig: _Child, deadline: float, shutdown: Shutdown) -> None:
    """Until the analysis node exits (it does once its fit has converged), the rig node exits,
    the deadline [s, monotonic] passes or a stop is requested."""
    while analysis.proc.poll() is None and not shutdown.requested:
        if rig.proc.poll() is not None:
            note("pipeline: the rig node exited before the fit converged")
            return
        if time.monotonic() > deadline:
            note("pipeline: no convergence within the timeout; stopping")
            return
        shutdown.sleep(POLL_S)
