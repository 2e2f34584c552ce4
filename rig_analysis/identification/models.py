"""The friction models ``spinrig identify`` fits, as maps from their free parameters to the C* that
each test's liquid gets (rig_sim.friction_models), and to the configuration keys that set them.

Every model here gives both modes one C* (C*_a = C*_s) per test, so a test's T_nut depends on its
parameters only through that one number: the surrogate (rig_analysis.identification.surrogate) is
a curve T_nut(C*) per test, and a model is a map theta -> C* per test, evaluated in closed form.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.identification.campaign import IdentificationError
from rig_sim.friction_models import (
    boundary_term,
    ekman_number,
    gravity_tilt_factor,
    internal_term,
    physical_lever_factor,
    tank_offset_m,
)
from rig_sim.identification_file import REFERENCE_SPIN_RPS, friction_overrides
from rig_sim.liquid import EQ25_EXPONENT

if TYPE_CHECKING:
    from rig_analysis.identification.campaign import Campaign, CampaignTest
    from rig_sim.config import RigConfig



@dataclass(frozen=True)
class Parameter:
    """A free parameter: name, unit, and the bounds of its log-uniform prior."""

    name: str
    unit: str
    low: float
    high: float
    doc: str
    liquid: str | None = None
    """The liquid it belongs to (per-liquid parameters), None if shared by every test."""


class IdModel:
    """A model's free parameters over one campaign: ``cstar(theta)`` per test, and the keys."""

    name = ""
    description = ""

    def __init__(self, campaign: Campaign) -> None:
        self.campaign = campaign
        self.parameters: tuple[Parameter, ...] = ()

    def cstar(self, theta: np.ndarray) -> np.ndarray:
        """C* of every test, shape (n, tests), for parameters ``theta`` of shape (n, parameters)."""
        raise NotImplementedError

    def overrides(self, theta: np.ndarray, config: RigConfig) -> dict[str, Any]:
        """Configuration keys that give ``config`` this model with ``theta`` (one parameter vector),
        as an identification file gives them (rig_sim.identification_file.friction_overrides)."""
        return friction_overrides(self.name, {p.name: float(v) for p, v in zip(self.parameters, theta, strict=True)},
                                  config)

    def check_counts(self) -> None:
        """IdentificationError unless each parameter is constrained by more tests than parameters."""
        tests = self.campaign.tests
        for liquid in {p.liquid for p in self.parameters}:
            own = [p for p in self.parameters if p.liquid == liquid]
            scope = [t for t in tests if liquid is None or t.liquid == liquid]
            if len(own) >= len(scope):
                names = ", ".join(p.name for p in own)
                label = f"liquid {liquid!r}" if liquid else "the campaign"
                where = scope[-1].name if scope else tests[-1].name
                plural = "s" if len(own) > 1 else ""
                raise IdentificationError(
                    f"test {where!r}: liquid.name: model {self.name!r} has {len(own)} free parameter{plural} ({names}) "
                    f"for the {len(scope)} test{'s' if len(scope) > 1 else ''} of {label}; it needs more tests than "
                    "free parameters")


class PaperModel(IdModel):
    """The paper's model: one C* per liquid at 2 rps, scaled to other spins by Eq. (25)."""

    name = "paper"
    description = "the paper's model: one C* per liquid (at 2 rps; Eq. 25 to other spins), geometry-blind"

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        liquids = sorted(campaign.liquids)
        self.parameters = tuple(Parameter(f"cstar_{liq}", "1", 1e-4, 0.1, f"C* of {liq} at {REFERENCE_SPIN_RPS:g} rps",
                                          liquid=liq) for liq in liquids)
        self._matrix = np.zeros((len(self.parameters), len(campaign.tests)))
        for j, test in enumerate(campaign.tests):
            spin = test.config.run.spin_rps
            self._matrix[liquids.index(test.liquid), j] = (REFERENCE_SPIN_RPS / spin) ** EQ25_EXPONENT

    def cstar(self, theta: np.ndarray) -> np.ndarray:
        return np.atleast_2d(theta) @ self._matrix


class BoundaryInternalModel(IdModel):
    """friction.model = boundary_internal: c_b and c_i shared by every liquid (rig_sim.friction_models)."""

    name = "boundary_internal"
    description = "boundary layer (Stokes, ~ E^1/2) + internal motion (~ (R/r_0)^1/2, viscosity-free)"

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.parameters = (
            Parameter("boundary_gain", "1", 1e-3, 10.0, "c_b, boundary-layer gain (friction.boundary_gain)"),
            Parameter("internal_gain", "1", 1e-4, 1.0, "c_i, internal-motion gain (friction.internal_gain)"),
        )
        rows = [[physical_lever_factor(t.config, t.config.tanks[0]) * term(t.config, t.config.tanks[0])
                 for t in campaign.tests] for term in (boundary_term, internal_term)]
        self._matrix = np.array(rows)

    def cstar(self, theta: np.ndarray) -> np.ndarray:
        return np.atleast_2d(theta) @ self._matrix


class BoundaryShearModel(IdModel):
    """friction.model = boundary_shear: c_b, c_i and the internal term's Ekman exponent beta, shared."""

    name = "boundary_shear"
    description = "boundary layer (~ E^1/2) + internal shear (~ E^beta (R/r_0)^1/2 / cos alpha_g)"

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.parameters = (
            Parameter("boundary_gain", "1", 1e-3, 10.0, "c_b, boundary-layer gain (friction.boundary_gain)"),
            Parameter("internal_gain", "1", 1e-4, 10.0, "c_i, internal-motion gain (friction.internal_gain)"),
            Parameter("internal_ekman_exponent", "1", 0.01, 0.5, "beta, internal term ~ E^beta "
                      "(friction.internal_ekman_exponent)"),
        )
        tests = campaign.tests
        lever = np.array([physical_lever_factor(t.config, t.config.tanks[0]) for t in tests])
        self._boundary = lever * np.array([boundary_term(t.config, t.config.tanks[0]) for t in tests])
        self._internal = lever * np.array([internal_term(t.config, t.config.tanks[0])
                                           * gravity_tilt_factor(t.config, t.config.tanks[0]) for t in tests])
        self._log_ekman = np.log([ekman_number(t.config, t.config.tanks[0]) for t in tests])

    def cstar(self, theta: np.ndarray) -> np.ndarray:
        theta = np.atleast_2d(theta)
        return (theta[:, :1] * self._boundary
                + theta[:, 1:2] * self._internal * np.exp(theta[:, 2:3] * self._log_ekman))


MODELS: dict[str, type[IdModel]] = {"paper": PaperModel, "boundary_internal": BoundaryInternalModel,
                                    "boundary_shear": BoundaryShearModel}
"""Models by name; ``paper`` is always fitted, the others with ``--model``."""


def check_identical_tanks(test: CampaignTest) -> None:
    """The surrogate takes one C* per test: every tank must have the first one's radius, fill and
    distance from the spin axis."""
    config = test.config
    first = config.tanks[0]
    for number, tank in config.numbered_tanks():
        for key, a, b in (("radius_m", tank.radius_m, first.radius_m),
                          ("fill_height_m", tank.fill_height_m, first.fill_height_m),
                          ("center_m", tank_offset_m(config, tank), tank_offset_m(config, first))):
            if abs(a - b) > 1e-12 * max(abs(a), abs(b), 1.0):
                raise IdentificationError(f"test {test.name!r}: tank{number}.{key}: the tanks differ; identification "
                                          "needs identical tanks (one C* per test)")


def check_same_conventions(campaign: Campaign) -> None:
    """Every test must have the first one's [model] conventions and friction exponents: a model's
    parameters hold in one set of conventions (identification_file.require_conventions)."""
    first = campaign.tests[0]
    for test in campaign.tests[1:]:
        for key, a, b in (*((f"model.{f.name}", getattr(first.config.model, f.name), getattr(test.config.model, f.name))
                            for f in dataclasses.fields(first.config.model)),
                          ("friction.n_a", first.config.friction.n_a, test.config.friction.n_a),
                          ("friction.n_s", first.config.friction.n_s, test.config.friction.n_s)):
            if a != b:
                raise IdentificationError(f"test {test.name!r}: {key}: {b} differs from test {first.name!r}'s {a}; "
                                          "every test of a campaign needs the same conventions")


def build_models(campaign: Campaign, names: list[str]) -> list[IdModel]:
    """The paper model and each named one, checked against the campaign."""
    for test in campaign.tests:
        check_identical_tanks(test)
    check_same_conventions(campaign)
    models = []
    for name in ["paper", *[n for n in names if n != "paper"]]:
        if name not in MODELS:
            raise IdentificationError(f"--model {name!r}: unknown model (known: {', '.join(MODELS)})")
        model = MODELS[name](campaign)
        model.check_counts()
        models.append(model)
    return models
