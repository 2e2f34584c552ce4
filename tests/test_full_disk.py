"""A full disk fails cleanly (issue 26, "Inputs are sacred"): every output is written to a temporary
file beside it and renamed into place only when complete, so a write that fails (no space, file too
large, a quota) leaves the old file byte-identical and no partial file, and the command exits 1 with
one error line naming the file and the system's reason, no traceback.

The commands run in a subprocess under ``ulimit -f`` (RLIMIT_FSIZE, with SIGXFSZ ignored so that the
write fails with EFBIG instead of killing the process)."""

from __future__ import annotations

import errno
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rig_analysis.outputs import PARTIAL, StagedOutputs, WriteFailure, atomic_output, write_text

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT / "recordings" / "nominal.mcap"
OLD_RRD = ROOT / "recordings" / "nominal.rrd"
"""An .rrd that the replay's own output differs from (another recording id): the old file."""
LIMIT_BYTES = 2000
"""The largest file the command may write: smaller than each output here, larger than nothing it needs."""
TOO_LARGE = os.strerror(errno.EFBIG)


def run_limited(argv: list[str], limit_bytes: int, cwd: Path) -> subprocess.CompletedProcess:
    """``spinrig argv`` with files limited to ``limit_bytes`` (``ulimit -f``)."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", *argv], cwd=cwd, env=env,
                          preexec_fn=limit, capture_output=True, text=True, timeout=300)


def assert_clean_failure(result: subprocess.CompletedProcess, command: str, failed: Path) -> None:
    """Exit 1, stdout empty, one error line naming ``failed`` and EFBIG's reason, no traceback."""
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if "error" in line.lower()]
    assert errors == [f"spinrig {command}: error: cannot write {failed}: {TOO_LARGE}; the old file is kept"], \
        result.stderr
    assert result.stderr.rstrip().splitlines()[-1] == errors[0]
    assert result.stdout == ""


def no_partial_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if PARTIAL in p.name]


def test_replay_keeps_the_old_rrd_when_the_disk_is_full(tmp_path):
    out = tmp_path / "out.rrd"
    shutil.copy(OLD_RRD, out)
    before = out.read_bytes()
    result = run_limited(["replay", str(RECORDING), "--rrd", str(out), "--overwrite"], 100_000, tmp_path)
    assert_clean_failure(result, "replay", out)
    assert out.read_bytes() == before
    assert no_partial_files(tmp_path)


def test_calibrate_keeps_the_old_calibration_when_the_disk_is_full(tmp_path):
    out = tmp_path / "calibration.json"
    out.write_text("old calibration\n")
    result = run_limited(["calibrate", "nominal", "--tnut", "310", "--duration", "30", "--jobs", "1",
                          "--out", str(out), "--overwrite"], LIMIT_BYTES, tmp_path)
    assert_clean_failure(result, "calibrate", out)
    assert out.read_text() == "old calibration\n"
    assert no_partial_files(tmp_path)


def test_sweep_keeps_both_old_files_when_one_cannot_be_written(tmp_path):
    """The CSV fits under the limit, the PNG does not: neither is replaced (all or none)."""
    csv, png = tmp_path / "sweep_friction_cstar.csv", tmp_path / "sweep_friction_cstar.png"
    csv.write_text("old csv\n")
    png.write_bytes(b"old png")
    result = run_limited(["sweep", "nominal", "--key", "friction.cstar", "--values", "0.005", "--duration", "60",
                          "--jobs", "1", "--out-dir", str(tmp_path), "--overwrite"], 10_000, tmp_path)
    assert_clean_failure(result, "sweep", png)
    assert csv.read_text() == "old csv\n" and png.read_bytes() == b"old png"
    assert no_partial_files(tmp_path)


# ---- the helper, in process ----------------------------------------------------------------------


def test_a_failed_write_removes_its_temporary_file_and_keeps_the_old_one(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("old")
    with pytest.raises(WriteFailure, match=f"cannot write {out}: No space left on device; the old file is kept"), \
            atomic_output(out) as staged:
        assert staged.parent == tmp_path and staged.suffix == ".json" and staged.exists()
        staged.write_text("half of the new")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert out.read_text() == "old"
    assert list(tmp_path.iterdir()) == [out]


def test_files_are_renamed_into_place_together_only_when_all_are_written(tmp_path):
    first, second = tmp_path / "a.csv", tmp_path / "b.png"
    with pytest.raises(RuntimeError), StagedOutputs() as out:
        with out.write(first) as staged:
            staged.write_text("new a")
        raise RuntimeError("the second file's plot failed")
    assert list(tmp_path.iterdir()) == []
    with StagedOutputs() as out:
        for path in (first, second):
            with out.write(path) as staged:
                staged.write_text(f"new {path.stem}")
        assert not first.exists()  # nothing is in place before the block ends
    assert first.read_text() == "new a" and second.read_text() == "new b"
    assert sorted(tmp_path.iterdir()) == [first, second]


def test_a_new_file_gets_the_mode_of_the_umask_and_a_link_stays_a_link(tmp_path):
    old_mask = os.umask(0o027)
    try:
        write_text(tmp_path / "new.txt", "x")
    finally:
        os.umask(old_mask)
    assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o640
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_a_folder_that_refuses_the_temporary_file_is_a_write_failure(tmp_path):
    with pytest.raises(WriteFailure, match=r"cannot write .*: No such file or directory"):
        write_text(tmp_path / "gone" / "out.json", "x")


# ---- streaming writers: the analysis node's MCAP and .rrd ------------------------------------------

STREAMS = """
import sys
import numpy as np
from rig_analysis.recording.mcap_writer import Ros2McapWriter
from rig_analysis.rerun_log import RerunLog
from rig_ros import interface

def error(line):
    print(line, file=sys.stderr)

mcap = Ros2McapWriter(sys.argv[1], flush_period_s=0.0, on_failure=error)
mcap.add_topic("/rig/attitude", interface.ATTITUDE.type_name)
rng = np.random.default_rng(1)
for i in range(2000):  # incompressible payloads: the file outgrows the limit
    mcap.write("/rig/attitude", rng.bytes(500), 10**9 + i * 10**7)
mcap.close()
rerun = RerunLog(sys.argv[2], recording_id="full-disk", manifest=False, on_failure=error)
rerun.mark_release(0.0)
for k in range(400):  # 0.5 s batches of 100 Hz samples, as the node feeds them
    t = k * 0.5 + np.arange(50) * 0.01
    rerun.log_attitude(t, np.column_stack([np.cos(t), np.sin(t), rng.random(len(t)), rng.random(len(t))]))
rerun.close()
print("ended")
"""
"""The analysis node's writers as it uses them (``on_failure``: its error log), past a file limit."""


def test_a_full_disk_ends_a_streamed_recording_with_one_error_line_each(tmp_path):
    """They stream, so they are written in place: the run goes on, each file reports its failure
    once and keeps what reached it (the MCAP readable up to its last whole chunk)."""
    from rig_analysis.recording.mcap_reader import read_recording

    mcap, rrd = tmp_path / "live.mcap", tmp_path / "live.rrd"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    result = subprocess.run([sys.executable, "-c", STREAMS, str(mcap), str(rrd)], env=env, preexec_fn=limit,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and result.stdout == "ended\n", result.stderr
    assert result.stderr.splitlines() == [
        f"cannot write {mcap}: {TOO_LARGE}; the recording ends here (the file holds what was written before)",
        f"cannot write {rrd}: {TOO_LARGE}; the recording ended where the write failed (the file holds what was "
        "written before)"], result.stderr
    recording = read_recording(mcap)
    assert not recording.complete and 0 < recording.count("/rig/attitude") < 2000
    assert mcap.stat().st_size <= 200_000 and rrd.stat().st_size <= 200_000


def test_a_streamed_recording_without_a_failure_handler_raises_one_write_failure():
    from rig_analysis.recording.mcap_writer import Ros2McapWriter

    with pytest.raises(WriteFailure, match="cannot write /dev/full: No space left on device"):
        writer = Ros2McapWriter("/dev/full", flush_period_s=0.0)
        writer.flush()
    writer.flush()  # the recording has ended: nothing more is written, nothing more raised
    writer.close()
    assert writer.closed


def test_a_full_stdout_is_one_error_line(tmp_path):
    """``spinrig presets > /dev/full``: the result cannot be written, exit 1, no traceback."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    with open("/dev/full", "w") as full:
        result = subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", "presets"], env=env, stdout=full,
                                stderr=subprocess.PIPE, text=True, timeout=60)
    assert result.returncode == 1
    assert result.stderr.splitlines() == ["spinrig presets: error: cannot write the output: No space left on device"]
