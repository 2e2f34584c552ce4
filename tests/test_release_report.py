"""What replay says about the release: its evidence when detected, and, when it is unknown, times
from the first sample used, never "after release" (issue 24)."""

from __future__ import annotations

import json
from pathlib import Path

from rig_analysis.cli.main import main

CAMERA = Path(__file__).resolve().parents[1] / "recordings" / "foreign" / "camera.csv"


def test_a_detected_release_reports_its_evidence(capsys):
    assert main(["replay", str(CAMERA), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    evidence = summary["release_detection"]
    assert summary["release"] == "detected" and "first_sample_stamp_s" not in summary
    assert evidence["onset_ratio"] >= evidence["threshold"] > 2.0 * evidence["quiet_ratio"]


def test_an_unknown_release_gives_times_from_the_first_sample(tmp_path, capsys):
    """The camera table from 40 s on: the spin-up and the release are cut off."""
    lines = CAMERA.read_text().splitlines()
    kept = [row for row in lines[1:] if float(row.split(",")[0]) >= 40_000.0]
    cut = tmp_path / "late.csv"
    cut.write_text("\n".join([lines[0], *kept]) + "\n")
    assert main(["replay", str(cut), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["release_stamp_s"] is None and summary["release"] is None
    assert summary["first_sample_stamp_s"] == float(kept[0].split(",")[0]) / 1000.0
    assert "after release" not in captured.err
    assert "s after the first sample (stamp 40." in captured.err and "release            unknown" in captured.err
