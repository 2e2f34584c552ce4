"""Calibration of C* to a measured ground T_nut and extrapolation to orbit (Sec. IV.C, V, Eq. 25)."""

import json
import math
import re
import types
from pathlib import Path

import pytest

from rig_analysis.cli.main import main
from rig_analysis.studies import calibration as cal
from rig_analysis.studies.calibration import (
    Calibration,
    CalibrationError,
    Measurement,
    PointCalibration,
    calibrate,
    load_calibration,
    measurement_from_recording,
    parse_measurement,
    parse_tnut,
)
from rig_analysis.studies.extrapolation import extrapolate
from rig_analysis.studies.runs import RunRecord, simulate_run
from rig_sim.aliases import with_cstar
from rig_sim.liquid import scale_cstar_to_spin
from rig_sim.presets import PAPER_TNUT_S, PRESETS

SHORT = {"run.duration_s": 300.0}
"""Synthetic round trips are self-consistent at any duration; 300 s (as the command-line tests
below) keeps them quick: the fit then spans about 20..300 s."""
NOMINAL_RECORDING = Path(__file__).resolve().parents[1] / "recordings" / "nominal.mcap"


# ---- measurements and parsing --------------------------------------------------------------


def test_measurement_bounds():
    assert Measurement(300.0, sigma_s=15.0).bounds_s == (285.0, 315.0)
    water = Measurement.from_interval(1050.0, 1120.0, spin_rps=2.0)
    assert water.t_nut_s == 1085.0 and water.bounds_s == (1050.0, 1120.0)
    assert Measurement(309.9).bounds_s is None


@pytest.mark.parametrize("kwargs, message", [
    ({"t_nut_s": -1.0}, "must be a positive number"),
    ({"t_nut_s": 300.0, "sigma_s": 400.0}, "sigma = 400 s must lie between 0 and"),
    ({"t_nut_s": 300.0, "interval_s": (310.0, 320.0)}, "must be positive, finite and contain"),
    ({"t_nut_s": 300.0, "interval_s": (250.0, float("inf"))}, "must be positive, finite and contain"),
    ({"t_nut_s": 300.0, "sigma_s": 5.0, "interval_s": (290.0, 310.0)}, "not both"),
    ({"t_nut_s": 300.0, "spin_rps": 0.0}, "must be > 0"),
])
def test_measurement_rejects_nonsense(kwargs, message):
    with pytest.raises(CalibrationError, match=message):
        Measurement(**kwargs)


def test_parsers():
    assert parse_tnut("1050..1120") == Measurement(1085.0, interval_s=(1050.0, 1120.0))
    assert parse_tnut("309.9", 15.0) == Measurement(309.9, sigma_s=15.0)
    assert parse_measurement("3:960..998") == Measurement(979.0, interval_s=(960.0, 998.0), spin_rps=3.0)
    assert parse_measurement("2:300:15") == Measurement(300.0, sigma_s=15.0, spin_rps=2.0)
    for bad in ("2-300", "2:abc", "2:1:2:3"):
        with pytest.raises(CalibrationError):
            parse_measurement(bad)


@pytest.fixture
def fake_recording(monkeypatch):
    """measurement_from_recording reads a replay fit of the given verdict on the water_3rps preset."""

    def install(verdict="converged", message="T_nut known to +-1.7 % over 900 s"):
        fit = types.SimpleNamespace(verdict=verdict, message=message, t_nut_s=310.0, interval_s=(300.0, 321.0),
                                    confidence=0.95)
        analysis = types.SimpleNamespace(fit=fit, config=PRESETS["water_3rps"], config_recorded=True)
        monkeypatch.setattr("rig_analysis.replay.analyse_recording", lambda path, rrd_path=None, options=None: analysis)

    return install


def test_measurement_from_recording_keeps_the_fits_confidence(fake_recording):
    fake_recording()
    measured = measurement_from_recording("x.mcap", PRESETS["water"])  # C* and spin rate aside, the same system
    assert measured == Measurement(310.0, interval_s=(300.0, 321.0), spin_rps=3.0, confidence=0.95)
    assert measured.bounds_meaning == "95 % confidence"


def test_measurement_from_recording_refuses_an_unconverged_fit(fake_recording):
    fake_recording("not_yet", "the fit spans 90 s, less than 0.5 T_nut = 155 s")
    with pytest.raises(CalibrationError, match=r"is not_yet \(the fit spans 90 s.*\): calibrate only to a converged"):
        measurement_from_recording("x.mcap")


def test_recording_of_another_system_is_refused(capsys):
    """The shipped nominal recording cannot calibrate the tanks-inside rig (refused before any run)."""
    assert main(["calibrate", "tanks_inside", "--recording", str(NOMINAL_RECORDING)]) == 2
    err = capsys.readouterr().err
    assert "was recorded on another system than 'tanks_inside': tank2.center_m, tank3.center_m differ" in err
    assert "run:" not in err


# ---- the root finder on a closed-form T_nut(C*) --------------------------------------------


@pytest.fixture
def power_law(monkeypatch):
    """Replace the simulation by T_nut = 1.7 s / C*^0.9 (close to the nominal rig's curve)."""

    def fake_run(config, role, progress=None):
        c = config.friction.cstar_s
        return RunRecord(role, config.run.environment, config.run.spin_rps, c, 1.7 * c**-0.9, True, 0.0, 0.0)

    monkeypatch.setattr(cal, "simulate_run", fake_run)


def test_search_needs_few_runs_and_maps_the_interval(power_law):
    point, runs = cal.calibrate_point(PRESETS["nominal"], Measurement(300.0, sigma_s=15.0))
    exact = (1.7 / 300.0) ** (1 / 0.9)
    assert point.cstar == pytest.approx(exact, rel=2e-3)
    assert abs(math.log(point.t_nut_s / 300.0)) <= cal.TNUT_RTOL
    lo, hi = point.cstar_interval
    assert lo == pytest.approx((1.7 / 315.0) ** (1 / 0.9), rel=2e-3)
    assert hi == pytest.approx((1.7 / 285.0) ** (1 / 0.9), rel=2e-3)
    assert point.t_nut_interval_s == pytest.approx((285.0, 315.0), rel=cal.TNUT_RTOL)
    assert len(runs) <= 6
    roles = [r.role for r in runs]
    assert roles == sorted(roles, key=("search", "interval").index) and "interval" in roles


def test_a_narrow_measurement_keeps_its_interval(power_law):
    """+-0.04 % measured (a gyro-only IMU's fit): the search resolves a tenth of it, so the C* interval
    is the measurement's (about +-0.044 % for T ~ C*^-0.9), not collapsed by the 0.1 % tolerance."""
    point, _ = cal.calibrate_point(PRESETS["nominal"], Measurement(300.0, sigma_s=0.12))
    lo, hi = point.cstar_interval
    assert lo < point.cstar < hi
    assert hi / lo == pytest.approx((300.12 / 299.88) ** (1 / 0.9), rel=2e-5)
    assert point.t_nut_interval_s == pytest.approx((299.88, 300.12), rel=2e-5)


def test_interval_runs_are_labelled_interval(power_law):
    """An unreachable interval end: the C* range ends simulated to say so count as interval runs."""
    runs = []
    with pytest.raises(CalibrationError, match="reachable are"):
        cal.calibrate_point(PRESETS["nominal"], Measurement(300.0, interval_s=(290.0, 1e7)), on_run=runs.append)
    ends = [r.role for r in runs if any(r.cstar == pytest.approx(c) for c in cal.CSTAR_RANGE)]
    assert ends == ["interval", "interval"]


@pytest.mark.parametrize("max_runs, message", [
    (12, r"no C\* between .* gives T_nut = 300 s within 0.1 % after 12 brentq iterations"),
    (40, r"T_nut jumps across 300 s near C\* = 0.005 on 'nominal'"),
])
def test_a_jump_in_t_nut_is_an_error(monkeypatch, max_runs, message):
    """T_nut steps from 400 s to 200 s at C* = 5e-3: no run can land within TNUT_RTOL of 300 s."""

    def step(config, role, progress=None):
        c = config.friction.cstar_s
        return RunRecord(role, "ground", 2.0, c, 400.0 if c < 5e-3 else 200.0, True, 0.0, 0.0)

    monkeypatch.setattr(cal, "simulate_run", step)
    monkeypatch.setattr(cal, "MAX_SEARCH_RUNS", max_runs)
    with pytest.raises(CalibrationError, match=message):
        cal.calibrate_point(PRESETS["nominal"], Measurement(300.0))


@pytest.mark.parametrize("t_nut", [1.0, 1e7])
def test_unreachable_measurement_names_the_reachable_range(power_law, t_nut):
    with pytest.raises(CalibrationError, match=r"no C\* in 0.0001..0.1 gives T_nut .* reachable are"):
        cal.calibrate_point(PRESETS["nominal"], Measurement(t_nut))


def test_non_monotone_curve_is_refused(monkeypatch):
    def u_shaped(config, role, progress=None):
        c = config.friction.cstar_s
        return RunRecord(role, "ground", 2.0, c, 30.0 * (c / 0.25 + 0.25 / c), True, 0.0, 0.0)

    monkeypatch.setattr(cal, "simulate_run", u_shaped)
    with pytest.raises(CalibrationError, match="does not fall as C"):
        cal.calibrate_point(PRESETS["nominal"], Measurement(50.0), cstar_range=(1e-3, 1.0))  # minimum: 60 s at 0.25


# ---- spin-rate scaling and the calibration file --------------------------------------------


def _point(spin, cstar, rel=0.05):
    return PointCalibration(Measurement(300.0, spin_rps=spin), spin, cstar, 300.0,
                            (cstar * (1 - rel), cstar * (1 + rel)), (290.0, 310.0))


def test_one_spin_rate_scales_by_eq25():
    calibration = Calibration(PRESETS["water"], (_point(2.0, 2.0e-3),), ())
    cstar, (lo, hi) = calibration.cstar_at(3.0)
    assert cstar == pytest.approx(1.63e-3, rel=2e-3)  # Sec. V
    assert (lo, hi) == pytest.approx((scale_cstar_to_spin(1.9e-3, 2, 3), scale_cstar_to_spin(2.1e-3, 2, 3)))
    assert calibration.spin_exponent == 0.5 and calibration.spin_exponent_interval is None


def test_two_spin_rates_fit_the_exponent():
    k = 0.3
    calibration = Calibration(PRESETS["water"], (_point(2.0, 2e-3), _point(3.0, 2e-3 * (2 / 3) ** k)), ())
    assert calibration.spin_exponent == pytest.approx(k)
    lo, hi = calibration.spin_exponent_interval
    assert lo < k < hi
    assert calibration.cstar_at(4.0)[0] == pytest.approx(2e-3 * 0.5**k)


def test_calibration_file_round_trip(tmp_path):
    calibration = Calibration(with_cstar(PRESETS["small_tanks"], 3e-3), (_point(2.0, 3e-3),),
                              (RunRecord("search", "ground", 2.0, 3e-3, 1500.0, True, 7000.0, 4.0),))
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(calibration.to_dict()))
    assert load_calibration(path) == calibration
    path.write_text('{"format": "something else"}')
    with pytest.raises(CalibrationError, match="not a spinrig calibration"):
        load_calibration(path)


# ---- physics: synthetic round trips --------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("exponent, cstar", [(1.0, 3.0e-3), (0.5, 1.0e-3)])
def test_synthetic_measurement_gives_back_its_cstar(exponent, cstar):
    """A T_nut simulated at a known C* (N fixed) calibrates back to that C* within 1 %."""
    config = PRESETS["nominal"].replace({**SHORT, "friction.n_a": exponent, "friction.n_s": exponent})
    t_nut = simulate_run(with_cstar(config, cstar), "truth").t_nut_s
    result = calibrate(config, [Measurement(t_nut, sigma_s=0.05 * t_nut)])
    assert result.reference.cstar == pytest.approx(cstar, rel=0.01)
    lo, hi = result.reference.t_nut_interval_s
    assert (lo, hi) == pytest.approx((0.95 * t_nut, 1.05 * t_nut), rel=2 * cal.TNUT_RTOL)


@pytest.mark.slow
def test_two_spin_rates_recover_a_known_exponent():
    config = PRESETS["nominal"].replace(SHORT)
    k, cstar = 0.3, 4e-3
    truth = {w: simulate_run(with_cstar(config.replace({"run.spin_rps": w}), cstar * (2.0 / w) ** k), "truth")
             for w in (2.0, 3.0)}
    result = calibrate(config, [Measurement(truth[w].t_nut_s, spin_rps=w) for w in (2.0, 3.0)], jobs=2)
    assert result.reference.cstar == pytest.approx(cstar, rel=0.01)
    assert result.spin_exponent == pytest.approx(k, abs=0.03)


# ---- physics: the paper's chain (Sec. IV.C, V) ---------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("ground, space", [("nominal", "space"), ("small_tanks", "space_small_tanks")])
def test_paper_chain_ground_to_orbit(ground, space):
    result = calibrate(PRESETS[ground], [Measurement(PAPER_TNUT_S[ground])])
    assert result.reference.cstar == pytest.approx(5.5e-3, rel=0.02)
    orbit = extrapolate(result)
    assert orbit.target.is_space
    assert orbit.t_nut_s == pytest.approx(PAPER_TNUT_S[space], rel=0.02)
    assert orbit.ratio == pytest.approx(PAPER_TNUT_S[space] / PAPER_TNUT_S[ground], abs=0.02)


@pytest.mark.slow
def test_water_at_3_rps_by_eq25(capsys):
    assert main(["extrapolate", "water", "--cstar", "2.0e-3", "--to", "ground", "--spin-rps", "3", "--jobs", "2",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cstar"] == pytest.approx(1.63e-3, rel=2e-3)
    assert out["environment"] == "ground" and out["spin_rps"] == 3.0
    assert out["t_nut_s"] == pytest.approx(936.5, rel=0.02)
    assert out["ratio"] == pytest.approx(0.92, abs=0.02)  # Table 2, faster spin


# ---- command line --------------------------------------------------------------------------


@pytest.mark.slow
def test_calibrate_file_feeds_extrapolate(tmp_path, capsys):
    path = tmp_path / "cal.json"
    assert main(["calibrate", "nominal", "--tnut", "280..300", "--duration", "300", "--out", str(path),
                 "--json"]) == 0
    calibrated = json.loads(capsys.readouterr().out)
    assert calibrated == json.loads(path.read_text())
    assert [r["role"] for r in calibrated["runs"]].count("interval") >= 2
    assert calibrated["ground_t_nut_interval_s"] == pytest.approx([280.0, 300.0], rel=2 * cal.TNUT_RTOL)
    lo, hi = calibrated["cstar_interval"]
    assert lo < calibrated["cstar"] < hi
    assert main(["extrapolate", "nominal", "--from-calibration", str(path), "--jobs", "2", "--json"]) == 0
    orbit = json.loads(capsys.readouterr().out)
    assert orbit["environment"] == "space" and orbit["cstar"] == calibrated["cstar"]
    assert orbit["ground_t_nut_s"] == calibrated["ground_t_nut_s"]
    t_lo, t_hi = orbit["t_nut_interval_s"]
    assert t_lo < orbit["t_nut_s"] < t_hi
    assert orbit["ratio"] == pytest.approx(1.34, abs=0.03)


@pytest.mark.parametrize("argv, message", [
    (["calibrate", "space", "--tnut", "416"], "'space' is a free-space case"),
    (["extrapolate", "hydrazine", "--cstar", "3e-3"], "is a free-space case"),
    (["calibrate", "nominal", "--tnut", "10", "--duration", "300", "--cstar-range", "3e-3:0.02"],
     r"no C\* in 0.003..0.02 gives T_nut = 10 s on 'nominal': reachable are"),
    (["calibrate", "nominal", "--tnut", "300..abc"], "must be seconds"),
    (["calibrate", "nominal", "--tnut", "280..300", "--tnut-sigma", "5"], "is an interval"),
    (["calibrate", "nominal", "--measurement", "2:300", "--measurement", "2:290"], "more than one measurement at 2"),
    (["calibrate", "nominal", "--measurement", "2:300", "--measurement", "3:290", "--measurement", "2:310"],
     "more than one measurement at 2 rps: give one measurement per spin rate"),
    (["calibrate", "nominal", "--tnut", "300", "--duration", "300", "--set", "main_body.inertia_kgm2=[3,3,5.5]"],
     r"the nutation decays at C\* = 0.0055 on 'nominal' \(T_nut = -\d+.* s\): "
     r"this rig is stable \(oblate spinner\); nothing to calibrate"),
    (["calibrate", "nominal", "--tnut", "300", "--set", "tank.offset_m=-0.155"], "tank.offset_m = -0.155 m must be"),
    (["calibrate", "nominal", "--measurement", "2-300"], "must be SPIN_RPS:TNUT"),
    (["calibrate", "nominal", "--tnut", "300", "--cstar-range", "0.1:0.01"], "0 < lo < hi"),
    (["extrapolate", "nominal", "--cstar", "5e-3", "--to", "ground"], "the target equals the ground case"),
    (["extrapolate", "--cstar", "5e-3"], "needs the ground case"),
    (["extrapolate", "--from-calibration", "/nonexistent/cal.json"], "cannot read the calibration file"),
])
def test_impossible_requests_exit_2(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert re.search(message, err.strip().splitlines()[-1])  # one line after the progress notes


@pytest.mark.parametrize("damage, message", [
    (lambda d: d.update(points=[]), "a calibration needs at least one point"),
    (lambda d: d.update(cstar_range=[1e-4]), "not a spinrig calibration file"),
    (lambda d: d["points"][0].update(cstar="abc"), "not a spinrig calibration file"),
    (lambda d: d["points"][0].update(measured_t_nut_s=-1.0), "must be a positive number"),
    (lambda d: d["config"]["run"].update(spin_rps=-2.0), "spin_rps"),
    (lambda d: d.update(points=d["points"] * 2), "more than one measurement at 2 rps"),
])
def test_damaged_calibration_file_exits_2(tmp_path, capsys, damage, message):
    data = Calibration(with_cstar(PRESETS["nominal"], 5e-3), (_point(2.0, 5e-3),), ()).to_dict()
    damage(data)
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(data))
    assert main(["extrapolate", "--from-calibration", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(path) in err and message in err


def test_extrapolate_refuses_another_system(tmp_path, capsys):
    calibration = Calibration(with_cstar(PRESETS["nominal"], 5e-3), (_point(2.0, 5e-3),), ())
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(calibration.to_dict()))
    assert main(["extrapolate", "small_tanks", "--from-calibration", str(path)]) == 2
    assert "is not the calibrated system 'nominal': tank2.fill_height_m" in capsys.readouterr().err
