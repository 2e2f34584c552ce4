"""``spinrig pipeline``: the rig node and the analysis node in separate processes on localhost
DDS, accelerated time, until the T_nut fit converges; then a summary of what was recorded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Sequence

from rig_analysis import viewer as rerun_viewer
from rig_analysis.progress import note
from rig_analysis.session import READY_MARK
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_sim.config import parse_assignment
from rig_sim.errors import SpinrigError
from rig_sim.presets import PRESETS, load_config
from rig_sim.ros.dds import ensure_localhost_dds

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


def run_pipeline(source: str, out_dir: Path, time_scale: float, timeout_s: float,
                 assignments: Sequence[str] = (), target_rel: float = DEFAULT_TARGET_REL,
                 view: str | None = None) -> dict[str, Any]:
    """Run the whole rig session; returns the analysis summary with the file paths. With ``view``
    ("native" or "web") a Rerun viewer of its own shows the analysis live (the analysis node streams
    there as it writes the .rrd) and stays open after the summary until it is closed or Ctrl-C."""
    if view is None:
        return _run(source, out_dir, time_scale, timeout_s, assignments, target_rel)
    watcher = rerun_viewer.start(None, web=view == "web")
    try:
        watcher.wait_ready()
        note(f"pipeline: live Rerun viewer ({view}): {watcher.link}")
        summary = _run(source, out_dir, time_scale, timeout_s, assignments, target_rel,
                       rerun_viewer.proxy_url(watcher.grpc_port))
        note(f"pipeline: done; the viewer stays open ({watcher.link}); Ctrl-C ends it")
        previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
        try:
            watcher.process.wait()
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)
        return summary
    finally:
        watcher.stop()


def _run(source: str, out_dir: Path, time_scale: float, timeout_s: float, assignments: Sequence[str],
         target_rel: float, rerun_connect: str = "") -> dict[str, Any]:
    config = load_config(source)
    overrides = dict(parse_assignment(a) for a in assignments)
    config = config.replace(overrides)  # validated here, before any process starts
    if config.is_space:
        raise PipelineError(f"{config.name} is a free-space case; the rig emulates the gas-bearing ground test")
    out_dir.mkdir(parents=True, exist_ok=True)
    mcap, rrd, summary_path = (out_dir / f"{config.name}{suffix}" for suffix in (".mcap", ".rrd", "-summary.json"))
    for path in (mcap, rrd, summary_path):
        path.unlink(missing_ok=True)
    env = ensure_localhost_dds(dict(os.environ))
    env.setdefault("ROS_LOG_DIR", str(out_dir / "ros-log"))
    rig_args = ["-p", f"preset:={source}"] if source in PRESETS else ["-p", f"config_file:={Path(source).resolve()}"]
    flat = config.flat()
    for key in overrides:
        rig_args += ["-p", f"{key}:={_ros_value(flat[key])}"]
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
        note(f"pipeline: {config.name} at time_scale {time_scale:g}, ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}, "
             "localhost DDS; waiting for the T_nut fit to converge")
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
    summary = json.loads(summary_path.read_text())
    summary.update({"mcap": str(mcap), "rrd": str(rrd), "summary": str(summary_path),
                    "wall_s": time.monotonic() - start, "time_scale": time_scale})
    print(format_summary(summary))
    return summary


def format_summary(s: dict[str, Any]) -> str:
    fit = s.get("fit")
    lines = [f"spinrig pipeline: {s.get('config')} (time_scale {s['time_scale']:g}, {s['wall_s']:.0f} s wall)"]
    if fit:
        lo, hi = fit["interval_s"]
        lines.append(f"  estimated T_nut  {fit['t_nut_s']:.1f} s, {100 * fit['confidence']:.0f} % interval "
                     f"[{lo:.1f}, {hi:.1f}] s ({fit['verdict']})")
        if s.get("truth_t_nut_s") is not None:
            lines.append(f"  truth fit        {s['truth_t_nut_s']:.1f} s over the same window "
                         f"(error {100 * s['error_vs_truth']:+.2f} %)")
    else:
        lines.append("  no T_nut fit (too little data)")
    lines += [f"  MCAP             {s['mcap']}   (spinrig replay {s['mcap']})",
              f"  Rerun            {s['rrd']}",
              f"  open it with     spinrig view {s['rrd']}   (or: rerun --bind 127.0.0.1 {s['rrd']})"]
    return "\n".join(lines)
