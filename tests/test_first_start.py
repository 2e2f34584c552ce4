"""No first-start stall (issue 12): the rig node publishes its spin-up before Numba has compiled
anything, with the kernels' Python source giving the same numbers bit for bit; a release waits
for the compiled kernels; the install step fills Numba's cache. Event orders, not durations
(bench/bench_first_start.py measures the times)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from scipy.signal import lfilter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rig_sim.emulator.phases import FrameBatch, Kernels, Phase, RigRun, RigSetup, Timing
from rig_sim.emulator.sensor import Measurements, first_order_filter
from rig_sim.presets import PRESETS
from rig_sim.simulation import series_from_states

from ros_helpers import NodeProcess, RosProbe, module_command, stamp_s, wait_until

NOMINAL_50HZ = PRESETS["nominal"].replace({"sensor.rate_hz": 50.0})
COLD_START_TIMEOUT_S = 300.0
"""Deadline for the release of a node compiling its kernels on this loaded machine (~10 s alone)."""
KERNEL_FREE = """
import json, sys
import numpy as np
from rig_sim.emulator.phases import KERNELS, Kernels, RigRun, RigSetup, Timing
from rig_sim.presets import PRESETS
for name in ("nominal", "space"):
    timing = Timing(spin_up_s=1.0, release_delay_s=2.0)
    run = RigRun(RigSetup.build(PRESETS[name]), timing, kernels=Kernels(ready=False))
    for _ in range(4):
        run.produce()
print(json.dumps({"signatures": [len(kernel.signatures) for kernel in KERNELS],
                  "scipy.signal": "scipy.signal" in sys.modules, "phase": run.schedule[-1].phase.value}))
"""
"""A process that builds two rigs and produces 4 s of spin-up frames with no compiled kernel ready."""
LOADED = """
import json
from rig_sim.emulator.phases import KERNELS, load_kernels
from rig_sim.presets import PRESETS
from rig_sim.simulation import simulate
compiled = load_kernels().compiled
for method in ("lsoda", "dop853"):
    simulate(PRESETS["space"].replace({"run.duration_s": 2.0, "solver.method": method}))
print(json.dumps({"compiled": compiled, "misses": sum(sum(k.stats.cache_misses.values()) for k in KERNELS)}))
"""
"""A process that loads the kernels, then simulates with both solvers: what it had to compile."""


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def assert_same_frames(a: FrameBatch, b: FrameBatch) -> None:
    for f in fields(FrameBatch):
        if f.name != "measurements":
            assert same_bits(getattr(a, f.name), getattr(b, f.name)), f.name
    for f in fields(Measurements):
        assert same_bits(getattr(a.measurements, f.name), getattr(b.measurements, f.name)), f.name


def frames(run: RigRun, until_s: float) -> FrameBatch:
    batches = []
    while run.next_frame_s <= until_s:
        batches.append(run.produce())
    return FrameBatch.concat(batches)


# ---- the kernels' Python source: the same numbers --------------------------------------------


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_spin_up_frames_without_compiled_kernels_are_bit_identical(preset):
    setup = RigSetup.build(PRESETS[preset])
    timing = Timing(spin_up_s=2.0, release_delay_s=-1.0)
    plain = frames(RigRun(setup, timing, kernels=Kernels(ready=False)), 4.0)
    compiled = frames(RigRun(setup, timing), 4.0)
    assert len(plain) == 499 and [s.phase for s in RigRun(setup, timing).schedule] == [Phase.SPIN_UP]
    assert_same_frames(plain, compiled)


@pytest.mark.parametrize("preset", ["nominal", "space"])
def test_series_from_the_kernels_python_source_equal_the_compiled_ones(preset):
    """Arbitrary states (liquids moving, attitudes anywhere), not only a rigid spin-up."""
    setup = RigSetup.build(PRESETS[preset])
    states = np.random.default_rng(12).normal(size=(300, setup.model.state.size))
    plain = series_from_states(setup.model, states, compiled=False)
    compiled = series_from_states(setup.model, states)
    assert plain.keys() == compiled.keys()
    for key in plain:
        assert same_bits(plain[key], compiled[key]), key


def test_the_drift_filter_is_lfilter_bit_for_bit():
    rng = np.random.default_rng(3)
    for decay in (0.0, 0.5, math.exp(-1.0 / (100.0 * 60.0)), 1.0 - 1e-12):
        for scale in (0.0, 1e-3):
            x = rng.standard_normal((1024, 3)) * scale
            z0 = decay * rng.standard_normal(3)
            expected, _ = lfilter([1.0], [1.0, -decay], x, axis=0, zi=z0[None, :])
            assert same_bits(first_order_filter(x, decay, z0), expected), (decay, scale)


def test_building_and_spinning_up_compiles_nothing_and_imports_no_scipy_signal(tmp_path, ros_env):
    cache = tmp_path / "numba"
    done = subprocess.run([sys.executable, "-c", KERNEL_FREE], env=dict(ros_env, NUMBA_CACHE_DIR=str(cache)),
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout) == {"signatures": [0, 0, 0], "scipy.signal": False, "phase": "spin_up"}
    assert not cache.exists() or not any(cache.rglob("*.nb*"))


def test_rig_node_help_compiles_nothing(tmp_path, ros_env):
    cache = tmp_path / "numba"
    done = subprocess.run([sys.executable, "-m", "rig_sim.ros.node", "--help"],
                          env=dict(ros_env, NUMBA_CACHE_DIR=str(cache)), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "release_delay_s" in done.stdout, done.stdout + done.stderr
    assert not cache.exists() or not any(cache.rglob("*.nb*"))


# ---- a release waits for the compiled kernels -------------------------------------------------


def test_a_release_waits_for_the_kernels_then_equals_an_ordinary_release_at_that_time():
    setup = RigSetup.build(NOMINAL_50HZ)
    kernels = Kernels(ready=False)
    run = RigRun(setup, Timing(spin_up_s=0.5, release_delay_s=1.0), kernels=kernels)
    before = frames(run, 3.0)  # due at 1.0 s: still spinning up at 3.0 s
    assert [s.phase for s in run.schedule] == [Phase.SPIN_UP]
    assert run.waiting_release_s == 1.0
    assert run.release(2.0) is False  # requested: it waits as well
    assert [s.phase for s in run.schedule] == [Phase.SPIN_UP]
    kernels.load()
    after = frames(run, 6.0)
    release_s = float(before.t_s[-1])  # the last frame produced while waiting
    assert [(s.phase, s.start_s) for s in run.schedule] == [(Phase.SPIN_UP, 0.0), (Phase.RELEASED, release_s)]
    assert run.waiting_release_s is None
    assert math.degrees(after.theta_nut_rad[0]) == pytest.approx(0.1, rel=0.01)

    ordinary = RigRun(setup, Timing(spin_up_s=0.5, release_delay_s=release_s))
    assert_same_frames(FrameBatch.concat([before, after]), frames(ordinary, 6.0))


def test_a_reset_forgets_a_waiting_release():
    run = RigRun(RigSetup.build(NOMINAL_50HZ), Timing(spin_up_s=0.5, release_delay_s=1.0), kernels=Kernels(ready=False))
    frames(run, 2.0)
    run.catch_up(2.0)
    run.reset(2.0)
    assert run.waiting_release_s is None
    run.kernels.load()
    after = frames(run, 5.0)  # the new spin-up's own release, at 3.0 s
    assert [(s.phase, s.start_s) for s in run.schedule[-2:]] == [(Phase.SPIN_UP, 2.0), (Phase.RELEASED, 3.0)]
    assert after.theta_nut_rad[after.t_s <= 3.0].max() == 0.0


# ---- the node on a first start: empty Numba cache ---------------------------------------------


@pytest.mark.slow
def test_a_first_start_publishes_before_the_kernels_are_compiled(tmp_path, ros_env):
    cache = tmp_path / "numba"
    env = dict(ros_env, NUMBA_CACHE_DIR=str(cache))
    command = module_command("rig_sim.ros.node", "-p", "spin_up_s:=0.0", "-p", "release_delay_s:=0.5",
                             "-p", "sensor.rate_hz:=50.0")  # no ramp: ~/release is accepted from the start
    with RosProbe("first_start") as probe:
        attitude = probe.record(PoseWithCovarianceStamped, "/rig/attitude")
        states = probe.record(JointState, "/rig/truth/state")
        diagnostics = probe.record(DiagnosticArray, "/diagnostics")

        def released() -> list:
            return [(m, s) for m in diagnostics.messages() for s in m.status
                    if {kv.key: kv.value for kv in s.values}.get("phase") == "released"]

        with NodeProcess(command, env, tmp_path / "rig.log") as node:
            answer = probe.call(Trigger, "/rig_node/release", COLD_START_TIMEOUT_S)  # answered meanwhile
            assert answer.success and "waits for the compiled kernels" in answer.message, answer.message
            assert wait_until(lambda: len(attitude) > 0 or not node.running(), COLD_START_TIMEOUT_S), node.output()
            assert "compiled derivatives" not in node.output()  # the spin-up is out, the kernels still compiling
            assert wait_until(lambda: len(released()) > 0 or not node.running(), COLD_START_TIMEOUT_S), node.output()
            stopped = node.stop(signal.SIGINT)
    output = stopped.output
    assert stopped.returncode == 0 and "Traceback" not in output, output
    waiting = [line for line in output.splitlines() if "waits for the compiled kernels" in line]
    assert len(waiting) == 1 and "the release due at t = 0.500 s (sim time)" in waiting[0], output
    compiled = [line for line in output.splitlines() if "compiled derivatives, invariants, euler_xyz_series" in line]
    assert len(compiled) == 1, output

    message, status = released()[0]
    values = {kv.key: kv.value for kv in status.values}
    origin_s = stamp_s(message) - float(values["sim_time_s"])
    release_s = float(values["release_stamp"]) - origin_s
    assert release_s > 0.5  # it waited
    stamps = np.array([stamp_s(m) for m in attitude.messages()]) - origin_s
    assert np.count_nonzero((stamps > 0.5) & (stamps <= release_s)) > 0  # the spin-up went on meanwhile
    first_released = min((m for m in states.messages() if stamp_s(m) - origin_s > release_s), key=stamp_s)
    assert math.degrees(first_released.position[3]) == pytest.approx(0.1, rel=0.02)

    # the node cached what it compiled, every argument type a simulation passes too
    again = subprocess.run([sys.executable, "-c", LOADED], env=env, capture_output=True, text=True, check=True)
    assert json.loads(again.stdout) == {"compiled": [], "misses": 0}, again.stdout
