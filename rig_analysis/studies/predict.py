"""T_nut of a spacecraft in orbit: its own configuration with C* transferred from the rig
(rig_analysis.studies.transfer) or given by an identified model
(rig_analysis.identification.identified_friction), simulated at that C*, at its interval ends and
at the ends of the band with the transfer's (or the model's) own error."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

from rig_analysis.studies.batch import SERIAL, BatchOptions, Runner, Task
from rig_analysis.studies.runs import RunRecord, simulate_run
from rig_analysis.studies.transfer import RigCstar, Transfer, TransferError, flight_with_cstar, transfer
from rig_analysis.studies.uncertainty import interval_distribution
from rig_sim.config import RigConfig

if TYPE_CHECKING:
    from rig_analysis.identification.identified_friction import IdentifiedFriction

BAND = (0.05, 0.95)
"""The quantiles of predict's band: 5 % and 95 %, as uq's."""
Z_BAND = NormalDist().inv_cdf(BAND[1])


@dataclass(frozen=True)
class Prediction:
    """The flight T_nut with the C* interval and the transfer's measured error carried through.

    A negative T_nut is a decay (an oblate spinner: the liquid damps the nutation);
    decay_time_constant_s is then -T_nut, the e-folding time of theta_nut a damper is sized by.
    """

    flight: RigConfig = field(repr=False)
    """The flight configuration with the transferred (central) C*."""
    transfer: Transfer = field(repr=False)
    rig_source: str | None
    """Where the rig's C* came from (``calibration FILE``, ``C* given``), None without a rig."""
    t_nut_s: float
    t_nut_interval_s: tuple[float, float] | None
    """(lo, hi) [s]: the 5-95 % band of T_nut with the calibration's C* interval and the transfer's
    measured error (log-normal sigmas in quadrature), simulated at the band's C* ends."""
    t_nut_cstar_interval_s: tuple[float, float] | None
    """(lo, hi) [s]: T_nut at the transferred C* interval's ends alone (the calibration's)."""
    sigma_calibration: float | None
    """Log-normal sigma of C* from the calibration's interval (uniform bounds: ln(hi/lo) / 2 sqrt 3)."""
    sigma_transfer: float | None
    """Log-normal sigma of C*_flight from the rule's error on the campaign (transfer_error), or the
    identified model's own error (its leave-one-out sigma_c)."""
    runs: tuple[RunRecord, ...] = field(repr=False)
    share_names: tuple[str, str] = ("calibration", "transfer")
    """What sigma_calibration and sigma_transfer are: ``identification`` and ``model error`` for an
    identified model."""

    @property
    def decays(self) -> bool:
        return self.t_nut_s < 0.0

    def __repr__(self) -> str:
        band = "" if self.t_nut_interval_s is None else " ({:.1f} to {:.1f})".format(*self.t_nut_interval_s)
        return (f"Prediction({self.flight.name!r}, rule {self.transfer.rule}, C* {self.transfer.cstar:.4g}, "
                f"T_nut {self.t_nut_s:.1f}{band} s{', a decay' if self.decays else ''})")

    @property
    def decay_time_constant_s(self) -> float | None:
        """-T_nut [s] if the nutation decays, else None."""
        return -self.t_nut_s if self.decays else None

    @property
    def shares(self) -> dict[str, float]:
        """Share of the variance of ln C*_flight: calibration (or identification) and transfer (or model error)."""
        parts = dict(zip(self.share_names, (self.sigma_calibration or 0.0, self.sigma_transfer or 0.0), strict=True))
        total = sum(v**2 for v in parts.values())
        return {k: v**2 / total for k, v in parts.items()} if total > 0.0 else {}

    def to_dict(self) -> dict[str, Any]:
        run = self.flight.run
        return {"name": self.flight.name, "environment": run.environment, "spin_rps": run.spin_rps,
                "liquid": self.flight.liquid.name, "rig_source": self.rig_source, **self.transfer.to_dict(),
                "regime": "decay" if self.decays else "growth", "t_nut_s": self.t_nut_s,
                "decay_time_constant_s": self.decay_time_constant_s, "t_nut_interval_s": self.t_nut_interval_s,
                "band_quantiles": list(BAND), "t_nut_cstar_interval_s": self.t_nut_cstar_interval_s,
                "sigma_calibration": self.sigma_calibration, "sigma_transfer": self.sigma_transfer,
                "variance_shares": self.shares, "runs": [dataclasses.asdict(r) for r in self.runs]}


def require_space(flight: RigConfig) -> None:
    """Raise unless ``flight`` is a free-space case (an orbit prediction)."""
    if not flight.is_space:
        raise TransferError(f"{flight.name!r} is a ground case: predict is for the spacecraft in orbit; set "
                            "run.environment = \"space\" (--set run.environment=space), or use extrapolate for the "
                            "rig itself")


def calibration_sigma(rig: RigCstar | None, interval: tuple[float, float] | None) -> float | None:
    """Log-normal sigma of C* from its interval: +-1 sigma, a confidence interval, or bounds
    (uniform: the standard deviation of ln C*, ln(hi/lo) / (2 sqrt 3))."""
    if interval is None:
        return None
    m = rig.calibration.reference.measurement if rig is not None and rig.calibration is not None else None
    distribution = interval_distribution(math.sqrt(interval[0] * interval[1]), interval,
                                         m.sigma_s if m else None, m.confidence if m else None)
    if distribution.kind == "lognormal":
        return distribution.b
    return math.log(interval[1] / interval[0]) / (2.0 * math.sqrt(3.0))


def predict(flight: RigConfig, rig: RigCstar | None, rule: str | None, options: BatchOptions = SERIAL,
            on_run: Callable[[RunRecord], None] | None = None, note: Callable[[str], None] | None = None,
            given_interval: tuple[float, float] | None = None, identified: IdentifiedFriction | None = None,
            orbit: bool = True) -> Prediction:
    """Transfer C* to ``flight`` by ``rule`` and simulate it at C*, at its interval ends and at
    the ends of the 5-95 % band that adds the transfer's measured error (rig None: the flight's own
    C*, within ``given_interval`` if known). With ``identified``: C* from the identified model
    instead, its posterior's spread and its model error in the band. ``orbit``: refuse a ground
    flight (``extrapolate`` predicts the rig itself on the ground at another spin)."""
    if orbit:
        require_space(flight)
    if identified is not None:
        result = identified.transfer(flight)
        sigma_cal: float | None = identified.sigma_posterior(flight)
        names = ("identification", "model error")

        def configure(cstar: float) -> RigConfig:
            return identified.configure(flight, cstar)
    else:
        result = transfer(rig, flight, rule, given_interval=given_interval)
        sigma_cal = calibration_sigma(rig, result.cstar_interval)
        names = ("calibration", "transfer")

        def configure(cstar: float) -> RigConfig:
            return flight_with_cstar(flight, rig, cstar)
    sigma_tr = result.error.sigma if result.error is not None else None
    total = math.hypot(sigma_cal or 0.0, sigma_tr or 0.0)
    cstars = {"point": result.cstar}
    if result.cstar_interval:
        cstars |= {"interval high": result.cstar_interval[1], "interval low": result.cstar_interval[0]}
    if total > 0.0:
        cstars |= {"band high": result.cstar * math.exp(Z_BAND * total),
                   "band low": result.cstar * math.exp(-Z_BAND * total)}
    tasks = {key: Task(simulate_run, (configure(c), "target"), {"cstar": c}) for key, c in cstars.items()}

    def on_done(_key: str, run: RunRecord, _done: int, _total: int) -> None:
        if on_run is not None:
            on_run(run)

    with Runner(options, len(tasks), note) as runner:
        runs = runner.run(tasks, on_done, stop_on_failure=True).results

    def ends(low: str, high: str) -> tuple[float, float] | None:
        if low not in runs:
            return None
        a, b = sorted((runs[low].t_nut_s, runs[high].t_nut_s))
        return a, b

    cstar_interval = ends("interval low", "interval high")
    band = ends("band low", "band high") or cstar_interval
    source = identified.source if identified is not None else rig.source if rig else None
    return Prediction(configure(result.cstar), result, source, runs["point"].t_nut_s, band, cstar_interval, sigma_cal,
                      sigma_tr, tuple(runs[k] for k in cstars), names)
