"""A whole rig moved by a namespace: the rig node and the analysis node both started with
``__ns:=/lab/rig_a`` run end to end, the analysis node remapped to its rig's clock only
(``-r /clock:=clock``, as analysis.launch does; issue: the ROS citizen)."""

from __future__ import annotations

import json
import signal

import pytest

from rig_analysis.recording.mcap_reader import read_recording
from rig_analysis.replay import analyse_recording
from rig_analysis.session import READY_MARK

from ros_helpers import NodeProcess, module_command, wait_until

pytestmark = pytest.mark.slow
NAMESPACE = "/lab/rig_a"
TIME_SCALE = 20
"""The rig node's time_scale: with a 50 Hz sensor both nodes keep up on 2 cores."""
RIG = {"time_scale": TIME_SCALE, "sensor.rate_hz": 50.0, "spin_up_s": 2.0, "release_delay_s": 80.0}
"""Release at 80 s of sim time (4 s wall: late enough for DDS discovery)."""
TARGET_REL = 0.05
START_TIMEOUT_S = 60.0
RUN_TIMEOUT_S = 240.0
"""Longest wall time to convergence (about 600 s of sim time at time_scale 20)."""


def test_a_namespaced_pipeline_runs_end_to_end(tmp_path, ros_env):
    mcap, summary_path = tmp_path / "rig_a.mcap", tmp_path / "rig_a.json"
    analysis = module_command("rig_analysis.ros.node", "-r", f"__ns:={NAMESPACE}", "-r", "/clock:=clock",
                              "-p", "use_sim_time:=true",
                              "-p", f"mcap_path:={mcap}", "-p", f"summary_path:={summary_path}",
                              "-p", "exit_on_converged:=true", "-p", f"target_rel:={TARGET_REL}")
    rig = module_command("rig_sim.ros.node", "-r", f"__ns:={NAMESPACE}",
                         *[arg for key, value in RIG.items() for arg in ("-p", f"{key}:={value}")])
    with NodeProcess(analysis, ros_env, tmp_path / "analysis.log") as analysis_node:
        assert wait_until(lambda: READY_MARK in analysis_node.output(), START_TIMEOUT_S), analysis_node.output()
        assert f"{NAMESPACE}/rig/attitude" in analysis_node.output()
        with NodeProcess(rig, ros_env, tmp_path / "rig.log") as rig_node:
            finished = analysis_node.wait(RUN_TIMEOUT_S)  # it exits once the fit has converged
            stopped = rig_node.stop(signal.SIGINT)
    assert finished.returncode == 0 and "Traceback" not in finished.output, finished.output
    assert stopped.returncode == 0 and "Traceback" not in stopped.output, stopped.output

    summary = json.loads(summary_path.read_text())
    fit = summary["fit"]
    assert fit["verdict"] == "converged" and summary["segments"] == 1
    assert summary["release_stamp_s"] == pytest.approx(RIG["release_delay_s"])  # its own rig's status was read
    assert fit["t_nut_s"] == pytest.approx(summary["truth_t_nut_s"], rel=3 * TARGET_REL)

    recording = read_recording(mcap)
    rig_topics = {f"{NAMESPACE}/rig/{name}" for name in ("attitude", "truth/attitude", "truth/state",
                                                          "truth/angular_momentum", "config")}
    outputs = {f"{NAMESPACE}/analysis/nutation", f"{NAMESPACE}/analysis/tnut"}
    assert set(recording.topic_types) == rig_topics | outputs | {"/diagnostics", f"{NAMESPACE}/clock"}
    assert recording.count(f"{NAMESPACE}/rig/attitude") == summary["inputs"]["attitude"]
    replay = analyse_recording(mcap)
    assert replay.fit.t_nut_s == fit["t_nut_s"]
    assert float(replay.recorded_fit["t_nut_s"]) == fit["t_nut_s"]
    assert replay.recorded_fit["n_windows"] == str(fit["n_windows"])  # an integer on the wire
