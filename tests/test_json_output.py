"""`--json`: whatever the command, stdout is one JSON document and nothing else; the human text,
progress and notes go to stderr (rig_analysis.cli.common.emit). `pipeline` is in test_pipeline.py,
`study paper` in test_paper.py.

Each command runs as a console process, so that output of worker processes counts too."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import rig_analysis
from rig_analysis.cli.common import json_default

RECORDING = Path(__file__).resolve().parents[1] / "recordings" / "nominal.mcap"
SIMULATE_KEYS = ["name", "environment", "t_nut_s", "c_deg", "t_nut_half_s", "t_nut_stderr_s", "exponential",
                 "fit_window_s", "equilibrium_deg", "slosh_hz", "h_drift_rel", "stop_reason", "simulated_s",
                 "final_nutation_deg", "n_rhs", "wall_s", "paper_t_nut_s"]
"""`spinrig simulate --json`'s keys, in order (README, Command line)."""
SHORT = ["--duration", "60"]
"""60 s simulated: the fit spans 20..60 s, enough for a T_nut within 1 % of the full run's."""


def run_json(argv, ros_env):
    """Run ``spinrig ARGV --json``; returns (parsed stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", *argv, "--json"], env=ros_env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout), proc.stderr  # json.loads refuses any text before or after the document


def test_simulate(ros_env):
    out, err = run_json(["simulate", "nominal", *SHORT], ros_env)
    assert list(out) == SIMULATE_KEYS
    assert out["t_nut_s"] == pytest.approx(309.9, rel=0.01)
    assert f"T_nut           {out['t_nut_s']:.1f} s" in err


def test_replay(ros_env, tmp_path):
    out, err = run_json(["replay", str(RECORDING), "--rrd", str(tmp_path / "replay.rrd")], ros_env)
    assert out["fit"]["verdict"] == "converged" and out["rrd"] == str(tmp_path / "replay.rrd")
    assert f"estimated T_nut    {out['fit']['t_nut_s']:.1f} s" in err
    api = json.loads(json.dumps(rig_analysis.analyse(RECORDING).to_dict(), default=json_default))
    assert api == {k: v for k, v in out.items() if k not in ("rrd", "plot")}  # the Python API's record is the CLI's


def test_calibrate(ros_env, tmp_path):
    path = tmp_path / "cal.json"
    out, err = run_json(["calibrate", "nominal", "--tnut", "280..300", *SHORT, "--out", str(path)], ros_env)
    assert out == json.loads(path.read_text())
    lo, hi = out["cstar_interval"]
    assert lo < out["cstar"] < hi
    assert "run: search" in err and f"written         {path}" in err


def test_extrapolate(ros_env):
    out, err = run_json(["extrapolate", "nominal", "--cstar", "5.5e-3", *SHORT, "--jobs", "2"], ros_env)
    assert out["environment"] == "space" and out["ratio"] > 1.0  # slower growth in orbit (Sec. IV.C)
    assert "ratio" in err and "run: target" in err


def test_sweep(ros_env, tmp_path):
    out, err = run_json(["sweep", "nominal", "--key", "friction.cstar", "--values", "5e-3,6e-3", *SHORT,
                         "--jobs", "2", "--out-dir", str(tmp_path)], ros_env)
    slow, fast = (p["t_nut_s"] for p in out["points"])
    assert slow > fast  # more friction, faster growth (for N = 1 below C* ~ 0.25)
    assert list(out["points"][0]) == ["value", *SIMULATE_KEYS]
    assert "| friction.cstar | T_nut [s]" in err and "[2/2]" in err


@pytest.mark.slow
def test_report(ros_env, tmp_path):
    out, err = run_json(["report", "--duration", "60", "--jobs", "2", "--out-dir", str(tmp_path)], ros_env)
    assert Path(out["report"]).is_file() and len(out["experiments"]) == 5
    assert f"written {out['report']}" in err
