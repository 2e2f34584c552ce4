"""`spinrig replay`: the offline analysis of recordings, good and bad (issue 4)."""

import json

import numpy as np
import pytest

from rig_analysis.cli.main import main
from rig_analysis.replay import ReplayError, analyze_recording
from rig_sim.presets import PRESETS
from recordings_factory import simulate_for_sensor, write_rig_recording

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def nominal():
    return simulate_for_sensor(PRESETS["nominal"], 240.0)


@pytest.fixture(scope="module")
def clean(nominal, tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "clean.mcap"
    write_rig_recording(path, nominal)
    return path, analyze_recording(path)


def test_replay_recovers_t_nut_and_reads_the_rig_config(clean, nominal):
    _, result = clean
    assert result.config == nominal.config
    assert result.fit.verdict == "converged"
    assert result.fit.t_nut_s == pytest.approx(result.summary.truth_t_nut_s, rel=0.03)
    assert result.fit.interval_s[0] < result.fit.t_nut_s < result.fit.interval_s[1]
    assert not result.warnings


def test_replay_cli_json(clean, capsys):
    path, result = clean
    assert main(["replay", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fit"]["t_nut_s"] == pytest.approx(result.fit.t_nut_s, rel=1e-12)
    assert out["inputs"]["attitude"] == result.summary.inputs.attitude


def _edit(nominal, tmp_path, name, hook):
    path = tmp_path / f"{name}.mcap"
    write_rig_recording(path, nominal, attitude_hook=hook)
    return analyze_recording(path)


def test_nan_duplicate_and_out_of_order_messages_are_dropped_and_counted(nominal, tmp_path, clean):
    def corrupt(t, q):
        q = q.copy()
        q[100:110] = np.nan
        t = np.insert(t, 500, t[500])  # a duplicate stamp
        q = np.insert(q, 500, q[500], axis=0)
        t[900], t[901] = t[901], t[900]  # two swapped messages
        return t, q

    result = _edit(nominal, tmp_path, "bad", corrupt)
    inputs = result.summary.inputs
    assert inputs.non_finite == 10 and inputs.duplicate == 1 and inputs.out_of_order == 1
    assert any("dropped 12 attitude messages" in w for w in result.warnings)
    assert result.fit.t_nut_s == pytest.approx(clean[1].fit.t_nut_s, rel=2e-3)


def test_a_gap_costs_windows_not_the_fit(nominal, tmp_path, clean):
    def gap(t, q):
        keep = (t < 200.0) | (t > 230.0)
        return t[keep], q[keep]

    result = _edit(nominal, tmp_path, "gap", gap)
    assert result.summary.n_windows < clean[1].summary.n_windows - 6
    assert result.fit.t_nut_s == pytest.approx(clean[1].fit.t_nut_s, rel=0.01)


def test_truncated_recording_is_analysed_up_to_the_damage(clean, tmp_path, capsys):
    path, _ = clean
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(0.5 * len(data))])
    assert main(["replay", str(cut)]) == 0
    captured = capsys.readouterr()
    assert "is damaged" in captured.err and "attitude messages before the damage" in captured.err
    assert "s, 95 % interval" in captured.out


@pytest.mark.parametrize("content, message", [
    (b"", "is not a readable MCAP file"),
    (b"not an mcap file at all, just text", "is not a readable MCAP file"),
])
def test_garbage_files_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "garbage.mcap"
    path.write_bytes(content)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_missing_file_and_recording_without_attitude_exit_2(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.mcap")]) == 2
    assert "cannot open" in capsys.readouterr().err
    from rig_analysis.recording.mcap import Ros2McapWriter
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    path = tmp_path / "config_only.mcap"
    writer = Ros2McapWriter(path)
    writer.add_topic("/rig/config", "std_msgs/msg/String")
    writer.write("/rig/config", serialize_message(String(data="x")), 1)
    writer.close()
    with pytest.raises(ReplayError, match="has no /rig/attitude messages"):
        analyze_recording(path)
    assert main(["replay", str(path)]) == 2


def test_without_diagnostics_the_fit_starts_at_the_first_attitude(nominal, tmp_path, clean):
    """No release known: t = 0 of the fit is the first attitude stamp (here: the release)."""
    from rig_analysis.recording.mcap import read_recording
    from rig_analysis.replay import replay_into
    from rig_analysis.session import AnalysisSession

    recording = read_recording(clean[0])
    del recording.messages["/diagnostics"]
    session = AnalysisSession()
    replay_into(recording, session)
    assert session.release_s is None and session.segments == 0
    assert session.fit_origin_s == pytest.approx(100.0, abs=0.02)
    assert session.fit.t_nut_s == pytest.approx(clean[1].fit.t_nut_s, rel=0.01)
