"""Attitude tables: CSV or TSV files from a camera's or an IMU's logger, one sample per row.

A header row names the columns (lines before it that start with ``#`` are skipped). Roles map to
columns with ``--columns ROLE=COLUMN,...``; a role not given is found by its common names
(compared in lower case, with ``.``, ``-``, ``/``, ``:`` and spaces as ``_``; a unit suffix such
as ``_ms``, ``[deg]`` or ``(s)`` is set aside and read as the column's unit):

- ``time``: t, time, timestamp, stamp, ts, __time, %time, header.stamp; or ``time_sec`` and
  ``time_nanosec``: ...stamp.sec and ...stamp.nanosec (two columns, as ROS 2 exports stamps);
- ``qw qx qy qz``, a quaternion: qw, q_w, quat_w, quaternion_w, orientation_w, rotation_w, rot_w,
  and any name ending in ``orientation.w``, ``rotation.w`` or ``quaternion.w`` (the order of the
  columns does not matter, only their names; q0..q3 are refused as ambiguous: name them);
- ``angle1 angle2 angle3``, Euler angles about the axes of ``--euler SEQ``, in its order
  (SciPy's Rotation convention: upper case intrinsic, R = R_1(angle1) R_2(angle2) R_3(angle3);
  lower case extrinsic, R = R_3(angle3) R_2(angle2) R_1(angle1)): roll, pitch, yaw (about x, y,
  z; default ``ZYX``, REP 103's R = Rz(yaw) Ry(pitch) Rx(roll)) or phi, psi, lambda (the paper's
  R = Rx(phi) Ry(psi) Rz(lambda); default ``XYZ``);
- ``wx wy wz``, body rates of a rates-only IMU: wx, omega_x, gyro_x, gyr_x, gx, rate_x, and names
  ending in ``angular_velocity.x``.

A quaternion wins over Euler angles, and both over rates. The attitude is the body's in the
sensor's frame, v_sensor = R v_body. Units: ``--time-unit s|ms|us|ns`` and ``--angle-unit
deg|rad`` (angles and rates, deg/s or rad/s), else the columns' unit suffixes, else s and rad.
Delimiter: ``--delimiter``, else tab for ``.tsv``/``.tab``, else the most frequent of ``,`` tab
``;`` ``|`` in the header line, else whitespace.

A wrong or missing column is a :class:`TableError` naming it. Rows that cannot be read (a cell
that is not a number, too few cells) are counted and dropped; rows with time going backwards or a
zero quaternion pass on to the analysis session, which drops and counts them.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig_analysis.recording.records import RecordingError

TABLE_SUFFIXES = (".csv", ".tsv", ".tab", ".txt")
TAB_SUFFIXES = (".tsv", ".tab")
QUATERNION = ("qw", "qx", "qy", "qz")
ANGLES = ("angle1", "angle2", "angle3")
RATES = ("wx", "wy", "wz")
TIME = "time"
SPLIT_TIME = ("time_sec", "time_nanosec")
ROLES = (TIME, *SPLIT_TIME, *QUATERNION, *ANGLES, *RATES)
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
"""Seconds per unit of ``--time-unit``."""
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
DELIMITER_NAMES = {"comma": ",", "tab": "\t", "\\t": "\t", "semicolon": ";", "pipe": "|", "space": None,
                   "whitespace": None}
"""Names ``--delimiter`` accepts besides a single character (None: runs of whitespace)."""
SNIFFED = (",", "\t", ";", "|")
MIN_SPACING_S = 1e-4
MAX_SPACING_S = 1.0
"""A median sample spacing outside these [s] means a wrong time unit: no attitude logger runs
faster than 10 kHz, and below 1 Hz a 4 s window holds too few samples for any estimate."""

_TIME_NAMES = {"t", "time", "timestamp", "stamp", "ts", "%time", "header_stamp", "field_header_stamp",
               "time_stamp", "sample_time"}
_NS_TIME_NAMES = {"%time", "field_header_stamp"}
"""ROS 1's ``rostopic echo -p`` writes these in nanoseconds."""
_QUATERNION_PREFIXES = ("q", "q_", "quat_", "quaternion_", "orientation_", "rotation_", "rot_")
_QUATERNION_SUFFIXES = ("_orientation_", "_rotation_", "_quaternion_")
_RATE_PREFIXES = ("w", "w_", "omega_", "gyro_", "gyr_", "g", "rate_", "angular_velocity_")
_RATE_SUFFIXES = ("_angular_velocity_",)
_EULER_FAMILIES = ((("roll", "pitch", "yaw"), "ZYX"), (("phi", "psi", "lambda"), "XYZ"))
"""Named Euler angles about x, y, z and their default sequence: REP 103's R = Rz(yaw) Ry(pitch)
Rx(roll); the paper's R = Rx(phi) Ry(psi) Rz(lambda)."""
_UNIT = re.compile(r"^(.*?)[\s_]*[\[(]\s*([^\])]*?)\s*[\])]\s*$|^(.*?)_(ns|us|ms|s|sec|deg|rad|degs|rads|dps)$",
                   re.IGNORECASE)
_TIME_UNIT_ALIASES = {"s": "s", "sec": "s", "secs": "s", "ms": "ms", "us": "us", "µs": "us", "ns": "ns"}
_ANGLE_UNIT_ALIASES = {"deg": "deg", "degs": "deg", "degree": "deg", "degrees": "deg", "deg/s": "deg", "dps": "deg",
                       "rad": "rad", "rads": "rad", "radian": "rad", "radians": "rad", "rad/s": "rad"}


class TableError(RecordingError):
    """A table that cannot be read as attitude samples: the message names the column or option."""


@dataclass(frozen=True)
class TableFormat:
    """How to read an attitude table (every field optional: found from the file where None)."""

    columns: Mapping[str, str] = field(default_factory=dict)
    """Role -> column name, e.g. {"time": "t_ms", "qw": "q0", ...} (roles: :data:`ROLES`)."""
    euler: str | None = None
    """Euler sequence for angle1..angle3, SciPy's convention (``ZYX`` intrinsic, ``xyz`` extrinsic)."""
    time_unit: str | None = None
    angle_unit: str | None = None
    delimiter: str | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.columns) - set(ROLES))
        if unknown:
            raise TableError(f"--columns: unknown role {unknown[0]!r} (roles: {', '.join(ROLES)})")
        if self.time_unit is not None and self.time_unit not in TIME_UNITS:
            raise TableError(f"--time-unit {self.time_unit!r} must be one of {', '.join(TIME_UNITS)}")
        if self.angle_unit is not None and self.angle_unit not in ANGLE_UNITS:
            raise TableError(f"--angle-unit {self.angle_unit!r} must be one of {', '.join(ANGLE_UNITS)}")
        if self.euler is not None and not re.fullmatch(r"(?!.*(.)\1)([xyz]{3}|[XYZ]{3})", self.euler):
            raise TableError(f"--euler {self.euler!r} must be three axes, no axis twice in a row, upper case "
                             "(intrinsic, e.g. ZYX) or lower case (extrinsic, e.g. xyz)")


def parse_columns(text: str) -> dict[str, str]:
    """``ROLE=COLUMN,ROLE=COLUMN`` -> {role: column}."""
    mapping: dict[str, str] = {}
    for item in (part.strip() for part in text.split(",") if part.strip()):
        role, sep, column = (s.strip() for s in item.partition("="))
        if not sep or not role or not column:
            raise TableError(f"--columns item {item!r} must be ROLE=COLUMN (roles: {', '.join(ROLES)})")
        if role in mapping:
            raise TableError(f"--columns names the role {role!r} twice")
        mapping[role] = column
    return mapping


@dataclass(frozen=True)
class Table:
    """Attitude samples read from a table."""

    path: Path
    t_s: np.ndarray
    """(N,) sample times [s], in the table's time base."""
    quaternion: np.ndarray | None
    """(N, 4) attitude (w, x, y, z), body -> sensor; None for a table of rates."""
    rates: np.ndarray | None
    """(N, 3) body rates in the IMU's frame [rad/s]; None for a table of attitudes."""
    columns: dict[str, str]
    """Role -> the column used."""
    source: str
    """What the columns hold, e.g. ``quaternion``, ``Euler ZYX [deg]``, ``body rates [rad/s]``."""
    bad_rows: int
    """Rows dropped because a cell was not a number or missing."""
    delimiter: str | None

    @property
    def container(self) -> str:
        return f"{'TSV' if self.delimiter == chr(9) else 'CSV'} table ({self.source})"


# ---- header --------------------------------------------------------------------------------


def _normalized(name: str) -> str:
    return re.sub(r"[\s.\-/:]+", "_", name.strip().lower()).strip("_") or name.strip().lower()


def _split_unit(name: str) -> tuple[str, str | None]:
    """(normalized name, unit or None): ``t [ms]`` -> (``t``, ``ms``), ``yaw_deg`` -> (``yaw``, ``deg``)."""
    match = _UNIT.match(name.strip())
    if match:
        base, unit = (match.group(1), match.group(2)) if match.group(1) is not None else (match.group(3),
                                                                                           match.group(4))
        if base.strip():
            return _normalized(base), unit.strip().lower()
    return _normalized(name), None


@dataclass
class _Header:
    names: list[str]
    bases: list[str]
    units: list[str | None]

    @classmethod
    def of(cls, names: list[str]) -> _Header:
        split = [_split_unit(n) for n in names]
        return cls(names, [b for b, _ in split], [u for _, u in split])

    def index(self, column: str, role: str, path: Path) -> int:
        if column not in self.names:
            raise TableError(f"{path}: column {column!r} ({role}) is not in the header (columns: "
                             f"{', '.join(self.names)})")
        if self.names.count(column) > 1:
            raise TableError(f"{path}: column {column!r} ({role}) appears {self.names.count(column)} times in the "
                             "header")
        return self.names.index(column)

    def find(self, role: str, matches, path: Path) -> int | None:
        """The one column whose normalized name ``matches``; None if none; TableError if several."""
        found = [i for i, base in enumerate(self.bases) if matches(base)]
        if len(found) > 1:
            raise TableError(f"{path}: columns {', '.join(repr(self.names[i]) for i in found)} all look like {role}: "
                             f"name one with --columns {role}=COLUMN")
        return found[0] if found else None


def _component_matcher(prefixes: Sequence[str], suffixes: Sequence[str], component: str):
    names = {p + component for p in prefixes}
    return lambda base: base in names or any(base.endswith(s + component) for s in suffixes)


def _auto(header: _Header, role: str, path: Path) -> int | None:
    if role == TIME:
        return header.find(role, lambda b: b in _TIME_NAMES, path)
    if role in SPLIT_TIME:
        ends = ("stamp_sec", "stamp_secs") if role == "time_sec" else ("stamp_nanosec", "stamp_nsec", "stamp_nsecs")
        return header.find(role, lambda b: b.endswith(ends), path)
    if role in QUATERNION:
        return header.find(role, _component_matcher(_QUATERNION_PREFIXES, _QUATERNION_SUFFIXES, role[1]), path)
    if role in RATES:
        return header.find(role, _component_matcher(_RATE_PREFIXES, _RATE_SUFFIXES, role[1]), path)
    return None


@dataclass
class _Layout:
    """Which column holds what."""

    time: list[int]
    """One column, or the sec and nanosec columns."""
    values: list[int]
    kind: str
    """``quaternion``, ``euler`` or ``rates``."""
    euler: str | None
    columns: dict[str, str]


@dataclass(frozen=True)
class _Kind:
    name: str
    """``quaternion``, ``euler`` or ``rates``."""
    roles: tuple[str, ...]
    euler: str | None = None
    named: tuple[str, str, str] | None = None
    """Auto-detected Euler angles: the names of the angles about x, y, z."""


def _layout(header: _Header, fmt: TableFormat, path: Path) -> _Layout:
    explicit = {role: header.index(column, role, path) for role, column in fmt.columns.items()}

    def column(role: str) -> int | None:
        return explicit[role] if role in explicit else _auto(header, role, path)

    kind = _kind(header, fmt, explicit, path)
    values = []
    for k, role in enumerate(kind.roles):
        if role in explicit or kind.named is None:
            index = column(role)
        else:
            index = _named_angle(header, kind, k, path)
        if index is None:
            raise TableError(f"{path}: no column for {role} (columns: {', '.join(header.names)}): name it with "
                             f"--columns {role}=COLUMN")
        values.append(index)
    time = column(TIME)
    found = [time] if time is not None else [column(role) for role in SPLIT_TIME]
    times = [i for i in found if i is not None]
    if len(times) != len(found):
        raise TableError(f"{path}: no time column (columns: {', '.join(header.names)}): name it with "
                         "--columns time=COLUMN")
    time_roles = [TIME] if len(times) == 1 else list(SPLIT_TIME)
    used = {role: header.names[i] for role, i in zip([*time_roles, *kind.roles], [*times, *values], strict=True)}
    return _Layout(times, values, kind.name, kind.euler, used)


def _kind(header: _Header, fmt: TableFormat, explicit: dict[str, int], path: Path) -> _Kind:
    """What the table holds: from the roles given, else from the names found."""
    for name, roles in (("quaternion", QUATERNION), ("euler", ANGLES), ("rates", RATES)):
        if any(role in explicit for role in roles):
            if name == "euler" and fmt.euler is None:
                raise TableError(f"{path}: --columns names Euler angles: give their sequence with --euler SEQ "
                                 "(e.g. ZYX intrinsic, xyz extrinsic)")
            return _Kind(name, roles, fmt.euler if name == "euler" else None)
    found = [role for role in QUATERNION if _auto(header, role, path) is not None]
    if found == list(QUATERNION):
        return _Kind("quaternion", QUATERNION)
    if found:
        missing = [role for role in QUATERNION if role not in found]
        raise TableError(f"{path}: no column for {', '.join(missing)} (found {', '.join(found)}; columns: "
                         f"{', '.join(header.names)}): name it with --columns {missing[0]}=COLUMN")
    for names, default in _EULER_FAMILIES:
        if all(header.find(n, _angle_matcher(n), path) is not None for n in names):
            return _Kind("euler", ANGLES, fmt.euler or default, names)
    if all(_auto(header, role, path) is not None for role in RATES):
        return _Kind("rates", RATES)
    if all(any(re.fullmatch(rf"q_?{k}", b) for b in header.bases) for k in "0123"):
        raise TableError(f"{path}: columns q0..q3 do not say which is w: name them, e.g. --columns "
                         "qw=q0,qx=q1,qy=q2,qz=q3 (w first) or qx=q0,qy=q1,qz=q2,qw=q3 (w last)")
    raise TableError(f"{path}: no attitude columns found (columns: {', '.join(header.names)}): name them with "
                     "--columns (qw, qx, qy, qz; or angle1, angle2, angle3 with --euler; or wx, wy, wz for rates)")


def _angle_matcher(name: str):
    return lambda base: base == name or base.endswith("_" + name)


def _named_angle(header: _Header, kind: _Kind, k: int, path: Path) -> int | None:
    """The column of the named angle (roll, yaw, phi ...) about axis ``kind.euler[k]``."""
    euler, named = kind.euler, kind.named
    assert euler is not None and named is not None, "auto-detected Euler angles have their sequence and names"
    if len(set(euler.lower())) < 3:
        raise TableError(f"{path}: --euler {euler} repeats an axis, so {', '.join(named)} cannot be "
                         "placed: name the columns with --columns angle1=...,angle2=...,angle3=...")
    name = named["xyz".index(euler[k].lower())]
    return header.find(name, _angle_matcher(name), path)


# ---- rows ----------------------------------------------------------------------------------


def _delimiter(fmt: TableFormat, path: Path, header_line: str) -> str | None:
    if fmt.delimiter is not None:
        if fmt.delimiter in DELIMITER_NAMES:
            return DELIMITER_NAMES[fmt.delimiter]
        if len(fmt.delimiter) != 1:
            raise TableError(f"--delimiter {fmt.delimiter!r} must be one character or one of "
                             f"{', '.join(DELIMITER_NAMES)}")
        return None if fmt.delimiter.isspace() and fmt.delimiter != "\t" else fmt.delimiter
    if path.suffix.lower() in TAB_SUFFIXES:
        return "\t"
    counts = {d: header_line.count(d) for d in SNIFFED}
    best = max(counts, key=counts.__getitem__)
    return best if counts[best] else (None if header_line.strip().count(" ") else ",")


def _lines(path: Path) -> Iterator[str]:
    try:
        with open(path, encoding="utf-8-sig", newline="") as handle:
            yield from handle
    except OSError as exc:
        raise TableError(f"cannot open {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise TableError(f"{path} is not a text table (byte {exc.start} is not UTF-8)") from None


def _rows(lines: Iterator[str], delimiter: str | None) -> Iterator[list[str]]:
    if delimiter is None:
        return (line.split() for line in lines)
    return csv.reader(lines, delimiter=delimiter, skipinitialspace=True)


def read_table(path: str | Path, fmt: TableFormat | None = None) -> Table:
    """Read an attitude table; TableError for a wrong or missing column or option."""
    path = Path(path)
    fmt = fmt or TableFormat()
    lines = _lines(path)
    header_line = next((line for line in lines if line.strip() and not line.lstrip().startswith("#")), None)
    if header_line is None:
        raise TableError(f"{path} is empty: a table needs a header row and samples")
    delimiter = _delimiter(fmt, path, header_line)
    names = [n.strip() for n in next(_rows(iter([header_line]), delimiter))]
    if all(_is_number(n) for n in names if n):
        raise TableError(f"{path}: the first row holds numbers, not column names: add a header row")
    header = _Header.of(names)
    layout = _layout(header, fmt, path)
    time_scale = TIME_UNITS[_time_unit(fmt, header, layout, path)]
    wanted = [*layout.time, *layout.values]
    last = max(wanted)
    values, bad = [], 0
    for row in _rows(lines, delimiter):
        if len(row) <= last:
            if any(cell.strip() for cell in row):
                bad += 1
            continue
        try:
            values.append([float(row[i]) for i in wanted])
        except ValueError:
            bad += 1
    data = np.array(values, dtype=float).reshape(len(values), len(wanted))
    if len(layout.time) == 2:
        t_s = data[:, 0] + data[:, 1] * 1e-9
        data = data[:, 2:]
    else:
        t_s = data[:, 0] * time_scale
        data = data[:, 1:]
    _check_spacing(t_s, fmt, path)
    quaternion = rates = None
    angle_unit = _angle_unit(fmt, header, layout, path)
    if layout.kind == "quaternion":
        quaternion = data
        source = "quaternion"
    elif layout.kind == "euler":
        assert layout.euler is not None, "an Euler layout has its sequence"
        quaternion = _from_euler(layout.euler, data * ANGLE_UNITS[angle_unit])
        source = f"Euler {layout.euler} [{angle_unit}]"
    else:
        rates = data * ANGLE_UNITS[angle_unit]
        source = f"body rates [{angle_unit}/s]"
    return Table(path, t_s, quaternion, rates, layout.columns, source, bad, delimiter)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _time_unit(fmt: TableFormat, header: _Header, layout: _Layout, path: Path) -> str:
    if fmt.time_unit is not None:
        return fmt.time_unit
    if len(layout.time) == 2:
        return "s"
    index = layout.time[0]
    unit = header.units[index]
    if unit is not None:
        if unit not in _TIME_UNIT_ALIASES:
            raise TableError(f"{path}: time column {header.names[index]!r} has the unit {unit!r}: give --time-unit "
                             f"({', '.join(TIME_UNITS)})")
        return _TIME_UNIT_ALIASES[unit]
    return "ns" if header.bases[index] in _NS_TIME_NAMES else "s"


def _angle_unit(fmt: TableFormat, header: _Header, layout: _Layout, path: Path) -> str:
    if fmt.angle_unit is not None or layout.kind == "quaternion":
        return fmt.angle_unit or "rad"
    given = (header.units[i] for i in layout.values)
    units = {_ANGLE_UNIT_ALIASES.get(unit, unit) for unit in given if unit is not None}
    if len(units) > 1 or not units <= set(ANGLE_UNITS):
        raise TableError(f"{path}: the angle columns have the units {', '.join(sorted(map(str, units)))}: give "
                         f"--angle-unit ({', '.join(ANGLE_UNITS)})")
    return units.pop() if units else "rad"


def _check_spacing(t_s: np.ndarray, fmt: TableFormat, path: Path) -> None:
    """A median spacing outside [MIN_SPACING_S, MAX_SPACING_S] is a wrong time unit."""
    steps = np.diff(t_s)
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if not len(steps):
        return
    spacing = float(np.median(steps))
    if not MIN_SPACING_S <= spacing <= MAX_SPACING_S:
        given = f"--time-unit {fmt.time_unit}" if fmt.time_unit else "the time unit (s unless the column says)"
        raise TableError(f"{path}: the samples are {spacing:.3g} s apart (median) with {given}: give the right "
                         f"--time-unit ({', '.join(TIME_UNITS)})")


def _from_euler(sequence: str, angles_rad: np.ndarray) -> np.ndarray:
    """(N, 4) (w, x, y, z) from (N, 3) Euler angles [rad] of ``sequence`` (SciPy's convention);
    rows with a non-finite angle give NaN."""
    from scipy.spatial.transform import Rotation

    out = np.full((len(angles_rad), 4), np.nan)
    finite = np.all(np.isfinite(angles_rad), axis=1)
    if finite.any():
        xyzw = Rotation.from_euler(sequence, angles_rad[finite]).as_quat()
        out[finite] = xyzw[:, [3, 0, 1, 2]]
    return out
