#!/usr/bin/env python3
"""Write the motion-capture exports of recordings/foreign/ (docs/recordings.md, "Lab exports"):
files laid out as the vendors' software writes them, from simulated runs of spinrig's rigs, and
their truth into recordings/foreign/truth.json (beside make_foreign_samples.py's).

- ``motive_take.csv.gz``: OptiTrack Motive 2.3 CSV (Format Version 1.23), one rigid body ``rig``
  at 100 Hz, quaternions and positions [mm] (no quality statistics); untracked frames (the
  sensor's dropouts and occlusion bursts) as empty cells;
- ``nexus_segments.csv.gz``: a Vicon Nexus CSV export, the Segments section of ``spinrig:rig`` at
  100 Hz: frame, sub-frame, global helical angles RX, RY, RZ [deg], positions [mm]; gaps as
  empty cells; frames counted from 1 (t = frame / rate);
- ``qualisys_6d.tsv.gz``: a Qualisys QTM TSV 6D export of the body ``rig`` at 50 Hz: positions,
  Roll, Pitch, Yaw (SciPy's ``XYZ``, not read), the residual and Rot[0..8] (column order);
  untracked frames as NaN;
- ``datastream_occluded.csv.gz``: a Vicon DataStream SDK logger's table of the tanks-inside rig
  at 100 Hz: frame, time, ``occluded`` and the helical angles [deg], 0, 0, 0 on the occluded
  frames (about 1 %);
- ``motive_swaps.csv.gz``: the Motive take of another run of the sensor with gross frames, as a
  marker swap or a mislabelled rigid body gives them: SWAPS runs of 1-6 frames turned 15-40 deg
  about random axes and FLIPS pairs of frames turned 180 deg (their count in the truth).

Each run starts with the spin-up; the release is found in the data. The truth T_nut is the truth
theta_nut fitted from FIT_START_S after the release to the end. Gzip-compressed (spinrig reads
them as they are; ``gunzip`` gives the vendor's file) with no name or time in the gzip header, so
the files are the same every run. Run from the repository: ``.venv/bin/python
scripts/make_lab_exports.py`` (seeded; a few minutes for the two simulations).
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from make_foreign_samples import FIT_START_S, OUT, frames_from_start, truth_t_nut
from scipy.spatial.transform import Rotation

from rig_sim.emulator.phases import FrameBatch
from rig_sim.emulator.sensor import Measurements, VisualSensor

RATE_HZ = 100.0
LAB_SENSOR = {"sensor.rate_hz": RATE_HZ, "sensor.stamp_jitter_s": 0.0, "sensor.dropout_prob": 0.004,
              "sensor.dropout_burst_prob": 0.0005, "sensor.dropout_burst_frames": 12.0}
"""A motion-capture system: frames stamped by their number, 0.4 % single dropouts and occlusion
bursts of 12 frames on average (about 1 % untracked in all)."""
SENSORS = {
    "motive_take.csv.gz": {**LAB_SENSOR, "sensor.marker_rotation_deg": [1.5, -2.0, 60.0], "sensor.seed": 21},
    "nexus_segments.csv.gz": {**LAB_SENSOR, "sensor.marker_rotation_deg": [-1.0, 0.5, -30.0],
                              "sensor.camera_rotation_deg": [2.0, 1.0, 0.0], "sensor.seed": 22},
    "qualisys_6d.tsv.gz": {**LAB_SENSOR, "sensor.marker_rotation_deg": [0.5, 1.0, 150.0], "sensor.seed": 23},
    "datastream_occluded.csv.gz": {**LAB_SENSOR, "sensor.marker_rotation_deg": [1.0, 1.0, 10.0],
                                   "sensor.dropout_prob": 0.005, "sensor.dropout_burst_prob": 0.001,
                                   "sensor.dropout_burst_frames": 4.0, "sensor.seed": 24},
}
SENSORS["motive_swaps.csv.gz"] = {**LAB_SENSOR, "sensor.marker_rotation_deg": [-2.0, 1.0, -160.0], "sensor.seed": 25}
PRESET = {"datastream_occluded.csv.gz": "tanks_inside"}
SWAPS, FLIPS, SWAP_SEED = 60, 15, 26
"""Gross frames of motive_swaps.csv.gz."""
QUALISYS_EVERY = 2
"""Qualisys at 50 Hz: every second frame of the 100 Hz run."""
PIVOT_MM = np.array([12.0, -40.0, 350.0])
"""The rigid body's origin at rest in the capture volume [mm]."""
OFFSET_MM = np.array([25.0, 10.0, 140.0])
"""The rigid body's pivot from the bearing point, in the body frame [mm]."""


def _gzip_text(path: Path, write: Callable[[io.TextIOBase], None]) -> None:
    with (open(path, "wb") as raw,
          gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as gz,
          io.TextIOWrapper(gz, encoding="utf-8", newline="") as text):
        write(text)


def _positions_mm(q: np.ndarray) -> np.ndarray:
    return PIVOT_MM + Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply(OFFSET_MM)


def write_motive(path: Path, m: Measurements) -> None:
    n = len(m.frame)
    meta = ["Format Version", "1.23", "Take Name", "spin_release_017", "Take Notes", "",
            "Capture Frame Rate", f"{RATE_HZ:.6f}", "Export Frame Rate", f"{RATE_HZ:.6f}",
            "Capture Start Time", "2026-12-21 10.15.02.418 AM", "Capture Start Frame", "412037",
            "Total Frames in Take", str(n), "Total Exported Frames", str(n), "Rotation Type", "Quaternion",
            "Length Units", "Millimeters", "Coordinate Space", "Global"]
    body = ["Rigid Body"] * 8
    lines = [",".join(meta), "",
             ",".join(["", "Type", *body]),
             ",".join(["", "Name", *["rig"] * 7]),
             ",".join(["", "ID", *["1"] * 7]),
             ",".join(["", "", *["Rotation"] * 4, *["Position"] * 3]),
             ",".join(["Frame", "Time (Seconds)", "X", "Y", "Z", "W", "X", "Y", "Z"])]
    position = _positions_mm(m.quat)

    def write(out: io.TextIOBase) -> None:
        out.write("\r\n".join(lines) + "\r\n")  # Motive writes CRLF
        for k, frame in enumerate(m.frame.tolist()):
            t = f"{frame / RATE_HZ:.6f}"
            if not m.valid[k]:
                out.write(f"{frame},{t},,,,,,,\r\n")
                continue
            w, x, y, z = m.quat[k]
            px, py, pz = position[k]
            out.write(f"{frame},{t},{x:.6f},{y:.6f},{z:.6f},{w:.6f},{px:.3f},{py:.3f},{pz:.3f}\r\n")

    _gzip_text(path, write)


def write_nexus(path: Path, m: Measurements) -> None:
    rotvec = Rotation.from_quat(m.quat[:, [1, 2, 3, 0]]).as_rotvec(degrees=True)
    position = _positions_mm(m.quat)
    lines = ["Segments", f"{RATE_HZ:g}", ",,spinrig:rig,,,,,", "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ",
             ",,deg,deg,deg,mm,mm,mm"]

    def write(out: io.TextIOBase) -> None:
        out.write("\r\n".join(lines) + "\r\n")
        for k, frame in enumerate(m.frame.tolist()):
            if not m.valid[k]:
                out.write(f"{frame + 1},0,,,,,,\r\n")
                continue
            rx, ry, rz = rotvec[k]
            tx, ty, tz = position[k]
            out.write(f"{frame + 1},0,{rx:.5f},{ry:.5f},{rz:.5f},{tx:.3f},{ty:.3f},{tz:.3f}\r\n")
        out.write("\r\n")

    _gzip_text(path, write)


def write_qualisys(path: Path, m: Measurements) -> None:
    rate = RATE_HZ / QUALISYS_EVERY
    rotation = Rotation.from_quat(m.quat[:, [1, 2, 3, 0]])
    matrix = rotation.as_matrix().transpose(0, 2, 1).reshape(-1, 9)  # column order: R11, R21, R31, R12, ...
    angles = rotation.as_euler("XYZ", degrees=True)
    position = _positions_mm(m.quat)
    residual = 0.9 + 0.3 * np.abs(np.sin(m.frame * 0.11))
    header = [("NO_OF_FRAMES", str(len(m.frame))), ("NO_OF_CAMERAS", "8"), ("NO_OF_BODIES", "1"),
              ("FREQUENCY", f"{rate:g}"), ("NO_OF_ANALOG", "0"), ("ANALOG_FREQUENCY", "0"), ("DESCRIPTION", "--"),
              ("TIME_STAMP", "2026-12-21, 10:15:02.418\t10502.41800000"), ("DATA_INCLUDED", "6D"),
              ("BODY_NAMES", "rig")]
    columns = ["Frame", "Time", "rig X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual", *(f"Rot[{k}]" for k in range(9))]
    nan = "\t".join(["NaN"] * 16)

    def write(out: io.TextIOBase) -> None:
        out.write("".join(f"{key}\t{value}\n" for key, value in header) + "\t".join(columns) + "\n")
        for k, frame in enumerate(m.frame.tolist()):
            t = f"{frame / rate:.5f}"
            if not m.valid[k]:
                out.write(f"{frame + 1}\t{t}\t{nan}\n")
                continue
            cells = [*position[k], *angles[k], residual[k], *matrix[k]]
            out.write(f"{frame + 1}\t{t}\t" + "\t".join(f"{v:.5f}" for v in cells) + "\n")

    _gzip_text(path, write)


def write_datastream(path: Path, m: Measurements) -> None:
    rotvec = Rotation.from_quat(m.quat[:, [1, 2, 3, 0]]).as_rotvec(degrees=True)

    def write(out: io.TextIOBase) -> None:
        out.write("frame,time_s,occluded,helical_x_deg,helical_y_deg,helical_z_deg\n")
        for k, frame in enumerate(m.frame.tolist()):
            t = f"{frame / RATE_HZ:.4f}"
            if not m.valid[k]:
                out.write(f"{frame},{t},1,0,0,0\n")
                continue
            rx, ry, rz = rotvec[k]
            out.write(f"{frame},{t},0,{rx:.5f},{ry:.5f},{rz:.5f}\n")

    _gzip_text(path, write)


def with_swaps(m: Measurements) -> tuple[Measurements, int]:
    """``m`` with SWAPS runs of 1-6 tracked frames turned 15-40 deg and FLIPS pairs turned 180 deg
    (seeded); (measurements, gross frames)."""
    rng = np.random.default_rng(SWAP_SEED)
    quat = m.quat.copy()
    gross = np.zeros(len(quat), bool)
    turns = [(int(rng.integers(1, 7)), np.radians(rng.uniform(15.0, 40.0)) * _unit(rng.normal(size=3)))
             for _ in range(SWAPS)] + [(2, np.array([np.pi, 0.0, 0.0]))] * FLIPS
    for start, (length, rotvec) in zip(rng.choice(len(quat) - 10, size=len(turns), replace=False), turns,
                                       strict=True):
        rows = slice(start, start + length)
        turned = Rotation.from_rotvec(rotvec) * Rotation.from_quat(quat[rows][:, [1, 2, 3, 0]])
        quat[rows] = turned.as_quat()[:, [3, 0, 1, 2]]
        gross[rows] = True
    return dataclasses.replace(m, quat=quat), int(np.count_nonzero(gross & m.valid))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


WRITERS = {"motive_take.csv.gz": write_motive, "nexus_segments.csv.gz": write_nexus,
           "qualisys_6d.tsv.gz": write_qualisys, "datastream_occluded.csv.gz": write_datastream,
           "motive_swaps.csv.gz": write_motive}
TIME_OFFSET_S = {"nexus_segments.csv.gz": 1 / RATE_HZ, "qualisys_6d.tsv.gz": 0.0}
"""The file's time minus the run's: Nexus counts frames from 1 (t = frame / rate)."""


def measure_all(frames: FrameBatch, name: str, overrides: dict) -> Measurements:
    """The sensor's measurements of every frame (dropouts kept, flagged ``valid`` False)."""
    from rig_sim.presets import PRESETS

    sensor = VisualSensor(PRESETS[PRESET.get(name, "nominal")].replace(overrides).sensor)
    every = QUALISYS_EVERY if name.startswith("qualisys") else 1
    index = np.arange(0, len(frames.t_s), every)
    m = sensor.measure(index, frames.quat[index])
    if every == 1:
        return m
    return Measurements(frame=index // every, exposure_s=m.exposure_s, stamp_s=m.stamp_s, publish_s=m.publish_s,
                        quat=m.quat, valid=m.valid, error_rad=m.error_rad)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    truth_path = OUT / "truth.json"
    truth = json.loads(truth_path.read_text()) if truth_path.exists() else {}
    runs: dict[str, tuple[FrameBatch, float]] = {}
    for name, overrides in SENSORS.items():
        preset = PRESET.get(name, "nominal")
        if preset not in runs:
            frames, release, _ = frames_from_start(overrides, preset)
            runs[preset] = (frames, release)
        frames, release = runs[preset]
        m = measure_all(frames, name, overrides)
        gross = None
        if name == "motive_swaps.csv.gz":
            m, gross = with_swaps(m)
        WRITERS[name](OUT / name, m)
        truth[name] = {"release_s": release + TIME_OFFSET_S.get(name, 0.0),
                       "truth_t_nut_s": truth_t_nut(frames, release), "truth_fit_start_s": FIT_START_S,
                       "preset": preset, "frames": len(m.frame),
                       "untracked_frames": int(np.count_nonzero(~m.valid)), "sensor": overrides,
                       **({"gross_frames": gross} if gross is not None else {})}
        print(f"{OUT / name}: {len(m.frame)} frames ({np.count_nonzero(~m.valid)} untracked), "
              f"{(OUT / name).stat().st_size / 1e3:.0f} kB, truth T_nut {truth[name]['truth_t_nut_s']:.1f} s")
    truth_path.write_text(json.dumps(truth, indent=2) + "\n")


if __name__ == "__main__":
    main()
