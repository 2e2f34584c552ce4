"""Sensitivities of T_nut (``spinrig sensitivity``): d ln T_nut / d ln p for every numeric
physical key of a configuration, or for a named list, by central differences on the batch
runner, ranked by size, with a bar chart.

Each key is run at p (1 - h) and p (1 + h); the elasticity is
(ln T_nut(+) - ln T_nut(-)) / (ln(1 + h) - ln(1 - h)). Keys whose value is 0 (a relative change is
none) and the run, solver and sensor settings (rig_sim.presets.NOT_PHYSICAL) are left out of the
default list. Named keys may be vector components (``KEY[i]``) and aliases.

With a rig's C* and a rule, every run's C* is transferred from the rig to that run's
configuration (as in uq), so a tank radius or fill moves C* as the rule says; the friction keys
are then the rig's and ``rig_cstar`` (the rig's C*) stands for them. With an identified model,
every run's C* is the model's for that run's tanks, liquid and spin, and ``identified_cstar`` (a
factor 1 on it) stands for the friction keys. For a decay (T_nut < 0) the elasticities are those of
its time constant tau = -T_nut.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rig_analysis.studies.batch import SERIAL, BatchOptions, Failure, Runner, Task
from rig_analysis.studies.runs import RunRecord, simulate_run
from rig_analysis.studies.transfer import (
    RigCstar,
    Transfer,
    check_spin_axis,
    flight_with_cstar,
    tank_geometry,
    transfer,
)
from rig_analysis.studies.uncertainty import (
    COMPONENT,
    CSTAR_KEYS,
    CSTAR_RATIO,
    UncertaintyError,
    apply_values,
    check_key,
)
from rig_analysis.studies.uq import IDENTIFIED_CSTAR, RIG_CSTAR, FlightCase
from rig_sim.config import RigConfig
from rig_sim.presets import NOT_PHYSICAL

if TYPE_CHECKING:
    from rig_analysis.identification.identified_friction import IdentifiedFriction

DEFAULT_STEP = 0.01
"""Relative step h: T_nut changes by ~1 % for an elasticity of 1, far above the ~1e-5 the fit
moves when the run ends one sample earlier or later."""
MAX_STEP = 0.5


def _fill_ratio(config: RigConfig) -> float:
    radius, fill = tank_geometry(config)
    return fill / radius


ALIAS_VALUES: dict[str, Callable[[RigConfig], float]] = {
    "friction.cstar": lambda c: c.friction.cstar_s,
    "friction.n": lambda c: c.friction.n_s,
    "tank.fill_height_m": lambda c: tank_geometry(c)[1],
    "tank.fill_ratio": _fill_ratio,
    "tank.radius_m": lambda c: tank_geometry(c)[0],
    "tank.offset_m": lambda c: math.hypot(*c.tanks[0].center_m[:2]),
    "run.spin_rps_eq25": lambda c: c.run.spin_rps,
    CSTAR_RATIO: lambda c: c.friction.cstar_a / c.friction.cstar_s,
}
"""The present value of each alias (and of C*_a/C*_s)."""


@dataclass(frozen=True)
class Elasticity:
    """d ln T_nut / d ln p of one key."""

    key: str
    value: float
    """p [the key's unit]."""
    elasticity: float | None
    """None if one of its runs failed."""
    t_nut_minus_s: float | None
    t_nut_plus_s: float | None


@dataclass(frozen=True)
class SensitivityResult:
    """The elasticities of one configuration, largest |d ln |T_nut| / d ln p| first (for a decay,
    T_nut < 0, those of its time constant tau = -T_nut)."""

    config: RigConfig = field(repr=False)
    step: float
    t_nut_s: float
    elasticities: tuple[Elasticity, ...] = field(repr=False)
    skipped: tuple[tuple[str, str], ...] = field(repr=False)
    """(key, why) of numeric keys left out of the default list."""
    failures: tuple[Failure, ...] = field(repr=False)
    transfer: Transfer | None = field(default=None, repr=False)
    """How the flight's C* follows the rig's on every run (None: the configuration's own C*)."""
    rig_source: str | None = None

    @property
    def decays(self) -> bool:
        return self.t_nut_s < 0.0

    def __repr__(self) -> str:
        top = ", ".join(f"{e.key} {e.elasticity:+.3g}" for e in self.elasticities[:3] if e.elasticity is not None)
        what = f"tau = {-self.t_nut_s:.1f} s (decay)" if self.decays else f"T_nut = {self.t_nut_s:.1f} s"
        return f"SensitivityResult({self.config.name!r}, {what}, {len(self.elasticities)} keys: {top}, ...)"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.config.name, "environment": self.config.run.environment, "step": self.step,
                "t_nut_s": self.t_nut_s, "regime": "decay" if self.decays else "growth",
                "decay_time_constant_s": -self.t_nut_s if self.decays else None,
                "transfer": self.transfer.to_dict() if self.transfer else None, "rig_source": self.rig_source,
                "elasticities": [{"key": e.key, "value": e.value, "elasticity": e.elasticity,
                                  "t_nut_minus_s": e.t_nut_minus_s, "t_nut_plus_s": e.t_nut_plus_s}
                                 for e in self.elasticities],
                "skipped": [{"key": k, "reason": r} for k, r in self.skipped],
                "failures": [f.to_dict() for f in self.failures]}


def value_of(config: RigConfig, key: str) -> float:
    """The present value of a key, vector component or alias."""
    if key in ALIAS_VALUES:
        return float(ALIAS_VALUES[key](config))
    component = COMPONENT.match(key)
    flat = config.flat()
    if component:
        return float(flat[component["key"]][int(component["index"])])
    if key not in flat:
        raise UncertaintyError(f"{key}: no present value known for this alias; name the configuration keys it sets")
    return float(flat[key])


def default_keys(config: RigConfig, stand_in: str | None = None) -> tuple[list[str], list[tuple[str, str]]]:
    """(every numeric physical key and vector component with a non-zero value, (key, why) of the
    numeric ones left out). ``stand_in`` (RIG_CSTAR or IDENTIFIED_CSTAR): the friction keys come
    from the rig or the identification on every run, and that input stands for them."""
    from_rig = stand_in is not None
    origin = "the rig" if stand_in == RIG_CSTAR else "the identification"
    keys, skipped = ([stand_in], [("friction.*", f"from {origin}: {stand_in}")]) if stand_in else ([], [])
    for key, value in config.flat().items():
        if isinstance(value, str) or (isinstance(value, int) and not isinstance(value, float)):
            continue
        names = [f"{key}[{i}]" for i in range(len(value))] if isinstance(value, tuple) else [key]
        values = value if isinstance(value, tuple) else (value,)
        for name, v in zip(names, values, strict=True):
            if key.startswith(NOT_PHYSICAL) or (from_rig and key.startswith("friction.")):
                continue
            if v == 0.0:
                skipped.append((name, "0: no relative change"))
            else:
                keys.append(name)
    return keys, skipped


def sensitivity(config: RigConfig, keys: Sequence[str] | None = None, step: float = DEFAULT_STEP,
                options: BatchOptions = SERIAL, note: Callable[[str], None] | None = None,
                rig: RigCstar | None = None, rule: str | None = None,
                identified: IdentifiedFriction | None = None) -> SensitivityResult:
    """Elasticities of T_nut to ``keys`` (default_keys if None), see the module docstring. With
    ``rig``, every run's C* is the rig's transferred by ``rule`` to that run's configuration (as
    in uq), and ``rig_cstar`` is the rig's C*; with ``identified``, the model's C* of that run's
    configuration, and ``identified_cstar`` a factor on it."""
    if not 0.0 < step <= MAX_STEP:
        raise UncertaintyError(f"--step {step:g} must lie in (0, {MAX_STEP:g}]")
    check_spin_axis(config)
    result_transfer = None
    if identified is not None:
        result_transfer = identified.transfer(config)
        config = identified.configure(config, result_transfer.cstar)
    elif rig is not None:
        result_transfer = transfer(rig, config, rule)
        config = flight_with_cstar(config, rig, result_transfer.cstar)
    case = FlightCase(config, rig, rule, result_transfer.omega_p_hz[0] if rig and result_transfer else None,
                      identified)
    derived = result_transfer is not None
    stand_in = IDENTIFIED_CSTAR if identified is not None else RIG_CSTAR
    skipped: list[tuple[str, str]] = []
    if keys is None:
        keys, skipped = default_keys(config, stand_in if derived else None)
    if not keys:
        raise UncertaintyError("no keys to vary")
    base_config = case.configure({}) if derived else config
    tasks: dict[str, Task] = {"base": Task(simulate_run, (base_config, "base"), {})}
    values = {}
    for key in keys:
        if key in (RIG_CSTAR, IDENTIFIED_CSTAR):
            if key != stand_in or not derived:
                need = ("--from-calibration or --rig with --cstar" if key == RIG_CSTAR else "--identification")
                raise UncertaintyError(f"{key} needs {need}")
            values[key] = rig.cstar if key == RIG_CSTAR and rig is not None else 1.0
        else:
            if derived and key in CSTAR_KEYS:
                origin = f"the rig by --rule {rule}" if rig is not None else "the identification"
                raise UncertaintyError(f"{key}: the flight's C* comes from {origin}; vary {stand_in} instead")
            check_key(key, config)
            values[key] = value_of(config, key)
        if values[key] == 0.0:
            raise UncertaintyError(f"{key} = 0: d ln T_nut / d ln p needs a non-zero value")
        for sign, name in ((-1.0, "minus"), (1.0, "plus")):
            v = values[key] * (1.0 + sign * step)
            varied = case.configure({key: v}) if derived else apply_values(config, {key: v})
            tasks[f"{key} {name}"] = Task(simulate_run, (varied, name), {key: v})
    with Runner(options, len(tasks), note) as runner:
        if note is not None:
            note(f"sensitivity {config.name}: {len(keys)} keys at +-{100 * step:g} %, {len(tasks)} runs on "
                 f"{runner.describe()}")
        batch = runner.run(tasks, _progress(note, len(tasks)))
    runs: dict[str, RunRecord] = batch.results
    if "base" not in runs:
        raise UncertaintyError(f"the base run failed: {batch.failures[0].error}")
    base = runs["base"].t_nut_s
    out = []
    for key in keys:
        minus, plus = runs.get(f"{key} minus"), runs.get(f"{key} plus")
        e = None
        if minus is not None and plus is not None and minus.t_nut_s * base > 0.0 and plus.t_nut_s * base > 0.0:
            e = math.log(plus.t_nut_s / minus.t_nut_s) / math.log((1.0 + step) / (1.0 - step))
        out.append(Elasticity(key, values[key], e, minus.t_nut_s if minus else None, plus.t_nut_s if plus else None))
    out.sort(key=lambda e: -abs(e.elasticity) if e.elasticity is not None else 0.0)
    source = identified.source if identified is not None else rig.source if rig else None
    return SensitivityResult(config, step, base, tuple(out), tuple(skipped), batch.failures, result_transfer, source)


def _progress(note: Callable[[str], None] | None, total: int) -> Callable[[str, Any, int, int], None] | None:
    if note is None:
        return None
    step = max(1, total // 10)

    def on_done(_key: str, _run: Any, done: int, _total: int) -> None:
        if done % step == 0 or done == total:
            note(f"[{done}/{total}] runs done")

    return on_done


def plot_sensitivity(result: SensitivityResult, path: Path) -> None:
    """Horizontal bars of d ln T_nut / d ln p, largest on top."""
    from matplotlib.figure import Figure

    from rig_analysis.studies.sweep import DPI

    rows = [(e.key, e.elasticity) for e in result.elasticities if e.elasticity is not None]
    fig = Figure(figsize=(7.0, 1.2 + 0.32 * max(1, len(rows))))
    ax = fig.subplots()
    y = range(len(rows))
    values = [value for _, value in reversed(rows)]
    ax.barh(y, values, color=["tab:red" if v > 0 else "tab:blue" for v in values])
    ax.set_yticks(y, [key for key, _ in reversed(rows)], fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("d ln T_nut / d ln p  (1: T_nut grows 1 % per 1 % of p)")
    ax.set_title(f"{result.config.name} ({result.config.run.environment}): T_nut = {result.t_nut_s:.1f} s, "
                 f"steps +-{100 * result.step:g} %", fontsize=9)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
