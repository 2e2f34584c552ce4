"""Calibration of the liquid friction C* to measured ground T_nut values (Sec. IV.C, V): the
measurements, the search for C*, the calibration with its spin scaling (Eq. 25 or fitted) and its
file. Extrapolating the calibrated system is rig_analysis.studies.extrapolation.

Duration policy: every T_nut here is the one ``spinrig simulate`` reports for the same
configuration (rig_analysis.studies.runs). The ``[run]`` section is used as given (by default
each run goes until theta_nut passes 15 deg, so the fit always spans theta_nut = 0.1 -> 15 deg,
about 5 T_nut), hence a calibration, its extrapolation and a plain simulation of the calibrated
configuration agree. A shorter ``run.duration_s`` is faster and moves T_nut by ~0.1 % (nominal:
309.2 s over 900 s against 309.5 s to 15 deg); use the same setting for calibration and
extrapolation.

C* is C*_s; C*_a follows with the configuration's ratio C*_a/C*_s (1 in every preset), and the
exponents N_a, N_s stay as configured.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, cast

from scipy.optimize import brentq

from rig_analysis.studies.batch import BatchOptions, Task, run_tasks
from rig_analysis.studies.runs import RunRecord, simulate_run
from rig_sim.aliases import with_cstar
from rig_sim.config import CSTAR_MAX, RigConfig
from rig_sim.errors import NoResult, SpinrigError
from rig_sim.liquid import EQ25_EXPONENT, scale_cstar_to_spin
from rig_sim.presets import physical_differences
from rig_sim.simulation import Progress

if TYPE_CHECKING:
    from rig_analysis.replay import InputOptions

CSTAR_RANGE = (1e-4, 0.1)
"""Default search range of C*. For the nominal rig (N = 1) T_nut falls monotonically with C* from
~15 600 s at 1e-4 to 33 s at 0.1, and has its minimum (~30 s) near C* = 0.25: beyond, the liquid
starts to lock to its tank and dissipates less. Other N need another range (N = 2: C* ~ 1-100)."""
TNUT_RTOL = 1e-3
"""A run with |ln(T_nut / T_target)| <= TNUT_RTOL ends a search: 0.1 %, inside the measured
intervals of the paper's tests and 5x the difference between the default duration and a 900 s
run; a narrower measured interval tightens it (:func:`search_rtol`)."""
INTERVAL_RESOLUTION = 10
"""A search resolves T_nut to at least 1/INTERVAL_RESOLUTION of the measured interval's half-width."""
SLOPE_HINT = 1.0
"""-d ln T_nut / d ln C* assumed for the first step (T_nut roughly proportional to 1/C*; the
nominal rig gives 0.70-1.00 over CSTAR_RANGE, 0.82 with N = 0.5, 1.06 with N = 2)."""
MAX_SEARCH_RUNS = 12
"""Most secant steps of one search, and most brentq iterations after them (a search typically
makes 2-4 runs in all)."""
BRENTQ_XTOL = 1e-3 * TNUT_RTOL
"""brentq's tolerance in ln C*. A search ends when a run lands within TNUT_RTOL; brentq stops on
its own first only if T_nut changes by more than TNUT_RTOL within this relative change of C* (a
jump), and the search then fails."""
FILE_FORMAT = "spinrig-calibration/1"
CALIBRATED_KEYS = ("friction.cstar_a", "friction.cstar_s", "run.spin_rps")
"""Keys a calibration sets: configurations differing only in these (and in
rig_sim.presets.NOT_PHYSICAL) are the same physical system."""


class CalibrationError(SpinrigError):
    """A calibration or extrapolation that cannot be made; the message says why and what to do."""


@dataclass(frozen=True)
class Measurement:
    """A measured ground T_nut with its uncertainty: a standard deviation or an interval."""

    t_nut_s: float
    sigma_s: float | None = None
    """One standard deviation [s]; the interval is then t_nut_s +- sigma_s (68 %)."""
    interval_s: tuple[float, float] | None = None
    """(lo, hi) [s] containing t_nut_s."""
    spin_rps: float | None = None
    """Spin rate of the test [rev/s]; None: the configuration's run.spin_rps."""
    confidence: float | None = None
    """Probability that T_nut lies in interval_s, for a fit's confidence interval; None: the
    interval's ends are bounds."""

    def __post_init__(self) -> None:
        t = self.t_nut_s
        if not (math.isfinite(t) and t > 0.0):
            raise CalibrationError(f"measured T_nut = {t:g} s must be a positive number")
        if self.sigma_s is not None and self.interval_s is not None:
            raise CalibrationError("give the measurement's sigma or its interval, not both")
        if self.sigma_s is not None and not 0.0 < self.sigma_s < t:
            raise CalibrationError(f"sigma = {self.sigma_s:g} s must lie between 0 and T_nut = {t:g} s")
        if self.interval_s is not None:
            lo, hi = self.interval_s
            if not 0.0 < lo <= t <= hi < math.inf:
                raise CalibrationError(
                    f"interval {lo:g}..{hi:g} s must be positive, finite and contain T_nut = {t:g} s")
        if self.spin_rps is not None and not self.spin_rps > 0.0:
            raise CalibrationError(f"spin rate = {self.spin_rps:g} rps must be > 0")
        if self.confidence is not None and not (self.interval_s is not None and 0.0 < self.confidence < 1.0):
            raise CalibrationError(f"confidence = {self.confidence:g} needs an interval and must lie between 0 and 1")

    @classmethod
    def from_interval(cls, lo_s: float, hi_s: float, spin_rps: float | None = None) -> Measurement:
        """A measurement known as an interval; T_nut is its midpoint."""
        return cls(0.5 * (lo_s + hi_s), interval_s=(lo_s, hi_s), spin_rps=spin_rps)

    @property
    def bounds_s(self) -> tuple[float, float] | None:
        """(lo, hi) [s]: the interval, or t_nut_s -+ sigma_s; None for an exact value."""
        if self.interval_s is not None:
            return self.interval_s
        if self.sigma_s is not None:
            return self.t_nut_s - self.sigma_s, self.t_nut_s + self.sigma_s
        return None

    @property
    def bounds_meaning(self) -> str:
        """What bounds_s is: ``1 sigma``, ``95 % confidence``, or '' (bounds as given, or none)."""
        if self.sigma_s is not None:
            return "1 sigma"
        return f"{100 * self.confidence:g} % confidence" if self.confidence is not None else ""


def measurement_from_recording(path: str, ground: RigConfig | None = None,
                               options: InputOptions | None = None) -> Measurement:
    """The converged T_nut fit of a recorded ground test (rig_analysis.replay, read with
    ``options``) as a Measurement at the rig's spin rate, with the fit's confidence interval (95 %)
    and its confidence. The rig is the one the recording carries (/rig/config), which must then be
    ``ground``'s physical system (CALIBRATED_KEYS aside), else ``ground``."""
    from rig_analysis.replay import InputOptions, analyse_recording

    if options is None:
        options = InputOptions(rig=ground)
    analysis = analyse_recording(path, None, options)
    recorded = analysis.config if analysis.config_recorded else None
    rig = recorded or ground
    if rig is None:
        raise CalibrationError(f"{path} records no rig configuration (/rig/config): its system and spin rate "
                               "are unknown; give the rig's configuration")
    if recorded is not None and ground is not None:
        difference = system_difference(recorded, ground)
        if difference:
            raise CalibrationError(f"{path} was recorded on another system than {ground.name!r}: {difference}")
    fit = analysis.fit
    if fit is None:
        raise NoResult(f"{analysis.no_fit_reason}; nothing to calibrate to")
    if fit.verdict != "converged":
        raise CalibrationError(f"the T_nut fit of {path} is {fit.verdict} ({fit.message}): "
                               "calibrate only to a converged fit")
    lo, hi = fit.interval_s
    return Measurement(fit.t_nut_s, interval_s=(lo, hi), spin_rps=rig.run.spin_rps, confidence=fit.confidence)


def parse_tnut(text: str, sigma_s: float | None = None, spin_rps: float | None = None) -> Measurement:
    """A measured T_nut: ``S`` (with an optional sigma) or ``LO..HI`` [s]."""
    lo, sep, hi = text.partition("..")
    try:
        if sep:
            if sigma_s is not None:
                raise CalibrationError(f"T_nut {text!r} is an interval: give no sigma with it")
            return Measurement.from_interval(float(lo), float(hi), spin_rps)
        return Measurement(float(text), sigma_s, spin_rps=spin_rps)
    except ValueError:
        raise CalibrationError(f"T_nut {text!r} must be seconds (e.g. 309.9) or an interval LO..HI") from None


def parse_measurement(text: str) -> Measurement:
    """``SPIN_RPS:TNUT[:SIGMA]``, TNUT a number or LO..HI."""
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        spin, sigma = float(parts[0]), float(parts[2]) if len(parts) == 3 else None
    except ValueError:
        raise CalibrationError(f"--measurement {text!r} must be SPIN_RPS:TNUT[:SIGMA], e.g. 2:1050..1120") from None
    return parse_tnut(parts[1], sigma, spin)


def parse_cstar_range(text: str | None) -> tuple[float, float]:
    """``LO:HI``; None: calibration.CSTAR_RANGE."""
    if text is None:
        return CSTAR_RANGE
    lo, _, hi = text.partition(":")
    try:
        return float(lo), float(hi)
    except ValueError:
        raise CalibrationError(f"--cstar-range {text!r} must be LO:HI, e.g. 1e-4:0.1") from None




def require_ground(config: RigConfig) -> None:
    """Raise unless ``config`` is a ground (gas-bearing) case."""
    if config.is_space:
        raise CalibrationError(
            f"{config.name!r} is a free-space case (run.environment = space); calibration and extrapolation start "
            "from the ground rig: give a ground preset such as nominal, or --set run.environment=ground")


class _Converged(Exception):
    """Ends a search: the run at log_cstar is within TNUT_RTOL of the target (brentq itself has
    no tolerance on the function value)."""

    def __init__(self, log_cstar: float) -> None:
        super().__init__(log_cstar)
        self.log_cstar = log_cstar


class CstarSearch:
    """Root finding of ln T_nut(ln C*) = ln T_target for one ground configuration.

    Secant steps in (ln C*, ln T_nut) from the configuration's own C* until a run lands within
    TNUT_RTOL of the target; once two runs bracket the target, scipy's brentq finishes. Every run
    is kept, so later targets (the interval ends) start from them and usually need one run each.
    """

    def __init__(self, config: RigConfig, cstar_range: tuple[float, float] = CSTAR_RANGE,
                 progress: Progress | None = None, on_run: Callable[[RunRecord], None] | None = None) -> None:
        require_ground(config)
        lo, hi = cstar_range
        if not 0.0 < lo < hi <= CSTAR_MAX:
            raise CalibrationError(f"C* range {lo:g}..{hi:g} must satisfy 0 < lo < hi <= {CSTAR_MAX:g} "
                                   "(friction.cstar_a's bound)")
        self.config = config
        self.cstar_range = cstar_range
        self.progress = progress
        self.on_run = on_run
        self._runs: dict[float, RunRecord] = {}
        """Every run made, by ln C*."""

    @property
    def runs(self) -> list[RunRecord]:
        """Every run made, in order."""
        return list(self._runs.values())

    def solve(self, t_target_s: float, role: str = "search", rtol: float = TNUT_RTOL) -> RunRecord:
        """The run whose simulated T_nut is t_target_s within ``rtol`` (in ln T); new runs get ``role``."""
        target = math.log(t_target_s)
        lo, hi = (math.log(c) for c in self.cstar_range)

        def residual(x: float) -> float:
            r = self._log_t(x, role) - target
            if abs(r) <= rtol:
                raise _Converged(x)
            return r

        if not self._runs:
            self._log_t(min(max(math.log(self.config.friction.cstar_s), lo), hi), role)
        try:
            for _ in range(MAX_SEARCH_RUNS):
                points = sorted((x, math.log(run.t_nut_s)) for x, run in self._runs.items())
                self._check_monotone(points)
                residual(min(points, key=lambda p: abs(p[1] - target))[0])
                too_slow = [x for x, y in points if y > target]
                too_fast = [x for x, y in points if y < target]
                if too_slow and too_fast:
                    self._bracketed(residual, max(too_slow), min(too_fast), t_target_s, rtol)
                x_next = min(max(self._secant(points, target), lo), hi)
                if x_next in self._runs:
                    raise self._unreachable(t_target_s, role)
                residual(x_next)
        except _Converged as done:
            return self._runs[done.log_cstar]
        raise CalibrationError(f"no C* found for T_nut = {t_target_s:g} s after {MAX_SEARCH_RUNS} runs")

    def _bracketed(self, residual: Callable[[float], float], a: float, b: float, t_target_s: float,
                   rtol: float) -> NoReturn:
        """brentq between ln C* = a and b; ends by _Converged or fails (brentq returns only runs
        outside ``rtol``, residual having raised on the others)."""
        try:
            xtol = BRENTQ_XTOL * rtol / TNUT_RTOL
            x = cast(float, brentq(residual, a, b, xtol=xtol, maxiter=MAX_SEARCH_RUNS))  # full_output=False
        except RuntimeError:  # maxiter reached
            raise CalibrationError(
                f"no C* between {math.exp(a):.6g} and {math.exp(b):.6g} gives T_nut = {t_target_s:g} s within "
                f"{100 * rtol:g} % after {MAX_SEARCH_RUNS} brentq iterations") from None
        raise CalibrationError(
            f"T_nut jumps across {t_target_s:g} s near C* = {math.exp(x):.6g} on {self.config.name!r}: "
            f"no C* gives it within {100 * rtol:g} %")

    def _log_t(self, log_cstar: float, role: str) -> float:
        """ln T_nut at ln C* (simulated once per value); refuses a decaying nutation."""
        if log_cstar not in self._runs:
            run = simulate_run(with_cstar(self.config, math.exp(log_cstar)), role, self.progress)
            if self.on_run is not None:
                self.on_run(run)
            if not (math.isfinite(run.t_nut_s) and run.t_nut_s > 0.0):
                raise CalibrationError(
                    f"the nutation decays at C* = {run.cstar:.4g} on {self.config.name!r} (T_nut = "
                    f"{run.t_nut_s:.4g} s): this rig is stable (oblate spinner); nothing to calibrate")
            self._runs[log_cstar] = run
        return math.log(self._runs[log_cstar].t_nut_s)

    @staticmethod
    def _secant(points: list[tuple[float, float]], target: float) -> float:
        """Next ln C* from the two runs nearest the target (one run: slope -SLOPE_HINT)."""
        near = sorted(points, key=lambda p: abs(p[1] - target))[:2]
        (x1, y1), *rest = near
        slope = (rest[0][1] - y1) / (rest[0][0] - x1) if rest else -SLOPE_HINT
        return x1 + (target - y1) / slope

    def _check_monotone(self, points: list[tuple[float, float]]) -> None:
        for (x1, y1), (x2, y2) in itertools.pairwise(points):
            if y2 >= y1:
                raise CalibrationError(
                    f"T_nut does not fall as C* grows on {self.config.name!r}: {math.exp(y1):.4g} s at "
                    f"C* = {math.exp(x1):.4g}, {math.exp(y2):.4g} s at C* = {math.exp(x2):.4g}; "
                    "calibrate within a C* range where it does (--cstar-range)")

    def _unreachable(self, t_target_s: float, role: str) -> CalibrationError:
        lo, hi = self.cstar_range
        t_hi_cstar, t_lo_cstar = (math.exp(self._log_t(math.log(c), role)) for c in (hi, lo))
        return CalibrationError(
            f"no C* in {lo:g}..{hi:g} gives T_nut = {t_target_s:.4g} s on {self.config.name!r}: reachable are "
            f"{t_hi_cstar:.4g} s (C* = {hi:g}) to {t_lo_cstar:.4g} s (C* = {lo:g}); T_nut falls as C* grows. "
            "Check the measurement and the configuration, or widen --cstar-range")


@dataclass(frozen=True)
class PointCalibration:
    """C* calibrated to one measurement at one spin rate."""

    measurement: Measurement
    spin_rps: float
    cstar: float
    t_nut_s: float
    """Simulated T_nut [s] at cstar (equals the measured value within TNUT_RTOL)."""
    cstar_interval: tuple[float, float] | None
    """(lo, hi): C* at the measurement's upper and lower T_nut (T_nut falls as C* grows)."""
    t_nut_interval_s: tuple[float, float] | None
    """(lo, hi) [s]: simulated T_nut at cstar_interval's (hi, lo)."""


def search_rtol(measurement: Measurement) -> float:
    """The search tolerance in ln T_nut for ``measurement``: TNUT_RTOL, or a tenth
    (INTERVAL_RESOLUTION) of its interval's half-width in ln T if that is smaller, so that the C*
    interval never collapses below what the measurement resolves."""
    if measurement.bounds_s is None:
        return TNUT_RTOL
    lo, hi = measurement.bounds_s
    return min(TNUT_RTOL, math.log(hi / lo) / (2.0 * INTERVAL_RESOLUTION))


def calibrate_point(config: RigConfig, measurement: Measurement, cstar_range: tuple[float, float] = CSTAR_RANGE,
                    progress: Progress | None = None, on_run: Callable[[RunRecord], None] | None = None,
                    ) -> tuple[PointCalibration, list[RunRecord]]:
    """C* (and its interval) for which ground ``config`` gives the measured T_nut; the measurement
    is taken at the configuration's spin rate."""
    spin = config.run.spin_rps
    if measurement.spin_rps not in (None, spin):
        raise CalibrationError(f"measurement at {measurement.spin_rps:g} rps, configuration at {spin:g} rps")
    measurement = dataclasses.replace(measurement, spin_rps=spin)
    search = CstarSearch(config, cstar_range, progress, on_run)
    rtol = search_rtol(measurement)
    best = search.solve(measurement.t_nut_s, rtol=rtol)
    cstar_interval = t_interval = None
    if measurement.bounds_s is not None:
        t_lo, t_hi = measurement.bounds_s
        slow, fast = search.solve(t_hi, "interval", rtol), search.solve(t_lo, "interval", rtol)
        cstar_interval, t_interval = (slow.cstar, fast.cstar), (fast.t_nut_s, slow.t_nut_s)
    point = PointCalibration(measurement, spin, best.cstar, best.t_nut_s, cstar_interval, t_interval)
    return point, search.runs


@dataclass(frozen=True)
class Calibration:
    """Calibrated friction of a ground configuration, from one or more measurements.

    The first measurement is the reference: its spin rate and C* are in ``config``. With several
    spin rates (each once), C* proportional to spin^-k is fitted through the reference point
    (least squares in ln C* against ln spin); with one, k = 1/2 (Eq. 25).
    """

    config: RigConfig
    points: tuple[PointCalibration, ...]
    runs: tuple[RunRecord, ...]
    cstar_range: tuple[float, float] = CSTAR_RANGE

    def __post_init__(self) -> None:
        if not self.points:
            raise CalibrationError("a calibration needs at least one point")
        require_distinct_spins([p.spin_rps for p in self.points])

    def __repr__(self) -> str:
        ref = self.reference
        interval = "" if ref.cstar_interval is None else " ({:.4g} to {:.4g})".format(*ref.cstar_interval)
        return (f"Calibration({self.config.name!r}, C* = {ref.cstar:.4g}{interval} at {ref.spin_rps:g} rps, "
                f"k = {self.spin_exponent:.3g}, {len(self.points)} point(s), {len(self.runs)} runs)")

    @property
    def reference(self) -> PointCalibration:
        return self.points[0]

    @property
    def fits_spin_exponent(self) -> bool:
        return len(self.points) > 1

    @property
    def spin_exponent(self) -> float:
        """k in C* proportional to spin^-k: fitted, or Eq. (25)'s 1/2."""
        return self._exponent([p.cstar for p in self.points])

    def _exponent(self, cstars: Sequence[float]) -> float:
        """k fitted to the points' spin rates and ``cstars``, or Eq. (25)'s."""
        if not self.fits_spin_exponent:
            return EQ25_EXPONENT
        return _fit_exponent([p.spin_rps for p in self.points], cstars)

    @property
    def spin_exponent_interval(self) -> tuple[float, float] | None:
        """Range of the fitted k over every combination of the points' C* interval ends."""
        if not self.fits_spin_exponent:
            return None
        return _corner_range(self.points, self._exponent)

    def cstar_at(self, spin_rps: float) -> tuple[float, tuple[float, float] | None]:
        """C* and its interval at another spin rate (Eq. 25, or the fitted power law)."""
        spin0 = self.reference.spin_rps

        def scaled(cstars: Sequence[float]) -> float:
            return scale_cstar_to_spin(cstars[0], spin0, spin_rps, self._exponent(cstars))

        return scaled([p.cstar for p in self.points]), _corner_range(self.points, scaled)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (the calibration file and ``spinrig calibrate --json``)."""
        ref = self.reference
        return {
            "format": FILE_FORMAT,
            "name": self.config.name,
            "spin_rps": ref.spin_rps,
            "cstar": ref.cstar,
            "cstar_interval": ref.cstar_interval,
            "cstar_a": self.config.friction.cstar_a,
            "cstar_s": self.config.friction.cstar_s,
            "n_a": self.config.friction.n_a,
            "n_s": self.config.friction.n_s,
            "ground_t_nut_s": ref.t_nut_s,
            "ground_t_nut_interval_s": ref.t_nut_interval_s,
            "spin_exponent": self.spin_exponent,
            "spin_exponent_interval": self.spin_exponent_interval,
            "spin_scaling": "fitted" if self.fits_spin_exponent else "Eq. (25)",
            "points": [_point_dict(p) for p in self.points],
            "cstar_range": list(self.cstar_range),
            "runs": [dataclasses.asdict(r) for r in self.runs],
            "config": self.config.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Calibration:
        if data.get("format") != FILE_FORMAT:
            raise CalibrationError(
                f"not a spinrig calibration (format {data.get('format')!r}, expected {FILE_FORMAT!r})")
        points = tuple(
            PointCalibration(
                Measurement(p["measured_t_nut_s"], p["measured_sigma_s"], _pair(p["measured_interval_s"]),
                            p["spin_rps"], p.get("measured_confidence")),
                float(p["spin_rps"]), float(p["cstar"]), float(p["t_nut_s"]), _pair(p["cstar_interval"]),
                _pair(p["t_nut_interval_s"]))
            for p in data["points"])
        runs = tuple(RunRecord(**r) for r in data["runs"])
        cstar_lo, cstar_hi = data["cstar_range"]
        return cls(RigConfig.from_dict(data["config"]), points, runs, (float(cstar_lo), float(cstar_hi)))


def calibrate(config: RigConfig, measurements: Sequence[Measurement], cstar_range: tuple[float, float] = CSTAR_RANGE,
              jobs: int = 1, progress: Progress | None = None,
              on_run: Callable[[RunRecord], None] | None = None) -> Calibration:
    """Calibrate C* of ground ``config`` to the measurements (one search per measurement).

    Several measurements are calibrated on ``jobs`` workers (rig_analysis.studies.batch; progress and on_run
    then report after each measurement, not per run). Each search starts from the configuration's C*, scaled
    by Eq. (25) to the measurement's spin rate.
    """
    require_ground(config)
    if not measurements:
        raise CalibrationError("no measurement given")
    spins = [m.spin_rps or config.run.spin_rps for m in measurements]
    require_distinct_spins(spins)
    cstar0 = config.friction.cstar_s
    configs = [with_cstar(config.replace({"run.spin_rps": w}), scale_cstar_to_spin(cstar0, config.run.spin_rps, w))
               for w in spins]
    if len(measurements) == 1 or jobs <= 1:
        results = [calibrate_point(c, m, cstar_range, progress, on_run)
                   for c, m in zip(configs, measurements, strict=True)]
    else:
        tasks = {str(i): Task(calibrate_point, (c, m, cstar_range), {"spin_rps": c.run.spin_rps, "t_nut_s": m.t_nut_s})
                 for i, (c, m) in enumerate(zip(configs, measurements, strict=True))}
        done = run_tasks(tasks, BatchOptions(jobs=jobs), stop_on_failure=True).results
        results = [done[str(i)] for i in range(len(tasks))]
        for run in (r for _, runs in results for r in runs):
            if on_run is not None:
                on_run(run)
    points = tuple(p for p, _ in results)
    runs = tuple(r for _, rs in results for r in rs)
    return Calibration(with_cstar(configs[0], points[0].cstar), points, runs, cstar_range)


def require_distinct_spins(spins: Sequence[float]) -> None:
    """Raise if a spin rate repeats (one measurement per spin rate, with its interval)."""
    repeated = sorted({w for w in spins if spins.count(w) > 1})
    if repeated:
        raise CalibrationError(
            f"more than one measurement at {', '.join(f'{w:g}' for w in repeated)} rps: give one measurement per "
            "spin rate (with its interval); two or more spin rates fit C* ~ spin^-k")


def system_difference(config: RigConfig, other: RigConfig) -> str:
    """How two configurations differ as physical systems (CALIBRATED_KEYS aside); '' if not."""
    differ = physical_differences(config, other, ignore=CALIBRATED_KEYS)
    if not differ:
        return ""
    key = differ[0]
    return (f"{', '.join(differ)} differ ({key} = {config.flat().get(key)} against "
            f"{other.flat().get(key)})")


def require_same_system(config: RigConfig, calibration: Calibration) -> None:
    """Raise unless ``config`` is the calibrated physical system (CALIBRATED_KEYS aside)."""
    difference = system_difference(config, calibration.config)
    if difference:
        raise CalibrationError(
            f"{config.name!r} is not the calibrated system {calibration.config.name!r}: {difference}; "
            "omit GROUND_PRESET_OR_TOML to use the calibration's, or give --cstar")


CALIBRATION_MAX_BYTES = 1 << 20
"""Largest calibration file read [bytes]: one is a few KB (a config, a few points and runs)."""


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a calibration can hold")


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file written by ``spinrig calibrate --out``: every number finite (JSON's
    NaN and Infinity refused), C* and T_nut positive, the configuration's C* that of its reference
    point, its spin rate the point's."""
    try:
        with Path(path).open("rb") as stream:
            data = stream.read(CALIBRATION_MAX_BYTES + 1)
        if len(data) > CALIBRATION_MAX_BYTES:
            raise CalibrationError(f"{path} is larger than {CALIBRATION_MAX_BYTES} bytes: not a calibration file")
        calibration = Calibration.from_dict(json.loads(data, parse_constant=_no_constant))
    except OSError as exc:
        raise CalibrationError(f"cannot read the calibration file {path}: {exc.strerror}") from exc
    except SpinrigError as exc:
        raise CalibrationError(f"{path}: {exc}") from exc
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, RecursionError) as exc:
        raise CalibrationError(f"{path} is not a spinrig calibration file ({exc!r})") from exc
    _check_calibration(calibration, path)
    return calibration


def _check_calibration(calibration: Calibration, path: str | Path) -> None:
    """Numbers a calibration file must hold (it is JSON: anyone can edit it)."""
    problems = []
    for i, p in enumerate(calibration.points):
        named = [("cstar", p.cstar), ("t_nut_s", p.t_nut_s), ("spin_rps", p.spin_rps)]
        named += [(f"{key}[{j}]", v) for key, pair in (("cstar_interval", p.cstar_interval),
                                                        ("t_nut_interval_s", p.t_nut_interval_s))
                  if pair is not None for j, v in enumerate(pair)]
        problems += [f"points[{i}].{key} = {v!r} must be a positive number" for key, v in named
                     if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0.0)]
        for key, pair in (("cstar_interval", p.cstar_interval), ("t_nut_interval_s", p.t_nut_interval_s)):
            if pair is not None and not pair[0] <= pair[1]:
                problems.append(f"points[{i}].{key} = {list(pair)} must have lo <= hi")
    lo, hi = calibration.cstar_range
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi <= CSTAR_MAX):
        problems.append(f"cstar_range = {[lo, hi]} must satisfy 0 < lo < hi <= {CSTAR_MAX:g}")
    ref, config = calibration.reference, calibration.config
    if not problems and not math.isclose(config.friction.cstar_s, ref.cstar, rel_tol=1e-9):
        problems.append(f"config friction.cstar_s = {config.friction.cstar_s!r} is not the calibrated C* = "
                        f"{ref.cstar!r} of points[0]")
    if not problems and config.run.spin_rps != ref.spin_rps:
        problems.append(f"config run.spin_rps = {config.run.spin_rps!r} is not points[0].spin_rps = {ref.spin_rps!r}")
    if problems:
        raise CalibrationError(f"{path} is not a valid calibration: {'; '.join(problems)}")


def _fit_exponent(spins: Sequence[float], cstars: Sequence[float]) -> float:
    """k of C* = C*_0 (spin/spin_0)^-k, least squares in logs through the first point."""
    dx = [math.log(w / spins[0]) for w in spins[1:]]
    dy = [math.log(c / cstars[0]) for c in cstars[1:]]
    return -sum(x * y for x, y in zip(dx, dy, strict=True)) / sum(x * x for x in dx)


def _corner_range(points: Sequence[PointCalibration], func: Callable[[Sequence[float]], float],
                  ) -> tuple[float, float] | None:
    """(min, max) of func(C* per point) over every combination of the points' interval ends
    (exact for functions monotone in each ln C*, as the power-law fit is)."""
    if all(p.cstar_interval is None for p in points):
        return None
    values = [func(c) for c in itertools.product(*(p.cstar_interval or (p.cstar,) for p in points))]
    return min(values), max(values)


def _point_dict(p: PointCalibration) -> dict[str, Any]:
    m = p.measurement
    return {"spin_rps": p.spin_rps, "measured_t_nut_s": m.t_nut_s, "measured_sigma_s": m.sigma_s,
            "measured_interval_s": m.interval_s, "measured_confidence": m.confidence,
            "measured_bounds_s": m.bounds_s, "measured_bounds_meaning": m.bounds_meaning, "cstar": p.cstar,
            "cstar_interval": p.cstar_interval, "t_nut_s": p.t_nut_s, "t_nut_interval_s": p.t_nut_interval_s}


def _pair(value: Any) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))
