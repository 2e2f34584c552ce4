"""Rerun .rrd output reads back with rerun's own reader and passes `rerun rrd verify` (issue 4)."""

import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from rig_analysis.replay import analyze_recording
from rig_sim.presets import PRESETS
from recordings_factory import simulate_for_sensor, write_rig_recording

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rrd")
    result = simulate_for_sensor(PRESETS["nominal"], 120.0)
    write_rig_recording(folder / "rec.mcap", result)
    analysis = analyze_recording(folder / "rec.mcap", folder / "rec.rrd")
    return folder / "rec.rrd", analysis


def test_entities_and_row_counts(rrd):
    path, analysis = rrd
    reader = RrdReader(str(path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    rows = Counter()
    for chunk in reader.stream():
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    assert rows["/plots/nutation/measured"] == analysis.summary.n_windows
    assert rows["/plots/nutation/fit"] == 200
    seconds = 120.0
    for entity in ("/plots/nutation/truth", "/plots/liquids/tank2", "/plots/liquids/tank3",
                   "/plots/main_body/measured", "/world/rig", "/world/rig/liquid_com", "/tilt/spin_axis"):
        assert rows[entity] == pytest.approx(10 * seconds, rel=0.02), entity  # decimated to 10 Hz
    # the running fit, with the truth fit beside it, ending on the final fit
    assert rows["/plots/tnut/estimate"] >= 5
    assert rows["/plots/tnut/truth"] == rows["/plots/tnut/estimate"]
    estimates = [value for chunk in reader.stream()
                 if chunk.entity_path == "/plots/tnut/estimate" and not chunk.is_static for value in chunk.to_record_batch().column("Scalars:scalars").flatten().to_pylist()]
    assert estimates[-1] == pytest.approx(analysis.fit.t_nut_s, rel=1e-9)
    texts = [text for chunk in reader.stream() if chunk.entity_path == "/events"
             for text in chunk.to_record_batch().column("TextLog:text").flatten().to_pylist()]
    assert any("motor released" in text for text in texts)
    assert any(text.startswith("T_nut fit: ") for text in texts)


def test_rerun_verify_accepts_the_file(rrd):
    path, _ = rrd
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    proc = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
