"""One wording of the analysis results (rig_analysis.text) in `spinrig replay`, `spinrig pipeline`
and the Rerun summary panel; the analysis summary's JSON keys are those of the shipped files."""

import dataclasses
import json
from pathlib import Path

import pytest

from rig_analysis.cli.recordings import format_pipeline, format_replay
from rig_analysis.replay import ReplayResult
from rig_analysis.ros.pipeline import PipelineResult
from rig_analysis.session import AnalysisSummary
from rig_analysis.text import format_interval, input_lines, summary_markdown, tnut_lines

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"


@pytest.fixture(params=["nominal", "tanks_inside"])
def shipped(request):
    """(file contents, AnalysisSummary) of a summary the analysis node wrote with the recording."""
    data = json.loads((RECORDINGS / f"{request.param}-summary.json").read_text())
    return data, AnalysisSummary.from_dict(data)


def test_summary_json_round_trip_keeps_the_files_keys_and_values(shipped):
    data, summary = shipped
    assert json.loads(json.dumps(summary.to_dict())) == data
    assert summary.fit.interval_s[0] < summary.fit.t_nut_s < summary.fit.interval_s[1]


def test_nominal_lines_carry_the_readme_figures():
    summary = AnalysisSummary.from_dict(json.loads((RECORDINGS / "nominal-summary.json").read_text()))
    lines = dict(tnut_lines(summary))
    assert lines["estimated T_nut"] == "311.0 s, 95 % interval [306.1, 316.1] s"
    assert lines["truth fit"] == "309.2 s over the same window (error +0.58 %)"
    assert lines["verdict"] == "converged (T_nut known to +-1.59 % over 160 s)"
    assert dict(input_lines(summary))["frames missing"].startswith("186 between stamps (1.0 %")


def _three_texts(summary):
    """The replay text, the pipeline text and the Rerun panel's Markdown of one summary."""
    replay = ReplayResult(Path("rec.mcap"), summary.fit, None, summary, None, [])
    pipeline = PipelineResult(summary, Path("out/x.mcap"), Path("out/x.rrd"), Path("out/x-summary.json"), 23.0, 10.0)
    return format_replay(replay, None), format_pipeline(pipeline), summary_markdown(summary)


def test_replay_pipeline_and_rerun_show_the_same_lines(shipped):
    _, summary = shipped
    lines = tnut_lines(summary)
    assert [label for label, _ in lines] == ["estimated T_nut", "verdict", "C", "fit window", "half-window T_nut",
                                             "truth fit"]
    for text in _three_texts(summary):
        for label, value in lines:
            assert label in text and value in text


def test_without_a_fit_all_three_say_so(shipped):
    _, summary = shipped
    bare = dataclasses.replace(summary, fit=None, truth_t_nut_s=None, error_vs_truth=None)
    assert tnut_lines(bare) == [("estimated T_nut", "no fit: too few nutation windows")]
    assert all("no fit: too few nutation windows" in text for text in _three_texts(bare))


def test_format_interval():
    assert format_interval(5.4712e-3, (5.37e-3, 5.57e-3), ".3g") == "0.00547 (0.00537 to 0.00557)"
    assert format_interval(309.94, None, ".1f") == "309.9"
