"""Damage (issue 10, "Faults and bad input"): 50 random byte flips and 20 random truncations of a
recording written by spinrig's MCAP writer. Every one is reported (``complete`` False, a problem
that says what was skipped, a replay warning); the reader gives back every chunk the damage did
not touch, message for message; and the replayed fit equals the fit of a recording that holds
exactly those chunks.

The chunks are fixed by the test's writer (a flush every CHUNK_MESSAGES attitude messages); where
they lie in the file comes from the summary as mcap's own reader reads it, not from spinrig's.
"""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from rig_analysis.nutation import DEFAULT_WINDOW_S
from rig_analysis.recording.mcap_metadata import SPINRIG_METADATA
from rig_analysis.recording.mcap_reader import read_buffer, read_recording
from rig_analysis.recording.mcap_writer import Ros2McapWriter
from rig_analysis.replay import ReplayError, analyse_recording
from rig_analysis.tnut import DEFAULT_TARGET_REL
from rig_ros import interface
from rig_ros.interface import ns_from_s
from rig_sim.emulator.sensor import VisualSensor
from rig_sim.presets import PRESETS

from recordings_factory import T0_S, rig_status, simulate_for_sensor

FLIPS = 50
TRUNCATIONS = 20
SEED = 10
"""The random offsets and flip values: the same damage on every run."""
DURATION_S = 150.0
"""Simulated time after release: about 30 cone-fit windows, enough for a T_nut fit."""
RATE_HZ = 25.0
"""The sensor's frame rate [Hz]: a quarter of the nominal rig's (12.5 frames per spin turn, 100 per
4 s cone-fit window), so that each of the 70 replays costs a quarter as much."""
CHUNK_MESSAGES = 375
"""Attitude messages per chunk (ten chunks): each chunk is what a damaged byte can cost."""
ATTITUDE = interface.ATTITUDE.resolve("/")

Message = tuple[str, str, bytes, int]
"""(topic, type, CDR bytes, log time [ns])."""


def rig_messages() -> list[list[Message]]:
    """The rig's configuration, a release status and its attitude, in chunks."""
    config = PRESETS["nominal"].replace({"sensor.rate_hz": RATE_HZ})
    result = simulate_for_sensor(config, DURATION_S)
    sensor = VisualSensor(config.sensor)
    m = sensor.measure(np.arange(len(result.t_s)), result.main_quaternion)
    t, q = m.exposure_s[m.valid] + T0_S, m.quat[m.valid]
    covariance = interface.attitude_covariance(sensor.variance_rad2)
    attitude = [(ATTITUDE, interface.ATTITUDE.type_name, data, log_ns) for data, log_ns in
                zip(interface.pose_covariance_messages(ns_from_s(t), q, covariance),
                    ns_from_s(t + config.sensor.latency_s).tolist(), strict=True)]
    first = [(interface.CONFIG.resolve("/"), interface.CONFIG.type_name, interface.string_message(config.to_toml()),
              ns_from_s(T0_S) - 1),
             (interface.DIAGNOSTICS.name, interface.DIAGNOSTICS.type_name, interface.diagnostics_message(
                 ns_from_s(T0_S), [rig_status(config, T0_S)]), ns_from_s(T0_S))]
    chunks = [attitude[i:i + CHUNK_MESSAGES] for i in range(0, len(attitude), CHUNK_MESSAGES)]
    chunks[0] = first + chunks[0]
    return chunks


def write(path: Path, chunks: list[list[Message]], keep: set[int] | None = None) -> None:
    """One MCAP chunk per list (only those in ``keep``), with the live node's settings metadata."""
    writer = Ros2McapWriter(path, flush_period_s=math.inf, metadata={SPINRIG_METADATA: {
        "window_s": repr(DEFAULT_WINDOW_S), "target_rel": repr(DEFAULT_TARGET_REL)}})
    for k, chunk in enumerate(chunks):
        if keep is not None and k not in keep:
            continue
        for topic, type_name, data, log_ns in chunk:
            writer.add_topic(topic, type_name)
            writer.write(topic, data, log_ns)
        writer.flush()
    writer.close()


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """(file bytes, chunks of messages, chunk extents (start, end) in bytes, fit cache by kept chunks)."""
    folder = tmp_path_factory.mktemp("damage")
    chunks = rig_messages()
    path = folder / "rig.mcap"
    write(path, chunks)
    with path.open("rb") as stream:
        indexes = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(indexes) == len(chunks)
    extents = [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in indexes]
    return path.read_bytes(), chunks, extents, {}, folder


def reference_fit(original, keep: frozenset[int]):
    """The fit of a recording holding exactly the chunks ``keep`` (None: no attitude, or no fit)."""
    _, chunks, _, cache, folder = original
    if keep not in cache:
        path = folder / f"keep_{'_'.join(map(str, sorted(keep))) or 'none'}.mcap"
        write(path, chunks, set(keep))
        cache[keep] = _fit(path)
    return cache[keep]


def _fit(path: Path):
    try:
        result = analyse_recording(path)
    except ReplayError as exc:
        assert "no /rig/attitude messages" in str(exc)
        return None, []
    fit = result.fit
    return (None if fit is None else (fit.t_nut_s, fit.interval_s, fit.n_windows)), result.warnings


def damage_cases() -> list[tuple[str, int, int]]:
    """(kind, offset, xor value): byte flips anywhere in the file, truncations anywhere."""
    rng = random.Random(SEED)
    return ([("flip", rng.random(), 1 + rng.randrange(255)) for _ in range(FLIPS)]
            + [("truncate", rng.random(), 0) for _ in range(TRUNCATIONS)])


def test_the_intact_recording_reads_whole_and_fits(original):
    data, chunks, _, _, folder = original
    recording = read_buffer(data, folder / "rig.mcap")
    assert recording.complete and not recording.problem
    assert recording.count(ATTITUDE) == sum(1 for chunk in chunks for m in chunk if m[0] == ATTITUDE)
    fit, _ = reference_fit(original, frozenset(range(len(chunks))))
    assert fit is not None and 250.0 < fit[0] < 370.0  # the nominal rig's T_nut, 310 s


@pytest.mark.slow
def test_every_damage_is_reported_and_every_intact_chunk_recovered(original, tmp_path):
    data, chunks, extents, _, _ = original
    outcomes = {"flip": [], "truncate": []}
    for kind, where, value in damage_cases():
        at = int(where * len(data))
        if kind == "flip":
            damaged = bytearray(data)
            damaged[at] ^= value
            touched = {k for k, (start, end) in enumerate(extents) if start <= at < end}
            intact = set(range(len(chunks))) - touched
        else:
            damaged = bytearray(data[:at])
            intact = {k for k, (_, end) in enumerate(extents) if end <= at}
        path = tmp_path / f"{kind}_{at}.mcap"
        path.write_bytes(bytes(damaged))
        label = f"{kind} at byte {at} of {len(data)}"

        try:
            recording = read_recording(path)
        except Exception as exc:  # only a file with no readable definition may be refused
            assert not intact, f"{label}: {exc}"
            outcomes[kind].append((at, "refused", 0))
            continue
        assert not recording.complete and recording.problem, f"{label}: not reported"
        got = recording.messages.get(ATTITUDE, [])
        kept = set(intact)
        expected = [m[2] for k in sorted(kept) for m in chunks[k] if m[0] == ATTITUDE]
        if kind == "flip" and len(got) != len(expected):  # the touched chunk may still be whole (CRC holds)
            kept = set(range(len(chunks)))
            expected = [m[2] for chunk in chunks for m in chunk if m[0] == ATTITUDE]
        assert [m.data for m in got] == expected, f"{label}: {recording.problem}"

        fit, warnings = _fit(path)
        assert fit == reference_fit(original, frozenset(kept))[0], label
        if fit is not None or got:
            assert any("damaged" in w for w in warnings), f"{label}: {warnings}"
        outcomes[kind].append((at, recording.problem, len(kept)))
    assert len(outcomes["flip"]) == FLIPS and len(outcomes["truncate"]) == TRUNCATIONS
    lost = sum(len(chunks) - n for _, _, n in outcomes["flip"])
    print(f"\n{FLIPS} flips: {lost} chunks of {FLIPS * len(chunks)} lost; {TRUNCATIONS} truncations; "
          f"{len(chunks)} chunks of about {len(data) // len(chunks)} bytes")
