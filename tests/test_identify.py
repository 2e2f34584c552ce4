"""spinrig identify: the campaign file, the checks before any run, and the surrogate's pieces
(no simulation here; tests/test_identify_selfcheck.py recovers known parameters)."""

import json

import numpy as np
import pytest

from rig_analysis.cli.main import main
from rig_analysis.identification.campaign import load_campaign, shipped_campaigns
from rig_analysis.identification.models import BoundaryInternalModel, BoundaryShearModel, PaperModel, build_models
from rig_sim.friction_models import effective_cstar

PAPER_RANGES = {"nominal": (285.0, 315.0), "water": (1050.0, 1120.0), "tanks_inside": (190.0, 230.0),
                "small_tanks": (1440.0, 1760.0), "water_3rps": (960.0, 998.0)}


def test_the_paper_campaign_is_shipped_with_its_five_tests():
    assert "paper" in shipped_campaigns()
    campaign = load_campaign("paper")
    assert {t.name: t.range_s for t in campaign.tests} == PAPER_RANGES
    assert set(campaign.liquids) == {"glycerin", "water"}
    assert all(t.meaning for t in campaign.tests)
    assert {t.name for t in campaign.tests if t.meaning.startswith("assumed")} == {"nominal", "small_tanks"}


def test_model_maps_reproduce_the_configured_friction():
    """Each model's C* per test is the C* the simulator's friction model gives that test."""
    campaign = load_campaign("paper")
    pairs = ((PaperModel(campaign), np.array([5.5e-3, 2.0e-3])),  # glycerin, water (sorted names)
             (BoundaryInternalModel(campaign), np.array([0.3, 0.04])),
             (BoundaryShearModel(campaign), np.array([0.05, 0.4, 1 / 6])))
    paper, theta_paper = pairs[0]
    for j, test in enumerate(campaign.tests):
        for model, theta in pairs:
            config = test.config.replace(model.overrides(theta, test.config))
            assert model.cstar(theta)[0, j] == pytest.approx(effective_cstar(config, config.tanks[0])[1], rel=1e-12)
    assert paper.cstar(theta_paper)[0, [t.name for t in campaign.tests].index("water_3rps")] == pytest.approx(
        2.0e-3 * (2.0 / 3.0) ** 0.5)


def write(tmp_path, body, name="c.toml"):
    path = tmp_path / name
    path.write_text(body)
    return str(path)


TEST = '[[test]]\nname = "{name}"\nconfig = "{config}"\n{measure}\n'


def campaign_text(*tests):
    return "".join(TEST.format(name=n, config=c, measure=m) for n, c, m in tests)


GOOD = [("a", "nominal", "range_s = [285.0, 315.0]"), ("b", "tanks_inside", "range_s = [190.0, 230.0]"),
        ("c", "water", "range_s = [1050.0, 1120.0]"), ("d", "water_3rps", "t_nut_s = 979.0\nsigma_s = 10.0")]


@pytest.mark.parametrize("tests, extra, expected", [
    ([*GOOD, ("e", "small_tank", "range_s = [1440.0, 1760.0]")], [], "test 'e': config:"),
    ([*GOOD, ("e", "small_tanks", "t_nut_s = 0.0")], [], "test 'e': t_nut_s:"),
    ([*GOOD, ("e", "small_tanks", "range_s = [1600.0, -1.0]")], [], "test 'e': range_s:"),
    ([*GOOD, ("e", "small_tanks", 'recording = "nothing.mcap"')], [], "test 'e': recording:"),
    ([*GOOD, ("e", "small_tanks", 'range_s = [1440.0, 1760.0]\nset = { "liquid.kinematic_viscosity_m2s" = 1e-3 }')],
     [], "test 'e': liquid.kinematic_viscosity_m2s:"),
    ([*GOOD, ("e", "hydrazine", "range_s = [900.0, 1000.0]")], [], "test 'e': config:"),
    ([*GOOD, ("e", "nominal", 'range_s = [1.0, 2.0]\nset = { "liquid.name" = "oil" }')], [], "test 'e': liquid.name:"),
    (GOOD[:3], [], "test 'c': liquid.name: model 'paper' has 1 free parameter (cstar_water) for the 1 test of"),
])
def test_bad_campaigns_exit_2_naming_the_test_and_key(tmp_path, capsys, tests, extra, expected):
    out = tmp_path / "out" / "r.json"
    code = main(["identify", write(tmp_path, campaign_text(*tests)), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and expected in err[0], err
    assert not out.parent.exists() or not any(out.parent.iterdir())


def test_more_shared_parameters_than_tests_is_refused(tmp_path):
    text = campaign_text(("a", "nominal", "range_s = [285.0, 315.0]"),
                         ("b", "tanks_inside", "range_s = [190.0, 230.0]"))
    campaign = load_campaign(write(tmp_path, text))
    with pytest.raises(Exception, match=r"test 'b': liquid\.name: model 'boundary_internal' has 2 free parameters"):
        build_models(campaign, ["boundary_internal"])


def test_an_unknown_shipped_campaign_is_refused(capsys):
    assert main(["identify", "no_such_campaign"]) == 2
    assert "neither a file nor a shipped campaign (paper)" in capsys.readouterr().err


def test_range_confidence_rescales_to_95_percent(tmp_path):
    text = campaign_text(("a", "nominal", "range_s = [285.0, 315.0]\nrange_confidence = 0.6827"))
    (test,) = load_campaign(write(tmp_path, text)).tests
    assert test.sigma_ln == pytest.approx(np.log(315 / 285) / 2, rel=1e-3)



def fake_surrogate(campaign):
    """A Surrogate whose nodes follow T_nut = T_0 (C* / C*_0)^-0.85 (no simulation)."""
    from rig_analysis.identification.surrogate import Surrogate, lattice_cstar

    surrogate = Surrogate(campaign, runner=None)
    calibrated = {"nominal": 5.7e-3, "water": 1.85e-3, "tanks_inside": 6.9e-3, "small_tanks": 3.4e-3,
                  "water_3rps": 1.56e-3}
    for j, test in enumerate(campaign.tests):
        surrogate.nodes[j] = {k: test.measured_s * (lattice_cstar(k) / calibrated[test.name]) ** -0.85
                              for k in range(-8, 14)}
    return surrogate


@pytest.mark.slow
def test_record_has_the_issue_fields_and_the_plots_are_written(tmp_path):
    """No simulation, but 12 emcee fits and 2 dynesty runs (about 20 s; 2 min on a loaded machine)."""
    from rig_analysis.identification import report
    from rig_analysis.identification.identify import Identification, ModelResult, _fits
    from rig_analysis.identification.posterior import Posterior

    campaign = load_campaign("paper")
    surrogate = fake_surrogate(campaign)
    results = []
    for model in build_models(campaign, ["boundary_internal"]):
        posterior = Posterior(model, surrogate, 1e-3)
        fits = _fits(posterior, True, 0)
        results.append(ModelResult(model, fits[0], posterior, fits[1:], log_evidence=posterior.log_evidence()))
    ident = Identification(campaign, results, surrogate, 1e-3, 0)
    rec = json.loads(json.dumps(report.record(ident)))
    for test in rec["tests"]:
        assert {"name", "measured_s", "fitted_s", "fitted_interval_s", "within_measured", "loo_s", "loo_interval_s",
                "loo_within"} <= set(test)
        lo, hi = test["fitted_interval_s"]
        assert lo <= test["fitted_s"] <= hi
    paper = rec["models"][0]
    assert paper["name"] == "paper" and set(paper["parameters"]) == {"cstar_glycerin", "cstar_water"}
    assert 1.6e-3 < paper["parameters"]["cstar_water"]["median"] < 1.9e-3
    assert all(m["log_evidence"] is not None and m["elpd_loo"] is not None for m in rec["models"])
    # the fake's truth is one C* per test: the paper model misses the geometry tests, as on the rig
    assert paper["within_measured"] < 5
    # ... so its leave-one-out residuals are wider than their scatter: a model error, which widens
    # every leave-one-out interval (each by the other tests' residuals)
    assert paper["model_error"]["sigma_ln_cstar"] > 0.05 and len(paper["model_error"]["residuals"]) == 5
    for row in paper["tests"]:
        (lo, hi), (plain_lo, plain_hi) = row["loo_interval_s"], row["loo_interval_without_model_error_s"]
        assert row["loo_model_error_sigma"] > 0.0 and lo < plain_lo and hi > plain_hi
    assert paper["loo_within"] >= paper["loo_within_without_model_error"]
    assert rec["conventions"]["friction"] == {"n_a": 1.0, "n_s": 1.0}
    assert set(rec["tests"][0]["coordinates"]) == {"nu", "radius", "fill_ratio", "offset", "spin"}
    text = report.text(rec)
    assert text.count("| nominal |") == 1 and "model boundary_internal" in text
    report.plot_measured_vs_predicted(rec, tmp_path / "mvp.png")
    report.plot_corner(ident, results[1], tmp_path / "corner.png")
    assert (tmp_path / "mvp.png").stat().st_size > 0 and (tmp_path / "corner.png").stat().st_size > 0


def test_simulate_takes_an_identification_file(tmp_path):
    from rig_sim.identification_file import apply_identification
    from rig_sim.presets import PRESETS

    path = tmp_path / "id.json"
    params = {"boundary_gain": {"median": 0.01}, "internal_gain": {"median": 0.3},
              "internal_ekman_exponent": {"median": 0.17}}
    path.write_text(json.dumps({"format": "spinrig-identification/1", "best_model": "boundary_shear",
                                "models": [{"name": "boundary_shear", "parameters": params},
                                           {"name": "paper", "parameters": {"cstar_water": {"median": 2e-3}}}]}))
    config = apply_identification(PRESETS["tanks_inside"], path)
    assert config.friction.model == "boundary_shear" and config.friction.internal_ekman_exponent == 0.17
    water3 = apply_identification(PRESETS["water_3rps"], path, "paper")
    assert water3.friction.cstar_s == pytest.approx(2e-3 * (2 / 3) ** 0.5)
    with pytest.raises(Exception, match="has C\\* for water only"):
        apply_identification(PRESETS["nominal"], path, "paper")
    path.write_text("{}")
    assert main(["simulate", "nominal", "--identification", str(path)]) == 2
