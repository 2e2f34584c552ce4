"""An identified friction model as a configuration: the rig node, simulate, and the flight end
(predict, uq, sensitivity, extrapolate with --identification)."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from std_msgs.msg import String

from rig_analysis.cli.main import main
from rig_analysis.identification.campaign import load_campaign
from rig_analysis.identification.identified_friction import RULE, IdentifiedFriction
from rig_analysis.identification.models import BoundaryShearModel, PaperModel
from rig_analysis.studies.predict import predict
from rig_analysis.studies.sensitivity import default_keys
from rig_analysis.studies.transfer_error import coordinates
from rig_analysis.studies.uq import IDENTIFIED_CSTAR, MODEL_ERROR, FlightCase
from rig_ros.interface import LATCHED_QOS
from rig_ros.wire import qos_profile
from rig_sim.identification_file import FILE_FORMAT, identified_cstar
from rig_sim.presets import PRESETS

from ros_helpers import NodeProcess, RosProbe, module_command, wait_until

SHEAR = {"boundary_gain": 0.0046, "internal_gain": 0.32, "internal_ekman_exponent": 0.168}
SIGMA_MODEL = 0.05
START_TIMEOUT_S = 120.0
"""Failure guard for a node to start [s]."""


def identification_record(sigma_model: float | None = SIGMA_MODEL) -> dict:
    """A boundary_shear identification of the paper's campaign: posterior samples scattered about SHEAR
    (2 % in c_i, 0.004 in beta), with the campaign's coordinates and conventions."""
    rng = np.random.default_rng(3)
    samples = np.column_stack([SHEAR["boundary_gain"] * np.ones(200),
                               SHEAR["internal_gain"] * np.exp(0.02 * rng.standard_normal(200)),
                               SHEAR["internal_ekman_exponent"] + 0.004 * rng.standard_normal(200)])
    campaign = load_campaign("paper")
    first = campaign.tests[0].config
    error = None if sigma_model is None else {"sigma_ln_cstar": sigma_model, "tests": 5}
    return {"format": FILE_FORMAT, "campaign": "paper", "best_model": "boundary_shear",
            "conventions": {"model": {f: getattr(first.model, f) for f in vars(first.model)},
                            "friction": {"n_a": 1.0, "n_s": 1.0}},
            "tests": [{"name": t.name, "environment": t.config.run.environment, "coordinates": coordinates(t.config)}
                      for t in campaign.tests],
            "models": [{"name": "boundary_shear", "parameters": {k: {"median": v} for k, v in SHEAR.items()},
                        "samples": samples.tolist(), "model_error": error},
                       {"name": "paper", "parameters": {"cstar_glycerin": {"median": 5.5e-3},
                                                        "cstar_water": {"median": 1.9e-3}},
                        "samples": [[5.5e-3, 1.9e-3], [5.6e-3, 1.9e-3]], "model_error": error}]}


@pytest.fixture
def identification(tmp_path):
    path = tmp_path / "paper.json"
    path.write_text(json.dumps(identification_record()))
    return path


def test_the_file_gives_each_test_the_c_star_of_the_identified_model():
    """rig_sim.identification_file (the rig node's, simulate's) and the identification's own models agree."""
    campaign = load_campaign("paper")
    theta = np.array([[SHEAR[k] for k in ("boundary_gain", "internal_gain", "internal_ekman_exponent")]])
    expected = BoundaryShearModel(campaign).cstar(theta)[0]
    got = [identified_cstar("boundary_shear", SHEAR, t.config) for t in campaign.tests]
    assert got == pytest.approx(expected, rel=1e-12)
    paper = PaperModel(campaign)  # parameters in sorted liquid order: glycerin, water
    expected = paper.cstar(np.array([[5.5e-3, 1.9e-3]]))[0]
    got = [identified_cstar("paper", {"cstar_glycerin": 5.5e-3, "cstar_water": 1.9e-3}, t.config)
           for t in campaign.tests]
    assert got == pytest.approx(expected, rel=1e-12)


def test_a_flight_gets_the_models_c_star_its_posterior_and_model_error(identification):
    identified = IdentifiedFriction.from_file(identification)
    flight = PRESETS["nominal"].replace({"run.environment": "space"})
    t = identified.transfer(flight)
    assert t.rule == RULE and t.cstar == pytest.approx(identified_cstar("boundary_shear", SHEAR, flight), rel=1e-12)
    lo, hi = t.cstar_interval
    assert lo < t.cstar < hi
    # the posterior's ln c_i scatter is 2 % and beta's moves C* by 0.004 |ln E|: about 3.4 % in all
    assert identified.sigma_posterior(flight) == pytest.approx(math.hypot(0.02, 0.004 * math.log(6.26e-3)), rel=0.15)
    assert t.error.sigma == SIGMA_MODEL
    assert any("environment space" in n for n in t.error.extrapolations)  # the campaign is all ground
    assert not any("radius" in n for n in t.error.extrapolations)
    big = flight.replace({"tank2.radius_m": 0.12, "tank3.radius_m": 0.12, "tank2.fill_height_m": 0.12,
                          "tank3.fill_height_m": 0.12})
    assert any("tank radius R [m] 0.12 is outside the campaign's 0.0725..0.0975" in n
               for n in identified.transfer(big).error.extrapolations)


def test_a_sample_of_uq_and_sensitivity_gets_its_own_models_c_star(identification):
    """A tank radius of a Monte Carlo sample moves C* as the model says, times the two factors."""
    identified = IdentifiedFriction.from_file(identification)
    flight = identified.configure(PRESETS["nominal"].replace({"run.environment": "space"}), 1e-3)
    case = FlightCase(flight, None, None, None, identified)
    values = {"tank.radius_m": 0.09, IDENTIFIED_CSTAR: 1.1, MODEL_ERROR: 0.9}
    sample = case.configure(values)
    assert sample.tanks[0].radius_m == 0.09 and sample.friction.model == "paper"
    expected = identified_cstar("boundary_shear", SHEAR, sample) * 1.1 * 0.9
    assert sample.friction.cstar_s == sample.friction.cstar_a == pytest.approx(expected, rel=1e-12)
    keys, skipped = default_keys(flight, IDENTIFIED_CSTAR)
    assert keys[0] == IDENTIFIED_CSTAR and not any(k.startswith("friction.") for k in keys)
    assert ("friction.*", f"from the identification: {IDENTIFIED_CSTAR}") in skipped


def test_predict_bands_the_posterior_and_the_model_error(identification):
    identified = IdentifiedFriction.from_file(identification)
    flight = PRESETS["nominal"].replace({"run.environment": "space", "run.duration_s": 400.0})
    result = predict(flight, None, None, identified=identified)
    assert result.flight.friction.cstar_s == pytest.approx(identified.cstar(flight), rel=1e-12)
    assert result.share_names == ("identification", "model error")
    assert set(result.shares) == {"identification", "model error"}
    assert result.shares["model error"] > 0.5  # 5 % against the posterior's 3.4 %
    lo, hi = result.t_nut_interval_s
    clo, chi = result.t_nut_cstar_interval_s
    assert lo < clo < result.t_nut_s < chi < hi  # the model error widens the posterior's band


@pytest.mark.parametrize("args, message", [
    (["predict", "space", "--rule", "direct"], "--rule: an identified model gives the flight its C*"),
    (["predict", "space", "--set", "model.friction_torque=as_printed"], "model.friction_torque = paper_results"),
    (["predict", "space", "--identification-model", "nope"], "paper.json: no model 'nope' (it has boundary_shear"),
    (["extrapolate", "nominal", "--to", "ground"], "the target equals the ground case"),
])
def test_bad_identified_requests_exit_2(identification, capsys, args, message):
    assert main([*args, "--identification", str(identification)]) == 2
    assert message in capsys.readouterr().err


def test_an_identification_without_leave_one_out_is_refused_for_predictions(tmp_path, capsys):
    path = tmp_path / "no_loo.json"
    path.write_text(json.dumps(identification_record(None)))
    assert main(["predict", "space", "--identification", str(path)]) == 2
    assert "run spinrig identify with --loo" in capsys.readouterr().err
    assert main(["simulate", "nominal", "--identification", str(path), "--duration", "30"]) == 0  # the median only
    assert main(["simulate", "nominal", "--identification", str(path), "--identification-model", "nope"]) == 2
    assert f"identification file {path}: no model 'nope' (it has boundary_shear, paper)" in capsys.readouterr().err


def test_rig_node_runs_the_identified_friction(tmp_path, ros_env, identification):
    command = module_command("rig_sim.ros.node", "-p", "preset:=tanks_inside", "-p",
                             f"identification_file:={identification}", "-p", "release_delay_s:=-1.0")
    with RosProbe("identified") as probe:
        config = probe.record(String, "/rig/config", qos_profile(LATCHED_QOS))
        with NodeProcess(command, ros_env, tmp_path / "rig.log") as node:
            assert wait_until(lambda: len(config) > 0, START_TIMEOUT_S), node.output()
    friction = tomllib.loads(config.messages()[0].data)["friction"]
    assert friction["model"] == "boundary_shear"
    assert {k: friction[k] for k in SHEAR} == SHEAR
    bad = NodeProcess(module_command("rig_sim.ros.node", "-p", f"identification_file:={tmp_path / 'none.json'}"),
                      ros_env, tmp_path / "bad.log")
    with bad:
        result = bad.wait(START_TIMEOUT_S)
    errors = [line for line in result.output.splitlines() if "ERROR" in line and "[rig_node]" in line]
    assert result.returncode == 2 and "Traceback" not in result.output, result.output
    assert len(errors) == 1 and "none.json: no such file" in errors[0], result.output
