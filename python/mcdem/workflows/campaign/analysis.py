"""The campaign's analysis: the figures (p*, p_k*, Z, mu_eff against the shear rate per
phi; p_QS against nu) and the quasi-static fit p_QS/k = alpha |phi - phi_C|^beta per
(model, mu, nu)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from ..._plot import pyplot, save_figure
from ...analysis.fits import fit_quasistatic, qs_law
from ...errors import InputError
from ...io.files import atomic_write_text, to_jsonable, write_json
from ...rheology import DATA_PATH as RHEOLOGY_PATH
from .spec import FULL_N
from .study import (
    MODEL_LABELS,
    QS_REL_FLOOR,
    findings,
    fit_rheology,
    format_findings,
    format_qs_table,
    p_star_error,
    plot_qs_parameters,
    plot_surface,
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
_QUANTITIES = (
    ("p_star", "p* = p d / k", True),
    ("p_k_star", "p_k* = p_k d / k", True),
    ("Z", "Z (all; dashed: without rattlers)", False),
    ("mu_eff", "mu_eff = tau / p", False),
)


def _phi_colors(rows, cmap) -> dict:
    """One colour per solid fraction of ``rows``, the same in every panel."""
    phis = sorted({r["phi"] for r in rows})
    return {phi: cmap(k / max(1, len(phis) - 1)) for k, phi in enumerate(phis)}


def _draw_vs_rate(ax, rs, qty, colors: dict) -> None:
    """``qty`` against gamma_dot*, one line per phi (hollow: not steady; Z: dashed Z_nr)."""
    for phi in sorted({r["phi"] for r in rs}):
        sel = sorted((r for r in rs if r["phi"] == phi), key=lambda r: r["shear_rate_star"])
        x = [r["shear_rate_star"] for r in sel]
        c = colors[phi]
        ax.errorbar(
            x,
            [r[qty] for r in sel],
            yerr=[r[qty + "_err"] for r in sel],
            marker="o",
            ms=3,
            color=c,
            label=f"phi={phi:g}",
            capsize=2,
        )
        un = [r for r in sel if r.get("steady") is not True]
        if un:  # not steady: hollow
            ax.plot(
                [r["shear_rate_star"] for r in un],
                [r[qty] for r in un],
                "o",
                mfc="white",
                mec=c,
                ms=6,
            )
        if qty == "Z":
            ax.plot(x, [r["Z_nr"] for r in sel], ls="--", color=c)
    ax.set_xscale("log")
    if next(lg for q, _, lg in _QUANTITIES if q == qty):
        ax.set_yscale("log")


def _overview(plt, groups: dict, model: str, mu: float, path, tag: str, cmap):
    """The paper's figure for one model and mu: p*, p_k* and Z against gamma_dot*, one row
    per nu, one line per phi."""
    nus = sorted(nu for (m, f, nu) in groups if m == model and f == mu)
    colors = _phi_colors([r for nu in nus for r in groups[(model, mu, nu)]], cmap)
    fig, axs = plt.subplots(len(nus), 3, figsize=(13, 3.1 * len(nus)), squeeze=False, sharex=True)
    for i, nu in enumerate(nus):
        for j, (qty, ylab, _) in enumerate(_QUANTITIES[:3]):
            ax = axs[i, j]
            _draw_vs_rate(ax, groups[(model, mu, nu)], qty, colors)
            ax.set_ylabel(ylab, fontsize=8)
            ax.set_title(f"nu = {nu:g}", fontsize=8)
            ax.grid(alpha=0.3, which="both")
            if i == len(nus) - 1:
                ax.set_xlabel(r"$\dot\gamma^* = \dot\gamma \sqrt{\rho d^3 / k}$")
    for phi, c in colors.items():  # one legend for every phi of the figure
        axs[0, 2].plot([], [], "o-", ms=3, color=c, label=f"phi={phi:g}")
    axs[0, 2].legend(fontsize=6, ncol=2)
    fig.suptitle(
        f"{MODEL_LABELS.get(model, model)}, mu = {mu:g}: pressure, kinetic pressure and "
        f"coordination against the shear rate{tag}; hollow: not steady",
        fontsize=10,
    )
    return save_figure(fig, path, 110)


def _group_key(r) -> tuple:
    return (r["model"], r["friction"], r["poisson"])


def analyze(directory: str | Path, out: str | Path | None = None, store: bool = False) -> dict:
    """Figures (PNG), the quasi-static fits and — for a study over models, mu and nu — the
    study results (:mod:`.study`: QS parameter table, preparation spread, response surface)
    of a campaign directory; writes ``fit.json`` (and ``rheology.json``, ``qs_table.md``) and
    returns its content. ``store`` also writes the study into the package data
    (:mod:`mcdem.rheology`).

    The error of p* is :func:`~.study.p_star_error` (the larger of the blocking and the
    two-batch error). Only the runs of the default preparation (``grow``) enter the groups
    and fits; runs whose sampled interval drifts by more than steady_rtol are drawn hollow
    and counted; runs that stopped on a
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
        },
        "stopped": [
            {
                k: r.get(k)
                for k in (
                    "key",
                    "model",
                    "phi",
                    "shear_rate_star",
                    "friction",
                    "poisson",
                    "failure_kind",
                    "failure_strain",
                )
            }
            for r in stopped
        ],
    }
    cmap = plt.get_cmap("viridis")
    spread = result["preparation_spread"] = preparation_spread(all_rows)
    for gk, rs in sorted(groups.items()):
        model, mu, nu = gk
        label = f"{model}, mu={mu:g}, nu={nu:g}"
        slug = f"{model}_mu{mu:g}_nu{nu:g}"
        for qty, ylab, _ in _QUANTITIES:
            fig, ax = plt.subplots(figsize=(5.5, 4.2))
            _draw_vs_rate(ax, rs, qty, _phi_colors(rs, cmap))
            ax.set_xlabel("gamma_dot* = gamma_dot sqrt(rho d^3 / k)")
            ax.set_ylabel(ylab)
            ax.set_title(label + tag + "; hollow: not steady", fontsize=9)
            ax.legend(fontsize=7)
            result["figures"].append(str(save_figure(fig, o / f"{qty}_vs_rate_{slug}.png", 120)))
        qs = quasistatic_branch(rs)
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
    for model, mu in sorted({(m, f) for (m, f, _) in groups}):
        if len([k for k in groups if k[:2] == (model, mu)]) > 1:
            result["figures"].append(
                str(
                    _overview(
                        plt, groups, model, mu, o / f"overview_{model}_mu{mu:g}.png", tag, cmap
                    )
                )
            )
    # p_QS vs nu: one figure per mu, one panel per model, one curve per phi
    by_mm: dict = {}
    for g in result["groups"]:
        by_mm.setdefault((g["model"], g["friction"]), []).append(g)
    for mu in sorted({m for _, m in by_mm}):
        models = sorted(
            (m for m, f in by_mm if f == mu),
            key=lambda m: (list(MODEL_LABELS).index(m) if m in MODEL_LABELS else 99, m),
        )
        fig, axs = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.0), squeeze=False)
        colors = _phi_colors(
            [q for m in models for g in by_mm[(m, mu)] for q in g["plateau"]], cmap
        )
        qphis = list(colors)
        for ax, model in zip(axs[0], models):
            gs = by_mm[(model, mu)]
            for phi in qphis:
                pts = sorted(
                    (g["poisson"], q["p_qs"], q["p_qs_err"])
                    for g in gs
                    for q in g["plateau"]
                    if q["phi"] == phi
                )
                if pts:
                    ax.errorbar(
                        *zip(*pts), marker="o", capsize=2, label=f"phi={phi:g}", color=colors[phi]
                    )
            ax.set_xlabel("nu")
            ax.set_ylabel("p_QS* (low-rate plateau)")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.set_title(f"{MODEL_LABELS.get(model, model)}, mu={mu:g}", fontsize=9)
            if qphis:
                ax.legend(fontsize=6)
        fig.suptitle("quasi-static pressure against the Poisson ratio" + tag, fontsize=10)
        result["figures"].append(str(save_figure(fig, o / f"p_qs_vs_nu_mu{mu:g}.png", 120)))
    # fit figure per group
    for g in result["groups"]:
        if not g["plateau"]:
            continue
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        q = g["plateau"]
        ax.errorbar(
            [x["phi"] for x in q],
            [x["p_qs"] for x in q],
            yerr=[x["p_qs_err"] for x in q],
            fmt="o",
            label="plateau",
        )
        f = g["fit"]
        if f.get("ok"):
            xx = np.linspace(f["phi_c"] + 1e-3, max(x["phi"] for x in q), 100)
            ax.plot(
                xx,
                qs_law(xx, f["alpha_qs"], f["phi_c"], f["beta"]),
                label=f"alpha={f['alpha_qs']:.3g}, phi_C={f['phi_c']:.3f}, beta={f['beta']:.2f}",
            )
        ax.set_yscale("log")
        ax.set_xlabel("phi")
        ax.set_ylabel("p_QS / k")
        ax.set_title(f"{g['model']}, mu={g['friction']:g}, nu={g['poisson']:g}" + tag, fontsize=9)
        ax.legend(fontsize=7)
        name = f"qs_fit_{g['model']}_mu{g['friction']:g}_nu{g['poisson']:g}.png"
        result["figures"].append(str(save_figure(fig, o / name, 120)))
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
        result["figures"].append(str(plot_qs_parameters(plt, qs, o / "qs_parameters.png", tag)))
    spread = result["preparation_spread"]  # the one the QS fits used
    result["findings"] = findings(result["groups"], all_rows, spread)
    atomic_write_text(o / "findings.md", format_findings(result["findings"]) + "\n")
    if stopped or any(r["model"] in ("mc", "amc_cal", "amc") for r in rows):
        result["figures"].append(str(_runaway_map(plt, all_rows, o / "runaway_map.png", tag)))
    fits = fit_rheology(all_rows, spread["relative"] or 0.0)
    result["rheology"] = {
        k: {kk: v for kk, v in f.items() if kk != "covariance"} for k, f in fits.items()
    }
    if fits:
        mu, nu = _reference_point(rows)
        result["figures"].append(
            str(plot_surface(plt, all_rows, fits, o / "surface.png", tag, mu, nu))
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


def _runaway_map(plt, all_rows, path, tag):
    """Per model, every run on the (gamma_dot*, phi) plane: the (mu, nu) variants of one
    point side by side (offset in rate, one colour each); grey dot: ran to the end, red
    cross: stopped (the strain at the stop written beside it)."""
    models = [m for m in MODEL_LABELS if any(r["model"] == m for r in all_rows)]
    models += sorted({r["model"] for r in all_rows} - set(models))
    variants = sorted({(r["friction"], r["poisson"]) for r in all_rows})
    cmap = plt.get_cmap("tab10")
    shift = {v: 10 ** (0.07 * (k - (len(variants) - 1) / 2)) for k, v in enumerate(variants)}
    fig, axs = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.0), squeeze=False)
    for ax, model in zip(axs[0], models):
        rs = [
            r
            for r in all_rows
            if r["model"] == model
            and r["status"] != "missing"
            and r.get("preparation", "grow") in ("grow", "")
        ]
        for k, v in enumerate(variants):
            sel = [r for r in rs if (r["friction"], r["poisson"]) == v]
            done = [r for r in sel if r["status"] == "done"]
            stop = [r for r in sel if r["status"] == "stopped"]
            c = cmap(k % 10)
            ax.plot(
                [r["shear_rate_star"] * shift[v] for r in done],
                [r["phi"] for r in done],
                "o",
                color=c,
                ms=3,
                alpha=0.6,
                label=f"mu={v[0]:g}, nu={v[1]:g}",
            )
            ax.plot(
                [r["shear_rate_star"] * shift[v] for r in stop],
                [r["phi"] for r in stop],
                "x",
                color="red",
                ms=6,
                mew=1.5,
            )
            for r in stop:
                ax.annotate(
                    f"{r['failure_strain']:.2g}",
                    (r["shear_rate_star"] * shift[v], r["phi"]),
                    fontsize=4,
                    xytext=(1, 3),
                    textcoords="offset points",
                    rotation=60,
                )
        n_stop = len([r for r in rs if r["status"] == "stopped"])
        ax.set_xscale("log")
        ax.set_xlabel(r"$\dot\gamma^*$ (the variants of a point side by side)")
        ax.set_ylabel(r"$\phi$")
        ax.set_title(
            f"{MODEL_LABELS.get(model, model)}: {n_stop} of {len(rs)} runs stopped", fontsize=9
        )
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=5, ncol=2, title="dot: ran, red x: stopped", title_fontsize=6)
    fig.suptitle("runs that ran away (strain at the stop)" + tag, fontsize=9)
    return save_figure(fig, path, 130)
