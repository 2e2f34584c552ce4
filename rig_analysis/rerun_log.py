"""Rerun ``.rrd`` logging of a rig session on the ``sim_time`` timeline (explicit RecordingStream).

Entities: ``/plots/nutation/{measured,truth,fit}`` (deg), ``/plots/tnut/{estimate,lower,upper,truth}``
(s), ``/plots/main_body/{measured,truth}`` (phi, psi in deg), ``/plots/liquids/tankK`` (q_x, q_y,
q_z in deg), ``/world/rig`` (body attitude) with static geometry under it and the liquids' c.m.
(``/world/rig/liquid_com``), ``/world/angular_momentum``, ``/tilt/spin_axis`` (the spin axis'
tilt from the sensor frame's Z [deg], in the direction it leans), ``/events`` and ``/summary``. High-rate streams are decimated to ``max_rate_hz``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rig_analysis.recording.mcap import RecordingError
from rig_analysis.nutation import NutationSample, spin_axis
from rig_analysis.tnut import TnutEstimate
from rig_sim.config import RigConfig
from rig_sim.liquid import liquid_body
from rig_sim.equilibrium import reference_frame, solve_equilibrium, tank_centers
from rig_sim.rotations import euler_xyz_series

APPLICATION_ID = "spinrig"
TIMELINE = "sim_time"
DEFAULT_MAX_RATE_HZ = 10.0
MOMENTUM_ARROW_M = 0.5
"""Length of the angular momentum arrow in the 3D view [m]."""
TRAIL_S = 10.0
"""History shown in the spin-axis tilt view [s]."""
FIT_CURVE_POINTS = 200
BODY_RADIUS_M = 0.25
BODY_LENGTH_M = 0.6
COLORS = {"measured": [31, 119, 180], "truth": [44, 160, 44], "fit": [214, 39, 40], "band": [255, 127, 14]}


def blueprint() -> rrb.Blueprint:
    """The layout the viewer opens on: plots left, 3D rig and tilt trace right."""
    trail = rr.VisibleTimeRange(TIMELINE, start=rr.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
                                end=rr.TimeRangeBoundary.cursor_relative())
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(name="theta_nut [deg]: measured, truth, fit", origin="/plots/nutation"),
                rrb.TimeSeriesView(name="T_nut estimate and interval [s]", origin="/plots/tnut"),
                rrb.TimeSeriesView(name="main body phi, psi [deg]", origin="/plots/main_body"),
                rrb.TimeSeriesView(name="liquids q_x, q_y, q_z [deg]", origin="/plots/liquids"),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(name="rig", origin="/world"),
                rrb.Spatial2DView(name="spin-axis tilt [deg], last 10 s", origin="/tilt", time_ranges=trail),
                rrb.Tabs(rrb.TextDocumentView(name="summary", origin="/summary"),
                         rrb.TextLogView(name="events", origin="/events")),
                row_shares=[3, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=True,
    )


BATCH_S = 20.0
"""Buffered time-series data is sent in chunks spanning at least this much sim time."""


def _scalars(values: np.ndarray):
    return rr.Scalars.columns(scalars=values)


def _transforms(values: np.ndarray):
    return rr.Transform3D.columns(quaternion=values)


def _points2d(values: np.ndarray):
    return rr.Points2D.columns(positions=values)


def _points3d(values: np.ndarray):
    """values (rows, points per row, 3): one batch of points per time."""
    rows, per_row, _ = values.shape
    return rr.Points3D.columns(positions=values.reshape(-1, 3)).partition([per_row] * rows)


def _arrows(values: np.ndarray):
    return rr.Arrows3D.columns(vectors=values)


class RerunLog:
    """Writes one session to an .rrd file; times are seconds after the session's time origin."""

    def __init__(self, path: str | Path, recording_id: str, max_rate_hz: float = DEFAULT_MAX_RATE_HZ) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.touch()
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror}") from None
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self.rec.save(str(self.path), default_blueprint=blueprint())
        self.min_period_s = 1.0 / max_rate_hz
        self._last: dict[str, float] = {}
        self._geometry: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._buffers: dict[str, tuple[Any, list[np.ndarray], list[np.ndarray]]] = {}
        self._static()

    def _static(self) -> None:
        rec = self.rec
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        styles = {
            "/plots/nutation": (["measured", "truth", "fit"], ["measured", "truth", "fit"]),
            "/plots/tnut": (["estimate", "lower", "upper", "truth"], ["measured", "band", "band", "truth"]),
        }
        for parent, (names, colors) in styles.items():
            for name, color in zip(names, colors):
                rec.log(f"{parent}/{name}", rr.SeriesLines(names=name, colors=COLORS[color]), static=True)
        for name in ("measured", "truth"):
            rec.log(f"/plots/main_body/{name}", rr.SeriesLines(names=[f"phi {name}", f"psi {name}"]), static=True)
        rec.log("/world/rig/body", rr.Cylinders3D(lengths=[BODY_LENGTH_M], radii=[BODY_RADIUS_M],
                                                  centers=[[0, 0, 0.5 * BODY_LENGTH_M - 0.15]],
                                                  colors=[[150, 150, 160, 90]], fill_mode="majorwireframe"),
                static=True)

    def _queue(self, path: str, columns: Any, t_s: np.ndarray, values: np.ndarray) -> None:
        """Buffer rows: one value (or vector, or batch of points) per time."""
        _, times, rows = self._buffers.setdefault(path, (columns, [], []))
        times.append(np.asarray(t_s, dtype=float))
        rows.append(np.asarray(values, dtype=float))
        if times[-1][-1] - times[0][0] >= BATCH_S:
            self._send(path)

    def _send(self, path: str) -> None:
        columns, times, rows = self._buffers.pop(path)
        t = np.concatenate(times)
        if len(t):
            values = np.concatenate(rows)
            self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=columns(values))

    def _decimate(self, key: str, t_s: np.ndarray) -> np.ndarray:
        """Indices of the first sample in each min_period_s bucket of time, continuing across calls."""
        bucket = np.floor(np.asarray(t_s) / self.min_period_s + 1e-6)
        first = np.r_[True, bucket[1:] != bucket[:-1]] & (bucket > self._last.get(key, -math.inf))
        if first.any():
            self._last[key] = float(bucket[first][-1])
        return np.nonzero(first)[0]

    def log_config(self, config: RigConfig) -> None:
        """Static rig geometry: tanks in the body frame; liquid frames for the c.m. markers."""
        centers = tank_centers(config)
        equilibrium = solve_equilibrium(config)
        frames = np.array([reference_frame(c, equilibrium.axis_point_m) for c in centers])
        offsets = np.array([liquid_body(t.radius_m, t.fill_height_m, config.liquid.density_kgm3).com_offset_m
                            for t in config.tanks])
        self._geometry = (centers, frames, offsets)
        radii = [t.radius_m for t in config.tanks]
        labels = [f"tank{n}" for n, _ in config.numbered_tanks()]
        self.rec.log("/world/rig/tanks", rr.Ellipsoids3D(centers=centers, half_sizes=[[r, r, r] for r in radii],
                                                         labels=labels, fill_mode="majorwireframe"), static=True)
        for number, _ in config.numbered_tanks():
            self.rec.log(f"/plots/liquids/tank{number}",
                         rr.SeriesLines(names=[f"q_{number}x", f"q_{number}y", f"q_{number}z"]), static=True)
        self.rec.log("/summary", rr.TextDocument(f"# {config.name}\n\n```toml\n{config.to_toml()}```",
                                                 media_type=rr.MediaType.MARKDOWN), static=True)

    def log_attitude(self, t_s: np.ndarray, quaternion: np.ndarray) -> None:
        """Measured attitude (w, x, y, z), body -> sensor frame."""
        idx = self._decimate("attitude", t_s)
        if not len(idx):
            return
        t, q = t_s[idx], quaternion[idx]
        self._queue("/world/rig", _transforms, t, q[:, [1, 2, 3, 0]])
        euler = euler_xyz_series(np.ascontiguousarray(q))
        self._queue("/plots/main_body/measured", _scalars, t, np.degrees(euler[:, :2]))
        axis = spin_axis(q)
        tilt = np.arctan2(np.hypot(axis[:, 0], axis[:, 1]), axis[:, 2])  # from the sensor frame's Z
        azimuth = np.arctan2(axis[:, 1], axis[:, 0])
        self._queue("/tilt/spin_axis", _points2d, t,
                    np.degrees(tilt)[:, None] * np.column_stack([np.cos(azimuth), np.sin(azimuth)]))

    def log_truth_state(self, t_s: np.ndarray, names: tuple[str, ...], position: np.ndarray) -> None:
        """Truth JointState columns: phi, psi, theta_nut and each liquid's q_x, q_y, q_z [rad]."""
        idx = self._decimate("truth_state", t_s)
        if not len(idx):
            return
        t, p = t_s[idx], position[idx]
        column = {name: i for i, name in enumerate(names)}
        if "theta_nut" in column:
            self._queue("/plots/nutation/truth", _scalars, t, np.degrees(p[:, column["theta_nut"]]))
        if "phi" in column and "psi" in column:
            self._queue("/plots/main_body/truth", _scalars, t, np.degrees(p[:, [column["phi"], column["psi"]]]))
        numbers = sorted({n[4:].split("_")[0] for n in names if n.startswith("tank")}, key=int)
        coms = []
        for k, number in enumerate(numbers):
            cols = [column[f"tank{number}_q{axis}"] for axis in "xyz"]
            self._queue(f"/plots/liquids/tank{number}", _scalars, t, np.degrees(p[:, cols]))
            if self._geometry is not None and k < len(self._geometry[0]):
                centers, frames, offsets = self._geometry
                a, b = p[:, cols[0]], p[:, cols[1]]
                direction = np.column_stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
                coms.append(centers[k] + offsets[k] * direction @ frames[k].T)
        if coms:
            self._queue("/world/rig/liquid_com", _points3d, t, np.stack(coms, axis=1))

    def log_momentum(self, t_s: np.ndarray, h: np.ndarray) -> None:
        """Truth angular momentum (inertial) as a fixed-length arrow from the bearing."""
        idx = self._decimate("momentum", t_s)
        if not len(idx):
            return
        norm = np.linalg.norm(h[idx], axis=1, keepdims=True)
        self._queue("/world/angular_momentum", _arrows, t_s[idx], MOMENTUM_ARROW_M * h[idx] / np.where(norm > 0, norm, 1.0))

    def log_nutation(self, samples: list[NutationSample], origin_s: float) -> None:
        if samples:
            t = np.array([s.t_s for s in samples]) - origin_s
            self._queue("/plots/nutation/measured", _scalars, t, np.degrees([s.theta_rad for s in samples]))

    def log_fit(self, t_s: float, fit: TnutEstimate, truth_t_nut_s: float | None) -> None:
        """Running T_nut estimate with its interval (and the truth fit) at time t_s."""
        self.rec.set_time(TIMELINE, duration=t_s)
        lo, hi = fit.interval_s
        for name, value in (("estimate", fit.t_nut_s), ("lower", lo), ("upper", hi), ("truth", truth_t_nut_s)):
            if value is not None and math.isfinite(value):
                self.rec.log(f"/plots/tnut/{name}", rr.Scalars(value))

    def log_event(self, t_s: float, text: str, level: str = "INFO") -> None:
        self.rec.set_time(TIMELINE, duration=t_s)
        self.rec.log("/events", rr.TextLog(text, level=level))

    def log_final(self, fit: TnutEstimate, release_s: float, summary_markdown: str) -> None:
        """The fitted curve C exp(t/T) over the fit window, and the summary document."""
        t = np.linspace(fit.fit_start_s, fit.fit_end_s, FIT_CURVE_POINTS)
        self._queue("/plots/nutation/fit", _scalars, t + release_s, fit.c_deg * np.exp(t / fit.t_nut_s))
        self.rec.log("/summary", rr.TextDocument(summary_markdown, media_type=rr.MediaType.MARKDOWN), static=True)

    def close(self) -> None:
        for path in list(self._buffers):
            self._send(path)
        self.rec.flush()
        self.rec.disconnect()
