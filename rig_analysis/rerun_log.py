"""Rerun logging of a rig session: an ``.rrd`` file (and, with ``connect``, a live viewer at the
same time) laid out for the question "how fast does the nutation grow, and is the fit done".

One timeline, ``sim_time``: seconds after the first release (the spin-up before it is negative),
in every recording, live or replayed. The callers pass the rig's stamps [s]; what arrives before
the release is known is held and written once it is (with no release in the input: at close, with
the first stamp as the origin). No ``log_time`` timeline.

Entities (angles in degrees, unless stated):

- ``/plots/nutation/{measured,truth,fit,window}``: log10 of theta_nut [deg] (the exponential is a
  line): the analysis' windows (points), the truth, the final fit over its window and a bar
  marking that window.
- ``/plots/tnut/{estimate,lower,upper,truth}``: the running T_nut fit and its interval [s], and the
  truth fit over the same window.
- ``/plots/main_body/{measured,truth}``: phi, psi (R = Rx(phi) Ry(psi) Rz(lambda), body -> sensor).
- ``/plots/liquids/tankK``: q_x, q_y, q_z of liquid K minus its equilibrium (q_x = -alpha_K).
- ``/world``: the rig in 3D, de-spun (lambda removed) with phi, psi, the liquids' excursions from
  equilibrium and H's tilt magnified by :func:`magnification`; body axes, H, the spin-axis trail.
- ``/tilt``: the measured spin axis' tilt from the sensor frame's Z (x, y [deg], +y up), H's tilt,
  reference circles.
- ``/summary`` (the running fit, then the session's summary), ``/config`` (the rig's TOML),
  ``/events``.

Time series are decimated to ``max_rate_hz``, the 3D and tilt views to SPATIAL_RATE_HZ.
"""

# ruff: noqa: E402 - rerun is imported after RUST_LOG is set (below)
from __future__ import annotations

import errno
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd=off,re_sdk::recording_stream=off")
"""Set before rerun loads (it reads RUST_LOG once): hides the file sink's warning that a file
without manifest is slower to seek (RerunLog(manifest=False) chooses that) and the lines its
writer thread logs when a write fails (a full disk), which :meth:`RerunLog.close` reports as one
error instead; a user's RUST_LOG wins."""

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn

from rig_analysis.nutation import NutationSample, spin_axis
from rig_analysis.progress import note
from rig_analysis.recording.records import RecordingError
from rig_analysis.tnut import TnutEstimate
from rig_sim.config import RigConfig
from rig_sim.equilibrium import reference_frame, solve_equilibrium, tank_centers
from rig_sim.liquid import liquid_body
from rig_sim.rotations import euler_xyz_series

APPLICATION_ID = "spinrig"
TIMELINE = "sim_time"
DEFAULT_MAX_RATE_HZ = 10.0
"""Time series rate: 8 samples per nutation period of the nominal rig (1.25 Hz)."""
SPATIAL_RATE_HZ = 30.0
"""3D and tilt rate: 24 poses per coning period of the nominal rig, a smooth motion at 1x."""
BATCH_S = 5.0
"""Buffered rows are sent in chunks spanning at least this much sim time (a live viewer lags by it)."""
FLUSH_TIMEOUT_S = 10.0
"""Longest wait at close for a live viewer to take the rest of the data."""
FOOTER_MAGIC = b"RRF2FOOT"
"""Rerun's .rrd footer (written with the manifest): the magic, then a 4-byte version, end the file."""
FOOTER_TAIL_BYTES = len(FOOTER_MAGIC) + 4
FILE_WRITER_GONE = "File-writer"
"""How Rerun's flush error starts when its file writer thread has died (a write failed)."""

MAGNIFIED_TILT_DEG = 5.0
"""The initial nutation is drawn about this large in the 3D view (see :func:`magnification`)."""
NICE_FACTORS = (1, 2, 5)
TILT_FRAME_FACTOR = 4.0
"""The tilt view spans +-this times the initial nutation (H is tilted by it, the cone's radius grows from it)."""
DEFAULT_INITIAL_NUTATION_DEG = 0.1
"""Scale used before (or without) a configuration."""
LOG_KEY_STEP = 0.1
LOG_KEY_VALUES = 4
"""The theta_nut view's title converts this many log10 values, this far apart, to degrees."""
REFERENCE_CIRCLES = 4
AXIS_LABEL_AT = 0.88
"""Axis labels sit inside the outer circle (a label is centred on its point)."""
TILT_MARGIN = 1.12
"""The tilt view's bounds leave this much room around the outer circle for its labels."""
CIRCLE_POINTS = 121
MIN_THETA_DEG = 1e-6
"""theta_nut at or below this is left out of the log plot (zero has no logarithm)."""
TRAIL_S = 10.0
"""History shown in the tilt view [s]."""
DETAIL_S = 10.0
"""The oscillating angles (main body, liquids) are plotted over this long before the time cursor
[s]: 12 nutation periods of the nominal rig; over the whole run they would fill a band."""
LABEL_RATE_HZ = 1.0
"""Rate of the 3D view's H label (it follows H's tip, which hardly moves)."""
CONFIG_WAIT_S = 5.0
"""After the release, the sinks open without a configuration once the stamps are this far past it
[s] (the blueprint is laid out for the configuration's tanks and scales)."""
CONE_TRAIL_S = 2.0
"""History of the spin-axis trail in the 3D view [s]: a few coning periods."""
FROM_ORIGIN = frozenset({"/plots/nutation/measured", "/plots/nutation/truth"})
"""Plotted from the release on: before it the bearings hold the body (truth theta_nut = 0) and the
windows of the spin-up measure the sensor's noise, 1/50 of the nutation on the log scale."""
FIT_CURVE_POINTS = 200
WINDOW_BAR_DECADES = 0.01
"""The fit-window bar sits this far (log10 units) below the fit line's start."""

BODY_RADIUS_M = 0.25
BODY_LENGTH_M = 0.6
BODY_BOTTOM_M = -0.15
"""Drawn main body: a cylinder around Z from this height above the bearing [m]."""
AXIS_LENGTH_M = 0.55
"""Body axes drawn from the bearing [m]; the spin-axis trail is at the tip of Z."""
MOMENTUM_ARROW_M = 0.75
"""H drawn this long from the bearing [m], beyond the body Z axis so that both are seen."""
EYE_POSITION_M = (1.0, -0.75, 0.75)
EYE_TARGET_M = (0.0, 0.0, 0.2)
"""Camera: above and to the side, both tanks apart, the whole rig and H in the frame."""

MEASURED, TRUTH, FIT, BAND = (31, 119, 180), (44, 160, 44), (214, 39, 40), (255, 127, 14)
PHI = {"measured": (158, 202, 225), "truth": (31, 119, 180)}
PSI = {"measured": (253, 174, 107), "truth": (217, 72, 1)}
AXES = ((214, 39, 40), (44, 160, 44), (31, 119, 180))
"""x, y, z: red, green, blue everywhere (body axes, liquid angles)."""
MOMENTUM = (255, 127, 14)
LIQUID = (227, 119, 194)
GUIDE = (150, 150, 150)
BODY = (150, 150, 160, 120)


def magnification(config: RigConfig | None) -> float:
    """Factor (1, 2, 5, 10, 20, 50, ...) that draws the initial nutation about MAGNIFIED_TILT_DEG
    large in the 3D view (x50 for the presets' 0.1 deg); tilts and liquid excursions use it."""
    initial = config.run.initial_nutation_deg if config is not None else DEFAULT_INITIAL_NUTATION_DEG
    wanted = MAGNIFIED_TILT_DEG / initial if initial > 0 else 1.0
    exponent = 10 ** math.floor(math.log10(max(wanted, 1.0)))
    return float(max(f * exponent for f in NICE_FACTORS if f * exponent <= max(wanted, 1.0)))


def tilt_frame_deg(config: RigConfig | None) -> float:
    """Half-width of the tilt view [deg]."""
    initial = config.run.initial_nutation_deg if config is not None else DEFAULT_INITIAL_NUTATION_DEG
    return TILT_FRAME_FACTOR * (initial if initial > 0 else DEFAULT_INITIAL_NUTATION_DEG)


def _whole_run() -> rrb.TimeAxis:
    return rrb.TimeAxis(view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                 end=rrb.TimeRangeBoundary.infinite()))


def _before_cursor(seconds: float) -> dict[str, Any]:
    """TimeSeriesView options: the axis and the query both span ``seconds`` before the cursor."""
    window = rr.TimeRange(start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
                          end=rrb.TimeRangeBoundary.cursor_relative())
    return {"axis_x": rrb.TimeAxis(view_range=window), "time_ranges": [_last(seconds)]}


def log_scale_key(config: RigConfig | None) -> str:
    """'-1.0 = 0.10°, ...': log10 values around the initial nutation, in degrees."""
    initial = config.run.initial_nutation_deg if config is not None else DEFAULT_INITIAL_NUTATION_DEG
    start = math.floor(10 * math.log10(max(initial, MIN_THETA_DEG))) / 10
    return ", ".join(f"{v:.1f} = {10 ** v:.2g}°" for v in start + LOG_KEY_STEP * np.arange(LOG_KEY_VALUES))


def _last(seconds: float) -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def blueprint(config: RigConfig | None = None) -> rrb.Blueprint:
    """Plots of the whole run left (theta_nut, T_nut, angles); 3D rig, tilt, summary right."""
    k = magnification(config)
    bounds = TILT_MARGIN * tilt_frame_deg(config)
    numbers = [n for n, _ in config.numbered_tanks()] if config is not None else []
    whole_run = _whole_run()
    detail = _before_cursor(DETAIL_S)
    key = "xyz = rgb"
    liquids = [rrb.TimeSeriesView(name=f"liquid {n}: q − q_eq [°], {key}", origin=f"/plots/liquids/tank{n}",
                                  plot_legend=rrb.PlotLegend(visible=False), **detail) for n in numbers] or [
        rrb.TimeSeriesView(name=f"liquids: q − q_eq [°], {key}", origin="/plots/liquids", **detail)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(name=f"θ_nut, log scale: log10(θ_nut / 1°); {log_scale_key(config)}",
                                   origin="/plots/nutation", plot_legend=rrb.Corner2D.RightBottom, axis_x=whole_run),
                rrb.TimeSeriesView(name="T_nut [s]: running fit, 95 % interval, truth fit", origin="/plots/tnut",
                                   plot_legend=rrb.Corner2D.RightTop, axis_x=whole_run),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="main body φ blue, ψ orange [°]",
                                       origin="/plots/main_body", plot_legend=rrb.PlotLegend(visible=False), **detail),
                    *liquids,
                ),
                row_shares=[3, 3, 2],
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial3DView(
                        name=f"rig, spin removed; tilt and liquid motion x{k:g}", origin="/world",
                        eye_controls=rrb.EyeControls3D(position=EYE_POSITION_M, look_target=EYE_TARGET_M,
                                                       eye_up=(0.0, 0.0, 1.0)),
                        overrides={"/world/spin_axis_trail": rrb.VisibleTimeRanges([_last(CONE_TRAIL_S)]),
                                   "/world/rig/liquid_com": rrb.VisibleTimeRanges([_last(CONE_TRAIL_S)])},
                    ),
                    rrb.Spatial2DView(
                        name=f"measured spin-axis tilt [°], last {TRAIL_S:g} s", origin="/tilt",
                        visual_bounds=rrb.VisualBounds2D(x_range=[-bounds, bounds], y_range=[-bounds, bounds]),
                        time_ranges=[_last(TRAIL_S)],
                        overrides={"/tilt/angular_momentum": rrb.VisibleTimeRanges([_last(1.0 / SPATIAL_RATE_HZ)])},
                    ),
                    column_shares=[3, 2],
                ),
                rrb.Horizontal(
                    rrb.TextDocumentView(name="summary", origin="/summary"),
                    rrb.Tabs(rrb.TextLogView(name="events", origin="/events", columns=rrb.TextLogColumns(
                                 text_log_columns=[TextLogColumn("EntityPath", visible=False),
                                                   TextLogColumn("LogLevel"),
                                                   TextLogColumn("Body")])),
                             rrb.TextDocumentView(name="configuration", origin="/config")),
                    column_shares=[3, 2],
                ),
                row_shares=[3, 2],
            ),
            column_shares=[11, 9],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
    )


def _log10_deg(t_s: np.ndarray, theta_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, log10 theta_nut [deg]) of the rows with a theta_nut above MIN_THETA_DEG."""
    keep = np.asarray(theta_deg) > MIN_THETA_DEG
    return np.asarray(t_s)[keep], np.log10(np.asarray(theta_deg)[keep])


def _rx_ry_quaternions(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w), Rerun's order, of Rx(a) Ry(b) [rad]."""
    ca, sa, cb, sb = np.cos(a / 2), np.sin(a / 2), np.cos(b / 2), np.sin(b / 2)
    return np.column_stack([sa * cb, ca * sb, sa * sb, ca * cb])


def _rx_ry_z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3) Rx(a) Ry(b) e_z."""
    return np.column_stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])


def _circle(radius: float) -> np.ndarray:
    angle = np.linspace(0.0, 2 * math.pi, CIRCLE_POINTS)
    return radius * np.column_stack([np.cos(angle), np.sin(angle)])


def _tilt_xy_deg(direction: np.ndarray) -> np.ndarray:
    """(N, 2) tilt of unit vectors from Z [deg] in the direction they lean, y flipped for the
    2D view's downward y axis (so +y is drawn up)."""
    tilt = np.degrees(np.arctan2(np.hypot(direction[:, 0], direction[:, 1]), direction[:, 2]))
    azimuth = np.arctan2(direction[:, 1], direction[:, 0])
    return tilt[:, None] * np.column_stack([np.cos(azimuth), -np.sin(azimuth)])


@dataclass(frozen=True)
class _Liquids:
    """What the 3D view needs to place each liquid's c.m. (body frame)."""

    numbers: tuple[int, ...]
    centers_m: np.ndarray
    frames: np.ndarray
    """(n, 3, 3) liquid reference frame L0 -> body."""
    offsets_m: np.ndarray
    """Tank centre to liquid c.m. [m] (l_z of Eq. 1f)."""
    q_x_eq_rad: np.ndarray
    """Equilibrium q_x = -alpha [rad]."""
    radii_m: np.ndarray

    def direction(self, k: int, q_x: np.ndarray, q_y: np.ndarray) -> np.ndarray:
        """(N, 3) direction from tank k's centre to its liquid's c.m. at (q_x, q_y) [rad], body frame."""
        return _rx_ry_z(q_x, q_y) @ self.frames[k].T

    def com_m(self, k: int, q_x: np.ndarray, q_y: np.ndarray) -> np.ndarray:
        """(N, 3) c.m. of liquid k at (q_x, q_y) [rad] in the body frame (paper's Eq. 1f geometry)."""
        return self.centers_m[k] + self.offsets_m[k] * self.direction(k, q_x, q_y)

    def rods_m(self, k: int, q_x: np.ndarray, q_y: np.ndarray) -> np.ndarray:
        """(N, 2, 3) segments from tank k's centre to its wall towards the liquid's c.m."""
        ends = self.centers_m[k] + self.radii_m[k] * self.direction(k, q_x, q_y)
        return np.stack([np.broadcast_to(self.centers_m[k], ends.shape), ends], axis=1)


class RerunLog:
    """Writes one session to an .rrd file (and streams it to ``connect``, a viewer's gRPC address such
    as ``rerun+http://127.0.0.1:9876/proxy``; an unreachable viewer costs only a warning at close).

    ``manifest``: end the file with Rerun's chunk manifest (its footer, for random access). The
    file sink keeps each chunk's entry in memory until it writes the footer at close, so memory
    grows with the chunks sent (the analysis node at 10x: +199 MiB/h, docs/performance.md "Long
    runs"). Without it the file is a valid .rrd that the viewer opens alike, as Rerun advises for
    long-running streams (``rerun rrd optimize`` adds the footer afterwards). The analysis node,
    which runs until stopped, writes without; bounded runs (replay) with.

    A write that fails (a full disk) stops Rerun's file writer, which says so only in its own log:
    :meth:`close` finds out and raises the OSError, or, with ``on_failure`` (the analysis node's
    error log, whose file streams and is written in place), reports it there once; the file then
    holds what was written before.
    """

    def __init__(self, path: str | Path, recording_id: str, max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
                 connect: str | None = None, manifest: bool = True,
                 on_failure: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self.manifest = manifest
        self._on_failure = on_failure
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.touch()
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror}") from None
        try:  # an address Rerun cannot parse fails here, not at the release
            self._grpc = rr.GrpcSink(connect) if connect else None
        except RuntimeError as exc:
            raise RecordingError(f"cannot stream to {connect!r}: {exc}") from None
        self.recording_id = recording_id
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self.rec.set_log_time_enabled(False)
        self.min_period_s = 1.0 / max_rate_hz
        self.origin_s: float | None = None
        """Stamp of the first release [s]: sim_time 0. None until the sinks are open."""
        self._release_s: float | None = None
        self.config: RigConfig | None = None
        self._liquids: _Liquids | None = None
        self._k = magnification(None)
        self._first_s = math.inf
        self._last_s = -math.inf
        self._last_bucket: dict[str, float] = {}
        self._buffers: dict[str, tuple[Callable[[np.ndarray], Any], list[np.ndarray], list[np.ndarray]]] = {}
        self._held: list[tuple[float | None, str, Any]] = []
        """(stamp or None for static, path, archetype) logged before the origin is known."""

    # ---- time origin and sinks ---------------------------------------------------------------

    def mark_release(self, stamp_s: float) -> None:
        """A release at ``stamp_s`` [s]; the first one becomes sim_time 0."""
        if self._release_s is None:
            self._release_s = stamp_s
            self._maybe_open()

    def _maybe_open(self) -> None:
        """Open the sinks once the origin and the configuration are known (or CONFIG_WAIT_S later)."""
        if self.origin_s is None and self._release_s is not None and (
                self.config is not None or self._last_s - self._release_s >= CONFIG_WAIT_S):
            self._open(self._release_s)

    def _open(self, origin_s: float) -> None:
        self.origin_s = origin_s
        self._k = magnification(self.config)
        bp = blueprint(self.config)
        sinks = (rr.FileSink(str(self.path), write_footer=self.manifest),) + ((self._grpc,) if self._grpc else ())
        self.rec.set_sinks(*sinks, default_blueprint=bp)
        name = self.config.name if self.config is not None else "unknown rig"
        self.rec.send_recording_name(f"{name} ({self.recording_id})")
        self._static_scene()
        held, self._held = self._held, []
        for stamp, path, archetype in held:
            self._log(stamp, path, archetype)
        for path in list(self._buffers):
            self._send(path)

    def _log(self, stamp_s: float | None, path: str, archetype: Any) -> None:
        """Log now (static when ``stamp_s`` is None), or hold until the origin is known."""
        if self.origin_s is None:
            self._held.append((stamp_s, path, archetype))
        elif stamp_s is None:
            self.rec.log(path, archetype, static=True)
        else:
            self.rec.set_time(TIMELINE, duration=stamp_s - self.origin_s)
            self.rec.log(path, archetype)

    def _seen(self, t_s: np.ndarray) -> None:
        if len(t_s):
            self._first_s = min(self._first_s, float(np.min(t_s)))
            self._last_s = max(self._last_s, float(np.max(t_s)))
            self._maybe_open()

    # ---- buffered columns ----------------------------------------------------------------------

    def _queue(self, path: str, columns: Callable[[np.ndarray], Any], t_s: np.ndarray, values: np.ndarray) -> None:
        """Buffer rows (one value, vector or batch of points per stamp) for one send_columns call."""
        if not len(t_s):
            return
        _, times, rows = self._buffers.setdefault(path, (columns, [], []))
        times.append(np.asarray(t_s, dtype=float))
        rows.append(np.asarray(values, dtype=float))
        if self.origin_s is not None and times[-1][-1] - times[0][0] >= BATCH_S:
            self._send(path)

    def _send(self, path: str) -> None:
        columns, times, rows = self._buffers.pop(path)
        t, values = np.concatenate(times), np.concatenate(rows)
        if path in FROM_ORIGIN:
            t, values = t[t >= self.origin_s], values[t >= self.origin_s]
        if len(t):
            self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t - self.origin_s)],
                                  columns=columns(values))

    def _decimate(self, key: str, t_s: np.ndarray, period_s: float) -> np.ndarray:
        """Indices of the first sample in each period_s bucket of time, continuing across calls."""
        bucket = np.floor(np.asarray(t_s) / period_s + 1e-6)
        first = np.r_[True, bucket[1:] != bucket[:-1]] & (bucket > self._last_bucket.get(key, -math.inf))
        if first.any():
            self._last_bucket[key] = float(bucket[first][-1])
        return np.nonzero(first)[0]

    # ---- inputs ----------------------------------------------------------------------------------

    def log_config(self, config: RigConfig) -> None:
        """The rig's configuration: its TOML, the tanks and the liquids' equilibrium (static)."""
        self.config = config
        equilibrium = solve_equilibrium(config)
        centers = tank_centers(config)
        self._liquids = _Liquids(
            numbers=tuple(n for n, _ in config.numbered_tanks()),
            centers_m=centers,
            frames=np.array([reference_frame(c, equilibrium.axis_point_m) for c in centers]),
            offsets_m=np.array([liquid_body(t.radius_m, t.fill_height_m, config.liquid.density_kgm3).com_offset_m
                                for t in config.tanks]),
            q_x_eq_rad=-np.array(equilibrium.tilt_rad),
            radii_m=np.array([t.radius_m for t in config.tanks]),
        )
        self._log(None, "/config", rr.TextDocument(f"# Rig configuration: {config.name}\n\n```toml\n"
                                                   f"{config.to_toml()}```", media_type=rr.MediaType.MARKDOWN))
        labels = [f"tank {n}" for n in self._liquids.numbers]
        self._log(None, "/world/rig/tanks", rr.Ellipsoids3D(
            centers=centers, half_sizes=[[t.radius_m] * 3 for t in config.tanks], labels=labels,
            colors=[GUIDE], fill_mode="majorwireframe"))
        liquids = self._liquids
        self._log(None, "/world/rig/liquid_equilibrium", rr.LineStrips3D(
            [liquids.rods_m(k, liquids.q_x_eq_rad[k:k + 1], np.zeros(1))[0] for k in range(len(centers))],
            radii=0.002, colors=[GUIDE]))
        for number in self._liquids.numbers:
            self._log(None, f"/plots/liquids/tank{number}", rr.SeriesLines(
                names=[f"q_{number}x − q_eq", f"q_{number}y", f"q_{number}z"], colors=list(AXES)))
        self._maybe_open()

    def _static_scene(self) -> None:
        """Styles and the geometry that does not depend on the configuration."""
        k = self._k
        log = self._log
        log(None, "/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        log(None, "/plots/nutation/measured", rr.SeriesPoints(names="analysis windows", colors=[MEASURED],
                                                               markers="circle", marker_sizes=4.0))
        log(None, "/plots/nutation/truth", rr.SeriesLines(names="truth", colors=[TRUTH], widths=1.0))
        log(None, "/plots/nutation/fit", rr.SeriesLines(names="fit C exp(t/T_nut)", colors=[FIT], widths=2.5))
        for name, color, width in (("estimate", MEASURED, 2.5), ("lower", BAND, 1.5), ("upper", BAND, 1.5),
                                   ("truth", TRUTH, 1.5)):
            label = {"estimate": "T_nut estimate", "lower": "95 % interval", "upper": "95 % interval",
                     "truth": "truth fit, same window"}[name]
            log(None, f"/plots/tnut/{name}", rr.SeriesLines(names=label, colors=[color], widths=width))
        log(None, "/plots/main_body/measured", rr.SeriesPoints(
            names=["phi measured", "psi measured"], colors=[PHI["measured"], PSI["measured"]], marker_sizes=[1.5, 1.5]))
        log(None, "/plots/main_body/truth", rr.SeriesLines(
            names=["phi truth", "psi truth"], colors=[PHI["truth"], PSI["truth"]], widths=[1.5, 1.5]))
        log(None, "/world/rig/body", rr.Cylinders3D(
            lengths=[BODY_LENGTH_M], radii=[BODY_RADIUS_M], centers=[[0, 0, BODY_BOTTOM_M + 0.5 * BODY_LENGTH_M]],
            colors=[BODY], fill_mode="majorwireframe"))
        axes = AXIS_LENGTH_M * np.array([[0.5, 0, 0], [0, 0.5, 0], [0, 0, 1.0]])
        log(None, "/world/rig/axes", rr.Arrows3D(vectors=axes, colors=list(AXES), labels=["x_B", "y_B", "z_B (spin)"],
                                                 radii=0.006))
        log(None, "/world/angular_momentum", rr.Arrows3D.from_fields(colors=[MOMENTUM], radii=0.008))
        log(None, "/world/angular_momentum_label", rr.Points3D.from_fields(
            colors=[MOMENTUM], radii=0.0, labels=["H (truth)"]))
        log(None, "/world/spin_axis_trail", rr.Points3D.from_fields(colors=[AXES[2]], radii=0.004))
        log(None, "/world/rig/liquid_com", rr.Points3D.from_fields(colors=[LIQUID], radii=0.005))
        log(None, "/world/rig/liquid_axis", rr.LineStrips3D.from_fields(colors=[LIQUID], radii=0.003))
        log(None, "/world/note", rr.Points3D([[0.0, 0.0, BODY_BOTTOM_M - 0.12]], radii=0.0, labels=[
            f"spin removed; tilts and liquid motion x{k:g}"], colors=[GUIDE]))
        frame = tilt_frame_deg(self.config)
        radii = frame / REFERENCE_CIRCLES * np.arange(1, REFERENCE_CIRCLES + 1)
        line = 0.002 * frame
        log(None, "/tilt/circles", rr.LineStrips2D([_circle(r) for r in radii], colors=[GUIDE], radii=line))
        diagonal = radii[:, None] * np.array([[math.sqrt(0.5), -math.sqrt(0.5)]])  # up and right (y flipped)
        log(None, "/tilt/circle_labels", rr.Points2D(diagonal, radii=line, colors=[GUIDE],
                                                     labels=[f"{r:.2g}°" for r in radii]))
        log(None, "/tilt/axes", rr.LineStrips2D([[[-frame, 0], [frame, 0]], [[0, -frame], [0, frame]]],
                                                colors=[GUIDE], radii=line))
        log(None, "/tilt/axis_labels", rr.Points2D([[AXIS_LABEL_AT * frame, 0], [0, -AXIS_LABEL_AT * frame]],
                                                   radii=line, colors=[GUIDE],
                                                   labels=["x_s [deg]", "y_s [deg]"]))
        log(None, "/tilt/spin_axis", rr.Points2D.from_fields(radii=3 * line, colors=[MEASURED]))
        log(None, "/tilt/angular_momentum", rr.Points2D.from_fields(radii=8 * line, colors=[MOMENTUM],
                                                                    labels=["H (truth)"]))

    def log_attitude(self, t_s: np.ndarray, quaternion: np.ndarray) -> None:
        """Measured attitude (w, x, y, z), body -> sensor frame, at stamps t_s [s]."""
        self._seen(t_s)
        idx = self._decimate("attitude", t_s, self.min_period_s)
        if len(idx):
            euler = euler_xyz_series(np.ascontiguousarray(quaternion[idx]))
            self._queue("/plots/main_body/measured", lambda v: rr.Scalars.columns(scalars=v), t_s[idx],
                        np.degrees(euler[:, :2]))
        idx = self._decimate("tilt", t_s, 1.0 / SPATIAL_RATE_HZ)
        if len(idx):
            self._queue("/tilt/spin_axis", lambda v: rr.Points2D.columns(positions=v), t_s[idx],
                        _tilt_xy_deg(spin_axis(quaternion[idx])))

    def log_truth_state(self, t_s: np.ndarray, names: tuple[str, ...], position: np.ndarray) -> None:
        """Truth JointState columns: phi, psi, theta_nut and each liquid's q_x, q_y, q_z [rad]."""
        self._seen(t_s)
        column = {name: i for i, name in enumerate(names)}
        idx = self._decimate("truth_state", t_s, self.min_period_s)
        if len(idx):
            t, p = t_s[idx], position[idx]
            if "theta_nut" in column:
                self._queue("/plots/nutation/truth", lambda v: rr.Scalars.columns(scalars=v),
                            *_log10_deg(t, np.degrees(p[:, column["theta_nut"]])))
            if "phi" in column and "psi" in column:
                self._queue("/plots/main_body/truth", lambda v: rr.Scalars.columns(scalars=v), t,
                            np.degrees(p[:, [column["phi"], column["psi"]]]))
            if self._liquids is not None:
                for k, number in enumerate(self._liquids.numbers):
                    keys = [f"tank{number}_q{axis}" for axis in "xyz"]
                    if all(key in column for key in keys):
                        cols = [column[key] for key in keys]
                        relative = np.degrees(p[:, cols]) - [math.degrees(self._liquids.q_x_eq_rad[k]), 0.0, 0.0]
                        self._queue(f"/plots/liquids/tank{number}", lambda v: rr.Scalars.columns(scalars=v), t,
                                    relative)
        idx = self._decimate("spatial", t_s, 1.0 / SPATIAL_RATE_HZ)
        if len(idx) and "phi" in column and "psi" in column:
            self._spatial(t_s[idx], position[idx], column)

    def _spatial(self, t: np.ndarray, p: np.ndarray, column: dict[str, int]) -> None:
        """The de-spun rig with phi, psi and the liquids' excursions magnified."""
        k = self._k
        a, b = k * p[:, column["phi"]], k * p[:, column["psi"]]
        self._queue("/world/rig", lambda v: rr.Transform3D.columns(quaternion=v), t, _rx_ry_quaternions(a, b))
        self._queue("/world/spin_axis_trail", lambda v: rr.Points3D.columns(positions=v), t,
                    AXIS_LENGTH_M * _rx_ry_z(a, b))
        liquids = self._liquids
        if liquids is None:
            return
        coms, rods = [], []
        for n, number in enumerate(liquids.numbers):
            cols = [column.get(f"tank{number}_q{axis}") for axis in "xy"]
            if None in cols:
                return
            q_x = liquids.q_x_eq_rad[n] + k * (p[:, cols[0]] - liquids.q_x_eq_rad[n])
            coms.append(liquids.com_m(n, q_x, k * p[:, cols[1]]))
            rods.append(liquids.rods_m(n, q_x, k * p[:, cols[1]]))
        self._queue("/world/rig/liquid_com",
                    lambda v: rr.Points3D.columns(positions=v.reshape(-1, 3)).partition([v.shape[1]] * len(v)),
                    t, np.stack(coms, axis=1))
        self._queue("/world/rig/liquid_axis",
                    lambda v: rr.LineStrips3D.columns(strips=v.reshape(-1, 2, 3)).partition([v.shape[1]] * len(v)),
                    t, np.stack(rods, axis=1))

    def log_momentum(self, t_s: np.ndarray, h: np.ndarray) -> None:
        """Truth angular momentum H (sensor frame): its direction, tilt magnified, as a labelled arrow."""
        self._seen(t_s)
        idx = self._decimate("momentum", t_s, 1.0 / SPATIAL_RATE_HZ)
        if not len(idx):
            return
        norm = np.linalg.norm(h[idx], axis=1, keepdims=True)
        direction = h[idx] / np.where(norm > 0, norm, 1.0)
        b = np.arcsin(np.clip(direction[:, 0], -1.0, 1.0))
        a = np.arctan2(-direction[:, 1], direction[:, 2])  # direction = Rx(a) Ry(b) e_z
        tips = MOMENTUM_ARROW_M * _rx_ry_z(self._k * a, self._k * b)
        self._queue("/world/angular_momentum", lambda v: rr.Arrows3D.columns(vectors=v), t_s[idx], tips)
        labelled = self._decimate("momentum_label", t_s[idx], 1.0 / LABEL_RATE_HZ)
        self._queue("/world/angular_momentum_label", lambda v: rr.Points3D.columns(positions=v),
                    t_s[idx][labelled], tips[labelled])
        self._queue("/tilt/angular_momentum", lambda v: rr.Points2D.columns(positions=v), t_s[idx],
                    _tilt_xy_deg(direction))

    def log_nutation(self, samples: list[NutationSample]) -> None:
        """The analysis' theta_nut windows (log10 of degrees, at the windows' stamps)."""
        if samples:
            t = np.array([s.t_s for s in samples])
            self._seen(t)
            self._queue("/plots/nutation/measured", lambda v: rr.Scalars.columns(scalars=v),
                        *_log10_deg(t, np.degrees([s.theta_rad for s in samples])))

    def log_fit(self, stamp_s: float, fit: TnutEstimate, truth_t_nut_s: float | None,
                release_known: bool = True) -> None:
        """The running T_nut fit with its interval (and the truth fit), and a summary of it, at stamp_s;
        its window is relative to the release, or to the first sample if ``release_known`` is false."""
        lo, hi = fit.interval_s
        for name, value in (("estimate", fit.t_nut_s), ("lower", lo), ("upper", hi), ("truth", truth_t_nut_s)):
            if value is not None and math.isfinite(value):
                self._log(stamp_s, f"/plots/tnut/{name}", rr.Scalars(value))
        lines = [f"# Running T_nut fit: {fit.verdict}", "",
                 f"- {fit.message}",
                 f"- T_nut = {fit.t_nut_s:.1f} s, {100 * fit.confidence:.0f} % interval [{lo:.1f}, {hi:.1f}] s",
                 f"- C = {fit.c_deg:.4f} deg, fit window {fit.fit_start_s:.0f} .. {fit.fit_end_s:.0f} s after "
                 + ("release" if release_known else "the first sample (the release is unknown)")]
        if truth_t_nut_s is not None:
            lines.append(f"- truth fit, same window: {truth_t_nut_s:.1f} s "
                         f"(error {100 * (fit.t_nut_s / truth_t_nut_s - 1):+.2f} %)")
        self._log(stamp_s, "/summary", rr.TextDocument("\n".join(lines) + "\n", media_type=rr.MediaType.MARKDOWN))

    def log_event(self, stamp_s: float, text: str, level: str = "INFO") -> None:
        self._log(stamp_s, "/events", rr.TextLog(text, level=level))

    def log_final(self, fit: TnutEstimate, fit_origin_s: float, summary_markdown: str) -> None:
        """The fitted line over its window (t after ``fit_origin_s``, a stamp [s]), the window bar and
        the session's summary at the last stamp."""
        t = np.linspace(fit.fit_start_s, fit.fit_end_s, FIT_CURVE_POINTS)
        log_theta = math.log10(fit.c_deg) + t / (fit.t_nut_s * math.log(10.0))
        self._queue("/plots/nutation/fit", lambda v: rr.Scalars.columns(scalars=v), t + fit_origin_s, log_theta)
        self._log(None, "/plots/nutation/window", rr.SeriesLines(
            names=f"fit window {fit.fit_start_s:.0f} .. {fit.fit_end_s:.0f} s", colors=[FIT], widths=6.0))
        ends = np.array([fit.fit_start_s, fit.fit_end_s]) + fit_origin_s
        self._queue("/plots/nutation/window", lambda v: rr.Scalars.columns(scalars=v), ends,
                    np.full(2, log_theta[0] - WINDOW_BAR_DECADES))
        self._log(max(self._last_s, float(ends[-1])), "/summary",
                  rr.TextDocument(summary_markdown, media_type=rr.MediaType.MARKDOWN))

    def close(self) -> None:
        """Write everything still buffered (taking the first stamp as origin if no release came)
        and close the file; an OSError if the file could not be written to its end."""
        if self.origin_s is None:
            first = self._first_s if math.isfinite(self._first_s) else 0.0
            self._open(self._release_s if self._release_s is not None else first)
        for path in list(self._buffers):
            self._send(path)
        file_failed = False
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:
            file_failed = str(exc).startswith(FILE_WRITER_GONE)
            if not file_failed:  # the live viewer is gone; the file sink has everything
                note(f"rerun: {exc}")
        self.rec.disconnect()  # the file sink writes the footer (with the manifest) and closes
        if file_failed or (self.manifest and not _has_footer(self.path)):
            error = _write_error(self.path)
            if self._on_failure is None:
                raise error
            self._on_failure(f"cannot write {self.path}: {error.strerror or error}; the recording ended where the "
                             "write failed (the file holds what was written before)")


def _has_footer(path: Path) -> bool:
    """Whether the .rrd file ends with Rerun's footer: written to its end."""
    try:
        with path.open("rb") as stream:
            stream.seek(0, os.SEEK_END)
            size = stream.tell()
            stream.seek(max(0, size - FOOTER_TAIL_BYTES))
            return stream.read().startswith(FOOTER_MAGIC)
    except OSError:
        return False


def _write_error(path: Path) -> OSError:
    """Why Rerun's file writer stopped (it logs the reason only): the OSError of appending one byte
    to the file now, which is then undone (a full disk or ``ulimit -f`` fails it alike)."""
    try:
        size = path.stat().st_size
        try:
            with path.open("ab") as stream:
                stream.write(b"\0")
                stream.flush()
                os.fsync(stream.fileno())
        finally:
            os.truncate(path, size)
    except OSError as exc:
        return exc
    return OSError(errno.EIO, "the Rerun file writer stopped before the end")
