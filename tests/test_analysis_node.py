"""The analysis node live: a recording played into it over loopback DDS (issue 4).

The node must record what it receives as rosbag2 would, give the same fit as `spinrig replay`
on its own recording, finalize its files on SIGINT/SIGTERM and keep what it flushed on SIGKILL.
The tests wait for data: the player starts paused and is resumed once the node has logged that
its readers match a publisher on every played topic; the node's MCAP file then holds every
message played, byte for byte (it flushes about once a second while it records), before a
signal is sent. How long the node takes to stop and how much a SIGKILL loses are wall-clock
figures: bench/bench_analysis.py.
"""

import json
import os
import re
import signal
import subprocess
import sys

import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from std_srvs.srv import Trigger

from rig_analysis.recording.mcap_reader import read_recording
from rig_analysis.recording.records import RecordingError
from rig_analysis.replay import analyse_recording
from rig_analysis.ros.node import MATCHED_MARK
from rig_analysis.session import READY_MARK
from rig_ros import interface, wire
from rig_ros.process import FINALIZING_MARK
from rig_ros.wire import message_class
from rig_sim.presets import PRESETS

from recordings_factory import simulate_for_sensor, write_rig_recording
from ros_helpers import STOP_TIMEOUT_S, NodeProcess, RosProbe, call_until, module_command, wait_until

pytestmark = pytest.mark.slow
PLAY_RATE = 10.0
START_TIMEOUT_S = 120.0
"""Failure guard for the node to start, or to exit with a usage error [s] (seconds; generous under load)."""
PLAY_TIMEOUT_S = 300.0
"""Failure guard for ``spinrig play`` of the 90 s source [s] (9 s at rate 10)."""
ARRIVAL_TIMEOUT_S = 120.0
"""Failure guard for the played messages to reach the node's file, or for the node's readers to
match the player's publishers [s]."""
RESUME_ATTEMPT_S = 5.0
"""A ~/resume call unanswered this long [s] is sent again."""
DISK_POLL_S = 0.5
"""Period of the reads of the node's MCAP file while it records [s]."""
ATTITUDE = "/rig/attitude"


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    path = tmp_path_factory.mktemp("source") / "source.mcap"
    write_rig_recording(path, simulate_for_sensor(PRESETS["nominal"], 90.0))
    return path


_started: list[NodeProcess] = []
"""Analysis nodes and players started by the current test."""


@pytest.fixture(autouse=True)
def kill_leftover_nodes():
    """Kill the nodes a failed test left running: they would answer the next tests' discovery
    (another test's parameter client found a leftover /analysis_node)."""
    yield
    while _started:
        _started.pop().close()


def start_node(tmp_path, ros_env, name="live", sim_time=True):
    files = {k: tmp_path / f"{name}.{k}" for k in ("mcap", "rrd", "json")}
    node = NodeProcess(module_command("rig_analysis.ros.node", "-p", f"use_sim_time:={str(sim_time).lower()}",
                                      "-p", f"mcap_path:={files['mcap']}", "-p", f"rrd_path:={files['rrd']}",
                                      "-p", f"summary_path:={files['json']}"),
                       ros_env, tmp_path / f"{name}.log")
    _started.append(node)
    assert wait_until(lambda: READY_MARK in node.output() or not node.running(), START_TIMEOUT_S), node.output()
    assert READY_MARK in node.output(), "analysis node did not start:\n" + node.output()
    return node, files


def matched(node: NodeProcess) -> dict[str, int]:
    """The publishers the node's readers match on each topic, as it last logged them."""
    return {topic: int(count) for topic, count in re.findall(rf"{MATCHED_MARK} (\S+): (\d+)", node.output())}


def play(tmp_path, source, ros_env, node, rate=PLAY_RATE, wait=True):
    """``spinrig play --start-paused``, resumed once the node has logged that its readers match a
    publisher on every played topic and /clock, so that it gets every message from the first (a
    reader that matches a publisher late misses what was sent before)."""
    topics = {*read_recording(source).messages, interface.TIME_SOURCE_CLOCK.name}
    player = NodeProcess([sys.executable, "-m", "rig_analysis.cli.main", "play", str(source), "--rate", str(rate),
                          "--start-paused"], ros_env, tmp_path / f"play{len(_started)}.log")
    _started.append(player)
    assert wait_until(lambda: all(matched(node).get(t, 0) for t in topics), ARRIVAL_TIMEOUT_S), \
        f"the node matched {matched(node)}, not each of {sorted(topics)}:\n{node.output()}\n{player.output()}"
    with RosProbe("resumer") as probe:
        client = probe.node.create_client(Trigger, "/spinrig_play/resume",
                                          qos_profile=wire.qos_profile(interface.SERVICE_QOS))
        assert client.wait_for_service(timeout_sec=START_TIMEOUT_S), player.output()
        # "resumed" (refused while its writers have not matched), or "playing" after a lost reply
        reply = call_until(client, lambda reply: reply.success, ARRIVAL_TIMEOUT_S, RESUME_ATTEMPT_S,
                           given_up=lambda: not player.running())
        assert (reply is not None and reply.success) or not player.running(), f"{reply}\n{player.output()}"
    if wait:
        assert player.wait(PLAY_TIMEOUT_S).returncode == 0, player.output()
    return player


def stop(node: NodeProcess, sig=signal.SIGINT):
    """Signal the node and collect its exit code and output."""
    end = node.stop(sig)
    return end.returncode, end.output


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
    played, byte for byte; returns how many."""
    played = [m.data for m in read_recording(source).messages[ATTITUDE]]
    assert wait_until(lambda: played[-1] in attitude_on_disk(mcap)[-1:], ARRIVAL_TIMEOUT_S, period=DISK_POLL_S), \
        f"the node recorded {on_disk(mcap)} of the {len(played)} attitude messages played, not the last"
    assert attitude_on_disk(mcap) == played, "the node's recording is not what was played"
    return len(played)


def read_until(node: NodeProcess, mark: str) -> str:
    """The node's output once it holds ``mark``."""
    assert wait_until(lambda: mark in node.output() or not node.running(), STOP_TIMEOUT_S), node.output()
    assert mark in node.output(), node.output()
    return node.output()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_live_fit_equals_replay_of_its_recording(tmp_path, ros_env, source, sig):
    proc, files = start_node(tmp_path, ros_env, f"live{int(sig)}")
    play(tmp_path, source, ros_env, proc)
    received = wait_for_every_message(files["mcap"], source)
    code, out = stop(proc, sig)
    assert code == 0 and "Traceback" not in out, out
    live = json.loads(files["json"].read_text())
    recorded = read_recording(files["mcap"])
    assert recorded.complete  # finalized: summary and footer present
    assert recorded.count(ATTITUDE) == received
    replay = analyse_recording(files["mcap"])
    assert replay.fit.t_nut_s == live["fit"]["t_nut_s"]
    assert replay.fit.interval_s == tuple(live["fit"]["interval_s"])
    assert float(replay.recorded_fit["t_nut_s"]) == live["fit"]["t_nut_s"]


def test_recording_decodes_with_rosbags_and_rclpy(tmp_path, ros_env, source):
    proc, files = start_node(tmp_path, ros_env, "decode")
    play(tmp_path, source, ros_env, proc, rate=30.0)
    wait_for_every_message(files["mcap"], source)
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
    proc, files = start_node(tmp_path, ros_env, "killed", sim_time=False)
    player = play(tmp_path, source, ros_env, proc, rate=1.0, wait=False)
    assert wait_until(lambda: on_disk(files["mcap"]) > 200, ARRIVAL_TIMEOUT_S, period=DISK_POLL_S)
    flushed = on_disk(files["mcap"])
    os.kill(proc.process.pid, signal.SIGKILL)
    proc.process.wait()
    player.stop()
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
    """Ctrl-C twice: once it is shutting down the node ignores SIGINT and SIGTERM to its exit, so
    the second signal, sent once it has said it is finalizing, does not cut it short (the
    finalization takes milliseconds here, so the signal comes during it or in the ROS teardown and
    the interpreter's exit after it, where Python would have restored the default action)."""
    proc, files = start_node(tmp_path, ros_env, "twice")
    play(tmp_path, source, ros_env, proc, rate=30.0)
    wait_for_every_message(files["mcap"], source)
    proc.process.send_signal(signal.SIGINT)
    before = read_until(proc, FINALIZING_MARK)
    code, out = stop(proc)  # the second Ctrl-C, during the finalization
    assert code == 0 and "Traceback" not in before + out and "files finalized" in out
    assert read_recording(files["mcap"]).complete
    assert json.loads(files["json"].read_text())["fit"] is not None


def test_a_paused_player_refuses_to_resume_without_subscribers_and_stops_on_sigint(tmp_path, ros_env, source):
    """Nobody listens: ~/resume is refused, naming the topics without a subscriber, and the player
    stays paused (it publishes nothing) until Ctrl-C, after which it exits 0."""
    with NodeProcess([sys.executable, "-m", "rig_analysis.cli.main", "play", str(source), "--start-paused"],
                     ros_env, tmp_path / "play.log") as player, RosProbe("resumer") as probe:
        response = probe.call(Trigger, "/spinrig_play/resume")
        assert not response.success and "still paused: no subscriber on" in response.message
        assert set(response.message.split(" yet")[0].split("on ", 1)[1].split(", ")) == set(
            read_recording(source).messages)
        end = player.stop()
        assert end.returncode == 0 and "played 0 messages" in end.output, end.output
