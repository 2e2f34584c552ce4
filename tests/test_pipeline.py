"""The main job: rig node and analysis node in separate processes to T_nut convergence (issue 4)."""

import json
import subprocess
import sys

import pytest

from rig_analysis.recording.mcap import read_recording
from rig_analysis.replay import analyze_recording

pytestmark = pytest.mark.slow


def test_pipeline_converges_records_and_summarises(tmp_path, ros_env):
    proc = subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", "pipeline", "cm_above",
                           "--out-dir", str(tmp_path), "--json"],
                          env=ros_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)  # --json: one JSON document is all of stdout
    assert "estimated T_nut" in proc.stderr and "spinrig view" in proc.stderr  # the text goes to stderr
    fit = summary["fit"]
    assert fit["verdict"] == "converged"
    assert fit["t_nut_s"] == pytest.approx(summary["truth_t_nut_s"], rel=0.03)
    assert fit["t_nut_s"] == pytest.approx(277.6, rel=0.05)  # the paper's c.m. 2 cm above
    recording = read_recording(summary["mcap"])
    assert recording.complete and recording.count("/rig/attitude") == summary["inputs"]["attitude"]
    # every frame the sensor sent arrived: what is missing is the sensor's own 1 % dropouts
    assert summary["missing_fraction"] <= summary["sensor_dropout_prob"] + 0.005
    replay = analyze_recording(summary["mcap"])
    assert replay.fit.t_nut_s == fit["t_nut_s"] and not replay.warnings


def test_pipeline_refuses_a_space_case(tmp_path, ros_env):
    command = [sys.executable, "-m", "rig_analysis.cli.main", "pipeline", "space", "--out-dir", str(tmp_path)]
    proc = subprocess.run(command, env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "free-space case" in proc.stderr
