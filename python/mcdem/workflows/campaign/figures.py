"""The shear campaign's figures (PNG): p*, p_k*, Z and mu_eff against the shear rate, the
quasi-static plateau against nu and its fit, the study's QS parameters, the response surface
and the map of runs that ran away. :func:`mcdem.workflows.campaign.analyze` decides which are
drawn; the numbers they show come from :mod:`.study` and the analysis. Every function takes
the pyplot module (``plt``) and returns the path it wrote."""

from __future__ import annotations

import math

import numpy as np

from ..._plot import save_figure
from ...analysis.fits import qs_law
from ...analysis.rheology import PARAMS, surface
from ...errors import InputError
from .study import HELD_OUT_NU, HELD_OUT_RATE, STUDY_MODELS, model_label, run_arrays, usable_runs

__all__ = [
    "QUANTITIES",
    "phi_colors",
    "draw_vs_rate",
    "plot_vs_rate",
    "plot_overview",
    "plot_qs_vs_nu",
    "plot_qs_fit",
    "plot_qs_parameters",
    "plot_surface",
    "plot_runaway_map",
]

#: (column, axis label, log axis) of the quantities drawn against the shear rate
QUANTITIES = (
    ("p_star", "p* = p d / k", True),
    ("p_k_star", "p_k* = p_k d / k", True),
    ("Z", "Z (all; dashed: without rattlers)", False),
    ("mu_eff", "mu_eff = tau / p", False),
)
#: how a figure title names each quantity
QUANTITY_NAMES = {
    "p_star": "pressure",
    "p_k_star": "kinetic pressure",
    "Z": "coordination",
    "mu_eff": "effective friction",
}


def phi_colors(rows, cmap) -> dict:
    """One colour per solid fraction of ``rows``, the same in every panel."""
    phis = sorted({r["phi"] for r in rows})
    return {phi: cmap(k / max(1, len(phis) - 1)) for k, phi in enumerate(phis)}


def draw_vs_rate(ax, rs, qty, colors: dict) -> None:
    """``qty`` against gamma_dot*, one line per phi (hollow: not steady; star: ordered,
    :mod:`mcdem.analysis.order`; Z: dashed Z_nr)."""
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
        od = [r for r in sel if r.get("ordered") is True]
        if od:  # crystallised: a star (left out of the fits)
            ax.plot([r["shear_rate_star"] for r in od], [r[qty] for r in od], "*", color=c, ms=10)
        if qty == "Z":
            ax.plot(x, [r["Z_nr"] for r in sel], ls="--", color=c)
    ax.set_xscale("log")
    if next(lg for q, _, lg in QUANTITIES if q == qty):
        ax.set_yscale("log")


def plot_vs_rate(plt, rs, qty: str, ylab: str, title: str, path):
    """``qty`` of one (model, mu, nu) group against gamma_dot*, one line per phi."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    draw_vs_rate(ax, rs, qty, phi_colors(rs, plt.get_cmap("viridis")))
    ax.set_xlabel("gamma_dot* = gamma_dot sqrt(rho d^3 / k)")
    ax.set_ylabel(ylab)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return save_figure(fig, path, 120)


def plot_qs_vs_nu(plt, by_mm: dict, mu: float, path, tag: str):
    """p_QS against nu at friction ``mu``: one panel per model, one curve per phi;
    ``by_mm``: (model, mu) -> the groups (``plateau`` rows) of :func:`~.analysis.analyze`."""
    models = sorted(
        (m for m, f in by_mm if f == mu),
        key=lambda m: (STUDY_MODELS.index(m) if m in STUDY_MODELS else 99, m),
    )
    fig, axs = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.0), squeeze=False)
    colors = phi_colors(
        [q for m in models for g in by_mm[(m, mu)] for q in g["plateau"]], plt.get_cmap("viridis")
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
        ax.set_title(f"{model_label(model)}, mu={mu:g}", fontsize=9)
        if qphis:
            ax.legend(fontsize=6)
    fig.suptitle("quasi-static pressure against the Poisson ratio" + tag, fontsize=10)
    return save_figure(fig, path, 120)


def plot_qs_fit(plt, g: dict, path, tag: str):
    """The quasi-static plateau of one group and its fit p_QS/k = alpha |phi - phi_C|^beta."""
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
    return save_figure(fig, path, 120)


def plot_overview(plt, groups: dict, model: str, mu: float, path, tag: str, quantities=None):
    """The paper's figure for one model and mu: ``quantities`` (default p*, p_k* and Z; rows
    of :data:`QUANTITIES`) against gamma_dot*, one row per nu, one line per phi."""
    quantities = QUANTITIES[:3] if quantities is None else quantities
    nus = sorted(nu for (m, f, nu) in groups if m == model and f == mu)
    colors = phi_colors([r for nu in nus for r in groups[(model, mu, nu)]], plt.get_cmap("viridis"))
    nq = len(quantities)
    fig, axs = plt.subplots(
        len(nus), nq, figsize=(13 * max(nq, 2) / 3, 3.1 * len(nus)), squeeze=False, sharex=True
    )
    for i, nu in enumerate(nus):
        for j, (qty, ylab, _) in enumerate(quantities):
            ax = axs[i, j]
            draw_vs_rate(ax, groups[(model, mu, nu)], qty, colors)
            ax.set_ylabel(ylab, fontsize=8)
            ax.set_title(f"nu = {nu:g}", fontsize=8)
            ax.grid(alpha=0.3, which="both")
            if i == len(nus) - 1:
                ax.set_xlabel(r"$\dot\gamma^* = \dot\gamma \sqrt{\rho d^3 / k}$")
    handles = [  # one legend for every phi of the figure (not each panel's own lines)
        axs[0, -1].plot([], [], "o-", ms=3, color=c, label=f"phi={phi:g}")[0]
        for phi, c in colors.items()
    ]
    axs[0, -1].legend(handles=handles, fontsize=6, ncol=2)
    names = [QUANTITY_NAMES[q] for q, _, _ in quantities]
    what = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
    fig.suptitle(
        f"{model_label(model)}, mu = {mu:g}: {what} against the shear rate{tag}; hollow: not "
        "steady",
        fontsize=10,
    )
    return save_figure(fig, path, 110)


def plot_qs_parameters(plt, qs: list[dict], path, tag: str):
    """alpha_QS and beta against nu (one line per model and mu), phi_C against mu."""
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    marks = {"hertz": "o", "mc": "s", "amc_cal": "^"}
    for model in sorted({r["model"] for r in qs}):
        for mu in sorted({r["friction"] for r in qs if r["model"] == model}):
            rs = sorted(
                (r for r in qs if r["model"] == model and r["friction"] == mu and r["ok"]),
                key=lambda r: r["poisson"],
            )
            if not rs:
                continue
            nu = [r["poisson"] for r in rs]
            lab = f"{model_label(model)}, mu={mu:g}"
            for ax, k in ((axs[0], "alpha_qs"), (axs[1], "beta")):
                ax.errorbar(
                    nu,
                    [r[k] for r in rs],
                    yerr=[r[k + "_err"] or 0 for r in rs],
                    marker=marks.get(model, "o"),
                    capsize=3,
                    label=lab,
                )
    for model in sorted({r["model"] for r in qs}):
        for nu in sorted({r["poisson"] for r in qs if r["model"] == model}):
            rs = sorted(
                (r for r in qs if r["model"] == model and r["poisson"] == nu and r["ok"]),
                key=lambda r: r["friction"],
            )
            if len(rs) > 1:
                axs[2].errorbar(
                    [r["friction"] for r in rs],
                    [r["phi_c"] for r in rs],
                    yerr=[r["phi_c_err"] or 0 for r in rs],
                    marker=marks.get(model, "o"),
                    capsize=3,
                    label=f"{model_label(model)}, nu={nu:g}",
                )
    axs[0].set_ylabel(r"$\alpha_{QS}$")
    axs[0].set_yscale("log")
    axs[1].set_ylabel(r"$\beta$")
    for ax in axs[:2]:
        ax.set_xlabel(r"$\nu$")
    axs[2].set_xlabel(r"$\mu$")
    axs[2].set_ylabel(r"$\phi_C$")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle(r"quasi-static law $p_{QS}/k = \alpha_{QS}|\phi-\phi_C|^\beta$" + tag, fontsize=10)
    return save_figure(fig, path, 120)


def plot_surface(
    plt, rows: list[dict], fits: dict, path, tag: str, mu: float = 0.3, nu: float = 0.5
):
    """p* against gamma_dot* at (mu, nu), data and surface, one panel per model, plus a
    parity panel of every usable run (held-out runs marked)."""
    models = [m for m in STUDY_MODELS if m in fits]
    if not models:
        raise InputError("plot_surface: no fitted model")
    fig, axs = plt.subplots(1, len(models) + 1, figsize=(4.4 * (len(models) + 1), 4))
    cmap = plt.get_cmap("viridis")
    for ax, model in zip(axs, models):
        f = fits[model]
        theta = [f["coefficients"][k] for k in PARAMS]
        rs = [
            r
            for r in rows
            if r["model"] == model
            and r["friction"] == mu
            and r["poisson"] == nu
            and r.get("preparation", "grow") == "grow"
            and r["status"] == "done"
        ]
        phis = sorted({r["phi"] for r in rs})
        for k, phi in enumerate(phis):
            c = cmap(k / max(1, len(phis) - 1))
            sel = sorted((r for r in rs if r["phi"] == phi), key=lambda r: r["shear_rate_star"])
            steady = [r for r in sel if r.get("steady")]
            ax.errorbar(
                [r["shear_rate_star"] for r in steady],
                [r["p_star"] for r in steady],
                yerr=[r["p_star_err"] for r in steady],
                fmt="o",
                ms=4,
                color=c,
                capsize=2,
                label=f"phi={phi:g}",
            )
            un = [r for r in sel if not r.get("steady")]
            ax.plot(
                [r["shear_rate_star"] for r in un],
                [r["p_star"] for r in un],
                "o",
                mfc="none",
                color=c,
                ms=5,
            )
            xx = np.logspace(
                np.log10(f["domain"]["shear_rate_star"][0]),
                np.log10(f["domain"]["shear_rate_star"][1]),
                60,
            )
            ax.plot(xx, surface(theta, phi, xx, mu, nu), "-", color=c, lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\dot\gamma^*$")
        ax.set_ylabel(r"$p^* = p d / k$")
        q = f["quality"]
        ax.set_title(
            f"{model_label(model)}, mu={mu:g}, nu={nu:g}: RMS rel. err "
            f"{q.get('rms_relative_error_all', float('nan')):.2f}",
            fontsize=8,
        )
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3)
    ax = axs[-1]
    for model in models:
        f = fits[model]
        theta = [f["coefficients"][k] for k in PARAMS]
        rs = [r for r in usable_runs(rows) if r["model"] == model]
        phi, rate, mu_, nu_, p, _ = run_arrays(rs, 0.0)
        held = np.isclose(rate, HELD_OUT_RATE) | np.isclose(nu_, HELD_OUT_NU)
        pred = surface(theta, phi, rate, mu_, nu_)
        line = ax.plot(p[~held], pred[~held], ".", ms=3, label=model_label(model))[0]
        ax.plot(p[held], pred[held], "x", ms=4, color=line.get_color())
    lim = [min(ax.get_xlim()[0], ax.get_ylim()[0]), max(ax.get_xlim()[1], ax.get_ylim()[1])]
    ax.plot(lim, lim, "k-", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("p* measured")
    ax.set_ylabel("p* surface")
    ax.set_title("all runs (x: held out)", fontsize=8)
    ax.legend(fontsize=7)
    fig.suptitle(
        "response surface p*(phi, gamma_dot*, mu, nu)" + tag + "; open: not steady", fontsize=10
    )
    return save_figure(fig, path, 120)


def models_in(rows) -> list[str]:
    """The models of ``rows`` in panel order: the study's first, then the others sorted."""
    models = [m for m in STUDY_MODELS if any(r["model"] == m for r in rows)]
    return models + sorted({r["model"] for r in rows} - set(models))


def plot_runaway_map(plt, all_rows, path, tag):
    """Per model, every run on the (gamma_dot*, phi) plane: the (mu, nu) variants of one
    point side by side (offset in rate, one colour each); grey dot: ran to the end, red
    cross: stopped (the strain at the stop written beside it)."""
    models = models_in(all_rows)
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
        ax.set_title(f"{model_label(model)}: {n_stop} of {len(rs)} runs stopped", fontsize=9)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=5, ncol=2, title="dot: ran, red x: stopped", title_fontsize=6)
    fig.suptitle("runs that ran away (strain at the stop)" + tag, fontsize=9)
    return save_figure(fig, path, 130)


def plot_energy_balance(plt, rows, path, tag):
    """The energy ledger of the runs that kept one (``ShearParams.energy``): per model the
    multi-contact closure's own work and the dissipation as shares of the shear work against
    phi, one line per (nu, gamma_dot*). Hertz's closure work is the integration error."""
    rs = [r for r in rows if isinstance(r.get("energy_mc_work_ratio"), float)]
    rs = [r for r in rs if math.isfinite(r["energy_mc_work_ratio"])]
    models = models_in(rs)
    cmap = plt.get_cmap("tab10")
    fig, axs = plt.subplots(1, 2, figsize=(10, 4.0))
    variants = sorted({(r["poisson"], r["shear_rate_star"]) for r in rs})
    styles = ["-", "--", ":", "-."]
    for k, model in enumerate(models):
        for v, (nu, rate) in enumerate(variants):
            sel = sorted(
                (
                    r
                    for r in rs
                    if r["model"] == model and (r["poisson"], r["shear_rate_star"]) == (nu, rate)
                ),
                key=lambda r: r["phi"],
            )
            if not sel:
                continue
            phi = [r["phi"] for r in sel]
            kw = dict(color=cmap(k % 10), ls=styles[v % len(styles)], marker="o", ms=4)
            label = f"{model_label(model)}, nu={nu:g}, rate*={rate:g}"
            axs[0].plot(phi, [100 * r["energy_mc_work_ratio"] for r in sel], label=label, **kw)
            axs[1].plot(phi, [r["energy_dissipation_ratio"] for r in sel], **kw)
    axs[0].axhline(0, color="k", lw=0.6)
    axs[0].set_ylabel("closure's own work / shear work [%]")
    axs[1].axhline(1, color="k", lw=0.6)
    axs[1].set_ylabel("dissipation / shear work")
    for ax in axs:
        ax.set_xlabel(r"$\phi$")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=6)
    fig.suptitle("energy balance of the sampled steady shear" + tag, fontsize=9)
    return save_figure(fig, path, 130)
