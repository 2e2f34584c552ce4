"""One identification: surrogate, posterior of every model, surrogate check, leave-one-out.

Steps: (1) surrogate nodes around each test's preset C*; (2) each model's posterior, and the
surrogate extended until every posterior's (and leave-one-out posterior's) C* lies inside its
nodes; (3) fresh simulations of each model at CHECK_DRAWS posterior draws (spread over the tests)
measure the surrogate's error, which (4) enters the likelihood of the final fits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.identification.model_error import Residual, residual, sigma_model
from rig_analysis.identification.models import IdModel, build_models
from rig_analysis.identification.posterior import Fit, Posterior
from rig_analysis.identification.surrogate import Surrogate, open_runner

if TYPE_CHECKING:
    from rig_analysis.identification.campaign import Campaign
    from rig_analysis.studies.batch import BatchOptions

CHECK_DRAWS = 20
"""Fresh simulations that check the surrogate, at random posterior draws: shared out among the
models, draw i of a model on test i % tests."""
SURROGATE_SIGMA_FLOOR = 1e-3
"""Least relative surrogate error entered in the likelihood."""
MAX_ROUNDS = 4
"""Most rounds of extending the surrogate to the posteriors."""
COVER_QUANTILES = (0.001, 0.999)


@dataclass
class ModelResult:
    model: IdModel
    fit: Fit
    posterior: Posterior
    loo: list[Fit] = field(default_factory=list)
    check: list[dict[str, Any]] = field(default_factory=list)
    log_evidence: tuple[float, float] | None = None

    @cached_property
    def residuals(self) -> list[Residual]:
        """Each test's leave-one-out residual."""
        return [residual(self.posterior, fit, j) for j, fit in enumerate(self.loo)]

    @property
    def sigma_model(self) -> float | None:
        """The model error sigma_c [ln C*] from every test's leave-one-out residual; None without LOO."""
        return sigma_model(self.residuals) if self.loo else None

    def sigma_model_without(self, i: int) -> float:
        """sigma_c from the other tests' leave-one-out residuals (test i's own left out)."""
        return sigma_model([r for r in self.residuals if r.test != i])

    @property
    def elpd_loo(self) -> float | None:
        if not self.loo:
            return None
        return sum(self.posterior.elpd_term(fit, j) for j, fit in enumerate(self.loo))


@dataclass
class Identification:
    campaign: Campaign
    results: list[ModelResult]
    surrogate: Surrogate
    sigma_surrogate: float
    seed: int


def identify(campaign: Campaign, model_names: list[str], options: BatchOptions, loo: bool = False,
             evidence: bool = True, seed: int = 0, on_progress: Callable[[str, int, int], None] | None = None,
             note: Callable[[str], None] | None = None, check_draws: int = CHECK_DRAWS) -> Identification:
    """Fit the paper's model and each named one to every test of ``campaign`` at once."""
    models = build_models(campaign, model_names)
    n_tests = len(campaign.tests)
    with open_runner(options, note) as runner:
        say = note or (lambda _text: None)
        surrogate = Surrogate(campaign, runner, on_progress)
        surrogate.initial()
        say(f"surrogate: {surrogate.runs} simulations on {runner.describe()}")
        fits: dict[str, list[Fit]] = {}
        for _ in range(MAX_ROUNDS):
            fits = {m.name: _fits(Posterior(m, surrogate), loo, seed) for m in models}
            added = surrogate.extend(_cover(fits, n_tests))
            if not added:
                break
            say(f"surrogate: {added} more simulations to cover the posteriors")
        share = [check_draws // len(models) + (i < check_draws % len(models)) for i in range(len(models))]
        check = {m.name: _check(m, fits[m.name][0], surrogate, seed, n) for m, n in zip(models, share, strict=True)}
        say(f"surrogate check: {sum(map(len, check.values()))} fresh simulations at posterior draws")
        errors = np.array([c["rel_error"] for rows in check.values() for c in rows])
        sigma = max(float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0, SURROGATE_SIGMA_FLOOR)
    results = []
    for model in models:
        posterior = Posterior(model, surrogate, sigma)
        model_fits = _fits(posterior, loo, seed)
        result = ModelResult(model, model_fits[0], posterior, model_fits[1:], check[model.name])
        if evidence:
            result.log_evidence = posterior.log_evidence(seed)
        results.append(result)
    return Identification(campaign, results, surrogate, sigma, seed)


def _fits(posterior: Posterior, loo: bool, seed: int) -> list[Fit]:
    """The fit to every test, then (``loo``) one without each test."""
    n = len(posterior.log_y)
    fits = [posterior.sample(None, seed)]
    if loo:
        for j in range(n):
            used = np.ones(n, bool)
            used[j] = False
            fits.append(posterior.sample(used, seed + 1 + j))
    return fits


def _cover(fits: dict[str, list[Fit]], n_tests: int) -> list[tuple[float, float]]:
    """Per test, the C* range (COVER_QUANTILES) of every fit's samples."""
    ranges = []
    for j in range(n_tests):
        values = np.concatenate([f.model.cstar(f.samples)[:, j] for model_fits in fits.values() for f in model_fits])
        lo, hi = np.quantile(values, COVER_QUANTILES)
        ranges.append((float(lo), float(hi)))
    return ranges


def _check(model: IdModel, fit: Fit, surrogate: Surrogate, seed: int, draws: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed + 1000)
    picks = rng.choice(len(fit.samples), size=draws, replace=False)
    n_tests = len(surrogate.campaign.tests)
    jobs = []
    for i, pick in enumerate(picks):
        j = i % n_tests
        theta = fit.samples[pick]
        overrides = model.overrides(theta, surrogate.campaign.tests[j].config)
        jobs.append((j, overrides, math.exp(float(fit.log_t[pick, j]))))
    return surrogate.check(jobs)
