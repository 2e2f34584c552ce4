"""Motion-capture exports as the labs write them (rig_analysis.recording.lab_exports and the table
options): OptiTrack Motive CSV, Vicon Nexus CSV, Qualisys TSV 6D and plain tables with a header
line, groups, positions and frame numbers; invalid samples dropped and counted by cause; the
samples of recordings/foreign/ (scripts/make_lab_exports.py) replayed as written against their
truth; bad input as exit-2 one-liners."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from input_writers import one_line_error
from scipy.spatial.transform import Rotation

from rig_analysis.cli.main import main
from rig_analysis.recording.table import TableError, TableFormat, parse_columns, read_table
from rig_analysis.session import InputCounts
from rig_sim.errors import EXIT_NO_RESULT

FOREIGN = Path(__file__).resolve().parent.parent / "recordings" / "foreign"
TRUTH = json.loads((FOREIGN / "truth.json").read_text())
LAB_SAMPLES = ("motive_take.csv.gz", "nexus_segments.csv.gz", "qualisys_6d.tsv.gz", "datastream_occluded.csv.gz",
               "motive_swaps.csv.gz")
RATE_HZ = 100.0


def spinning(n: int = 200) -> tuple[np.ndarray, Rotation]:
    """(t [s], rotations body -> sensor): 2 rev/s about an axis 3 deg off Z, from t = 1 s, seen by a
    tilted camera (never the identity, which a helical angle of zeros would be)."""
    t = 1.0 + np.arange(n) / RATE_HZ
    axis = np.array([math.sin(math.radians(3.0)), 0.0, math.cos(math.radians(3.0))])
    return t, Rotation.from_rotvec([0.05, -0.03, 0.2]) * Rotation.from_rotvec(np.outer(2 * np.pi * 2.0 * t, axis))


def same_rotations(q_wxyz: np.ndarray, rotations: Rotation) -> bool:
    return bool(np.allclose(np.abs(np.sum(q_wxyz * rotations.as_quat()[:, [3, 0, 1, 2]], axis=1)), 1.0, atol=1e-9))


def motive_csv(path: Path, bodies: dict[str, Rotation], t: np.ndarray, untracked=(), markers_only=False) -> Path:
    """A Motive 2.3 CSV (Format Version 1.23) with one group of rotation, position, mean marker
    error per rigid body (or marker positions only); frames in ``untracked`` as empty cells."""
    meta = ("Format Version,1.23,Take Name,take,Take Notes,,Capture Frame Rate,100.000000,Export Frame Rate,"
            "100.000000,Capture Start Time,2026-12-21 10.15.02.418 AM,Capture Start Frame,1,Total Frames in Take,"
            f"{len(t)},Total Exported Frames,{len(t)},Rotation Type,Quaternion,Length Units,Millimeters,"
            "Coordinate Space,Global")
    if markers_only:
        types, names, parts, axes = ["Marker"] * 6, ["rig:M1"] * 3 + ["rig:M2"] * 3, ["Position"] * 6, list("XYZXYZ")
    else:
        types = [kind for _ in bodies for kind in ["Rigid Body"] * 8 + ["Rigid Body Marker"] * 3]
        names = [n for b in bodies for n in [b] * 8 + [f"{b}:Marker1"] * 3]
        parts = [p for _ in bodies for p in ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
                 + ["Position"] * 3]
        axes = [a for _ in bodies for a in [*"XYZW", *"XYZ", "", *"XYZ"]]
    lines = [meta, "", ",".join(["", "Type", *types]), ",".join(["", "Name", *names]),
             ",".join(["", "ID", *["1"] * len(types)]), ",".join(["", "", *parts]),
             ",".join(["Frame", "Time (Seconds)", *axes])]
    for k, tk in enumerate(t):
        cells = []
        for rotation in bodies.values():
            x, y, z, w = rotation[k].as_quat()
            group = [x, y, z, w, 10.0, 20.0, 300.0, 0.1, 11.0, 21.0, 301.0]
            cells += ["" if k in untracked else f"{v:.9f}" for v in group]
        if markers_only:
            cells = ["1.0"] * 6
        lines.append(",".join([str(k), f"{tk:.6f}", *cells]))
    path.write_text("\r\n".join(lines) + "\r\n")
    return path


def test_motive_rigid_body_quaternions_and_untracked_frames(tmp_path):
    t, rotations = spinning()
    table = read_table(motive_csv(tmp_path / "take.csv", {"rig": rotations}, t, untracked={5, 6, 50}))
    assert table.export == "OptiTrack Motive CSV 1.23, rigid body 'rig'"
    assert table.invalid == {"empty_cells": 3} and table.bad_rows == 0
    kept = np.setdiff1d(np.arange(len(t)), [5, 6, 50])
    assert table.t_s == pytest.approx(t[kept] - 1.0 + 1.0, abs=1e-6)
    assert same_rotations(table.quaternion, rotations[kept])


def test_motive_with_two_rigid_bodies_needs_body(tmp_path, capsys):
    t, rotations = spinning()
    wand = Rotation.from_rotvec(np.outer(np.ones(len(t)), [0.1, 0.2, 0.3]))
    path = motive_csv(tmp_path / "take.csv", {"wand": wand, "rig": rotations}, t)
    assert main(["replay", str(path)]) == 2
    assert "holds 2 rigid bodies: wand, rig; choose one with --body NAME" in one_line_error(capsys)
    table = read_table(path, TableFormat(body="rig"))
    assert same_rotations(table.quaternion, rotations)
    assert main(["replay", str(path), "--body", "arm"]) == 2
    assert "has no rigid body 'arm' (rigid bodies: wand, rig)" in one_line_error(capsys)


def test_motive_with_no_rigid_body_is_a_one_line_error(tmp_path, capsys):
    t, rotations = spinning(20)
    path = motive_csv(tmp_path / "markers.csv", {"rig": rotations}, t, markers_only=True)
    assert main(["replay", str(path)]) == 2
    line = one_line_error(capsys)
    assert "OptiTrack Motive CSV 1.23 with no rigid body (found 6 Marker columns (2: rig:M1, rig:M2))" in line
    assert "export it with the Rigid Bodies option on" in line


def nexus_csv(path: Path, t_frames: np.ndarray, rotations: Rotation | None, gaps=(), trajectories=True) -> Path:
    """A Nexus CSV export: a Joints section, the Segments section of spinrig:rig (helical angles
    in deg, positions in mm), a Trajectories section; frames from 1."""
    lines = ["Joints", "100", ",,spinrig:hinge,,", "Frame,Sub Frame,RX,RY,RZ", ",,deg,deg,deg", "1,0,1,2,3", ""]
    if rotations is not None:
        rotvec = rotations.as_rotvec(degrees=True)
        lines += ["Segments", "100", ",,spinrig:rig,,,,,", "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ",
                  ",,deg,deg,deg,mm,mm,mm"]
        for k, frame in enumerate(t_frames):
            cells = ",,,,," if k in gaps else ",".join(f"{v:.8f}" for v in rotvec[k]) + ",1,2,3"
            lines.append(f"{frame},0,{cells}")
        lines.append("")
    if trajectories:
        lines += ["Trajectories", "100", ",,spinrig:M1,,,spinrig:M2,,", "Frame,Sub Frame,X,Y,Z,X,Y,Z",
                  ",,mm,mm,mm,mm,mm,mm", *(f"{f},0,1,2,3,4,5,6" for f in t_frames), ""]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_nexus_segments_helical_angles_at_frame_over_rate(tmp_path):
    t, rotations = spinning()
    frames = np.arange(1, len(t) + 1)
    table = read_table(nexus_csv(tmp_path / "trial.csv", frames, rotations, gaps={3, 4}))
    assert table.export == "Vicon Nexus CSV Segments at 100 Hz, segment 'spinrig:rig'"
    assert table.source == "helical angles [deg]" and table.invalid == {"empty_cells": 2}
    kept = np.setdiff1d(np.arange(len(t)), [3, 4])
    assert table.t_s == pytest.approx(frames[kept] / RATE_HZ)
    assert same_rotations(table.quaternion, rotations[kept])
    assert read_table(tmp_path / "trial.csv", TableFormat(body="rig")).t_s.size == len(kept)


def test_nexus_with_only_trajectories_is_a_one_line_error(tmp_path, capsys):
    path = nexus_csv(tmp_path / "markers.csv", np.arange(1, 50), None)
    path.write_text(path.read_text().split("\n\n", 1)[1])  # the Trajectories section alone
    assert main(["replay", str(path)]) == 2
    line = one_line_error(capsys)
    assert "Vicon Nexus CSV with no Segments section (found Trajectories (2: spinrig:M1, spinrig:M2): markers only" \
        in line and "export the Segments" in line


def qualisys_tsv(path: Path, t: np.ndarray, bodies: dict[str, Rotation], untracked=()) -> Path:
    names = list(bodies)
    lines = [f"NO_OF_FRAMES\t{len(t)}", "NO_OF_CAMERAS\t8", f"NO_OF_BODIES\t{len(names)}", "FREQUENCY\t100",
             "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--", "TIME_STAMP\t2026-12-21, 10:15:02.418\t1.0",
             "DATA_INCLUDED\t6D", "BODY_NAMES\t" + "\t".join(names)]
    columns = ["Frame", "Time"]
    for name in names:
        columns += [f"{name} X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual", *(f"Rot[{k}]" for k in range(9))]
    lines.append("\t".join(columns))
    for k, tk in enumerate(t):
        cells = [str(k + 1), f"{tk:.5f}"]
        for rotation in bodies.values():
            matrix = rotation[k].as_matrix().T.ravel()  # column order
            group = [1.0, 2.0, 3.0, *rotation[k].as_euler("XYZ", degrees=True), 1.1, *matrix]
            cells += ["NaN" if k in untracked else f"{v:.9f}" for v in group]
        lines.append("\t".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_qualisys_rotation_matrix_in_column_order_and_nan_untracked(tmp_path):
    t, rotations = spinning()
    other = Rotation.from_rotvec(np.outer(np.ones(len(t)), [0.3, 0.0, 0.0]))
    path = qualisys_tsv(tmp_path / "trial_6D.tsv", t, {"wand": other, "rig": rotations}, untracked={7})
    table = read_table(path, TableFormat(body="rig"))
    assert table.export == "Qualisys TSV 6D at 100 Hz, body 'rig'" and table.source == "rotation matrix"
    assert table.invalid == {"untracked": 1}
    kept = np.setdiff1d(np.arange(len(t)), [7])
    assert same_rotations(table.quaternion, rotations[kept])


def test_qualisys_column_order_matches_a_qtm_export(tmp_path):
    """A row of a QTM 6D export (Roll -0.65630, Pitch 0.09391, Yaw 0.05772 deg, Rot[0..8]): read in
    column order, the rotation is Roll about X (its sign included), not its transpose."""
    rot = ["1.00000", "0.00099", "-0.00165", "-0.00101", "0.99993", "-0.01145", "0.00164", "0.01145", "0.99993"]
    header = ["NO_OF_FRAMES\t2", "FREQUENCY\t100", "DATA_INCLUDED\t6D", "BODY_NAMES\tPSVH",
              "\t".join(["Frame", "Time", "PSVH X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual",
                         *(f"Rot[{k}]" for k in range(9))])]
    rows = ["\t".join([str(k + 1), f"{k / 100:.5f}", "-194.9", "2.2", "1.0", "-0.65630", "0.09391", "0.05772",
                       "4.98", *rot]) for k in range(2)]
    path = tmp_path / "qtm_6D.tsv"
    path.write_text("\n".join(header + rows) + "\n")
    rotvec = Rotation.from_quat(read_table(path).quaternion[0, [1, 2, 3, 0]]).as_rotvec(degrees=True)
    assert rotvec == pytest.approx([-0.6563, 0.0939, 0.0577], abs=3e-3)


def test_plain_table_header_row_units_row_positions_and_frames(tmp_path):
    """A logger's table: a preamble, the header on line 4, a units row; columns chosen by
    position; frame numbers at --rate."""
    t, rotations = spinning()
    rotvec = rotations.as_rotvec()
    lines = ["logger v2", "subject: rig", "", "Frame,A,B,C", ",rad,rad,rad"]
    lines += [f"{k + 100},{a:.12f},{b:.12f},{c:.12f}" for k, (a, b, c) in enumerate(rotvec)]
    path = tmp_path / "logger.csv"
    path.write_text("\n".join(lines) + "\n")
    fmt = TableFormat(parse_columns("rx=#2,ry=#3,rz=#4"), header_row=4, rate_hz=RATE_HZ)
    table = read_table(path, fmt)
    assert table.source == "helical angles [rad]"
    assert table.t_s == pytest.approx((np.arange(len(t)) + 100) / RATE_HZ)
    assert same_rotations(table.quaternion, rotations)


def test_plain_table_of_frames_without_rate_says_to_give_it(tmp_path, capsys):
    _, rotations = spinning(20)
    q = rotations.as_quat()
    path = tmp_path / "frames.csv"
    path.write_text("frame,qx,qy,qz,qw\n" + "".join(f"{k},{x},{y},{z},{w}\n" for k, (x, y, z, w) in enumerate(q)))
    assert main(["replay", str(path)]) == 2
    assert "no time column, only frame numbers ('frame'): give the frame rate with --rate HZ" in one_line_error(capsys)


def test_plain_table_groups_by_the_row_above_the_header(tmp_path):
    """Two bodies side by side, named in the row above the header (empty cells continue a group)."""
    t, rotations = spinning()
    other = Rotation.from_rotvec(np.outer(np.ones(len(t)), [0.0, 0.4, 0.0]))
    lines = [",wand,,,,rig,,,", "t,qw,qx,qy,qz,qw,qx,qy,qz"]
    for k, tk in enumerate(t):
        cells = [v for r in (other, rotations) for v in r[k].as_quat()[[3, 0, 1, 2]]]
        lines.append(",".join([repr(float(tk)), *map(repr, map(float, cells))]))
    path = tmp_path / "two.csv"
    path.write_text("\n".join(lines) + "\n")
    table = read_table(path, TableFormat(header_row=2, body="rig"))
    assert same_rotations(table.quaternion, rotations)


def test_occlusion_column_and_zero_orientations_are_counted_by_cause(tmp_path):
    t, rotations = spinning()
    rotvec = rotations.as_rotvec(degrees=True)
    rows = []
    for k, (tk, r) in enumerate(zip(t, rotvec, strict=True)):
        occluded = k in (10, 11, 12)
        cells = ["0", "0", "0"] if occluded or k == 40 else [repr(float(v)) for v in r]
        if k == 60:
            cells = ["nan", "nan", "nan"]
        rows.append(",".join([f"{tk:.4f}", str(int(occluded)), *cells]))
    path = tmp_path / "datastream.csv"
    path.write_text("time_s,occluded,helical_x_deg,helical_y_deg,helical_z_deg\n" + "\n".join(rows) + "\n")
    table = read_table(path)
    assert table.invalid == {"occluded": 3, "zero_orientation": 1, "untracked": 1}
    assert len(table.t_s) == len(t) - 5


def test_chosen_columns_all_empty_is_a_one_line_error(tmp_path, capsys):
    t, rotations = spinning(50)
    q = rotations.as_quat()
    path = tmp_path / "empty.csv"
    path.write_text("t,qw,qx,qy,qz,w2,x2,y2,z2\n" + "".join(
        f"{tk},,,,,{w},{x},{y},{z}\n" for tk, (x, y, z, w) in zip(t, q, strict=True)))
    assert main(["replay", str(path)]) == 2
    line = one_line_error(capsys)
    assert "no sample in the columns used (qw, qx, qy, qz): every row dropped (empty_cells 50)" in line
    assert "--columns ROLE=COLUMN (a name or #N)" in line


def test_new_counts_stay_out_of_a_clean_runs_json():
    assert set(InputCounts().to_dict()) == {"attitude", "missing", "non_finite", "out_of_order", "duplicate",
                                             "undecodable"}
    counts = InputCounts()
    counts.add_invalid({"occluded": 3})
    assert counts.to_dict()["occluded"] == 3 and counts.dropped == 3


@pytest.mark.parametrize("name", LAB_SAMPLES)
def test_lab_sample_replayed_as_written_gives_the_truth(name, capsys):
    """``spinrig replay recordings/foreign/<file> --json``, no option: T_nut within 2 % of the truth
    (1 % for the occluded and the marker-swap recordings), the truth inside the 95 % interval, the
    untracked frames dropped and counted, and the gross frames (marker swaps, flips) left out."""
    truth = TRUTH[name]
    assert (FOREIGN / name).stat().st_size < 1_000_000
    assert main(["replay", str(FOREIGN / name), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fit = out["fit"]
    tolerance = 0.01 if "occluded" in name or "swaps" in name else 0.02
    assert fit["t_nut_s"] == pytest.approx(truth["truth_t_nut_s"], rel=tolerance)
    assert fit["interval_s"][0] <= truth["truth_t_nut_s"] <= fit["interval_s"][1]
    inputs = out["inputs"]
    cause = {"motive": "empty_cells", "nexus": "empty_cells", "qualisys": "untracked", "datastream": "occluded"}
    assert inputs[cause[name.split("_")[0]]] == truth["untracked_frames"]
    assert inputs["attitude"] == truth["frames"] - truth["untracked_frames"]
    gross = truth.get("gross_frames", 0)
    assert gross <= out.get("gross_frames", 0) <= 1.2 * gross  # and good frames between close events


@pytest.mark.parametrize("cells", ["motive", "nan_and_text"])
def test_numpy_parser_and_row_reader_agree(tmp_path, cells):
    """The block parser (NumPy's loadtxt, empty cells as NaN) gives what the row-by-row reader gives;
    a block it cannot take (a text cell, NaN beside empty cells) is left to the row reader."""
    from rig_analysis.recording import table as tables

    t, rotations = spinning()
    path = motive_csv(tmp_path / "take.csv", {"rig": rotations}, t, untracked={3, 90, 91})
    lines = path.read_text().splitlines(keepends=True)
    if cells == "nan_and_text":
        for k, text in ((20, "nan"), (30, "x")):
            cells_k = lines[k].split(",")
            cells_k[2] = text
            lines[k] = ",".join(cells_k)
    table = read_table(path.with_name("take.csv") if cells == "motive" else _write(path, lines))
    layout = tables.Layout([1], "time", [5, 2, 3, 4], "quaternion", None, {})
    data = lines[7:]
    fast = tables._parse_fast(data, ",", layout)
    slow = tables._parse_rows(tables.split_rows(iter(data), ","), layout)
    if cells == "nan_and_text":
        assert fast is None and slow[2:] == (1, 3)
        assert table.invalid == {"empty_cells": 3, "untracked": 1} and table.bad_rows == 1
    else:
        assert fast is not None and fast[2:] == slow[2:] == (0, 3)
        assert np.array_equal(fast[0], slow[0])


def _write(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(lines))
    return path


def test_table_options_from_the_command_line(tmp_path, capsys):
    """--header-row, --rate, --columns by position and --body reach the reader."""
    t, rotations = spinning()
    rotvec = rotations.as_rotvec()
    lines = ["logger v2", ",,rig,,", "Frame,x,A,B,C"]
    lines += [f"{k},0,{a:.12f},{b:.12f},{c:.12f}" for k, (a, b, c) in enumerate(rotvec)]
    path = tmp_path / "logger.csv"
    path.write_text("\n".join(lines) + "\n")
    args = ["replay", str(path), "--header-row", "3", "--rate", "100", "--body", "rig", "--columns",
            "rx=#3,ry=#4,rz=#5", "--json"]
    assert main(args) == EXIT_NO_RESULT  # read in full; 2 s of data hold no T_nut fit
    out = json.loads(capsys.readouterr().out)
    assert out["input"]["container"] == "CSV table (helical angles [rad])"
    assert out["input"]["columns"] == {"frame": "Frame", "rx": "A", "ry": "B", "rz": "C"}
    assert out["inputs"]["attitude"] == len(t)
    assert main(["replay", str(FOREIGN / "motive_take.csv.gz"), "--rate", "100"]) == 2
    assert "OptiTrack Motive CSV 1.23 export, read by its own header: --rate is for plain tables" \
        in one_line_error(capsys)


CELLS = st.sampled_from(["", " ", "nan", "NaN", "x", "1e400", "-0", '"1"', "0", "0.5", ",", "\t"])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.integers(0, 29), st.integers(0, 12), CELLS), max_size=12),
       vendor=st.sampled_from(["motive", "nexus", "qualisys"]))
def test_damaged_exports_give_samples_or_a_table_error_never_a_traceback(tmp_path, edits, vendor):
    t, rotations = spinning(30)
    path = tmp_path / f"{vendor}.csv"
    if vendor == "motive":
        motive_csv(path, {"rig": rotations}, t)
        first_data, delimiter = 7, ","
    elif vendor == "nexus":
        nexus_csv(path, np.arange(1, 31), rotations, trajectories=False)
        first_data, delimiter = 12, ","
    else:
        qualisys_tsv(path, t, {"rig": rotations})
        first_data, delimiter = 11, "\t"
    lines = path.read_text().splitlines()
    for row, column, text in edits:
        k = first_data + min(row, len(t) - 1)  # a data row
        cells = lines[k].split(delimiter)
        cells[min(column, len(cells) - 1)] = text
        lines[k] = delimiter.join(cells)
    path.write_text("\n".join(lines) + "\n")
    try:
        table = read_table(path)
    except TableError:
        return
    assert table.quaternion is not None and len(table.quaternion) == len(table.t_s)
    assert len(table.t_s) + table.bad_rows + sum(table.invalid.values()) <= len(t)
