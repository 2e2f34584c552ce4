"""Rig node benchmark: prints figures, asserts nothing (these machines are shared and noisy).

    python bench/bench_rig_node.py [--skip-sweep] [--skip-jitter] [--skip-main-run]

1. Sweep: the highest time_scale the node sustains with a 50 Hz sensor while a subscriber in
   another process receives every /rig/attitude message (truth topics on too), trying
   time_scale 10, 20, 40, ... until one fails. Sustained: no frame missing, stamps advancing at
   >= 97 % of time_scale, and the node's largest publish delay (its /diagnostics) under 100 ms.
2. Jitter in real time at 100 Hz: each /rig/attitude message's lateness at the subscriber
   (receive time - exposure - latency: transport and the subscriber's own delay included), the
   deviation of inter-arrival times from 10 ms, the node's own largest publish delay, and for
   scale the wake-up lateness of a bare Python sleeper running at the same time.
3. The tests' main run (tests/test_rig_node.py: time_scale 10, 50 Hz, latency 0.1 s), timed as a
   subscriber in the benchmark's process sees it (these figures were wall-clock assertions of the
   tests; the tests now assert what does not depend on the machine's load): DDS discovery (the
   first frame received), the /clock rate at the subscriber, each measurement's age [frames past
   exposure + latency] at its publication (source timestamp) and at its callback, the periods of a
   use_sim_time follower's 0.5 s timer, and how long the node takes to exit on SIGTERM.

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
"""Sensor rate of the sweep [Hz]: the tests' main run's rate, so the sweep says how far above it the node keeps up."""
SWEEP_SCALES = (10, 20, 40, 80, 160, 320, 640)
"""time_scale steps, doubling from the tests' 10 until the node falls behind (640 x 50 Hz = 32 kHz of frames)."""
SWEEP_SIM_S = 1200.0
"""Simulated seconds measured per sweep step at most (the nominal rig stops near 1550 s)."""
SWEEP_WINDOW_S = 6.0
"""Wall seconds measured per sweep step: a few hundred frames at the lowest scale, short enough for the whole sweep."""
JITTER_RATE_HZ = 100.0
"""Sensor rate of the real-time jitter run [Hz]: the nominal preset's rate."""
JITTER_WINDOW_S = 20.0
"""Wall seconds of the jitter run: 2000 frames, enough for a stable 99th percentile."""
WARM_UP_S = 1.0
"""Messages of the first second after the first one are not counted."""
LATENCY_S = 0.02
"""Sensor latency of the sweep and jitter runs [s]: 2 frames at 100 Hz, subtracted from each lateness."""
KEEP_PACE = 0.97
"""Sustained: stamps advance at least this fraction of time_scale x wall time (3 % for start-up and scheduling)."""
MAX_DELAY_MS = 100.0
"""Sustained: the node's largest publish delay (its /diagnostics) under this [ms], 5 frames at 50 Hz."""
DISCOVERY_TIMEOUT_S = 60.0
"""Failure guard for the first frame to arrive [s]: generous, it costs nothing when discovery works."""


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


MAIN_RUN = {"time_scale": 10.0, "sensor.rate_hz": 50.0, "sensor.latency_s": 0.1, "sensor.dropout_prob": 0.1,
            "spin_up_s": 2.0, "release_delay_s": 70.0, "run.duration_s": 20.0}
"""The tests' main run (tests/test_rig_node.py)."""
MAIN_RUN_END_S = 90.0
"""Its last frame [s, sim time]."""
TICK_S = 0.5
"""Period of the use_sim_time follower's timer [s, sim time] (the one the tests used to assert)."""


def main_run() -> None:
    """Section 3 (see the module docstring)."""
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # here: sections 1, 2 need no ROS here
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
    from ros_helpers import RECORD_DEPTH, RosProbe, wait_until

    scale, rate, latency = MAIN_RUN["time_scale"], MAIN_RUN["sensor.rate_hz"], MAIN_RUN["sensor.latency_s"]
    print(f"\n3. the tests' main run: time_scale {scale:g}, {rate:g} Hz, latency {latency:g} s")
    qos = QoSProfile(depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    got: dict[str, list[tuple[int, int, int, object]]] = {"attitude": [], "truth": [], "clock": []}
    """(callback time, DDS source timestamp, DDS receive timestamp [ns, system clock], message)."""

    def keep(name: str):
        return lambda msg, info: got[name].append((time.time_ns(), info["source_timestamp"],
                                                   info["received_timestamp"], msg))

    with RosProbe("bench_recorder") as probe, RosProbe("bench_follower", use_sim_time=True) as follower:
        ticks: list[float] = []
        follower.node.create_timer(TICK_S, lambda: ticks.append(follower.node.get_clock().now().nanoseconds * 1e-9))
        probe.node.create_subscription(PoseWithCovarianceStamped, "/rig/attitude", keep("attitude"), qos)
        probe.node.create_subscription(PoseStamped, "/rig/truth/attitude", keep("truth"), qos)
        probe.node.create_subscription(Clock, "/clock", keep("clock"), qos)
        args = [arg for key, value in MAIN_RUN.items() for arg in ("-p", f"{key}:={value}")]
        node = subprocess.Popen([sys.executable, "-m", "rig_sim.ros.node", "--ros-args", *args],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            last_ns = round(MAIN_RUN_END_S * 1e9)
            done = lambda: any(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == last_ns  # noqa: E731
                               for *_, m in got["truth"][-50:])
            wait_until(done, DISCOVERY_TIMEOUT_S + 60)
        finally:
            signalled = time.monotonic()
            node.send_signal(signal.SIGTERM)
            node.wait(60)
            exit_s = time.monotonic() - signalled
    stamp = lambda m: m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec  # noqa: E731
    clock = [(t, src, rcv, m.clock.sec + 1e-9 * m.clock.nanosec) for t, src, rcv, m in got["clock"]]
    if not clock or not got["truth"]:
        print("  (no data)")
        return
    first_sim = min(stamp(m) for *_, m in got["truth"])
    print(f"  node start -> first truth frame received: {first_sim:.2f} s of sim time "
          f"({first_sim / scale:.2f} s of the node's wall time; the tests need it before the release at "
          f"{MAIN_RUN['release_delay_s']:g} s)")
    rate_cb = (clock[-1][3] - clock[0][3]) / ((clock[-1][0] - clock[0][0]) * 1e-9)
    rate_src = (clock[-1][3] - clock[0][3]) / ((clock[-1][1] - clock[0][1]) * 1e-9)
    print(f"  /clock rate: {rate_cb:.3f} sim s per wall s at the callbacks, {rate_src:.3f} from source timestamps "
          f"(time_scale {scale:g})")
    wall_0_ns = min(src - sim * 1e9 / scale for _, src, _, sim in clock)
    frame = 1.0 / rate

    def ages(column: int) -> np.ndarray:
        """Measurement age past exposure + latency [frames], from a wall time column [ns]."""
        return np.array([(scale * (entry[column] - wall_0_ns) * 1e-9 - stamp(entry[3]) - latency) / frame
                         for entry in got["attitude"]])

    for label, column in (("at publication (source timestamp)", 1), ("at DDS reception", 2), ("at the callback", 0)):
        p0, p10, p50, top = np.percentile(ages(column), [0, 10, 50, 100])
        print(f"  measurement age {label:<36} [frames past latency]: min {p0:6.2f}  p10 {p10:6.2f}  "
              f"p50 {p50:6.2f}  max {top:7.2f}")
    kept = np.array(ticks[1:])  # (the first fires at the jump from 0 to the first /clock)
    periods = np.diff(kept)
    if periods.size:
        skipped = round((kept[-1] - kept[0]) / TICK_S) - periods.size
        print(f"  use_sim_time follower's {TICK_S:g} s timer: {kept.size} ticks, period median "
              f"{np.median(periods):.3f} s, mean {periods.mean():.3f} s, ticks skipped {skipped}")
    print(f"  exit after SIGTERM: {exit_s:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subscribe", type=float, metavar="WINDOW_S", help=argparse.SUPPRESS)
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-jitter", action="store_true")
    parser.add_argument("--skip-main-run", action="store_true")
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
    if not args.skip_main_run:
        main_run()


if __name__ == "__main__":
    main()
