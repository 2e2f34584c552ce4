"""`[uncertainty]`, `spinrig uq` (Latin hypercube Monte Carlo) and `spinrig sensitivity`."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import pytest

from rig_analysis.cli.main import main
from rig_analysis.studies.sensitivity import sensitivity
from rig_analysis.studies.uncertainty import (
    Distribution,
    UncertainInput,
    UncertaintyError,
    interval_distribution,
    parse_distribution,
)
from rig_analysis.studies.uq import latin_hypercube, run_uq
from rig_sim.aliases import apply_overrides
from rig_sim.presets import PRESETS
from rig_sim.study import summarize

SHORT = {"run.duration_s": 300.0}
SPACE = PRESETS["space"].replace(SHORT)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def write(tmp_path, uncertainty: str, preset: str = "space") -> str:
    path = tmp_path / "case.toml"
    path.write_text(f'preset = "{preset}"\n\n[run]\nduration_s = 300.0\n\n[uncertainty]\n{uncertainty}\n')
    return str(path)


# ---- distributions and the design ----------------------------------------------------------


def test_distributions():
    normal = parse_distribution("k", {"dist": "normal", "mean": 1.0, "sd": 0.1, "min": 0.95, "max": 1.2})
    assert normal.ppf(1e-9) == pytest.approx(0.95) and normal.ppf(1 - 1e-12) == pytest.approx(1.2)
    assert parse_distribution("k", {"dist": "normal", "mean": 1.0, "sd": 0.1}).median == pytest.approx(1.0)
    lognormal = parse_distribution("k", {"dist": "lognormal", "median": 2.0, "sigma": 0.3})
    assert lognormal.median == pytest.approx(2.0)
    assert lognormal.ppf(0.8413447460685429) == pytest.approx(2.0 * math.exp(0.3))  # +1 sigma in ln X
    assert parse_distribution("k", {"dist": "uniform", "min": 1.0, "max": 3.0}).ppf(0.25) == 1.5
    sigma = interval_distribution(5.5e-3, (5.0e-3, 6.0e-3), 10.0, None)
    assert (sigma.kind, sigma.b) == ("lognormal", pytest.approx(math.log(1.2) / 2))
    assert interval_distribution(5.5e-3, (5.0e-3, 6.0e-3), None, 0.95).b == pytest.approx(math.log(1.2) / 3.919928)
    assert interval_distribution(5.5e-3, (5.0e-3, 6.0e-3), None, None) == Distribution("uniform", 5.0e-3, 6.0e-3)


def test_latin_hypercube_fills_every_stratum_once_and_depends_on_the_seed_alone():
    u = latin_hypercube(50, 3, seed=4)
    for column in u.T:
        assert sorted((column * 50).astype(int)) == list(range(50))
    assert (latin_hypercube(50, 3, seed=4) == u).all() and not (latin_hypercube(50, 3, seed=5) == u).all()


# ---- bad input -----------------------------------------------------------------------------


@pytest.mark.parametrize("uncertainty, message", [
    ('tank.fil_ratio = { dist = "normal", mean = 1.0, sd = 0.1 }', r"\[uncertainty\] tank.fil_ratio: unknown key; "
                                                                   "did you mean 'tank.fill_ratio'"),
    ('"main_body.inertia_kgm2" = { dist = "uniform", min = 1, max = 2 }', "is a vector: give one component"),
    ('"main_body.inertia_kgm2[3]" = { dist = "uniform", min = 1, max = 2 }', "index must be 0, 1 or 2"),
    ('liquid.name = { dist = "uniform", min = 1, max = 2 }', "is not a real number"),
    ('tank.fill_ratio = { dist = "gauss", mean = 1.0, sd = 0.1 }', "dist = 'gauss' must be one of normal, uniform"),
    ('tank.fill_ratio = { dist = "normal", mean = 1.0, sd = -0.1 }', "sd = -0.1 must be > 0"),
    ('tank.fill_ratio = { dist = "normal", mean = 1.0 }', "normal needs mean and sd \\(sd missing\\)"),
    ('tank.fill_ratio = { dist = "normal", mean = 1.0, stdev = 0.1 }', "unknown parameter 'stdev'"),
    ('tank.fill_ratio = { dist = "uniform", min = 1.1, max = 0.9 }', "min = 1.1 must be < max = 0.9"),
    ('friction.n = { dist = "lognormal", median = -1.0, sigma = 0.1 }', "median = -1 must be > 0"),
    ('friction.n = { dist = "lognormal", median = 1.0, sigma = 0.0 }', "sigma = 0 must be > 0"),
    ('tank.fill_ratio = { dist = "normal", mean = 1.0, sd = 0.01, min = 2.0, max = 3.0 }', "holds no probability"),
    ('tank.fill_ratio = { dist = "normal", mean = "1" , sd = 0.1 }', "mean = '1' must be a finite number"),
    ('tank.fill_ratio = 1.0', "must be a table with dist ="),
    ('tank.fill_ratio = { dist = "uniform", min = 2.1, max = 2.5 }', "at its median 2.3: .*must be < 2\\*radius_m"),
])
def test_a_bad_uncertainty_section_exits_2(tmp_path, capsys, uncertainty, message):
    assert main(["uq", write(tmp_path, uncertainty), "--samples", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err


@pytest.mark.parametrize("argv, message", [
    (["--samples", "0"], "--samples 0 must be an integer >= 1"),
    (["--samples", "-3"], "--samples -3 must be an integer >= 1"),
    (["--samples", "4", "--cstar", "5e-3..6e-3"], r"\[uncertainty\] friction.cstar: C\* comes from --cstar"),
    (["--samples", "4", "--rule", "direct"], "--rule direct transfers C\\* from a rig"),
])
def test_bad_monte_carlo_requests_exit_2(tmp_path, capsys, argv, message):
    path = write(tmp_path, 'friction.cstar = { dist = "uniform", min = 5e-3, max = 6e-3 }')
    assert main(["uq", path, *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err


# ---- the Monte Carlo -----------------------------------------------------------------------


def test_one_uncertain_input_gives_the_band_of_its_quantiles():
    """T_nut is monotone in C*: the Monte Carlo's 5 %, 50 % and 95 % T_nut are T_nut at C*'s."""
    cstar = Distribution("uniform", 4.5e-3, 6.5e-3)
    result = run_uq(SPACE, (UncertainInput("friction.cstar", cstar),), 20, seed=3)
    direct = {q: summarize(apply_overrides(SPACE, {"friction.cstar": cstar.ppf(q)})).t_nut_s for q in (0.05, 0.5, 0.95)}
    assert result.band_s == pytest.approx((direct[0.95], direct[0.05]), rel=0.01)  # more friction, faster growth
    assert result.median_s == pytest.approx(direct[0.5], rel=0.01)
    shares, r2 = result.shares()
    assert shares["friction.cstar"] == pytest.approx(1.0, abs=0.01) and r2 == pytest.approx(1.0, abs=0.01)


def test_no_uncertain_input_collapses_to_the_point_value():
    result = run_uq(SPACE, (), 3)
    point = summarize(SPACE).t_nut_s
    assert result.point_t_nut_s == result.median_s == point and result.band_s == (point, point)
    assert result.shares() == ({}, pytest.approx(math.nan, nan_ok=True)) and result.swings == ()


def test_uq_writes_samples_histogram_tornado_and_ranks_the_inputs(tmp_path, capsys):
    """C* (+-10 %) moves T_nut far more than a 0.1 % fill spread: the larger share and the widest bar."""
    path = write(tmp_path, 'friction.cstar = { dist = "lognormal", median = 5.5e-3, sigma = 0.1 }\n'
                           'tank.fill_ratio = { dist = "normal", mean = 1.0, sd = 0.001 }')
    assert main(["uq", path, "--samples", "8", "--jobs", "1", "--out-dir", str(tmp_path / "uq"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    with open(out["files"]["csv"], newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 8 and list(rows[0])[:3] == ["sample", "friction.cstar", "tank.fill_ratio"]
    assert all(float(r["t_nut_s"]) > 0.0 and r["error"] == "" for r in rows)
    for name in ("histogram", "tornado"):
        assert Path(out["files"][name]).read_bytes()[:8] == PNG_MAGIC
    shares = out["variance_shares"]
    assert shares["friction.cstar"] > 0.95 > 0.05 > shares["tank.fill_ratio"]
    assert [bar["key"] for bar in out["tornado"]] == ["friction.cstar", "tank.fill_ratio"]
    lo, hi = out["band_t_nut_s"]
    assert lo < out["median_t_nut_s"] < hi and out["failed"] == 0


def test_a_failed_sample_is_reported_with_its_inputs_and_the_others_kept(tmp_path, capsys):
    """Releases tilted beyond ~58 deg need a transverse rate above the spin: those runs fail."""
    path = write(tmp_path, 'run.initial_nutation_deg = { dist = "uniform", min = 10.0, max = 80.0 }')
    assert main(["uq", path, "--samples", "4", "--set", "run.stop_nutation_deg=89", "--duration", "60",
                 "--jobs", "1", "--out-dir", str(tmp_path / "uq"), "--json"]) == 1
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    failed = [f for f in out["failures"] if f["key"].startswith("sample")]
    assert failed and all(f["inputs"]["run.initial_nutation_deg"] > 58.0 for f in failed)
    assert all("needs a transverse rate above the spin rate" in f["error"] for f in failed)
    assert out["median_t_nut_s"] is not None and out["failed"] == len(out["failures"])
    assert f"{out['failed']} of 7 runs failed (listed above)" in captured.err  # 4 samples, 2 tornado, the point


# ---- sensitivities -------------------------------------------------------------------------


def test_sensitivities_agree_with_finite_differences_of_simulate():
    keys = ("friction.cstar", "tank.fill_ratio", "run.spin_rps")
    result = sensitivity(SPACE, keys)
    base = summarize(SPACE).t_nut_s
    assert result.t_nut_s == base
    step = 0.03
    for e in result.elasticities:
        value = {"friction.cstar": 5.5e-3, "tank.fill_ratio": 1.0, "run.spin_rps": 2.0}[e.key]
        moved = summarize(apply_overrides(SPACE, {e.key: value * (1 + step)})).t_nut_s
        assert e.elasticity == pytest.approx(math.log(moved / base) / math.log(1 + step), rel=0.05), e.key
    assert [e.key for e in result.elasticities] == ["tank.fill_ratio", "run.spin_rps", "friction.cstar"]


def test_sensitivity_command_defaults_to_every_numeric_physical_key(tmp_path, capsys, monkeypatch):
    """The default key list (no runs: the simulation is replaced by T_nut = 100 s (C*/5.5e-3)^-0.8)."""
    from rig_analysis.studies import runs
    from rig_analysis.studies import sensitivity as module

    def fake(config, role, progress=None):
        t = 100.0 * (config.friction.cstar_s / 5.5e-3) ** -0.8
        return runs.RunRecord(role, config.run.environment, config.run.spin_rps, config.friction.cstar_s, t, True,
                              0.0, 0.0)

    monkeypatch.setattr(module, "simulate_run", fake)
    assert main(["sensitivity", "space", "--jobs", "1", "--out-dir", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = [e["key"] for e in out["elasticities"]]
    assert keys[0] == "friction.cstar_s" and out["elasticities"][0]["elasticity"] == pytest.approx(-0.8, rel=1e-6)
    assert {"main_body.inertia_kgm2[2]", "tank2.fill_height_m", "run.spin_rps", "liquid.density_kgm3"} <= set(keys)
    assert not any(k.startswith(("solver.", "sensor.", "run.duration_s")) for k in keys)
    assert "main_body.com_m[2]" in {s["key"] for s in out["skipped"]}
    assert Path(out["png"]).read_bytes()[:8] == PNG_MAGIC


def test_sensitivity_rejects_bad_keys_and_steps():
    with pytest.raises(UncertaintyError, match="unknown key"):
        sensitivity(SPACE, ["friction.cstr"])
    with pytest.raises(UncertaintyError, match=r"main_body\.com_m\[2\] = 0: d ln T_nut / d ln p needs a non-zero"):
        sensitivity(SPACE, ["main_body.com_m[2]"])
    with pytest.raises(UncertaintyError, match="--step 0 must lie in"):
        sensitivity(SPACE, ["friction.cstar"], step=0.0)
