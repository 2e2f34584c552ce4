"""An identification file (``spinrig identify --out``) applied to a configuration: the friction of
an identified model at its posterior median (``simulate --identification``, the rig node's
``identification_file``), and the C* it gives any tank, vectorised over posterior samples.

The file is JSON (format FILE_FORMAT); what it holds is described in docs/identification.md.
This module reads only its ``models`` (``name``, ``parameters`` with each ``median``,
``samples``), ``best_model`` and ``conventions`` (the campaign's [model] conventions and friction
exponents ``n_a``, ``n_s``, which the identified friction carries); it imports nothing outside
the physics core.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rig_sim.config import RigConfig, Tank
from rig_sim.errors import SpinrigError
from rig_sim.friction_models import family_cstar
from rig_sim.liquid import EQ25_EXPONENT

FILE_FORMAT = "spinrig-identification/1"
REFERENCE_SPIN_RPS = 2.0
"""Spin rate at which the paper model's per-liquid C* is identified (the paper's 2 rps); other spins
follow Eq. (25), C* ~ spin^-1/2."""
FAMILY_KEYS: dict[str, tuple[str, ...]] = {
    "boundary_internal": ("boundary_gain", "internal_gain"),
    "boundary_shear": ("boundary_gain", "internal_gain", "internal_ekman_exponent"),
}
"""The friction keys (``friction.<name>``) of each model family, in its parameter order."""


class IdentificationFileError(SpinrigError):
    """Not an identification file, or one that cannot give this configuration its friction."""


def read_identification(path: str | Path) -> dict[str, Any]:
    """The record of the identification file at ``path``; IdentificationFileError if it is not one."""
    try:
        rec = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise IdentificationFileError(f"identification file {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise IdentificationFileError(f"identification file {path}: not an identification file ({exc})") from None
    if not isinstance(rec, dict) or rec.get("format") != FILE_FORMAT or not isinstance(rec.get("models"), list):
        raise IdentificationFileError(f"identification file {path}: format is not {FILE_FORMAT!r}")
    return rec


def model_record(rec: Mapping[str, Any], model: str | None = None) -> dict[str, Any]:
    """The record of ``model`` (default: the file's best) in an identification record."""
    name = model or rec.get("best_model")
    found = [m for m in rec["models"] if isinstance(m, dict) and m.get("name") == name]
    if not found:
        raise IdentificationFileError(f"no model {name!r} (it has "
                                      f"{', '.join(str(m.get('name', '?')) for m in rec['models'])})")
    if name != "paper" and name not in FAMILY_KEYS:
        raise IdentificationFileError(f"model {name!r} of the identification file is not known to this spinrig")
    return found[0]


def median_parameters(record: Mapping[str, Any]) -> dict[str, float]:
    """{parameter name: posterior median} of a model record."""
    return {k: float(v["median"]) for k, v in record["parameters"].items()}


def friction_overrides(name: str, params: Mapping[str, float], config: RigConfig) -> dict[str, Any]:
    """The configuration keys that give ``config`` model ``name`` with ``params``."""
    if name in FAMILY_KEYS:
        return {"friction.model": name, **{f"friction.{k}": float(params[k]) for k in FAMILY_KEYS[name]}}
    cstar = float(paper_cstar(params, config))
    return {"friction.model": "paper", "friction.cstar_a": cstar, "friction.cstar_s": cstar}


def paper_cstar(params: Mapping[str, Any], config: RigConfig) -> Any:
    """The paper model's C* of ``config``'s liquid at its spin (Eq. 25 from REFERENCE_SPIN_RPS);
    ``params`` values may be arrays of samples."""
    key = f"cstar_{config.liquid.name}"
    if key not in params:
        raise IdentificationFileError(
            f"liquid.name = {config.liquid.name!r}: the identification's paper model has C* for "
            f"{', '.join(k.removeprefix('cstar_') for k in params)} only")
    return params[key] * (REFERENCE_SPIN_RPS / config.run.spin_rps) ** EQ25_EXPONENT


def identified_cstar(name: str, params: Mapping[str, Any], config: RigConfig, tank: Tank | None = None) -> Any:
    """C* (both modes) that model ``name`` with ``params`` gives ``tank`` (default: the first) of
    ``config``; parameter values may be numpy arrays of posterior samples (then an array)."""
    if name == "paper":
        return paper_cstar(params, config)
    gains = [np.asarray(params[k], float) for k in FAMILY_KEYS[name]]
    return family_cstar(name, config, tank or config.tanks[0], *gains)


def identified_overrides(rec: Mapping[str, Any], config: RigConfig, model: str | None = None) -> dict[str, Any]:
    """The keys that give ``config`` the identified ``model`` (default: the file's best) at its
    posterior median; IdentificationFileError if ``config``'s [model] conventions are not the
    campaign's."""
    record = model_record(rec, model)
    require_conventions(rec, config)
    return {**friction_exponents(rec), **friction_overrides(record["name"], median_parameters(record), config)}


def friction_exponents(rec: Mapping[str, Any]) -> dict[str, float]:
    """``friction.n_a`` and ``friction.n_s`` of the campaign (empty if the file does not say)."""
    return {f"friction.{k}": float(v) for k, v in rec.get("conventions", {}).get("friction", {}).items()}


def require_conventions(rec: Mapping[str, Any], config: RigConfig) -> None:
    """IdentificationFileError naming the keys where ``config``'s [model] differs from the
    campaign's (a friction model is identified in one set of conventions)."""
    conventions = rec.get("conventions", {}).get("model")
    if not conventions:
        return
    differ = [(k, v, getattr(config.model, k)) for k, v in conventions.items() if getattr(config.model, k, v) != v]
    if differ:
        raise IdentificationFileError(
            f"the friction was identified with {', '.join(f'model.{k} = {v}' for k, v, _ in differ)}, the "
            f"configuration has {', '.join(f'model.{k} = {c}' for k, _, c in differ)}: an identified model holds only "
            f"in the conventions of its campaign; {' '.join(f'--set model.{k}={v}' for k, v, _ in differ)}")


def apply_identification(config: RigConfig, path: str | Path, model: str | None = None) -> RigConfig:
    """``config`` with the identified friction of the file at ``path`` (its posterior median)."""
    rec = read_identification(path)
    try:
        return config.replace(identified_overrides(rec, config, model))
    except IdentificationFileError as exc:
        raise IdentificationFileError(f"identification file {path}: {exc}") from None
