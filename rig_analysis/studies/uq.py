"""Monte Carlo of T_nut (``spinrig uq``): the inputs of ``[uncertainty]`` and the C* interval of
the rig (transferred by the rule on every sample), or an identified model's posterior and model
error (its C* re-derived for every sample's configuration), sampled by a seeded Latin hypercube,
every sample simulated on the batch runner; the median, the 5-95 % band, each input's share of the
variance, a tornado of one-at-a-time swings, and every sample as CSV.

Sampling: each input's range of probability is cut into N equal strata; each stratum gets one
sample at a uniformly random place in it, and the strata of different inputs are paired by
independent random permutations (numpy Generator(seed)). The samples depend on the seed alone,
not on how many workers run them.

Variance shares: squared standardized regression coefficients (SRC^2) of ln |T_nut| on the inputs
(ln X for log-normal inputs; |T_nut|: a decay's time constant); for independent inputs they
sum to R^2 of that linear fit, which is printed: near 1 the shares are the first-order variance
shares, lower means interactions or strong non-linearity and the shares are indicative. With
samples that grow and samples that decay they are computed on T_nut itself.

Tornado: T_nut with one input at its 5 % and then its 95 % quantile, every other input at its
median (2 runs per input, besides the run with every input at its median: the point value).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.outputs import OutputFolder, StagedOutputs
from rig_analysis.studies.batch import SERIAL, BatchOptions, Failure, Runner, Task
from rig_analysis.studies.calibration import with_cstar
from rig_analysis.studies.runs import RunRecord, simulate_run
from rig_analysis.studies.transfer import (
    RigCstar,
    Transfer,
    check_spin_axis,
    flight_with_cstar,
    omega_p_hz,
    rule_factor,
    transfer,
)
from rig_analysis.studies.uncertainty import (
    CSTAR_KEYS,
    CSTAR_RATIO,
    Distribution,
    UncertainInput,
    UncertaintyError,
    apply_values,
    interval_distribution,
)
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError

if TYPE_CHECKING:
    from rig_analysis.identification.identified_friction import IdentifiedFriction

RIG_CSTAR = "rig_cstar"
"""Input name of the rig's C*, sampled from its interval (calibration or --cstar with --rig)."""
TRANSFER_ERROR = "transfer_error"
"""Input name of the rule's own error: a factor on the flight C*, log-normal about 1 with the
sigma measured on the campaign of ground tests (rig_analysis.studies.transfer_error)."""
SHARES_METHOD = ("squared standardized regression coefficients (SRC^2) of ln |T_nut| on the inputs (ln X for "
                 "log-normal inputs); they sum to the linear model's R^2")
IDENTIFIED_CSTAR = "identified_cstar"
"""Input name of the identified model's posterior: a factor on its median C*, log-normal about 1 with
the sigma of ln C* over the posterior samples at the point case."""
MODEL_ERROR = "model_error"
"""Input name of the identified model's own error: a factor on C*, log-normal about 1 with its
leave-one-out sigma_c (rig_analysis.identification.model_error)."""
FLIGHT_CSTAR = "friction.cstar"
"""Input name of the flight's own C*, sampled from --cstar LO..HI without a rig."""
BAND = (0.05, 0.95)
"""The band's quantiles: 5 % and 95 %."""
QUANTILE_METHOD = "hazen"
"""Plotting positions (k - 1/2) / N: the centre of each Latin hypercube stratum."""
DEFAULT_SEED = 1
PROGRESS_STEPS = 10
TORNADO_MARGIN = 0.15
"""Room either side of the tornado's bars for the input values at their ends (fraction of the span)."""
"""Progress lines per Monte Carlo (every tenth of the runs)."""


@dataclass(frozen=True)
class Sample:
    """One Monte Carlo sample: its input values and what its run gave."""

    index: int
    values: dict[str, float]
    cstar: float | None
    """Flight C*_s of the sample [-]; None if its configuration was invalid."""
    t_nut_s: float | None
    exponential: bool | None
    error: str | None


@dataclass(frozen=True)
class Swing:
    """One tornado bar: T_nut with ``key`` at its 5 % and 95 % quantiles, the others at their medians."""

    key: str
    low_value: float
    high_value: float
    t_nut_low_s: float | None
    t_nut_high_s: float | None

    @property
    def width_s(self) -> float:
        if self.t_nut_low_s is None or self.t_nut_high_s is None:
            return 0.0
        return abs(self.t_nut_high_s - self.t_nut_low_s)


@dataclass(frozen=True)
class UQResult:
    """The Monte Carlo of one configuration."""

    config: RigConfig = field(repr=False)
    """Every input at its median (the point case)."""
    inputs: tuple[UncertainInput, ...] = field(repr=False)
    transfer: Transfer | None = field(repr=False)
    rig_source: str | None
    seed: int
    samples: tuple[Sample, ...] = field(repr=False)
    point_t_nut_s: float | None
    """T_nut with every input at its median [s]."""
    swings: tuple[Swing, ...] = field(repr=False)
    """Tornado bars, widest first."""
    failures: tuple[Failure, ...] = field(repr=False)

    def __repr__(self) -> str:
        ok = len(self.t_nut_s)
        body = f"median {self.median_s:.1f} s, band {self.band_s[0]:.1f}..{self.band_s[1]:.1f} s" if ok else "no run"
        return (f"UQResult({self.config.name!r}, {len(self.samples)} samples of {len(self.inputs)} inputs, "
                f"{self.regime if ok else ''} {body}, {len(self.failures)} failed)")

    @property
    def t_nut_s(self) -> np.ndarray:
        """T_nut of every successful sample [s], in sample order."""
        return np.array([s.t_nut_s for s in self.samples if s.t_nut_s is not None])

    @property
    def regime(self) -> str:
        """``growth`` (every successful sample's T_nut > 0), ``decay`` (every one < 0) or ``mixed``."""
        t = self.t_nut_s
        return "growth" if np.all(t > 0.0) else "decay" if np.all(t < 0.0) else "mixed"

    @property
    def median_s(self) -> float:
        return float(np.quantile(self.t_nut_s, 0.5, method=QUANTILE_METHOD))

    @property
    def band_s(self) -> tuple[float, float]:
        """(5 %, 95 %) quantiles of T_nut [s]."""
        lo, hi = np.quantile(self.t_nut_s, BAND, method=QUANTILE_METHOD)
        return float(lo), float(hi)

    def shares(self) -> tuple[dict[str, float], float]:
        """({input: SRC^2}, R^2) of ln T_nut (see the module docstring); empty without inputs."""
        ok = [s for s in self.samples if s.t_nut_s is not None]
        if not self.inputs or len(ok) <= len(self.inputs) + 1:
            return {}, math.nan
        y = np.array([s.t_nut_s for s in ok])
        y = np.log(np.abs(y)) if np.all(y > 0.0) or np.all(y < 0.0) else y
        columns = [np.array([s.values[i.key] for s in ok]) for i in self.inputs]
        x = np.column_stack([np.log(c) if i.distribution.log_scale else c
                             for c, i in zip(columns, self.inputs, strict=True)])
        spread_x, spread_y = x.std(axis=0), y.std()
        if spread_y == 0.0:
            return {i.key: 0.0 for i in self.inputs}, math.nan
        varying = spread_x > 0.0
        z = (x[:, varying] - x[:, varying].mean(axis=0)) / spread_x[varying]
        coefficients, *_ = np.linalg.lstsq(z, (y - y.mean()) / spread_y, rcond=None)
        residual = (y - y.mean()) / spread_y - z @ coefficients
        beta = np.zeros(len(self.inputs))
        beta[varying] = coefficients
        return ({i.key: float(b**2) for i, b in zip(self.inputs, beta, strict=True)},
                float(1.0 - np.mean(residual**2)))

    def to_dict(self) -> dict[str, Any]:
        shares, r2 = self.shares()
        ok = len(self.t_nut_s) > 0
        return {
            "name": self.config.name, "environment": self.config.run.environment, "seed": self.seed,
            "samples": len(self.samples), "failed": len(self.failures),
            "inputs": [i.to_dict() for i in self.inputs],
            "transfer": self.transfer.to_dict() if self.transfer else None, "rig_source": self.rig_source,
            "point_t_nut_s": self.point_t_nut_s,
            "regime": self.regime if ok else None,
            "median_t_nut_s": self.median_s if ok else None, "band_t_nut_s": list(self.band_s) if ok else None,
            "median_decay_time_constant_s": -self.median_s if ok and self.regime == "decay" else None,
            "band_decay_time_constant_s": [-self.band_s[1], -self.band_s[0]] if ok and self.regime == "decay"
            else None,
            "band_quantiles": list(BAND),
            "variance_shares": shares, "variance_shares_method": SHARES_METHOD, "r2": None if math.isnan(r2) else r2,
            "tornado": [{"key": w.key, "low_value": w.low_value, "high_value": w.high_value,
                         "t_nut_low_s": w.t_nut_low_s, "t_nut_high_s": w.t_nut_high_s} for w in self.swings],
            "failures": [f.to_dict() for f in self.failures],
        }


def latin_hypercube(n_samples: int, n_inputs: int, seed: int) -> np.ndarray:
    """(n_samples, n_inputs) probabilities in (0, 1): one per stratum and input, strata paired by
    random permutations (see the module docstring)."""
    rng = np.random.default_rng(seed)
    u = np.empty((n_samples, n_inputs))
    for j in range(n_inputs):
        u[:, j] = (rng.permutation(n_samples) + rng.random(n_samples)) / n_samples
    return u


@dataclass(frozen=True)
class FlightCase:
    """How a set of input values becomes a configuration: the inputs of [uncertainty] applied to
    the base case, then C* (from the rig by the rule, re-applied to the sample's configuration),
    then C*_a/C*_s."""

    base: RigConfig
    rig: RigCstar | None
    rule: str | None
    omega_p_rig_hz: float | None
    identified: IdentifiedFriction | None = None
    """An identified model: each sample's C* from its own tanks, liquid and spin, times the factors
    IDENTIFIED_CSTAR and MODEL_ERROR."""

    def configure(self, values: Mapping[str, float]) -> RigConfig:
        config = apply_values(self.base, {k: v for k, v in values.items()
                                          if k not in (RIG_CSTAR, CSTAR_RATIO, TRANSFER_ERROR, IDENTIFIED_CSTAR,
                                                       MODEL_ERROR)})
        if self.identified is not None:
            cstar = self.identified.cstar(config) * values.get(IDENTIFIED_CSTAR, 1.0) * values.get(MODEL_ERROR, 1.0)
            return self.identified.configure(config, cstar)
        if self.rig is not None:
            if self.rule is None:
                raise UncertaintyError("a C* from the rig needs a transfer rule")
            omega = None
            if self.rule == "plate_flow" and self.omega_p_rig_hz is not None:
                omega = (self.omega_p_rig_hz, omega_p_hz(config))
            factor = rule_factor(self.rule, self.rig, config, omega)
            config = with_cstar(config, factor * values.get(RIG_CSTAR, self.rig.cstar)
                                * values.get(TRANSFER_ERROR, 1.0))
        if CSTAR_RATIO in values:
            config = config.replace({"friction.cstar_a": values[CSTAR_RATIO] * config.friction.cstar_s})
        return config


def cstar_input(rig: RigCstar | None, flight_cstar: tuple[float, tuple[float, float] | None] | None,
                ) -> UncertainInput | None:
    """The C* input: the rig's C* interval, or --cstar LO..HI for the flight itself (uniform)."""
    if rig is not None and rig.interval is not None:
        m = rig.calibration.reference.measurement if rig.calibration is not None else None
        return UncertainInput(RIG_CSTAR, interval_distribution(
            rig.cstar, rig.interval, m.sigma_s if m else None, m.confidence if m else None))
    if rig is None and flight_cstar is not None and flight_cstar[1] is not None:
        return UncertainInput(FLIGHT_CSTAR, Distribution("uniform", *flight_cstar[1]))
    return None


def run_uq(config: RigConfig, inputs: tuple[UncertainInput, ...], n_samples: int, seed: int = DEFAULT_SEED,
           rig: RigCstar | None = None, rule: str | None = None,
           flight_cstar: tuple[float, tuple[float, float] | None] | None = None,
           options: BatchOptions = SERIAL, note: Callable[[str], None] | None = None,
           identified: IdentifiedFriction | None = None) -> UQResult:
    """Monte Carlo of ``config`` (module docstring). C*: the rig's (``rig``, transferred by
    ``rule``), or ``flight_cstar`` = (C*, interval or None) for the configuration itself, or an
    ``identified`` model's with its posterior and model error, or the configuration's own."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or not 1 <= n_samples <= MAX_SAMPLES:
        raise UncertaintyError(f"--samples {n_samples!r} must be an integer >= 1 and <= {MAX_SAMPLES} (each sample is "
                               "a simulation)")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise UncertaintyError(f"--seed {seed!r} must be an integer in [0, {MAX_SEED}]")
    check_spin_axis(config)
    say = note or (lambda _message: None)
    named_cstar = [i.key for i in inputs if i.key in CSTAR_KEYS]
    if named_cstar and (rig is not None or flight_cstar is not None or identified is not None):
        source = "the rig" if rig else "--cstar" if flight_cstar else "the identification"
        raise UncertaintyError(f"[uncertainty] {named_cstar[0]}: C* comes from {source}; drop it from [uncertainty] "
                               "or the C* option")
    result_transfer = None
    if flight_cstar is not None:
        config = with_cstar(config, flight_cstar[0])
    if identified is not None:
        result_transfer = identified.transfer(config)
        config = identified.configure(config, result_transfer.cstar)
        inputs = (*inputs, UncertainInput(IDENTIFIED_CSTAR, Distribution("lognormal", 1.0,
                                                                         identified.sigma_posterior(config))))
        if identified.sigma_model > 0.0:
            inputs = (*inputs, UncertainInput(MODEL_ERROR, Distribution("lognormal", 1.0, identified.sigma_model)))
    elif rig is not None or flight_cstar is not None:
        result_transfer = transfer(rig, config, rule, given_interval=flight_cstar[1] if flight_cstar else None)
        config = flight_with_cstar(config, rig, result_transfer.cstar)
    extra = cstar_input(rig, flight_cstar)
    inputs = (*inputs, extra) if extra is not None else inputs
    if (identified is None and result_transfer is not None and result_transfer.error is not None
            and result_transfer.error.sigma > 0.0):
        inputs = (*inputs, UncertainInput(TRANSFER_ERROR, Distribution("lognormal", 1.0, result_transfer.error.sigma)))
    case = FlightCase(config, rig, rule, result_transfer.omega_p_hz[0] if result_transfer else None, identified)
    medians = {i.key: i.distribution.median for i in inputs}
    design = latin_hypercube(n_samples, len(inputs), seed)
    sample_values = [{i.key: i.distribution.ppf(float(u)) for i, u in zip(inputs, row, strict=True)}
                     for row in design]
    point = case.configure(medians)
    tasks: dict[str, Task] = {"point": Task(simulate_run, (point, "point"), medians)}
    invalid: dict[int, str] = {}
    configs: dict[int, RigConfig] = {}
    for index, values in enumerate(sample_values):
        try:
            configs[index] = case.configure(values)
        except SpinrigError as exc:  # a sample outside what the configuration accepts: reported, not run
            invalid[index] = f"{type(exc).__name__}: {exc}"
        else:
            tasks[f"sample {index}"] = Task(simulate_run, (configs[index], "sample"), values)
    for i in inputs:
        for end, u in (("low", BAND[0]), ("high", BAND[1])):
            values = medians | {i.key: i.distribution.ppf(u)}
            tasks[f"tornado {i.key} {end}"] = Task(simulate_run, (case.configure(values), "tornado"), values)
    step = max(1, len(tasks) // PROGRESS_STEPS)

    def on_done(_key: str, _run: RunRecord, done: int, total: int) -> None:
        if done % step == 0 or done == total:
            say(f"[{done}/{total}] runs done")

    with Runner(options, len(tasks), note) as runner:
        say(f"uq {config.name}: {n_samples} samples of {len(inputs)} inputs (Latin hypercube, seed {seed}), "
            f"{2 * len(inputs)} tornado runs and the point case: {len(tasks)} runs on "
            f"{runner.describe()}")
        batch = runner.run(tasks, on_done)
    runs: dict[str, RunRecord] = batch.results
    failed = {f.key: f for f in batch.failures}
    samples = []
    for index, values in enumerate(sample_values):
        run = runs.get(f"sample {index}")
        error = invalid.get(index) or (failed[f"sample {index}"].error if f"sample {index}" in failed else None)
        samples.append(Sample(index, values, configs[index].friction.cstar_s if index in configs else None,
                              run.t_nut_s if run else None, run.exponential if run else None, error))
    failures = (*batch.failures, *(Failure(f"sample {i}", sample_values[i], e) for i, e in invalid.items()))

    def t_nut(key: str) -> float | None:
        return runs[key].t_nut_s if key in runs else None

    swings = sorted((Swing(i.key, i.distribution.ppf(BAND[0]), i.distribution.ppf(BAND[1]),
                           t_nut(f"tornado {i.key} low"), t_nut(f"tornado {i.key} high")) for i in inputs),
                    key=lambda w: -w.width_s)
    source = identified.source if identified is not None else rig.source if rig else None
    return UQResult(point, inputs, result_transfer, source, seed, tuple(samples),
                    t_nut("point"), tuple(swings), tuple(failures))


# ---- outputs -------------------------------------------------------------------------------


def write_csv(result: UQResult, path: Path) -> None:
    """One row per sample: its index, every input's value, the flight C*_s, T_nut, exponential, error."""
    keys = [i.key for i in result.inputs]
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(("sample", *keys, "cstar_s", "t_nut_s", "exponential", "error"))
        for s in result.samples:
            writer.writerow((s.index, *(repr(s.values[k]) for k in keys), _cell(s.cstar), _cell(s.t_nut_s),
                             _cell(s.exponential), s.error or ""))


def plot_histogram(result: UQResult, path: Path) -> None:
    """Histogram of T_nut with the median, the 5-95 % band and the point value."""
    from matplotlib.figure import Figure

    from rig_analysis.studies.sweep import DPI

    t = result.t_nut_s
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    ax.hist(t, bins=max(10, int(math.sqrt(len(t)))), color="tab:blue", alpha=0.7)
    lo, hi = result.band_s
    ax.axvspan(lo, hi, color="tab:orange", alpha=0.15, label=f"5-95 %: {lo:.0f} .. {hi:.0f} s")
    ax.axvline(result.median_s, color="tab:orange", label=f"median {result.median_s:.1f} s")
    if result.point_t_nut_s is not None:
        ax.axvline(result.point_t_nut_s, color="k", ls="--", lw=1,
                   label=f"inputs at their medians: {result.point_t_nut_s:.1f} s")
    ax.set_xlabel("T_nut [s]")
    ax.set_ylabel("samples")
    ax.set_title(f"{result.config.name} ({result.config.run.environment}): {len(t)} samples")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


def plot_tornado(result: UQResult, path: Path) -> None:
    """Bars from T_nut at each input's 5 % quantile to its 95 %, widest on top, about the point value."""
    from matplotlib.figure import Figure

    from rig_analysis.studies.sweep import DPI

    swings = [(w, w.t_nut_low_s, w.t_nut_high_s) for w in result.swings
              if w.t_nut_low_s is not None and w.t_nut_high_s is not None]
    fig = Figure(figsize=(7.0, 1.2 + 0.5 * max(1, len(swings))))
    ax = fig.subplots()
    for row, (w, low, high) in enumerate(reversed(swings)):
        ax.barh(row, w.width_s, left=min(low, high), color="tab:blue", alpha=0.7)
        ax.text(low, row, f" {w.low_value:.4g} ", va="center", fontsize=7, ha="right" if low <= high else "left")
        ax.text(high, row, f" {w.high_value:.4g} ", va="center", fontsize=7, ha="left" if low <= high else "right")
    ax.set_yticks(range(len(swings)), [w.key for w, _, _ in reversed(swings)], fontsize=8)
    ax.use_sticky_edges = False  # bars stick to their ends otherwise, leaving no room for the labels
    ax.margins(x=TORNADO_MARGIN)
    if result.point_t_nut_s is not None:
        ax.axvline(result.point_t_nut_s, color="k", lw=1)
    ax.set_xlabel("T_nut [s], one input at its 5 % / 95 % quantile (its values at the bar ends)")
    ax.set_title(f"{result.config.name}: tornado")
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


MAX_SAMPLES = 10_000
"""Most Latin hypercube samples: each is a simulation of seconds to minutes (10 000 take about a
day on a workstation); the 90 % band is within ~1 % of its limit long before that."""
MAX_SEED = 2**63 - 1
"""Seeds are 64-bit integers (NumPy's SeedSequence takes any non-negative integer)."""

OUTPUT_NAMES = {"csv": "uq_samples.csv", "histogram": "uq_histogram.png", "tornado": "uq_tornado.png"}
"""The files of ``spinrig uq`` (the histogram needs a successful run, the tornado uncertain inputs)."""


def output_paths(folder: OutputFolder) -> dict[str, Path]:
    """Every file uq may write, in the folder, checked before the runs (rig_analysis.outputs)."""
    return {kind: folder.file(name) for kind, name in OUTPUT_NAMES.items()}


def write_outputs(result: UQResult, paths: dict[str, Path]) -> dict[str, Path]:
    """uq_samples.csv, uq_histogram.png (if a run succeeded) and uq_tornado.png (with inputs) at
    ``paths`` (from :func:`output_paths`), all or none (:class:`rig_analysis.outputs.StagedOutputs`:
    a write that fails leaves the old files); returns those written."""
    writers: dict[str, Callable[[UQResult, Path], None]] = {"csv": write_csv}
    if len(result.t_nut_s):
        writers["histogram"] = plot_histogram
    if result.swings:
        writers["tornado"] = plot_tornado
    with StagedOutputs() as out:
        for name, writer in writers.items():
            with out.write(paths[name]) as staged:
                writer(result, staged)
    return {name: paths[name] for name in writers}


def _cell(value: Any) -> str:
    return "" if value is None else repr(value) if isinstance(value, float) else str(value)
