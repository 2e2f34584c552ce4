"""A model's own error, from its leave-one-out residuals (docs/identification.md, "Model error").

Test j left out, the refit to the other tests predicts ln T_j with mean m_j and variance
v_j = var(ln T_j over the refit's samples) + sigma_j^2 (the measurement's and the surrogate's).
The residual is r_j = ln y_j - m_j. The model error is a log-normal scatter sigma_c of the model's
C* about the one that reproduces a test: at test j it moves ln T_j by s_j sigma_c, with
s_j = |d ln T_j / d ln C*| there (the surrogate's slope). sigma_c is the maximum-likelihood value
for r_j ~ N(0, v_j + s_j^2 sigma_c^2) over the left-out tests; 0 when the residuals are no wider
than the predictive scatter alone.

A flight prediction takes sigma_c from every test's residual. The leave-one-out check of test i
takes it from the other tests' residuals: test i's own residual never widens the interval it is
checked against (the other tests' refits include test i's measurement; a nested leave-two-out
would leave a three-parameter model with three tests, its predictions set by the prior).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize_scalar

if TYPE_CHECKING:
    from rig_analysis.identification.posterior import Fit, Posterior

SLOPE_STEP = 0.01
"""Step in ln C* of the surrogate's slope d ln T / d ln C*."""
SIGMA_MAX = 3.0
"""Upper end of the search for sigma_c [ln C*] (a factor e^3 = 20)."""


@dataclass(frozen=True)
class Residual:
    """Test ``test`` predicted by a refit without it."""

    test: int
    residual: float
    """r = ln y - mean ln T of the refit [ln s]."""
    variance: float
    """v = var ln T of the refit + sigma_test^2 [ln s ^ 2]."""
    slope: float
    """s = |d ln T / d ln C*| of the test at the refit's median C*."""

    def to_dict(self, names: list[str]) -> dict[str, float | str]:
        return {"test": names[self.test], "residual_ln_t": self.residual,
                "predictive_sd_ln_t": math.sqrt(self.variance), "slope": self.slope}


def residual(posterior: Posterior, fit: Fit, j: int) -> Residual:
    """Test j's residual under ``fit`` (a refit without j)."""
    log_t = fit.log_t[:, j]
    cstar = np.median(fit.model.cstar(fit.samples), axis=0)
    ends = posterior.surrogate.log_t_nut(np.vstack([cstar * math.exp(-SLOPE_STEP), cstar * math.exp(SLOPE_STEP)]))
    slope = abs(float(ends[1, j] - ends[0, j])) / (2.0 * SLOPE_STEP)
    return Residual(j, float(posterior.log_y[j] - log_t.mean()), float(log_t.var() + posterior.sigma[j] ** 2), slope)


def sigma_model(residuals: list[Residual]) -> float:
    """The maximum-likelihood sigma_c [ln C*] of ``residuals`` (module docstring); 0 without any."""
    if not residuals:
        return 0.0
    r = np.array([x.residual for x in residuals])
    v = np.array([x.variance for x in residuals])
    s2 = np.array([x.slope for x in residuals]) ** 2

    def negative_log_likelihood(sigma: float) -> float:
        total = v + s2 * sigma * sigma
        return float(0.5 * np.sum(np.log(total) + r * r / total))

    best = minimize_scalar(negative_log_likelihood, bounds=(0.0, SIGMA_MAX), method="bounded",
                           options={"xatol": 1e-6})
    sigma = float(best.x)
    return sigma if negative_log_likelihood(sigma) < negative_log_likelihood(0.0) else 0.0
