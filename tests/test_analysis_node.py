"""The analysis node live: a recording played into it over loopback DDS (issue 4).

The node must record what it receives as rosbag2 would, give the same fit as `spinrig replay`
on its own recording, finalize its files on SIGINT/SIGTERM and keep what it flushed on SIGKILL.
The tests wait for data: the node's MCAP file holds the last message played and every one before
it from the first it received (it flushes about once a second while it records) before a signal
is sent. How long the node takes to stop and how much a SIGKILL loses are wall-clock figures:
bench/bench_analysis.py.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader

from rig_analysis.recording.mcap import RecordingError, read_recording
from rig_analysis.replay import analyze_recording
from rig_analysis.session import READY_MARK
from rig_sim.presets import PRESETS
from rig_sim.ros.lifecycle import FINALIZING_MARK
from rig_sim.ros.wire import message_class

from recordings_factory import simulate_for_sensor, write_rig_recording
from ros_helpers import STOP_TIMEOUT_S, wait_until

pytestmark = pytest.mark.slow
PLAY_RATE = 10.0
START_TIMEOUT_S = 120.0
"""Failure guard for the node to start, or to exit with a usage error [s] (seconds; generous under load)."""
PLAY_TIMEOUT_S = 300.0
"""Failure guard for ``spinrig play`` of the 90 s source [s] (9 s at rate 10)."""
ARRIVAL_TIMEOUT_S = 120.0
"""Failure guard for the played messages to reach the node's file [s]."""
DISK_POLL_S = 0.5
"""Period of the reads of the node's MCAP file while it records [s]."""
ATTITUDE = "/rig/attitude"


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    path = tmp_path_factory.mktemp("source") / "source.mcap"
    write_rig_recording(path, simulate_for_sensor(PRESETS["nominal"], 90.0))
    return path


_started: list[subprocess.Popen] = []
"""Analysis nodes started by the current test."""


@pytest.fixture(autouse=True)
def kill_leftover_nodes():
    """Kill the nodes a failed test left running: they would answer the next tests' discovery
    (another test's parameter client found a leftover /analysis_node)."""
    yield
    while _started:
        proc = _started.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def start_node(tmp_path, ros_env, name="live", sim_time=True):
    files = {k: tmp_path / f"{name}.{k}" for k in ("mcap", "rrd", "json")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig_analysis.ros.node", "--ros-args", "-p", f"use_sim_time:={str(sim_time).lower()}",
         "-p", f"mcap_path:={files['mcap']}", "-p", f"rrd_path:={files['rrd']}",
         "-p", f"summary_path:={files['json']}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    _started.append(proc)
    lines = []
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if READY_MARK in line:
            return proc, files, lines
    proc.kill()
    raise AssertionError("analysis node did not start:\n" + "".join(lines))


def play(source, ros_env, rate=PLAY_RATE, wait=True):
    command = [sys.executable, "-m", "rig_analysis.cli.main", "play", str(source), "--rate", str(rate)]
    if wait:
        subprocess.run(command, env=ros_env, check=True, timeout=PLAY_TIMEOUT_S, capture_output=True)
        return None
    return subprocess.Popen(command, env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(proc, sig=signal.SIGINT):
    """Signal the node and collect its exit code and output."""
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=STOP_TIMEOUT_S)
    return proc.returncode, out


def attitude_on_disk(mcap) -> list[bytes]:
    """The attitude messages (CDR bytes) in the node's MCAP file so far (flushed while it records)."""
    try:
        return [m.data for m in read_recording(mcap, topics=[ATTITUDE]).messages.get(ATTITUDE, [])]
    except RecordingError:  # not even the channels are flushed yet
        return []


def on_disk(mcap) -> int:
    return len(attitude_on_disk(mcap))


def wait_for_every_message(mcap, source) -> int:
    """Until the node's file holds the last attitude message played, then that it holds every one
    from its first on, byte for byte; returns how many it holds.

    The node's reader may match the player's writer after the first messages went out (volatile
    topics, as with ``ros2 bag play``; under load that took 0.1-0.2 s of wall time), and those
    it does not get; every later one it must."""
    played = [m.data for m in read_recording(source).messages[ATTITUDE]]
    assert wait_until(lambda: played[-1] in attitude_on_disk(mcap)[-1:], ARRIVAL_TIMEOUT_S, period=DISK_POLL_S), \
        f"the node recorded {on_disk(mcap)} of the {len(played)} attitude messages played, not the last"
    recorded = attitude_on_disk(mcap)
    assert recorded == played[len(played) - len(recorded):], "the node's recording is not the tail of what was played"
    return len(recorded)


def read_until(proc: subprocess.Popen, mark: str) -> str:
    """The node's output up to and including the first line holding ``mark`` (its stdout is a pipe)."""
    lines = []
    deadline = time.monotonic() + STOP_TIMEOUT_S
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if mark in line or not line:
            break
    assert mark in "".join(lines), "".join(lines)
    return "".join(lines)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_live_fit_equals_replay_of_its_recording(tmp_path, ros_env, source, sig):
    proc, files, _ = start_node(tmp_path, ros_env, f"live{int(sig)}")
    play(source, ros_env)
    received = wait_for_every_message(files["mcap"], source)
    code, out = stop(proc, sig)
    assert code == 0 and "Traceback" not in out, out
    live = json.loads(files["json"].read_text())
    recorded = read_recording(files["mcap"])
    assert recorded.complete  # finalized: summary and footer present
    assert recorded.count(ATTITUDE) == received
    replay = analyze_recording(files["mcap"])
    assert replay.fit.t_nut_s == live["fit"]["t_nut_s"]
    assert replay.fit.interval_s == tuple(live["fit"]["interval_s"])
    assert float(replay.recorded_fit["t_nut_s"]) == live["fit"]["t_nut_s"]


def test_recording_decodes_with_rosbags_and_rclpy(tmp_path, ros_env, source):
    proc, files, _ = start_node(tmp_path, ros_env, "decode")
    play(source, ros_env, rate=30.0)
    assert stop(proc)[0] == 0
    with AnyReader([files["mcap"]]) as reader:
        topics = {c.topic for c in reader.connections}
        count = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
    assert {"/rig/attitude", "/rig/truth/state", "/rig/config", "/diagnostics", "/clock",
            "/analysis/nutation", "/analysis/tnut"} <= topics
    recording = read_recording(files["mcap"])
    assert count == sum(len(v) for v in recording.messages.values())
    for topic, messages in recording.messages.items():
        for m in messages[:50]:
            deserialize_message(m.data, message_class(recording.topic_types[topic]))


def test_sigkill_keeps_every_flushed_message(tmp_path, ros_env, source):
    """On SIGKILL the file keeps every message flushed before the kill: seen on disk while the node
    ran (it flushes about once a second; how much a kill loses in wall time: bench/bench_analysis.py)."""
    proc, files, _ = start_node(tmp_path, ros_env, "killed", sim_time=False)
    player = play(source, ros_env, rate=1.0, wait=False)
    assert wait_until(lambda: on_disk(files["mcap"]) > 200, ARRIVAL_TIMEOUT_S, period=DISK_POLL_S)
    flushed = on_disk(files["mcap"])
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    player.send_signal(signal.SIGINT)
    player.wait(timeout=STOP_TIMEOUT_S)
    recording = read_recording(files["mcap"])
    assert not recording.complete
    assert recording.count(ATTITUDE) >= flushed > 200


@pytest.mark.parametrize("value, message", [("100.0", "window_s = 100 s must be <= 60 s"),
                                            ("1", "window_s = 1 s must be >= 2 s"),
                                            ("abc", "window_s = 'abc' must be a number")])
def test_bad_parameter_exits_2(ros_env, value, message):
    proc = subprocess.run([sys.executable, "-m", "rig_analysis.ros.node", "--ros-args", "-p", f"window_s:={value}"],
                          env=ros_env, capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if "ERROR" in line and "[analysis_node]" in line]
    assert len(errors) == 1 and message in errors[0] and "Traceback" not in proc.stderr, proc.stderr


def test_double_sigint_still_finalizes(tmp_path, ros_env, source):
    """Ctrl-C twice: once it is shutting down the node ignores SIGINT and SIGTERM, so the second
    signal, sent during the finalization, does not cut it short."""
    proc, files, _ = start_node(tmp_path, ros_env, "twice")
    play(source, ros_env, rate=30.0)
    wait_for_every_message(files["mcap"], source)
    proc.send_signal(signal.SIGINT)
    before = read_until(proc, FINALIZING_MARK)
    code, out = stop(proc)  # the second Ctrl-C, during the finalization
    assert code == 0 and "Traceback" not in before + out and "files finalized" in out
    assert read_recording(files["mcap"]).complete
    assert json.loads(files["json"].read_text())["fit"] is not None
