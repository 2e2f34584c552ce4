"""Soak of a rig asked to run faster than the machine can: RSS over time and the time scale the rig
achieved (issue 21, item 3); prints figures, asserts nothing.

    python bench/bench_rig_backlog.py [--preset water] [--time-scale 20] [--minutes 3] [--sample-s 10]
                                      [--no-analysis] [--burner N]

The docs' example, ``preset:=water time_scale:=20``, with the analysis node recording it on sim
time as pipeline.launch starts it, both in the namespace ``/backlog`` (their clock is
``/backlog/clock``; ``/diagnostics`` remapped under it too, so the bench shares a ROS domain with
tests without a topic in common). ``--burner N``: N busy processes beside it for the whole run
(the issue's load). Every ``--sample-s`` it prints the wall time, each node's VmRSS [MiB], and
from the rig's /diagnostics of that interval: the sim time, ``time_scale_achieved`` (the lowest
and the last), ``publish_delay_max_ms`` (the largest), and how many reports and clock messages
arrived. A rig that keeps its backlog bounded has a flat RSS and its reports keep coming; one that
cannot keep up reports an achieved scale below the one asked for.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", os.environ.get("SPINRIG_DOMAIN_ID") or str(os.getpid() % 100 + 1))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench-backlog-ros-log-"))

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from rig_ros.interface import RIG_STATUS_NAME

NAMESPACE = "/backlog"
REMAPS = ["-r", f"__ns:={NAMESPACE}", "-r", "/clock:=clock", "-r", f"/diagnostics:={NAMESPACE}/diagnostics"]
STOP_TIMEOUT_S = 60.0


def rss_mb(pid: int) -> float:
    """Resident set size of a process [MiB] (VmRSS); NaN once it has gone."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except FileNotFoundError:
        pass
    return float("nan")


class Probe:
    """Counts the rig's clock messages and keeps its reports, on a context of its own."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("backlog_probe", context=self.context)
        self.lock = threading.Lock()
        self.reports: list[dict[str, str]] = []
        self.clocks = 0
        self.node.create_subscription(DiagnosticArray, f"{NAMESPACE}/diagnostics", self._on_report, 100)
        self.node.create_subscription(Clock, f"{NAMESPACE}/clock", self._on_clock,
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def _on_report(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.reports += [{kv.key: kv.value for kv in s.values} for s in msg.status if s.name == RIG_STATUS_NAME]

    def _on_clock(self, _msg: Clock) -> None:
        with self.lock:
            self.clocks += 1

    def take(self) -> tuple[list[dict[str, str]], int]:
        with self.lock:
            taken = self.reports, self.clocks
            self.reports, self.clocks = [], 0
        return taken

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def burn() -> None:
    while True:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="water")
    parser.add_argument("--time-scale", type=float, default=20.0)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--sample-s", type=float, default=10.0)
    parser.add_argument("--no-analysis", action="store_true", help="the rig alone")
    parser.add_argument("--burner", type=int, default=0, help="busy processes beside the nodes")
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench-backlog-"))
    rig_cmd = [sys.executable, "-m", "rig_sim.ros", "--ros-args", *REMAPS, "-p", f"preset:={args.preset}",
               "-p", f"time_scale:={args.time_scale!r}"]
    analysis_cmd = [sys.executable, "-m", "rig_analysis.ros", "--ros-args", *REMAPS, "-p", "use_sim_time:=true",
                    "-p", f"mcap_path:={out / 'backlog.mcap'}", "-p", f"summary_path:={out / 'summary.json'}"]
    burners = [multiprocessing.Process(target=burn, daemon=True) for _ in range(args.burner)]
    for burner in burners:
        burner.start()
    probe = Probe()
    nodes = {}
    if not args.no_analysis:
        nodes["analysis"] = subprocess.Popen(analysis_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nodes["rig"] = subprocess.Popen(rig_cmd, stderr=subprocess.PIPE, text=True, stdout=subprocess.DEVNULL)
    warnings: list[str] = []
    threading.Thread(target=lambda: warnings.extend(line.strip() for line in nodes["rig"].stderr
                                                    if "WARN" in line or "ERROR" in line), daemon=True).start()
    print(f"{args.preset} at time_scale {args.time_scale:g}, {args.burner} burners, {os.cpu_count()} CPUs; "
          f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}")
    print(" wall_s  rig_MiB  analysis_MiB   sim_s  achieved(min/last)  delay_max_ms  reports  clocks")
    start = time.monotonic()
    try:
        while time.monotonic() - start < 60.0 * args.minutes:
            time.sleep(args.sample_s)
            reports, clocks = probe.take()
            achieved = [float(r["time_scale_achieved"]) for r in reports if "time_scale_achieved" in r]
            delays = [float(r["publish_delay_max_ms"]) for r in reports]
            sim = reports[-1]["sim_time_s"] if reports else "-"
            scale = f"{min(achieved):.3g}/{achieved[-1]:.3g}" if achieved else "-"
            print(f"{time.monotonic() - start:7.1f}  {rss_mb(nodes['rig'].pid):7.0f}  "
                  f"{rss_mb(nodes['analysis'].pid) if 'analysis' in nodes else float('nan'):12.0f}  {sim:>7}  "
                  f"{scale:>18}  {max(delays, default=float('nan')):12.1f}  {len(reports):7d}  {clocks:6d}",
                  flush=True)
    finally:
        stop_start = time.monotonic()
        for node in nodes.values():
            node.send_signal(signal.SIGINT)
        for name, node in nodes.items():
            try:
                node.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait()
            print(f"{name} node: exit {node.returncode}, {time.monotonic() - stop_start:.1f} s after SIGINT")
        probe.close()
        for burner in burners:
            burner.terminate()
    print("rig warnings:", *warnings or ["none"], sep="\n  ")


if __name__ == "__main__":
    main()
