"""The analysis node live: a recording played into it over loopback DDS (issue 4).

The node must record what it receives as rosbag2 would, give the same fit as `spinrig replay`
on its own recording, finalize its files on SIGINT/SIGTERM and lose at most ~1 s on SIGKILL.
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

from rig_analysis.recording.mcap import read_recording
from rig_analysis.replay import analyze_recording
from rig_analysis.session import READY_MARK
from rig_sim.presets import PRESETS
from rig_sim.ros.wire import message_class

from recordings_factory import simulate_for_sensor, write_rig_recording

pytestmark = pytest.mark.slow
PLAY_RATE = 10.0


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    path = tmp_path_factory.mktemp("source") / "source.mcap"
    write_rig_recording(path, simulate_for_sensor(PRESETS["nominal"], 90.0))
    return path


def start_node(tmp_path, ros_env, name="live", sim_time=True):
    files = {k: tmp_path / f"{name}.{k}" for k in ("mcap", "rrd", "json")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig_analysis.ros.node", "--ros-args", "-p", f"use_sim_time:={str(sim_time).lower()}",
         "-p", f"mcap_path:={files['mcap']}", "-p", f"rrd_path:={files['rrd']}",
         "-p", f"summary_path:={files['json']}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    deadline = time.monotonic() + 60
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
        subprocess.run(command, env=ros_env, check=True, timeout=120, capture_output=True)
        return None
    return subprocess.Popen(command, env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(proc, sig=signal.SIGINT, timeout=5.0):
    sent = time.monotonic()
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=timeout + 5)
    return proc.returncode, time.monotonic() - sent, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_live_fit_equals_replay_of_its_recording(tmp_path, ros_env, source, sig):
    proc, files, _ = start_node(tmp_path, ros_env, f"live{int(sig)}")
    play(source, ros_env)
    time.sleep(1.0)
    code, seconds, out = stop(proc, sig)
    assert code == 0 and seconds < 5.0 and "Traceback" not in out, out
    live = json.loads(files["json"].read_text())
    recorded = read_recording(files["mcap"])
    assert recorded.complete  # finalized: summary and footer present
    assert recorded.count("/rig/attitude") == read_recording(source).count("/rig/attitude")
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


def test_sigkill_keeps_all_but_the_last_second(tmp_path, ros_env, source):
    """On the node's own (wall) clock: the last message recovered was received <= ~1 s before the kill."""
    proc, files, _ = start_node(tmp_path, ros_env, "killed", sim_time=False)
    player = play(source, ros_env, rate=1.0, wait=False)
    time.sleep(8.0)
    os.kill(proc.pid, signal.SIGKILL)
    killed_ns = time.time_ns()
    proc.wait()
    player.send_signal(signal.SIGINT)
    player.wait(timeout=10)
    recording = read_recording(files["mcap"])
    assert not recording.complete
    assert recording.count("/rig/attitude") > 200
    last_ns = max(m.log_time_ns for m in recording.messages["/rig/attitude"])
    assert (killed_ns - last_ns) * 1e-9 <= 1.2


@pytest.mark.parametrize("value, message", [("100.0", "window_s = 100 s must be <= 60 s"),
                                            ("1", "window_s = 1 s must be >= 2 s"),
                                            ("abc", "window_s = 'abc' must be a number")])
def test_bad_parameter_exits_2(ros_env, value, message):
    proc = subprocess.run([sys.executable, "-m", "rig_analysis.ros.node", "--ros-args", "-p", f"window_s:={value}"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if "ERROR" in line and "[analysis_node]" in line]
    assert len(errors) == 1 and message in errors[0] and "Traceback" not in proc.stderr, proc.stderr


def test_double_sigint_still_finalizes(tmp_path, ros_env, source):
    """Ctrl-C twice: the second signal arrives during finalization and must not cut it short."""
    proc, files, _ = start_node(tmp_path, ros_env, "twice")
    play(source, ros_env, rate=30.0)
    time.sleep(1.0)  # let the node take what DDS still holds for it
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    code, _, out = stop(proc)
    assert code == 0 and "Traceback" not in out
    assert read_recording(files["mcap"]).complete
    assert json.loads(files["json"].read_text())["fit"] is not None
