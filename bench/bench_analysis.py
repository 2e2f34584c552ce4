"""Analysis benchmark: prints figures, asserts nothing (these machines are shared and noisy).

    python bench/bench_analysis.py [--skip-node]

1. Replay + fit of a 15-minute, 100 Hz recording of the nominal rig (made offline from the
   simulation and the sensor model, as the rig node would publish it).
2. The analysis node's sustained input rate: a recording's /rig/attitude played into the node
   over loopback DDS at increasing speed; the highest rate at which the node's own recording
   holds every message sent.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rig_analysis.recording.mcap import read_recording
from rig_analysis.replay import analyze_recording
from rig_analysis.session import READY_MARK
from rig_sim.presets import PRESETS
from rig_sim.ros.dds import configure_dds

from recordings_factory import simulate_for_sensor, write_rig_recording

REPLAY_S = 900.0
NODE_SOURCE_S = 60.0
RATES = (10.0, 20.0, 40.0, 80.0, 160.0)
"""Playback speed factors: x 100 attitude messages per second."""


def bench_replay(folder: Path) -> None:
    path = folder / "15min.mcap"
    start = time.perf_counter()
    result = simulate_for_sensor(PRESETS["nominal"], REPLAY_S)
    count = write_rig_recording(path, result, truth=False)
    print(f"made a {REPLAY_S / 60:.0f}-minute recording ({count} attitude messages, "
          f"{path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s")
    analyze_recording(path)  # warm-up (imports, Numba cache)
    start = time.perf_counter()
    replay = analyze_recording(path)
    wall = time.perf_counter() - start
    print(f"replay + fit: {wall:.2f} s wall ({count / wall:.0f} msg/s); T_nut = {replay.fit.t_nut_s:.1f} s "
          f"({replay.fit.verdict})")


def node_rate(folder: Path, source: Path, sent: int, rate: float, env: dict[str, str]) -> int:
    out = folder / f"node-{rate:g}.mcap"
    node = subprocess.Popen([sys.executable, "-m", "rig_analysis.ros.node", "--ros-args", "-p", f"mcap_path:={out}"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    while READY_MARK not in node.stdout.readline():
        pass
    subprocess.run([sys.executable, "-m", "rig_analysis.cli.main", "play", str(source), "--rate", str(rate),
                    "--topic", "/rig/attitude"], env=env, check=True, capture_output=True)
    time.sleep(1.0)
    node.send_signal(signal.SIGINT)
    node.communicate(timeout=30)
    return read_recording(out).count("/rig/attitude")


def bench_node(folder: Path) -> None:
    env = configure_dds(dict(os.environ))
    source = folder / "node-source.mcap"
    sent = write_rig_recording(source, simulate_for_sensor(PRESETS["nominal"], NODE_SOURCE_S), truth=False)
    best = 0.0
    for rate in RATES:
        received = node_rate(folder, source, sent, rate, env)
        print(f"analysis node at {100 * rate:.0f} attitude msg/s: received {received} of {sent}")
        if received < sent:
            break
        best = 100 * rate
    print(f"highest input rate without drops (it and every lower rate tried): {best:.0f} msg/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skip-node", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="spinrig-bench-") as tmp:
        folder = Path(tmp)
        bench_replay(folder)
        if not args.skip_node:
            bench_node(folder)


if __name__ == "__main__":
    main()
