"""Posterior of a model's parameters given the campaign, on the surrogate: emcee for the samples,
dynesty for the evidence, and exact leave-one-out (a refit without each test).

Likelihood: ln T_nut of test i is normal about the surrogate's ln T_i(theta) with variance
sigma_i^2 + sigma_s^2: sigma_i from the test's 95 % range (campaign), sigma_s the surrogate's
relative error measured against fresh simulations. Prior: log-uniform within each parameter's
bounds (the sampler works in ln theta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import minimize

if TYPE_CHECKING:
    from rig_analysis.identification.models import IdModel
    from rig_analysis.identification.surrogate import Surrogate

WALKERS = 24
STEPS = 1500
BURN = 500
THIN = 5
"""emcee: 24 walkers x 1500 steps, the first 500 dropped, every 5th kept: 4800 samples."""
LIVE_POINTS = 200
"""dynesty's live points (the evidence's dlogz goal is 0.1)."""
HALF_LN_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass
class Fit:
    """Samples of one model's posterior with some tests left out."""

    model: IdModel
    samples: np.ndarray
    """(n, parameters), in the parameters' own units."""
    used: np.ndarray
    """Boolean mask of the tests that entered the likelihood."""
    log_t: np.ndarray
    """(n, tests): the surrogate's ln T_nut at each sample, for every test."""


class Posterior:
    """A model over a campaign, on a surrogate; ``sigma_surrogate`` is relative."""

    def __init__(self, model: IdModel, surrogate: Surrogate, sigma_surrogate: float = 0.0) -> None:
        self.model = model
        self.surrogate = surrogate
        tests = model.campaign.tests
        self.log_y = np.log([t.measured_s for t in tests])
        self.sigma = np.sqrt(np.array([t.sigma_ln for t in tests]) ** 2 + sigma_surrogate**2)
        self.low = np.log([p.low for p in model.parameters])
        self.high = np.log([p.high for p in model.parameters])

    def log_t(self, log_theta: np.ndarray) -> np.ndarray:
        """(n, tests) ln T_nut of the surrogate at ln theta of shape (n, parameters)."""
        return self.surrogate.log_t_nut(self.model.cstar(np.exp(np.atleast_2d(log_theta))))

    def pointwise(self, log_t: np.ndarray) -> np.ndarray:
        """(n, tests) log-likelihood of each test."""
        z = (log_t - self.log_y) / self.sigma
        return -0.5 * z * z - np.log(self.sigma) - HALF_LN_2PI

    def log_prob(self, log_theta: np.ndarray, used: np.ndarray) -> np.ndarray:
        log_theta = np.atleast_2d(log_theta)
        inside = np.all((log_theta >= self.low) & (log_theta <= self.high), axis=1)
        out = np.full(len(log_theta), -np.inf)
        if inside.any():
            out[inside] = self.pointwise(self.log_t(log_theta[inside]))[:, used].sum(axis=1)
        return out

    def best(self, used: np.ndarray) -> np.ndarray:
        """ln theta of the highest posterior density, by Nelder-Mead from a coarse grid's best point."""
        grid = np.stack(np.meshgrid(*[np.linspace(lo, hi, 25) for lo, hi in zip(self.low, self.high, strict=True)]),
                        axis=-1).reshape(-1, len(self.low)) if len(self.low) <= 3 else (
            0.5 * (self.low + self.high))[None, :]
        start = grid[np.argmax(self.log_prob(grid, used))]
        result = minimize(lambda x: -self.log_prob(x, used)[0], start, method="Nelder-Mead",
                          options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000})
        return result.x

    def sample(self, used: np.ndarray | None = None, seed: int = 0) -> Fit:
        """emcee samples with the tests in ``used`` (default: all)."""
        import emcee

        n_tests = len(self.log_y)
        used = np.ones(n_tests, bool) if used is None else used
        rng = np.random.default_rng(seed)
        centre = self.best(used)
        ndim = len(centre)
        start = centre + 1e-3 * rng.standard_normal((WALKERS, ndim))
        start = np.clip(start, self.low + 1e-9, self.high - 1e-9)
        sampler: Any = emcee.EnsembleSampler(WALKERS, ndim, lambda x: self.log_prob(x, used), vectorize=True)
        sampler.random_state = np.random.RandomState(int(rng.integers(2**31))).get_state()
        sampler.run_mcmc(start, STEPS, progress=False)
        log_theta = np.asarray(sampler.get_chain(discard=BURN, thin=THIN, flat=True))
        return Fit(self.model, np.exp(log_theta), used, self.log_t(log_theta))

    def log_evidence(self, seed: int = 0) -> tuple[float, float]:
        """(ln Z, its error) by dynesty, every test used; Z of the ln T_nut data."""
        import dynesty

        used = np.ones(len(self.log_y), bool)
        span = self.high - self.low

        def prior_transform(u: np.ndarray) -> np.ndarray:
            return self.low + span * u

        nested: Any = dynesty.NestedSampler  # its stubs declare none of its keyword arguments
        sampler = nested(lambda x: float(self.log_prob(x, used)[0]), prior_transform, len(self.low),
                         nlive=LIVE_POINTS, rstate=np.random.default_rng(seed), bootstrap=0)
        sampler.run_nested(dlogz=0.1, print_progress=False)
        results: Any = sampler.results
        return float(results.logz[-1]), float(results.logzerr[-1])

    def predictive(self, fit: Fit, j: int, rng: np.random.Generator, model_sigma_ln_t: float = 0.0) -> np.ndarray:
        """Draws of a measurement of test j [s]: the surrogate's T_j at the samples times the
        measurement's and the surrogate's scatter, and a model error of ``model_sigma_ln_t`` in ln T."""
        scatter = math.hypot(self.sigma[j], model_sigma_ln_t)
        return np.exp(fit.log_t[:, j] + scatter * rng.standard_normal(len(fit.log_t)))

    def elpd_term(self, fit: Fit, j: int) -> float:
        """ln p(y_j | the fit's samples): ln of the mean likelihood of test j."""
        values = self.pointwise(fit.log_t)[:, j]
        peak = values.max()
        return float(peak + math.log(np.mean(np.exp(values - peak))))
