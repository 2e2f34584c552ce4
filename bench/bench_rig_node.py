"""Rig node benchmark: prints figures, asserts nothing (these machines are shared and noisy).

    python bench/bench_rig_node.py [--skip-sweep] [--skip-jitter]

1. Sweep: the highest time_scale the node sustains with a 50 Hz sensor while a subscriber in
   another process receives every /rig/attitude message (truth topics on too), trying
   time_scale 10, 20, 40, ... until one fails. Sustained: no frame missing, stamps advancing at
   >= 97 % of time_scale, and the node's largest publish delay (its /diagnostics) under 100 ms.
2. Jitter in real time at 100 Hz: each /rig/attitude message's lateness at the subscriber
   (receive time - exposure - latency: transport and the subscriber's own delay included), the
   deviation of inter-arrival times from 10 ms, the node's own largest publish delay, and for
   scale the wake-up lateness of a bare Python sleeper running at the same time.

DDS stays on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST is forced, and a ROS domain
and log directory of this run's own are used unless ROS_DOMAIN_ID / ROS_LOG_DIR are set.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench-rig-node-"))

import numpy as np

SWEEP_RATE_HZ = 50.0
SWEEP_SCALES = (10, 20, 40, 80, 160, 320, 640)
SWEEP_SIM_S = 1200.0
"""Simulated seconds measured per sweep step at most (the nominal rig stops near 1550 s)."""
SWEEP_WINDOW_S = 6.0
JITTER_RATE_HZ = 100.0
JITTER_WINDOW_S = 20.0
WARM_UP_S = 1.0
"""Messages of the first second after the first one are not counted."""
LATENCY_S = 0.02
KEEP_PACE = 0.97
MAX_DELAY_MS = 100.0
DISCOVERY_TIMEOUT_S = 60.0


def subscribe(window_s: float) -> None:
    """Subscriber process: record /rig/attitude and the node's publish delays, print JSON."""
    import gc

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = Node("bench_subscriber")
    received: list[tuple[float, int]] = []
    delays: list[float] = []

    def on_attitude(msg: PoseWithCovarianceStamped) -> None:
        received.append((time.time(), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == "rig_sim: rig" and received and time.time() > received[0][0] + WARM_UP_S:
                delays.append(float(values["publish_delay_max_ms"]))

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(PoseWithCovarianceStamped, "/rig/attitude", on_attitude, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    gc.freeze()
    deadline = time.time() + DISCOVERY_TIMEOUT_S
    while time.time() < deadline and (not received or time.time() < received[0][0] + WARM_UP_S + window_s):
        executor.spin_once(timeout_sec=0.05)
    start = received[0][0] + WARM_UP_S if received else 0.0
    kept = [(t, s) for t, s in received if t >= start]
    print(json.dumps({"recv": [t for t, _ in kept], "stamp_ns": [s for _, s in kept], "delay_ms": delays}))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def run_pair(node_args: list[str], window_s: float) -> dict:
    """Start a subscriber, then the node; wait for the subscriber's result; stop the node."""
    subscriber = subprocess.Popen([sys.executable, __file__, "--subscribe", str(window_s)], stdout=subprocess.PIPE,
                                  text=True)
    time.sleep(1.0)
    node = subprocess.Popen([sys.executable, "-m", "rig_sim.ros.node", "--ros-args", *node_args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out, _ = subscriber.communicate(timeout=DISCOVERY_TIMEOUT_S + window_s + 30)
    finally:
        node.send_signal(signal.SIGINT)
        node.wait(10)
    return json.loads(out)


def rig_args(time_scale: float, rate_hz: float) -> list[str]:
    values = {"time_scale": time_scale, "sensor.rate_hz": rate_hz, "sensor.dropout_prob": 0.0,
              "sensor.latency_s": LATENCY_S, "spin_up_s": 1.0, "release_delay_s": 1.0}
    return [arg for key, value in values.items() for arg in ("-p", f"{key}:={value}")]


def sweep() -> None:
    print(f"1. time_scale sweep, {SWEEP_RATE_HZ:g} Hz sensor, truth topics on, subscriber in another process")
    print(f"{'time_scale':>10}{'messages':>10}{'missing':>9}{'pace':>8}{'max delay':>11}  sustained")
    best = None
    for scale in SWEEP_SCALES:
        r = run_pair(rig_args(scale, SWEEP_RATE_HZ), min(SWEEP_WINDOW_S, SWEEP_SIM_S / scale))
        stamps = np.unique(r["stamp_ns"])
        if stamps.size < 2:
            print(f"{scale:>10}{stamps.size:>10}  (no data)")
            break
        period_ns = 1e9 / SWEEP_RATE_HZ
        missing = round((stamps[-1] - stamps[0]) / period_ns) + 1 - stamps.size
        pace = (stamps[-1] - stamps[0]) * 1e-9 / (r["recv"][-1] - r["recv"][0]) / scale
        delay = max(r["delay_ms"], default=float("nan"))
        ok = missing == 0 and pace >= KEEP_PACE and delay < MAX_DELAY_MS
        print(f"{scale:>10}{stamps.size:>10}{missing:>9}{pace:>8.3f}{delay:>9.1f}ms  {'yes' if ok else 'no'}")
        if not ok:
            break
        best = scale
    print(f"highest sustained time_scale at {SWEEP_RATE_HZ:g} Hz: {best}")


def sleeper_lateness(period_s: float, stop: threading.Event, out: list[float]) -> None:
    """A bare Python thread waking every period_s: its lateness [s] (the machine's noise floor)."""
    wake = threading.Condition()
    due = time.monotonic() + period_s
    with wake:
        while not stop.is_set():
            now = time.monotonic()
            if now < due:
                wake.wait(due - now)
                continue
            out.append(now - due)
            due += period_s


def jitter() -> None:
    print(f"\n2. real time (time_scale 1), {JITTER_RATE_HZ:g} Hz sensor, {JITTER_WINDOW_S:g} s measured")
    floor: list[float] = []
    stop = threading.Event()
    thread = threading.Thread(target=sleeper_lateness, args=(1.0 / JITTER_RATE_HZ, stop, floor), daemon=True)
    thread.start()
    r = run_pair(rig_args(1, JITTER_RATE_HZ), JITTER_WINDOW_S)
    stop.set()
    thread.join()
    recv, stamps = np.array(r["recv"]), np.array(r["stamp_ns"]) * 1e-9
    lateness_ms = (recv - stamps - LATENCY_S) * 1e3
    deviation_ms = np.abs(np.diff(recv) - 1.0 / JITTER_RATE_HZ) * 1e3
    delays = np.array(r["delay_ms"])

    def line(label: str, x: np.ndarray) -> str:
        p50, p99, top = np.percentile(x, [50, 99, 100])
        return f"  {label:<46} p50 {p50:7.3f} ms   p99 {p99:7.3f} ms   max {top:7.3f} ms"

    print(f"  {len(recv)} messages")
    print(line("lateness at the subscriber", lateness_ms))
    print(line("jitter: |lateness - its median|", np.abs(lateness_ms - np.median(lateness_ms))))
    print(line("inter-arrival deviation from the period", deviation_ms))
    if delays.size:
        print(line("node's largest publish delay per second", delays))
    print(line("bare Python sleeper at the same rate", np.array(floor[100:]) * 1e3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subscribe", type=float, metavar="WINDOW_S", help=argparse.SUPPRESS)
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-jitter", action="store_true")
    args = parser.parse_args()
    if args.subscribe is not None:
        subscribe(args.subscribe)
        return
    domain = os.environ["ROS_DOMAIN_ID"]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, ROS_DOMAIN_ID {domain}")
    if not args.skip_sweep:
        sweep()
    if not args.skip_jitter:
        jitter()


if __name__ == "__main__":
    main()
