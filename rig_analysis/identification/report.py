"""What ``spinrig identify`` prints and writes: the side-by-side table, the model-comparison
lines, the JSON record (also the identification file), the corner and measured-vs-predicted plots."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.studies.transfer_error import coordinates
from rig_sim.identification_file import FILE_FORMAT

if TYPE_CHECKING:
    from rig_analysis.identification.campaign import Campaign
    from rig_analysis.identification.identify import Identification, ModelResult

QUANTILES = (0.025, 0.5, 0.975)
MODEL_ERROR_METHOD = ("log-normal sigma of the model's C*, maximum likelihood of the leave-one-out residuals "
                      "(rig_analysis.identification.model_error)")
PREDICTIVE_SEED = 7


def _band(values: np.ndarray) -> tuple[float, float, float]:
    lo, mid, hi = np.quantile(values, QUANTILES)
    return float(lo), float(mid), float(hi)


def test_rows(ident: Identification, result: ModelResult) -> list[dict[str, Any]]:
    """Per test: measured, fitted (95 % band), z, inside, and (with LOO) the LOO prediction."""
    rng = np.random.default_rng(PREDICTIVE_SEED)
    rows = []
    for j, test in enumerate(ident.campaign.tests):
        lo, mid, hi = _band(np.exp(result.fit.log_t[:, j]))
        z = (math.log(mid) - result.posterior.log_y[j]) / result.posterior.sigma[j]
        row: dict[str, Any] = {
            "name": test.name, "liquid": test.liquid, "measured_s": list(test.range_s),
            "measured_central_s": test.measured_s, "measured_meaning": test.meaning,
            "fitted_s": mid, "fitted_interval_s": [lo, hi], "z": z,
            "within_measured": bool(test.range_s[0] <= mid <= test.range_s[1]),
            "loo_s": None, "loo_interval_s": None, "loo_within": None, "loo_median_within_measured": None,
        }
        if result.loo:
            plain = _band(result.posterior.predictive(result.loo[j], j, rng))
            model_sigma = result.residuals[j].slope * result.sigma_model_without(j)  # in ln T of test j
            plo, pmid, phi = _band(result.posterior.predictive(result.loo[j], j, rng, model_sigma))
            row.update(loo_s=pmid, loo_interval_s=[plo, phi], loo_within=bool(plo <= test.measured_s <= phi),
                       loo_median_within_measured=bool(test.range_s[0] <= pmid <= test.range_s[1]),
                       loo_interval_without_model_error_s=[plain[0], plain[2]],
                       loo_within_without_model_error=bool(plain[0] <= test.measured_s <= plain[2]),
                       loo_model_error_sigma=result.sigma_model_without(j))
        rows.append(row)
    return rows


def model_record(ident: Identification, result: ModelResult) -> dict[str, Any]:
    params = {}
    for i, p in enumerate(result.model.parameters):
        lo, mid, hi = _band(result.fit.samples[:, i])
        params[p.name] = {"median": mid, "interval": [lo, hi], "unit": p.unit, "doc": p.doc,
                          "prior": [p.low, p.high], "liquid": p.liquid}
    rows = test_rows(ident, result)
    errors = [c["rel_error"] for c in result.check]
    names = [t.name for t in ident.campaign.tests]
    model_error = None if not result.loo else {
        "sigma_ln_cstar": result.sigma_model, "tests": len(result.loo), "method": MODEL_ERROR_METHOD,
        "residuals": [r.to_dict(names) for r in result.residuals]}
    return {
        "name": result.model.name, "description": result.model.description, "parameters": params,
        "log_evidence": result.log_evidence[0] if result.log_evidence else None,
        "log_evidence_error": result.log_evidence[1] if result.log_evidence else None,
        "elpd_loo": result.elpd_loo,
        "within_measured": sum(r["within_measured"] for r in rows),
        "loo_within": sum(bool(r["loo_within"]) for r in rows) if result.loo else None,
        "loo_within_without_model_error": (sum(bool(r["loo_within_without_model_error"]) for r in rows)
                                           if result.loo else None),
        "model_error": model_error,
        "surrogate_check": {"draws": len(errors), "max_abs_rel_error": max(map(abs, errors), default=None),
                            "runs": result.check},
        "samples": result.fit.samples[:: max(1, len(result.fit.samples) // 400)].tolist(),
        "tests": rows,
    }


def record(ident: Identification) -> dict[str, Any]:
    """The JSON document of ``--json`` and of the identification file: ``tests`` with the best
    model's columns (highest ln Z, else elpd_loo) and every model's under ``models``."""
    models = [model_record(ident, r) for r in ident.results]
    best = max(models, key=lambda m: (m["log_evidence"] if m["log_evidence"] is not None else
                                      m["elpd_loo"] if m["elpd_loo"] is not None else -math.inf))
    tests = []
    for j, test in enumerate(ident.campaign.tests):
        entry = dict(best["tests"][j])
        entry["models"] = {m["name"]: {k: m["tests"][j][k] for k in ("fitted_s", "fitted_interval_s", "z",
                                                                       "within_measured", "loo_s", "loo_interval_s",
                                                                       "loo_within")} for m in models}
        entry["config"] = test.config.name
        entry["notes"] = test.notes
        entry["environment"] = test.config.run.environment
        entry["coordinates"] = coordinates(test.config)
        tests.append(entry)
    return {
        "format": FILE_FORMAT, "campaign": ident.campaign.name, "campaign_source": ident.campaign.source,
        "best_model": best["name"], "tests": tests, "models": models,
        "conventions": conventions(ident.campaign),
        "surrogate": {"runs": ident.surrogate.runs, "sigma_rel": ident.sigma_surrogate,
                      "run_wall_s": ident.surrogate.wall_s,
                      "nodes": {t.name: sorted(ident.surrogate.nodes[j].items()) for j, t in
                                enumerate(ident.campaign.tests)}},
        "seed": ident.seed,
    }


def conventions(campaign: Campaign) -> dict[str, dict[str, Any]]:
    """The [model] conventions and friction exponents of the campaign's tests (build_models checks
    that every test has the first one's)."""
    first = campaign.tests[0].config
    return {"model": dataclasses.asdict(first.model),
            "friction": {"n_a": first.friction.n_a, "n_s": first.friction.n_s}}


def _seconds(value: float) -> str:
    return f"{value:.0f}" if value >= 100 else f"{value:.1f}"


def text(rec: dict[str, Any]) -> str:
    """The side-by-side table, one block of columns per model, then one comparison line per model."""
    models = rec["models"]
    loo = any(m["loo_within"] is not None for m in models)
    head = ["test", "measured [s]"]
    for m in models:
        head += [f"{m['name']}: fitted (95 %)", "z", "in"] + (["LOO (95 %, with model error)", "in"] if loo else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for j, t in enumerate(rec["tests"]):
        lo, hi = t["measured_s"]
        cells = [t["name"], f"{_seconds(lo)}..{_seconds(hi)}"]
        for m in models:
            r = m["tests"][j]
            flo, fhi = r["fitted_interval_s"]
            cells += [f"{_seconds(r['fitted_s'])} ({_seconds(flo)}..{_seconds(fhi)})", f"{r['z']:+.1f}",
                      "yes" if r["within_measured"] else "no"]
            if loo:
                plo, phi = r["loo_interval_s"]
                cells += [f"{_seconds(r['loo_s'])} ({_seconds(plo)}..{_seconds(phi)})",
                          "yes" if r["loo_within"] else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    n = len(rec["tests"])
    for m in models:
        params = ", ".join(f"{k} = {v['median']:.3g} ({v['interval'][0]:.3g}..{v['interval'][1]:.3g})"
                           for k, v in m["parameters"].items())
        parts = [f"{m['within_measured']}/{n} inside the measured ranges"]
        if m["loo_within"] is not None:
            sigma = m["model_error"]["sigma_ln_cstar"]
            parts.append(f"LOO {m['loo_within']}/{n} inside the predictive intervals with the model error "
                         f"({m['loo_within_without_model_error']}/{n} without); model error sigma_c = {sigma:.3f} of "
                         f"ln C* (x {math.exp(sigma):.3f})")
        if m["log_evidence"] is not None:
            parts.append(f"ln Z = {m['log_evidence']:.2f} +- {m['log_evidence_error']:.2f}")
        if m["elpd_loo"] is not None:
            parts.append(f"elpd_loo = {m['elpd_loo']:.2f}")
        check = m["surrogate_check"]
        if check["draws"]:
            parts.append(f"surrogate error <= {100 * check['max_abs_rel_error']:.2f} % at {check['draws']} draws")
        lines.append(f"model {m['name']:<18} " + "; ".join(parts))
        lines.append(f"      {'':<18} {params}")
    s = rec["surrogate"]
    lines.append(f"surrogate          {s['runs']} simulations ({s['run_wall_s']:.0f} s of runs), sigma = "
                 f"{100 * s['sigma_rel']:.2f} % in the likelihood; best model {rec['best_model']}")
    return "\n".join(lines)


def plot_corner(ident: Identification, result: ModelResult, path: Path) -> None:
    import corner
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"ln {p.name}" for p in result.model.parameters]
    figure = corner.corner(np.log(result.fit.samples), labels=labels, quantiles=[0.025, 0.5, 0.975],
                           show_titles=True, title_fmt=".3f")
    figure.suptitle(f"{ident.campaign.name}: {result.model.name}", y=1.02)
    figure.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(figure)


def plot_measured_vs_predicted(rec: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(7.5, 4.5))
    tests = rec["tests"]
    x = np.arange(len(tests))
    for j, t in enumerate(tests):
        lo, hi = t["measured_s"]
        ax.fill_between([j - 0.4, j + 0.4], lo, hi, color="0.85", label="measured (95 %)" if j == 0 else None)
    width = 0.6 / max(1, len(rec["models"]))
    for i, m in enumerate(rec["models"]):
        offset = -0.3 + width * (i + 0.5)
        fitted = np.array([r["fitted_s"] for r in m["tests"]])
        band = np.array([r["fitted_interval_s"] for r in m["tests"]])
        color = f"C{i}"
        ax.errorbar(x + offset, fitted, yerr=[fitted - band[:, 0], band[:, 1] - fitted], fmt="o", capsize=3,
                    color=color, label=f"{m['name']} fitted")
        if m["loo_within"] is not None:
            loo = np.array([r["loo_s"] for r in m["tests"]])
            lband = np.array([r["loo_interval_s"] for r in m["tests"]])
            ax.errorbar(x + offset + width / 3, loo, yerr=[loo - lband[:, 0], lband[:, 1] - loo], fmt="x",
                        capsize=2, alpha=0.6, color=color, label=f"{m['name']} LOO (with model error)")
    ax.set_yscale("log")
    ax.set_xticks(x, [t["name"] for t in tests], rotation=15)
    ax.set_ylabel("T_nut [s]")
    ax.set_title(f"campaign {rec['campaign']}: measured and identified T_nut")
    ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
