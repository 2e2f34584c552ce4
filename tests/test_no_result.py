"""Exit code 3, "ran, no result" (issue 26, "Exit codes that mean something"): ``spinrig replay``
and ``spinrig calibrate --recording`` that read a recording to its end but find no T_nut exit 3
with the reason in one line on stderr; replay still prints what it read (``fit: null`` with
``--json``), so that a script can tell a result (0) from nothing (3), bad input (2) and a failure (1)."""

from __future__ import annotations

import json

import pytest

from rig_analysis.cli.main import main
from rig_sim.errors import EXIT_BAD_INPUT, EXIT_NO_RESULT, EXIT_RUN_FAILED

HEADER = "time,qw,qx,qy,qz\n"
RATE_HZ = 100.0


def two_rows(tmp_path):
    path = tmp_path / "two.csv"
    path.write_text(HEADER + "0.0,1,0,0,0\n0.01,1,0,0,0\n")
    return path


def constant_quaternion(tmp_path, seconds: float = 60.0):
    """A rig that never moves: the same unit quaternion at every sample."""
    path = tmp_path / "constant.csv"
    rows = (f"{i / RATE_HZ:.2f},0.5,0.5,0.5,0.5\n" for i in range(int(seconds * RATE_HZ)))
    path.write_text(HEADER + "".join(rows))
    return path


def reason_line(capsys) -> tuple[str, str]:
    """(stdout, the one line of the command's own on stderr: the last; with --json, the result's text
    goes to stderr before it)."""
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    own = [line for line in lines if line.startswith("spinrig ")]
    assert own == lines[-1:], captured.err
    return captured.out, lines[-1]


def test_the_exit_codes_are_distinct():
    assert len({0, EXIT_RUN_FAILED, EXIT_BAD_INPUT, EXIT_NO_RESULT}) == 4 and EXIT_NO_RESULT == 3


@pytest.mark.parametrize("recording", [two_rows, constant_quaternion])
def test_replay_without_a_fit_exits_3_with_the_reason(capsys, tmp_path, recording):
    path = recording(tmp_path)
    assert main(["replay", str(path), "--json"]) == EXIT_NO_RESULT
    out, line = reason_line(capsys)
    record = json.loads(out)
    assert record["fit"] is None and record["n_windows"] == 0
    assert line.startswith("spinrig replay: no result: no T_nut fit: 0 nutation windows")
    assert f"{record['inputs']['attitude']} attitude samples of {path.name}" in line
    assert "too few nutation windows" not in " ".join(record["warnings"])  # the reason is said once


def test_replay_text_without_a_fit_still_says_what_it_read(capsys, tmp_path):
    assert main(["replay", str(two_rows(tmp_path))]) == EXIT_NO_RESULT
    out, line = reason_line(capsys)
    assert "2 attitude samples" in out and "no fit" in out
    assert "no result" in line


@pytest.mark.parametrize("recording", [two_rows, constant_quaternion])
def test_calibrate_from_a_recording_without_a_fit_exits_3(capsys, tmp_path, recording):
    out_file = tmp_path / "calibration.json"
    assert main(["calibrate", "nominal", "--recording", str(recording(tmp_path)), "--out", str(out_file)]) \
        == EXIT_NO_RESULT
    _, line = reason_line(capsys)
    assert line.startswith("spinrig calibrate: no result: no T_nut fit") and "nothing to calibrate to" in line
    assert not out_file.exists()
