"""The calibration's report: the table, the JSON summary and the figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..._plot import pyplot, save_figure

__all__ = ["table_rows", "format_table", "format_validation", "make_plots", "summary"]


def table_rows(result: dict) -> list[dict]:
    return [
        {
            "poisson": r["poisson"],
            **{f"nrmse_{k}": r["nrmse"].get(k) for k in ("hertz", "mc", "amc", "amc_cal")},
            "gamma": r["gamma"],
            "e_scale": r["e_scale"],
            "mpr": r["mpr"],
            "gamma_se": r.get("gamma_se"),
            "e_scale_se": r.get("e_scale_se"),
            "gamma_opt": r.get("gamma_opt"),
            "e_scale_opt": r.get("e_scale_opt"),
            "chosen": r.get("chosen"),
            "nrmse_floor": r.get("nrmse_floor"),
            "n_evaluations": r["n_evaluations"],
            "points": r["n_points"].get("mc"),
        }
        for r in result["per_nu"]
    ]


def format_table(result: dict) -> str:
    f = lambda v, w=8, p=4: f"{v:{w}.{p}f}" if v is not None else f"{'-':>{w}}"  # noqa: E731
    lines = [
        f"{'nu':>5} {'Hertz':>8} {'MC':>8} {'AMC':>8} {'AMC cal':>8} {'floor':>7} "
        f"{'gamma':>7} {'+-':>6} {'E/E0':>7} {'+-':>6} {'MPR':>7} {'evals':>5}  "
        f"(NRMSE; MC over its points; gamma, E/E0: surface optimum +- bootstrap s.e.; "
        f"AMC cal: best verified run)"
    ]
    for t, r in zip(table_rows(result), result["per_nu"]):
        lines.append(
            f"{t['poisson']:5.3f} {f(t['nrmse_hertz'])} {f(t['nrmse_mc'])} "
            f"{f(t['nrmse_amc'])} {f(t['nrmse_amc_cal'])} {f(t['nrmse_floor'], 7)} "
            f"{f(t['gamma_opt'] if t['gamma_opt'] is not None else t['gamma'], 7, 3)} "
            f"{f(t['gamma_se'], 6, 3)} "
            f"{f(t['e_scale_opt'] if t['e_scale_opt'] is not None else t['e_scale'], 7, 3)} "
            f"{f(t['e_scale_se'], 6, 3)} "
            f"{f(t['mpr'], 7, 3)} {t['n_evaluations']:5d}  "
            f"{t['points']}/{len(r['phi'])}" + (" MC stopped" if r["failure"].get("mc") else "")
        )
    for name in ("gamma_fit", "E_fit", "mpr_fit"):
        if name in result:
            q = result[name]
            lines.append(
                f"{name:9s}: {q['slope']:.4g} (+-{_fmt(q['slope_se'])}) nu + "
                f"{q['intercept']:.4g} (+-{_fmt(q['intercept_se'])}),  R^2 = {_fmt(q['r2'])}"
                + (
                    "   [2 nu values: the line interpolates them, no standard errors]"
                    if q.get("n") == 2
                    else ""
                )
            )
    if "validation" in result:
        lines += ["", *format_validation(result["validation"])]
    return "\n".join(lines)


VALIDATION_COLUMNS = (
    ("hertz", "Hertz"),
    ("mc", "MC"),
    ("amc", "AMC"),
    ("amc_cal", "lines in"),
    ("amc_cal_out_of_sample", "lines out"),
    ("amc_table", "table in"),
    ("amc_table_out_of_sample", "table out"),
)


def format_validation(v: dict) -> list[str]:
    """The out-of-sample table (:mod:`.validate`)."""
    f = lambda x, w=7, p=4: f"{x:{w}.{p}f}" if x is not None else f"{'-':>{w}}"  # noqa: E731
    lines = [
        f"Error on packings ({v['method']}, {len(v['packings'])} packings: "
        f"{', '.join(v['packings'])}); NRMSE = RMS over packings +- bootstrap s.e.",
        f"{'nu':>5} "
        + " ".join(f"{lab:>15}" for _, lab in VALIDATION_COLUMNS)
        + f" {'out/in':>6} {'ref spread':>10}",
    ]
    for r in v["per_nu"]:
        cells = [
            f"{f(r['nrmse'].get(k))} +-{f(r['nrmse_se'].get(k), 5, 3)}"
            for k, _ in VALIDATION_COLUMNS
        ]
        lines.append(
            f"{r['poisson']:5.3f} "
            + " ".join(f"{c:>15}" for c in cells)
            + f" {f(r['ratio_out_in'], 6, 2)} {f(r['reference_spread'], 10, 3)}"
        )
    sm = v["summary"]
    lines.append(
        f"calibrated AMC out of sample beats standard MC at every nu: "
        f"{sm['beats_mc_everywhere']}, Hertz: {sm['beats_hertz_everywhere']}; "
        f"largest out/in ratio {f(sm['max_ratio_out_in'], 4, 2)}"
    )
    if "table_beats_mc_everywhere" in sm:
        lines.append(
            f"per-nu table out of sample beats standard MC at every nu: "
            f"{sm['table_beats_mc_everywhere']}, Hertz: {sm['table_beats_hertz_everywhere']}; "
            f"largest out/in ratio {f(sm['table_max_ratio_out_in'], 4, 2)}; overall out of "
            f"sample: lines {f(sm['nrmse_out_of_sample_overall'])}, table "
            f"{f(sm['table_nrmse_out_of_sample_overall'])} -> stored: {v['parametrisation']}"
        )
    return lines


def _fmt(v):
    return "nan" if v is None else f"{v:.3g}"


def make_plots(result: dict, out: Path) -> list[Path]:
    plt = pyplot()

    rows = result["per_nu"]
    nus = np.array([r["poisson"] for r in rows])
    names = [
        ("hertz", "Hertz"),
        ("mc", "standard MC"),
        ("amc", "advanced MC"),
        ("amc_cal", "advanced MC, calibrated"),
    ]
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, lab in names:
        ax.plot(
            nus,
            [r["nrmse"].get(k) if r["nrmse"].get(k) is not None else np.nan for r in rows],
            "o-",
            label=lab,
        )
    ax.plot(
        nus,
        [r.get("nrmse_floor") if r.get("nrmse_floor") is not None else np.nan for r in rows],
        "k:",
        label="s.e. of the ensemble mean (noise floor)",
    )
    ax.set_xlabel(r"Poisson ratio $\nu$")
    ax.set_ylabel("NRMSE vs nonlocal reference")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"reference kernel: {result['kernel']}")
    paths.append(save_figure(fig, out / "nrmse.png"))
    show = [r for r in rows if any(abs(r["poisson"] - v) < 1e-9 for v in (0.3, 0.5))] or [
        rows[0],
        rows[-1],
    ]
    fig, axs = plt.subplots(1, len(show), figsize=(5.2 * len(show), 4), squeeze=False)
    for ax, r in zip(axs[0], show):
        phi = np.array(r["phi"])
        ax.plot(phi, np.array(r["reference"], float), "k-", lw=2.2, label="nonlocal reference")
        for k, lab in names:
            ax.plot(
                phi,
                np.array(r["curves"][k], float),
                "o--" if k == "amc_cal" else ".-",
                ms=4,
                label=f"{lab} ({_fmt(r['nrmse'][k])})",
            )
        ax.set_title(rf"$\nu$ = {r['poisson']}")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(r"piston stress $\sigma_{zz}$ [Pa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(save_figure(fig, out / "stress_phi.png"))
    if "validation" in result:
        paths.append(_plot_validation(plt, result["validation"], out))
    if "gamma_fit" in result:
        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        xx = np.linspace(nus.min(), nus.max(), 50)
        for ax, key, fit, lab in (
            (axs[0], "gamma", "gamma_fit", r"$\gamma$"),
            (axs[1], "e_scale", "E_fit", r"$E_{fit}/E$"),
        ):
            q = result[fit]
            err = [r.get(f"{key}_se") for r in rows]
            err = np.array([np.nan if e is None else e for e in err], float)
            opt = result.get("fit_of") == "parameters_opt"
            ax.errorbar(
                nus,
                [r[f"{key}_opt" if opt else key] for r in rows],
                yerr=np.where(np.isfinite(err), err, 0.0),
                fmt="o",
                capsize=3,
                label="surface optimum per $\\nu$ (bootstrap s.e.)" if opt else "fitted per $\\nu$",
            )
            if opt:
                ax.plot(
                    nus,
                    [r[key] for r in rows],
                    "x",
                    color="0.4",
                    label="best verified run (table's calibrated curve)",
                )
            ax.plot(
                xx,
                q["slope"] * xx + q["intercept"],
                "-",
                label=f"{q['slope']:.3g}$\\nu$ + {q['intercept']:.3g}, $R^2$ = {_fmt(q['r2'])}",
            )
            ax.set_xlabel(r"$\nu$")
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        paths.append(save_figure(fig, out / "gamma_E_fit.png"))
    return paths


def _plot_validation(plt, v: dict, out: Path) -> Path:
    rows = v["per_nu"]
    nus = np.array([r["poisson"] for r in rows])
    fig, ax = plt.subplots(figsize=(9.2, 4.2))
    labels = {
        "hertz": "Hertz",
        "mc": "standard MC",
        "amc": "advanced MC (gamma 1, MPR 0.1)",
        "amc_cal": "calibrated AMC, lines in nu, in sample",
        "amc_cal_out_of_sample": "calibrated AMC, lines in nu, out of sample (LOPO)",
        "amc_table": "calibrated AMC, per-nu table, in sample",
        "amc_table_out_of_sample": "calibrated AMC, per-nu table, out of sample (LOPO)",
    }
    labels = {k: lab for k, lab in labels.items() if k in rows[0]["nrmse"]}
    for j, (k, lab) in enumerate(labels.items()):
        y = np.array([np.nan if r["nrmse"][k] is None else r["nrmse"][k] for r in rows], float)
        e = np.array([0.0 if r["nrmse_se"][k] is None else r["nrmse_se"][k] for r in rows], float)
        ax.errorbar(
            nus + 0.002 * (j - 3),
            y,
            yerr=e,
            marker="os^DPvX"[j],
            capsize=3,
            label=lab,
            ls="--" if k in ("amc_cal", "amc_table") else "-",
        )
    ax.set_xlabel(r"Poisson ratio $\nu$")
    ax.set_ylabel("NRMSE vs nonlocal reference (RMS over packings)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the data
    ax.set_title(f"{len(v['packings'])} packings, leave one packing out", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out / "nrmse_validation.png")


def summary(result: dict) -> dict:
    keys = ("hertz", "mc", "amc", "amc_cal")
    out = {
        "nrmse": {k: result["nrmse"].get(k) for k in keys},
        "nrmse_nu": result["nrmse_nu"],
        "kernel": result["kernel"],
        "mode": result["mode"],
        "table": table_rows(result),
        "wall_time_s": result["provenance"]["wall_time_s"],
        "evaluations_computed": result["provenance"]["evaluations_computed"],
        "evaluations_cached": result["provenance"]["evaluations_cached"],
        "evaluations_stale": result["provenance"].get("evaluations_stale", 0),
    }
    for name in ("gamma_fit", "E_fit", "mpr_fit"):
        if name in result:
            out[name] = result[name]
    if "validation" in result:
        v = result["validation"]
        out["validation"] = {
            "method": v["method"],
            "packings": v["packings"],
            "summary": v["summary"],
            "parametrisation": v.get("parametrisation"),
            "per_nu": [
                {
                    k: r[k]
                    for k in ("poisson", "nrmse", "nrmse_se", "ratio_out_in", "reference_spread")
                }
                for r in v["per_nu"]
            ],
        }
    return out
