"""From the rig to a spacecraft: C* transfer rules (Sec. V, Eqs. 22-25) and `spinrig predict`."""

from __future__ import annotations

import json
import math

import pytest

from rig_analysis.cli.main import main
from rig_analysis.studies.calibration import Calibration, Measurement, PointCalibration, calibrate, with_cstar
from rig_analysis.studies.predict import predict
from rig_analysis.studies.transfer import (
    PLATE_FLOW_GLYCERIN,
    PLATE_FLOW_WATER,
    RigCstar,
    TransferError,
    flight_with_cstar,
    plate_flow_estimate,
    transfer,
)
from rig_sim.model import build_model, rigid_inertia, solve_equilibrium
from rig_sim.presets import PAPER_TNUT_S, PRESET_DESCRIPTIONS, PRESETS, WATER
from rig_sim.study import summarize

SHORT = {"run.duration_s": 300.0}
FLIGHT_TOML = """\
preset = "space"
name = "spacecraft"

[main_body]
inertia_kgm2 = [9.0, 9.0, 5.5]

[liquid]
name = "water"
density_kgm3 = 998.0
kinematic_viscosity_m2s = 1.0e-6

[tank2]
radius_m = 0.085
fill_height_m = 0.0765

[tank3]
radius_m = 0.085
fill_height_m = 0.0765

[run]
spin_rps = 2.5
duration_s = 300.0

[uncertainty]
tank.fill_ratio = { dist = "normal", mean = 0.9, sd = 0.02 }
"""
"""Another inertia, tank size and fill, liquid and spin rate than the nominal rig (its
[uncertainty] is for uq; predict ignores it)."""


def rig_cstar(cstar: float = 5.5e-3, interval=(5.3e-3, 5.7e-3), rig: str = "nominal", spins=(2.0,), k=0.5):
    """A calibration of ``rig`` without runs: C* (and its interval) at each spin rate, C* ~ spin^-k."""
    points = tuple(PointCalibration(Measurement(300.0, sigma_s=10.0, spin_rps=w), w, cstar * (spins[0] / w) ** k,
                                    300.0, tuple(c * (spins[0] / w) ** k for c in interval), (290.0, 310.0))
                   for w in spins)
    return RigCstar.from_calibration(Calibration(with_cstar(PRESETS[rig], cstar), points, ()), "test")


def omega_p_by_hand(config) -> float:
    """Body-frame nutation frequency [Hz] of the frozen system: spin sqrt((1 - Izz/Ixx)(1 - Izz/Iyy))."""
    equilibrium = solve_equilibrium(config)
    i = rigid_inertia(build_model(config, equilibrium), equilibrium)
    return config.run.spin_rps * math.sqrt((1 - i[2, 2] / i[0, 0]) * (1 - i[2, 2] / i[1, 1]))


def eq22_by_hand(config, omega_p_hz: float) -> float:
    """C* = 3 (H/R)^-2 (3 - H/R)^-1 sqrt(omega_p nu) / (R omega_sp), Eq. (22)."""
    tank, nu = config.tanks[0], config.liquid.kinematic_viscosity_m2s
    x = tank.fill_height_m / tank.radius_m
    return 3 / (x**2 * (3 - x)) * math.sqrt(2 * math.pi * omega_p_hz * nu) / (tank.radius_m * 2 * math.pi
                                                                             * config.run.spin_rps)


@pytest.mark.slow
def test_direct_transfer_reproduces_the_papers_chain():
    """Nominal ground 309.9 s -> C* 5.5e-3 -> the same system in orbit, 416 s (Sec. IV.A, IV.C)."""
    calibration = calibrate(PRESETS["nominal"], [Measurement(PAPER_TNUT_S["nominal"])])
    assert calibration.reference.cstar == pytest.approx(5.5e-3, rel=0.02)
    result = predict(PRESETS["space"], RigCstar.from_calibration(calibration, "test"), "direct")
    assert result.transfer.cstar == calibration.reference.cstar and result.transfer.factor == 1.0
    assert result.t_nut_s == pytest.approx(416.0, rel=0.02)


def test_a_flight_case_with_its_own_inertia_tanks_liquid_and_spin(tmp_path, capsys):
    """plate_flow: accepted; the point prediction is `simulate` of the flight at the transferred C*,
    which is Eq. (22)'s ratio computed here by hand."""
    path = tmp_path / "spacecraft.toml"
    path.write_text(FLIGHT_TOML)
    assert main(["predict", str(path), "--rig", "nominal", "--cstar", "5.3e-3..5.7e-3", "--rule", "plate_flow",
                 "--jobs", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    from rig_analysis.studies.uncertainty import load_case_with_uncertainty

    flight, _ = load_case_with_uncertainty(str(path))
    rig = with_cstar(PRESETS["nominal"], 5.5e-3)
    w_rig, w_flight = omega_p_by_hand(rig), omega_p_by_hand(flight)
    factor = eq22_by_hand(flight, w_flight) / eq22_by_hand(rig, w_rig)
    assert out["omega_p_hz"] == pytest.approx([w_rig, w_flight], rel=1e-12)
    assert out["cstar"] == pytest.approx(5.5e-3 * factor, rel=1e-12)
    assert out["cstar_interval"] == pytest.approx([5.3e-3 * factor, 5.7e-3 * factor], rel=1e-12)
    assert out["rig_cstar"] == pytest.approx(5.5e-3) and out["rule"] == "plate_flow"
    simulated = summarize(flight_with_cstar(flight, RigCstar.given(PRESETS["nominal"], 5.5e-3, None), out["cstar"]))
    assert out["t_nut_s"] == pytest.approx(simulated.t_nut_s, rel=1e-3)
    lo, hi = out["t_nut_interval_s"]
    assert lo < out["t_nut_s"] < hi  # more friction, faster growth
    assert any("Eq. (22)" in a for a in out["assumptions"]) and "13x" in out["caveat"] and "1.3x" in out["caveat"]


def test_eq25_scales_with_spin_by_the_calibrations_exponent():
    flight = PRESETS["space"].replace({"run.spin_rps": 3.0, "main_body.inertia_kgm2": [9.0, 9.0, 5.5]})
    one = transfer(rig_cstar(), flight, "eq25")
    assert one.cstar == pytest.approx(5.5e-3 * (2 / 3) ** 0.5, rel=1e-12)
    assert one.cstar_interval == pytest.approx((5.3e-3 * (2 / 3) ** 0.5, 5.7e-3 * (2 / 3) ** 0.5), rel=1e-12)
    fitted = transfer(rig_cstar(spins=(2.0, 4.0), k=0.3), flight, "eq25")
    assert fitted.cstar == pytest.approx(5.5e-3 * (2 / 3) ** 0.3, rel=1e-9)
    assert any("k = 0.3 fitted" in a for a in fitted.assumptions)


def test_plate_flow_across_liquids_shows_the_papers_caveat():
    """Eq. (24) for the nominal rig at the paper's 0.75 Hz, and glycerin -> water by plate flow:
    5.5e-3 x 2.65e-3 / 7.24e-2 = 2.0e-4, ten times below water's identified 2.0e-3 (Sec. V)."""
    slosh = 2 * math.pi * 0.75
    assert plate_flow_estimate(PRESETS["nominal"], slosh) == pytest.approx(PLATE_FLOW_GLYCERIN, rel=0.01)
    assert plate_flow_estimate(PRESETS["water"], slosh) == pytest.approx(PLATE_FLOW_WATER, rel=0.01)
    water_in_orbit = PRESETS["space"].replace({"liquid.name": "water", "liquid.density_kgm3": WATER.density_kgm3,
                                               "liquid.kinematic_viscosity_m2s": WATER.kinematic_viscosity_m2s})
    result = transfer(rig_cstar(interval=(5.3e-3, 5.7e-3)), water_in_orbit, "plate_flow")
    assert result.cstar == pytest.approx(5.5e-3 * PLATE_FLOW_WATER / PLATE_FLOW_GLYCERIN, rel=0.02)
    assert "10x below water's identified 0.002" in result.caveat
    assert "13x for glycerin, 1.3x for water" in PRESET_DESCRIPTIONS["hydrazine"]


@pytest.mark.parametrize("rule, settings, message", [
    ("direct", {"liquid.kinematic_viscosity_m2s": 1e-6}, "--rule direct needs the rig's liquid.*use --rule eq25 if"),
    ("direct", {"run.spin_rps": 3.0}, r"spin 2 rps on the rig, 3 rps in flight; use --rule eq25"),
    ("eq25", {"tank2.radius_m": 0.08, "tank3.radius_m": 0.08},
     "--rule eq25 needs the rig's liquid and tanks.*plate_flow"),
    ("plate_flow", {"tank3.fill_height_m": 0.08}, "tank3 .* differs from tank2 .* tanks of one size and fill"),
])
def test_a_rule_refuses_what_it_cannot_transfer(rule, settings, message):
    with pytest.raises(TransferError, match=message):
        transfer(rig_cstar(), PRESETS["space"].replace(settings), rule)


def test_plate_flow_needs_n_1():
    rig = RigCstar.given(PRESETS["nominal"].replace({"friction.n_a": 2.0, "friction.n_s": 2.0}), 5.5e-3, None)
    with pytest.raises(TransferError, match=r"plate-flow model's N = 1 \(Eq. 21\); the rig has N_a = 2"):
        transfer(rig, PRESETS["space"], "plate_flow")


@pytest.mark.parametrize("argv, message", [
    (["predict", "nominal", "--cstar", "5e-3"], "'nominal' is a ground case: predict is for the spacecraft in orbit"),
    (["predict", "space", "--from-calibration", "cal.json"],
     "--from-calibration needs --rule: how C\\* goes from the rig"),
    (["predict", "space", "--cstar", "5e-3", "--rule", "eq25"], "--rule eq25 transfers C\\* from a rig"),
    (["predict", "space", "--cstar", "5e-3", "--rig", "nominal"], "--rig needs --rule"),
    (["predict", "space", "--cstar", "abc"], "--cstar 'abc' must be a number"),
    (["predict", "space", "--cstar", "6e-3..5e-3"], "must be positive \\(and LO < HI\\)"),
    (["predict", "space", "--cstar", "5e-3", "--rig", "space", "--rule", "direct"], "'space' is a free-space case"),
])
def test_impossible_predictions_exit_2(capsys, argv, message):
    import re

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
