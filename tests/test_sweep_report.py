"""`spinrig sweep` (keys, aliases, values, ranges) and `spinrig report` (figures and Markdown)."""

import csv
import itertools
import json
from pathlib import Path

import pytest

from rig_analysis.cli.main import main
from rig_analysis.studies.report import FIGURES
from rig_analysis.studies.sweep import SweepError, parse_range, parse_values
from rig_sim.presets import PRESETS
from rig_sim.study import summarize

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_values_and_ranges():
    assert parse_values("0.05,0.0975") == [0.05, 0.0975]
    assert parse_values("[0,0,0.02],[0,0,-0.02]") == [[0, 0, 0.02], [0, 0, -0.02]]
    assert parse_values("paper,integrated") == ["paper", "integrated"]
    assert parse_range("0.05:0.15:3") == pytest.approx([0.05, 0.10, 0.15])
    assert parse_range("1e-3:1e-1:3", log=True) == pytest.approx([1e-3, 1e-2, 1e-1])


@pytest.mark.parametrize("call, message", [
    (lambda: parse_values(""), "gives no values"),
    (lambda: parse_range("1:2"), "must be START:STOP:COUNT"),
    (lambda: parse_range("1:2:x"), "must be START:STOP:COUNT"),
    (lambda: parse_range("1:2:0"), "gives no values"),
    (lambda: parse_range("0:1:3", log=True), "needs START and STOP > 0"),
])
def test_bad_sweep_input(call, message):
    with pytest.raises(SweepError, match=message):
        call()


@pytest.mark.parametrize("argv, message", [
    (["sweep", "nominal", "--key", "friction.cstar", "--values", ""], "gives no values"),
    (["sweep", "nominal", "--key", "friction.cstar", "--range", "1e-3:1e-2"], "must be START:STOP:COUNT"),
    (["sweep", "nominal", "--key", "tank.fil_ratio", "--values", "1"], "did you mean 'tank.fill_ratio'"),
    (["sweep", "nominal", "--key", "tank2.center_m", "--values", "0.1"], "must be a list of 3 numbers"),
    (["sweep", "nominal", "--key", "tank.offset_m", "--values", "0.1,-0.1"], "tank.offset_m = -0.1 m must be > 0"),
    (["sweep", "nominal", "--key", "friction.cstar", "--values", "1e-3,1e-2", "--log"], "--log goes with --range"),
    (["report", "--duration", "0"], "run.duration_s = 0 s must be > 0"),
])
def test_impossible_requests_exit_2(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_sweep_over_tank_offset_gives_table2_ratio(tmp_path, capsys):
    """Tanks 45 mm inside: T_nut / T_nut(nominal) = 0.82 (Table 2); CSV and PNG written."""
    assert main(["sweep", "nominal", "--key", "tank.offset_m", "--values", "0.110,0.155", "--duration", "300",
                 "--jobs", "2", "--out-dir", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    inside, nominal = (p["t_nut_s"] for p in out["points"])
    assert inside / nominal == pytest.approx(0.82, abs=0.02)
    with open(out["csv"], newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [float(r["tank.offset_m"]) for r in rows] == [0.110, 0.155]
    assert float(rows[0]["t_nut_s"]) == pytest.approx(inside)
    assert Path(out["png"]).read_bytes()[:8] == PNG_MAGIC


@pytest.mark.slow
def test_sweep_over_a_vector_key(tmp_path, capsys):
    """Main body c.m. 2 cm above / below the bearing: higher c.m., faster growth (Sec. IV.D)."""
    assert main(["sweep", "nominal", "--key", "main_body.com_m", "--values", "[0,0,0.02],[0,0,-0.02]",
                 "--duration", "300", "--jobs", "2", "--out-dir", str(tmp_path), "--json"]) == 0
    above, below = (p["t_nut_s"] for p in json.loads(capsys.readouterr().out)["points"])
    assert above == pytest.approx(277.6, rel=0.02) and below == pytest.approx(346.0, rel=0.02)


@pytest.mark.slow
def test_report_writes_figures_and_markdown(tmp_path, capsys):
    assert main(["report", "--out-dir", str(tmp_path), "--duration", "120", "--jobs", "2", "--formats", "png,svg",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for name in FIGURES.values():
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC
        assert (tmp_path / name).with_suffix(".svg").read_text().startswith("<?xml")
    assert "the paper: T_nut = " in (tmp_path / "nutation_ground.svg").read_text()  # text kept as text
    text = (tmp_path / "report.md").read_text()
    assert all(f"]({name})" in text for name in FIGURES.values())
    assert "from 20 s until θ_nut passes 15° or 120 s have been simulated" in text
    short = PRESETS["nominal"].replace({"run.duration_s": 120.0})
    assert out["t_nut_s"]["nominal"] == pytest.approx(summarize(short).t_nut_s, rel=1e-9)
    curve = out["calibration_curve"]
    for env in ("ground", "space"):  # T_nut falls as C* grows; slower growth in space (Sec. IV.C)
        assert all(a > b for a, b in itertools.pairwise(curve[env]))
    assert all(s > g for s, g in zip(curve["space"], curve["ground"], strict=True))
    assert len(out["table2"]) == 3 and len(out["experiments"]) == 5
    for e in out["experiments"]:
        lo, hi = e["orbit_t_nut_interval_s"]
        assert lo < e["orbit_t_nut_s"] < hi and e["ratio"] > 1.0  # orbit T_nut above the ground's (Sec. IV.C)
