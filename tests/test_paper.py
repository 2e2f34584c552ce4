"""The seed paper's numbers (Sec. IV-V, Table 2), recomputed by `spinrig study paper`.

The study runs once, as a console process with ``--json`` (so that output of its worker processes
counts too): stdout is one JSON document and nothing else, the table and the progress go to
stderr; the paper's numbers are checked on the cases that document holds."""

import dataclasses
import json
import subprocess
import sys

import pytest

from rig_sim.presets import PAPER_TNUT_S
from rig_sim.study import CaseSummary, closed_form_rows, simulated_rows, study_cases

pytestmark = pytest.mark.slow

@pytest.fixture(scope="module")
def study(ros_env):
    """(parsed stdout, stderr) of ``spinrig study paper --jobs 2 --json``."""
    proc = subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", "study", "paper", "--jobs", "2", "--json"],
                          env=ros_env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout), proc.stderr  # json.loads refuses any text before or after the document


@pytest.fixture(scope="module")
def summaries(study):
    return {name: CaseSummary(**{key: tuple(value) if isinstance(value, list) else value
                                 for key, value in case.items()})
            for name, case in study[0]["cases"].items()}


def test_the_json_holds_every_case_and_row_and_stderr_the_table(study, summaries):
    out, err = study
    assert list(out["cases"]) == list(study_cases())
    keys = [field.name for field in dataclasses.fields(CaseSummary)]  # `simulate --json`'s (test_json_output.py)
    assert all(list(case) == keys for case in out["cases"].values())
    assert out["rows"] == [row.to_dict() for row in closed_form_rows() + simulated_rows(summaries)]
    n = len(out["cases"])
    assert "| quantity | paper section |" in err and f"[{n}/{n}]" in err


@pytest.mark.parametrize("case", list(PAPER_TNUT_S))
def test_t_nut_matches_the_paper(summaries, case):
    s = summaries[case]
    assert s.t_nut_s == pytest.approx(PAPER_TNUT_S[case], rel=0.02)
    assert s.exponential, f"half-data T_nut disagree: {s.t_nut_half_s}"


def test_nominal_amplitude(summaries):
    assert summaries["nominal"].c_deg == pytest.approx(0.102, rel=0.02)


@pytest.mark.parametrize("quantity, expected", [
    ("ratio Tanks, 45 mm inside", 0.82),
    ("ratio Smaller tanks (R = 9.75 -> 7.25 cm)", 3.46),
    ("ratio Faster spin (2 -> 3 rps), water", 0.92),
])
def test_table2_numerical_ratios(study, quantity, expected):
    row = next(r for r in study[0]["rows"] if r["quantity"] == quantity)
    assert row["value"] == pytest.approx(expected, abs=0.02)


def test_t_nut_insensitive_to_initial_nutation(summaries):
    assert summaries["nominal_2deg"].t_nut_s == pytest.approx(summaries["nominal"].t_nut_s, rel=0.01)


def test_space_keeps_angular_momentum(summaries):
    assert summaries["space_tight"].h_drift_rel < 1e-9
