"""Undeclared ``-p`` / ``--params-file`` parameters are refused (issue 26, "Unknown names are
errors"): rclpy ignores a parameter no node declares, so ``rig_node -p tank9.radius_m:=0.05`` ran
the nominal rig. Both nodes now exit 2 at start-up with one error line naming the parameter and
the closest declared name; ROS's own parameters (``use_sim_time``, ``qos_overrides.*``) stay
accepted."""

from __future__ import annotations

import json

from rig_analysis.session import READY_MARK

from ros_helpers import NodeProcess, module_command, wait_until

START_TIMEOUT_S = 120.0
"""Failure guard for a node's start-up or refusal [s] (a refusal takes about a second)."""

RIG = "rig_sim.ros.node"
ANALYSIS = "rig_analysis.ros.node"
UNKNOWN = [
    (RIG, ["-p", "tank9.radius_m:=0.05"], "'tank9.radius_m' (did you mean 'tank3.radius_m'?)"),
    (RIG, ["-p", "sensor.rate_hz_typo:=5"], "'sensor.rate_hz_typo' (did you mean 'sensor.rate_hz'?)"),
    (RIG, ["--params-file", "{d}/rig.yaml"], "'friction.cstar_aa' (did you mean 'friction.cstar_a'?)"),
    (ANALYSIS, ["-p", "window_s_typo:=5.0"], "'window_s_typo' (did you mean 'window_s'?)"),
    (ANALYSIS, ["-p", "tank2.radius_m:=0.05", "-p", "target_rell:=0.02"],
     "unknown parameters 'tank2.radius_m', 'target_rell' (did you mean 'target_rel'?)"),
]
"""(node, arguments, what its one error line says)."""


def test_undeclared_parameters_exit_2_with_one_error_line(tmp_path, ros_env):
    (tmp_path / "rig.yaml").write_text(json.dumps(  # JSON is YAML
        {"rig_node": {"ros__parameters": {"friction.cstar_aa": 0.004, "time_scale": 2.0}}}))
    nodes = [NodeProcess(module_command(module, *(a.format(d=tmp_path) for a in args)), ros_env,
                         tmp_path / f"node{i}.log")
             for i, (module, args, _) in enumerate(UNKNOWN)]  # all at once: start-up dominates
    for node, (module, args, message) in zip(nodes, UNKNOWN, strict=True):
        with node:
            result = node.wait(START_TIMEOUT_S)
        name = "rig_node" if module == RIG else "analysis_node"
        errors = [line for line in result.output.splitlines() if "ERROR" in line and f"[{name}]" in line]
        assert result.returncode == 2, (args, result.output)
        assert "Traceback" not in result.output, (args, result.output)
        assert len(errors) == 1 and message in errors[0], (args, result.output)
        assert "declares no such parameter" in errors[0]


def test_ros_own_parameters_are_still_accepted(tmp_path, ros_env):
    """use_sim_time (declared by rclpy) and a topic's qos_overrides (rclpy's, declared only for an
    endpoint that opts in) start the analysis node as before."""
    args = ["-p", "use_sim_time:=true", "-p", "qos_overrides./rig/attitude.subscription.depth:=5"]
    with NodeProcess(module_command(ANALYSIS, *args), ros_env, tmp_path / "analysis.log") as node:
        assert wait_until(lambda: READY_MARK in node.output() or not node.running(), START_TIMEOUT_S)
        assert node.running(), node.output()
        result = node.stop()
    assert result.returncode == 0, result.output
    assert "ERROR" not in result.output
