"""An identified friction model carried to another configuration (``predict``, ``uq``,
``sensitivity``, ``extrapolate`` with ``--identification FILE``; docs/identification.md).

The model gives the configuration's tanks their C* from the tanks, liquid and spin themselves (no
transfer rule): at the posterior median of its parameters (as ``simulate --identification`` and the
rig node), with the spread of ln C* over the file's posterior samples, and with the model's own
error, the log-normal sigma_c of C* measured by leave-one-out on the campaign
(rig_analysis.identification.model_error). A configuration outside the range of the campaign's
tests (viscosity, tank radius, fill, offset, spin, environment) is an extrapolation, reported with
its log distance: the model error is measured inside that range only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig_analysis.studies.transfer import Transfer, omega_p_hz, tank_geometry
from rig_analysis.studies.transfer_error import TransferUncertainty, coordinates
from rig_sim.config import RigConfig
from rig_sim.identification_file import (
    IdentificationFileError,
    friction_exponents,
    identified_cstar,
    median_parameters,
    model_record,
    read_identification,
    require_conventions,
)

RULE = "identified"
"""Transfer.rule of a C* that an identified model gives the flight."""
BAND = (0.025, 0.975)
"""The posterior interval of C* reported: 95 %."""
COORDINATE_LABELS = {"nu": "viscosity nu [m^2/s]", "radius": "tank radius R [m]", "fill_ratio": "fill H/R",
                     "offset": "tank offset r_0 [m]", "spin": "spin [rps]"}


@dataclass(frozen=True)
class IdentifiedFriction:
    """One model of an identification file, ready to give any configuration its C*."""

    source: str
    """``identification FILE`` for the output."""
    model: str
    campaign: str
    medians: dict[str, float]
    samples: dict[str, np.ndarray] = field(repr=False)
    """Posterior samples per parameter."""
    sigma_model: float
    """sigma_c [ln C*] from the campaign's leave-one-out residuals."""
    model_error_tests: int
    record: dict[str, Any] = field(repr=False)
    """The whole identification record."""

    @classmethod
    def from_file(cls, path: str | Path, model: str | None = None) -> IdentifiedFriction:
        """The file's ``model`` (default: its best); IdentificationFileError unless it has the model's
        posterior samples and leave-one-out model error (``identify --loo``)."""
        rec = read_identification(path)
        try:
            m = model_record(rec, model)
        except IdentificationFileError as exc:
            raise IdentificationFileError(f"identification file {path}: {exc}") from None
        error = m.get("model_error")
        if not error or error.get("sigma_ln_cstar") is None:
            raise IdentificationFileError(
                f"identification file {path}: model {m['name']!r} has no leave-one-out model error: run spinrig "
                "identify with --loo (a prediction without the model's own error would understate its uncertainty)")
        names = list(m["parameters"])
        samples = np.asarray(m.get("samples") or [], float)
        if samples.ndim != 2 or samples.shape[1] != len(names) or len(samples) < 2:
            raise IdentificationFileError(f"identification file {path}: model {m['name']!r} has no posterior samples")
        return cls(f"identification {path}", m["name"], str(rec.get("campaign")), median_parameters(m),
                   {k: samples[:, i] for i, k in enumerate(names)}, float(error["sigma_ln_cstar"]),
                   int(error.get("tests", 0)), rec)

    def check(self, config: RigConfig) -> None:
        """IdentificationFileError if the model cannot give ``config`` a C* (conventions, liquid, tanks)."""
        require_conventions(self.record, config)
        tank_geometry(config)
        identified_cstar(self.model, self.medians, config)

    def cstar(self, config: RigConfig) -> float:
        """C* of ``config``'s tanks at the posterior median parameters."""
        return float(identified_cstar(self.model, self.medians, config))

    def posterior_cstar(self, config: RigConfig) -> np.ndarray:
        """C* of ``config``'s tanks at every posterior sample."""
        return np.asarray(identified_cstar(self.model, self.samples, config), float)

    def sigma_posterior(self, config: RigConfig) -> float:
        """Standard deviation of ln C* over the posterior samples for ``config``."""
        return float(np.std(np.log(self.posterior_cstar(config))))

    def configure(self, config: RigConfig, cstar: float) -> RigConfig:
        """``config`` with C*_a = C*_s = ``cstar`` (friction.model = paper) and the campaign's exponents."""
        return config.replace({**friction_exponents(self.record), "friction.model": "paper", "friction.cstar_a": cstar,
                               "friction.cstar_s": cstar})

    def extrapolations(self, config: RigConfig) -> tuple[tuple[str, ...], dict[str, float]]:
        """(one sentence per coordinate outside the campaign's range, {coordinate: log distance})."""
        tests = self.record.get("tests", [])
        own = coordinates(config)
        notes, distance = [], {}
        for key, value in own.items():
            values = [t["coordinates"][key] for t in tests if "coordinates" in t]
            if not values:
                continue
            lo, hi = min(values), max(values)
            d = max(lo - value, value - hi, 0.0)
            distance[key] = d
            if d > 1e-9:
                notes.append(f"{COORDINATE_LABELS[key]} {math.exp(value):.4g} is outside the campaign's "
                             f"{math.exp(lo):.4g}..{math.exp(hi):.4g} (log distance {d:.3g}): an extrapolation; the "
                             "band holds the model error measured inside the campaign's range only")
        environments = {t.get("environment") for t in tests}
        if config.run.environment not in environments and None not in environments:
            notes.append(f"environment {config.run.environment}: the campaign's tests are all "
                         f"{', '.join(sorted(environments))} (the model's gravity dependence is extrapolated)")
        return tuple(notes), distance

    def transfer(self, config: RigConfig) -> Transfer:
        """The C* of ``config`` as a Transfer (rule RULE), with the model error as its error."""
        self.check(config)
        cstar = self.cstar(config)
        lo, hi = (float(v) for v in np.quantile(self.posterior_cstar(config), BAND))
        notes, distance = self.extrapolations(config)
        params = ", ".join(f"{k} = {v:.4g}" for k, v in self.medians.items())
        error = TransferUncertainty(self.sigma_model, {"model": self.sigma_model}, distance, notes)
        assumptions = (f"{self.model} identified on campaign {self.campaign!r}, at its posterior median: {params}",
                       f"C* {lo:.4g}..{hi:.4g} over the posterior (95 %), both modes (C*_a = C*_s)")
        caveat = (f"the model's own error, sigma_c = {self.sigma_model:.3g} of ln C*, comes from the leave-one-out "
                  f"residuals of the campaign's {self.model_error_tests} tests; it holds inside their range")
        return Transfer(RULE, f"C*_flight = C* of {self.model} at the flight's tanks, liquid and spin", None, None, 1.0,
                        cstar, (lo, hi), (None, omega_p_hz(config)), assumptions, caveat, error)
