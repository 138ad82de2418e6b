"""The campaign's analysis: the figures (p*, p_k*, Z, mu_eff against the shear rate per
phi; p_QS against nu) and the quasi-static fit p_QS/k = alpha |phi - phi_C|^beta per
(model, mu, nu)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from ..._plot import pyplot
from ...analysis.fits import fit_quasistatic
from ...errors import InputError
from ...io.files import atomic_write_text, to_jsonable, write_json
from ...rheology import DATA_PATH as RHEOLOGY_PATH
from . import figures
from .spec import FULL_N
from .study import (
    QS_REL_FLOOR,
    findings,
    fit_rheology,
    format_findings,
    format_qs_table,
    p_star_error,
    preparation_spread,
    qs_errors,
    qs_table,
    store_document,
    study_points,
)
from .table import read_table

__all__ = ["quasistatic_branch", "analyze"]


def quasistatic_branch(rows: list[dict], plateau_rtol: float = 0.25) -> list[dict]:
    """p_QS(phi) from the low-rate plateau: at each phi the two lowest rates must agree
    within ``plateau_rtol`` (relative; a rate-independent, quasi-static response; below
    phi_C p* falls ~ rate^2 instead); p_QS is then their error-weighted mean. Only steady
    runs count (their sample does not drift by more than steady_rtol) when a table says
    which are; a phi without two steady runs has no plateau."""
    out = []
    by_phi: dict = {}
    for r in rows:
        if (
            r.get("status") == "done"
            and r["p_star"] == r["p_star"]
            and r.get("steady", True) is not False
        ):
            by_phi.setdefault(r["phi"], []).append(r)
    for phi, rs in sorted(by_phi.items()):
        rs = sorted(rs, key=lambda r: r["shear_rate_star"])
        if len(rs) < 2:
            continue
        a, b = rs[0], rs[1]
        if not (a["p_star"] > 0 and b["p_star"] > 0):
            continue
        if abs(a["p_star"] - b["p_star"]) > plateau_rtol * max(a["p_star"], b["p_star"]):
            continue
        ea = max(a["p_star_err"], 1e-3 * a["p_star"])
        eb = max(b["p_star_err"], 1e-3 * b["p_star"])
        w = np.array([1 / ea**2, 1 / eb**2])
        m = float((w @ [a["p_star"], b["p_star"]]) / w.sum())
        # error: the larger of the statistical error and half the plateau difference
        err = max(1.0 / math.sqrt(w.sum()), 0.5 * abs(a["p_star"] - b["p_star"]))
        out.append(
            {
                "phi": phi,
                "p_qs": m,
                "p_qs_err": err,
                "rates": [a["shear_rate_star"], b["shear_rate_star"]],
            }
        )
    return out


#: (column, axis label, log axis) of the figures against the shear rate
def _group_key(r) -> tuple:
    return (r["model"], r["friction"], r["poisson"])


#: what names a run in the lists of the analysis (stopped, ordered, energy)
RUN_ID = ("key", "model", "phi", "shear_rate_star", "friction", "poisson")


def _run_id(r: dict, *extra: str) -> dict:
    return {k: r.get(k) for k in (*RUN_ID, *extra)}


def analyze(
    directory: str | Path,
    out: str | Path | None = None,
    store: bool = False,
    group_figures: bool = False,
) -> dict:
    """Figures (PNG, :mod:`.figures`), the quasi-static fits and — for a study over models,
    mu and nu — the study results (:mod:`.study`: QS parameter table, preparation spread,
    response surface) of a campaign directory; writes ``fit.json`` (and ``rheology.json``,
    ``qs_table.md``) and returns its content. ``store`` also writes the study into the package
    data (:mod:`mcdem.rheology`).

    Figures against the shear rate: per (model, mu) with more than one nu, the overview (p*,
    p_k*, Z; one row per nu) and its mu_eff companion; per (model, mu, nu) group one figure
    per quantity where no overview shows the group, or for every group with
    ``group_figures`` (a study's 21 groups make 84 figures, most of the analysis time).

    The error of p* is :func:`~.study.p_star_error` (the larger of the blocking and the
    two-batch error). Only the runs of the default preparation (``grow``) enter the groups
    and fits; runs whose sampled interval drifts by more than steady_rtol are drawn hollow
    and counted; crystallised runs (``ordered``, :mod:`mcdem.analysis.order`) are drawn as
    stars, counted, listed and left out of the quasi-static branch and the surface; runs
    that stopped on a
    numerical failure (a standard-MC runaway) are listed with their kind and strain and drawn
    on the runaway map."""
    plt = pyplot()

    d = Path(directory)
    if not (d / "results.csv").is_file():
        raise InputError(
            f"{d}: not a campaign directory (no results.csv); run "
            "mcdem campaign shear SPEC --dir DIR first"
        )
    o = Path(out) if out is not None else d / "analysis"
    o.mkdir(parents=True, exist_ok=True)
    all_rows = read_table(d)
    for r in all_rows:  # the study's error of p* everywhere below (figures, fits, table)
        r["p_star_err_blocking"] = r.get("p_star_err", math.nan)
        r["p_star_err"] = p_star_error(r)
    rows = [
        r
        for r in all_rows
        if r["status"] == "done" and r.get("preparation", "grow") in ("grow", "")
    ]
    if not rows:
        raise InputError(f"{d}: no finished runs in results.csv")
    n_min = int(min(r["n"] for r in rows))
    tag = f" (reduced N = {n_min})" if n_min < FULL_N else f" (N = {n_min})"
    groups: dict = {}
    for r in rows:
        groups.setdefault(_group_key(r), []).append(r)
    stopped = [r for r in all_rows if r["status"] == "stopped"]
    result = {
        "n": n_min,
        "reduced_n": n_min < FULL_N,
        "groups": [],
        "figures": [],
        "runs": {
            "done": len([r for r in all_rows if r["status"] == "done"]),
            "stopped": len(stopped),
            "missing": len([r for r in all_rows if r["status"] == "missing"]),
            "not_steady": len([r for r in rows if r.get("steady") is not True]),
            "ordered": len([r for r in rows if r.get("ordered") is True]),
        },
        "ordered": [
            _run_id(r, "q6", "crystalline_fraction") for r in rows if r.get("ordered") is True
        ],
        "stopped": [_run_id(r, "failure_kind", "failure_strain") for r in stopped],
    }
    spread = result["preparation_spread"] = preparation_spread(all_rows)
    overviews = sorted(
        (m, f) for (m, f) in {k[:2] for k in groups} if sum(k[:2] == (m, f) for k in groups) > 1
    )
    for gk, rs in sorted(groups.items()):
        model, mu, nu = gk
        label = f"{model}, mu={mu:g}, nu={nu:g}"
        slug = f"{model}_mu{mu:g}_nu{nu:g}"
        for qty, ylab, _ in figures.QUANTITIES if group_figures or gk[:2] not in overviews else ():
            title = label + tag + "; hollow: not steady; star: ordered"
            path = o / f"{qty}_vs_rate_{slug}.png"
            result["figures"].append(str(figures.plot_vs_rate(plt, rs, qty, ylab, title, path)))
        qs = quasistatic_branch([r for r in rs if r.get("ordered") is not True])
        fit = (
            fit_quasistatic(
                [q["phi"] for q in qs],
                [q["p_qs"] for q in qs],
                qs_errors(qs, spread["relative"]),
                rel_floor=QS_REL_FLOOR,
            )
            if qs
            else {"ok": False, "reason": "no plateau"}
        )
        result["groups"].append(
            {"model": model, "friction": mu, "poisson": nu, "plateau": qs, "fit": fit}
        )
    for model, mu in overviews:
        path = o / f"overview_{model}_mu{mu:g}.png"
        result["figures"].append(str(figures.plot_overview(plt, groups, model, mu, path, tag)))
        path = o / f"overview_mu_eff_{model}_mu{mu:g}.png"
        mu_eff = [q for q in figures.QUANTITIES if q[0] == "mu_eff"]
        result["figures"].append(
            str(figures.plot_overview(plt, groups, model, mu, path, tag, quantities=mu_eff))
        )
    # p_QS vs nu: one figure per mu, one panel per model, one curve per phi
    by_mm: dict = {}
    for g in result["groups"]:
        by_mm.setdefault((g["model"], g["friction"]), []).append(g)
    for mu in sorted({m for _, m in by_mm}):
        path = o / f"p_qs_vs_nu_mu{mu:g}.png"
        result["figures"].append(str(figures.plot_qs_vs_nu(plt, by_mm, mu, path, tag)))
    # fit figure per group
    for g in result["groups"]:
        if g["plateau"]:
            name = f"qs_fit_{g['model']}_mu{g['friction']:g}_nu{g['poisson']:g}.png"
            result["figures"].append(str(figures.plot_qs_fit(plt, g, o / name, tag)))
    _study(plt, result, all_rows, rows, stopped, o, d, tag, store)
    result = to_jsonable(result)
    write_json(o / "fit.json", result)
    shutil.copy(o / "fit.json", d / "fit.json")
    return result


def _study(plt, result, all_rows, rows, stopped, o, d, tag, store) -> None:
    """The study's results (:mod:`.study`) when the campaign spans models, mu or nu."""
    qs = qs_table(result["groups"])
    result["qs_table"] = qs
    atomic_write_text(o / "qs_table.md", format_qs_table(qs) + "\n")
    if len(qs) > 1:
        result["figures"].append(
            str(figures.plot_qs_parameters(plt, qs, o / "qs_parameters.png", tag))
        )
    spread = result["preparation_spread"]  # the one the QS fits used
    result["findings"] = findings(result["groups"], all_rows, spread)
    atomic_write_text(o / "findings.md", format_findings(result["findings"]) + "\n")
    if any(isinstance(r.get("energy_mc_work_ratio"), float) for r in rows):
        result["energy"] = [
            _run_id(r, "energy_dissipation_ratio", "energy_mc_work_ratio", "energy_imbalance")
            for r in rows
            if isinstance(r.get("energy_mc_work_ratio"), float)
        ]
        path = o / "energy_balance.png"
        result["figures"].append(str(figures.plot_energy_balance(plt, rows, path, tag)))
    if stopped or any(r["model"] in ("mc", "amc_cal", "amc") for r in rows):
        path = o / "runaway_map.png"
        result["figures"].append(str(figures.plot_runaway_map(plt, all_rows, path, tag)))
    fits = fit_rheology(all_rows, spread["relative"] or 0.0)
    result["rheology"] = {
        k: {kk: v for kk, v in f.items() if kk != "covariance"} for k, f in fits.items()
    }
    if fits:
        mu, nu = _reference_point(rows)
        result["figures"].append(
            str(figures.plot_surface(plt, all_rows, fits, o / "surface.png", tag, mu, nu))
        )
        doc = store_document(study_points(all_rows), fits, qs, spread, tag, d)
        doc["findings"] = result["findings"]
        write_json(o / "rheology.json", doc)
        if store:
            write_json(RHEOLOGY_PATH, doc)
            result["stored"] = str(RHEOLOGY_PATH)
    elif store:
        raise InputError(
            f"{d}: no model has enough steady runs for the response surface (nothing stored)"
        )


def _reference_point(rows) -> tuple[float, float]:
    """(mu, nu) of the surface figure: 0.3 and 0.5 when present, else the commonest."""
    mus = [r["friction"] for r in rows]
    nus = [r["poisson"] for r in rows]
    mu = 0.3 if 0.3 in mus else max(set(mus), key=mus.count)
    nu = 0.5 if 0.5 in nus else max(set(nus), key=nus.count)
    return mu, nu
