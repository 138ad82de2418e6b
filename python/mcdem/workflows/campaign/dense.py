"""The shear study's dense points rerun with the calibrated set-up (issue #24).

The packaged spec ``shear_dense.toml`` reruns the shipped study's points at phi >= 0.8 with
``mc_patch_cal`` (the patch closure with its lattice-FEM calibration, what
:func:`mcdem.calibrated` returns), on the study's protocol (``shear_paper.toml``: N = 2,000,
frictionless growth, pre-shear 0.3, steady windows of 0.2, <= 1.0 of transient, 0.8
sampled). :func:`dense_rerun` pairs every finished run with the shipped study's runs of the
same state (:func:`mcdem.rheology.load_study`: the calibrated half-space advanced model
``amc_cal`` and Hertz) and reports

* ``states``: per (phi, gamma_dot*, mu, nu) p*, p_k*, Z of each model, and p* of the new
  model over ``amc_cal``'s;
* ``kinetic``: the kinetic pressure's rate ratio p_k*(3e-4) / p_k*(3e-3) per (phi, mu, nu)
  and model (a quasi-static flow's p_k* ~ gamma_dot*^2 gives 0.01; the issue's bar is 0.05);
* ``nu_effect``: one row per model, phi and nu at mu = 0.3: p_QS(nu) / p_QS(0.3)
  (the low-rate plateau of :func:`mcdem.workflows.campaign.quasistatic_branch`, the study's
  definition), and the ratio left after dividing out the contact modulus
  E* = e_scale E / (2 (1 - nu^2));
* ``cost``: the runs' wall time summed (worker-seconds), and how many ran, stopped or are
  missing.

``mcdem analyze dense DIR [--store]`` writes it (``dense.json``, ``dense.md``, a figure) and
with ``--store`` into the package (``mcdem/data/rheology_dense.json``, read by
:func:`mcdem.rheology.load_dense`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from ..._plot import pyplot
from ...errors import InputError
from ...io.files import atomic_write_text, source_commit, to_jsonable, write_json
from ...rheology import DENSE_PATH, DENSE_SCHEMA, load_study
from .analysis import quasistatic_branch
from .spec import load_spec
from .study import estar_scale, study_points
from .table import gather_table

__all__ = [
    "NEW_MODEL",
    "BASELINES",
    "dense_rerun",
    "compare_dense",
    "format_dense",
    "plot_dense",
    "store_dense",
]

#: the model of the rerun and the shipped study's models it is compared with
NEW_MODEL = "mc_patch_cal"
BASELINES = ("amc_cal", "hertz")
#: the rate pair of the kinetic-pressure ratio (slow, fast) and the friction of the nu effect
KINETIC_RATES = (3e-4, 3e-3)
NU_FRICTION = 0.3
_NU_REF = 0.3


def _state(p: dict) -> tuple:
    return (p["phi"], p["shear_rate_star"], p["friction"], p["poisson_ratio"])


def _ratio(a, ea, b, eb):
    """a / b with the relative errors in quadrature (None where either is unknown)."""
    if not (a and b) or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None, None
    r = a / b
    parts = [e / v for e, v in ((ea, a), (eb, b)) if e is not None and math.isfinite(e)]
    return r, abs(r) * math.hypot(*parts) if len(parts) == 2 else None


def _plateaus(points: list[dict], model: str, mu: float) -> dict:
    """nu -> phi -> plateau (quasistatic_branch) of ``model`` at friction ``mu``."""
    out: dict = {}
    for nu in sorted({p["poisson_ratio"] for p in points if p["model"] == model}):
        rs = [
            p
            for p in points
            if p["model"] == model and p["friction"] == mu and p["poisson_ratio"] == nu
        ]
        out[nu] = {q["phi"]: q for q in quasistatic_branch(rs)}
    return out


def dense_rerun(directory: str | Path, study: dict | None = None) -> dict:
    """The comparison of the rerun in campaign ``directory`` (module docstring) with the
    shipped study (``study``: :func:`mcdem.rheology.load_study` by default). Gathers the
    campaign's table first, so a campaign cut short is compared on the runs it finished."""
    d = Path(directory)
    if not (d / "spec.toml").is_file():
        raise InputError(
            f"{d}: not a campaign directory (no spec.toml); run "
            "mcdem campaign shear dense --dir DIR first"
        )
    spec = load_spec(d / "spec.toml")
    rows = gather_table(d, spec.runs())
    new = [
        p for p in study_points(rows, models=(NEW_MODEL,)) if p.get("preparation", "grow") == "grow"
    ]
    if not new:
        raise InputError(
            f"{d}: no finished {NEW_MODEL} run (the dense rerun is spec dense: "
            "mcdem campaign shear dense --dir DIR)"
        )
    study = load_study() if study is None else study
    walls = [r.get("wall_time_s") for r in rows if r["status"] in ("done", "stopped")]
    cost = {
        "n_runs": len(rows),
        "done": sum(p["status"] == "done" for p in new),
        "stopped": sum(p["status"] == "stopped" for p in new),
        "missing": sum(r["status"] == "missing" for r in rows),
        "worker_seconds": float(sum(w for w in walls if w is not None and math.isfinite(w))),
    }
    return to_jsonable(
        {
            "schema": DENSE_SCHEMA,
            "description": (
                "the shear study's points at phi >= 0.8 rerun with mc_patch_cal "
                "(mcdem.calibrated), compared with the shipped study's amc_cal and hertz"
            ),
            "provenance": {
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "campaign": spec.name,
                "commit": source_commit(),
                "study": study.get("provenance", {}).get("campaign"),
            },
            "model": NEW_MODEL,
            "baselines": list(BASELINES),
            "kinetic_rates": list(KINETIC_RATES),
            "cost": cost,
            "points": new,
            **compare_dense(new, study["points"]),
        }
    )


def compare_dense(new: list[dict], study_points: list[dict]) -> dict:
    """``states``, ``kinetic`` and ``nu_effect`` (module docstring) of the rerun's points
    ``new`` against the shipped study's ``study_points`` (both as
    :func:`mcdem.rheology.load_study`'s points; only the ``grow`` preparation counts)."""
    new = [p for p in new if p["model"] == NEW_MODEL and p.get("preparation", "grow") == "grow"]
    base = [
        p
        for p in study_points
        if p["model"] in BASELINES and p.get("preparation", "grow") == "grow"
    ]
    by_model: dict = {m: {} for m in (NEW_MODEL, *BASELINES)}
    for p in (*new, *base):
        by_model[p["model"]][_state(p)] = p

    states = []
    for key in sorted(by_model[NEW_MODEL]):
        p = by_model[NEW_MODEL][key]
        row = dict(zip(("phi", "shear_rate_star", "friction", "poisson_ratio"), key))
        row["status"] = p["status"]
        for m in (NEW_MODEL, *BASELINES):
            q = by_model[m].get(key)
            if q is None:
                continue
            row[m] = {
                k: q.get(k) for k in ("p_star", "p_star_err", "p_k_star", "p_k_star_err", "z")
            } | {"status": q["status"], "steady": q.get("steady")}
        a, b = row.get(NEW_MODEL), row.get("amc_cal")
        if a and b and a["status"] == b["status"] == "done":
            row["p_ratio_to_amc_cal"], row["p_ratio_to_amc_cal_err"] = _ratio(
                a["p_star"], a["p_star_err"], b["p_star"], b["p_star_err"]
            )
        states.append(row)

    slow, fast = KINETIC_RATES
    kinetic = []
    for phi, _, mu, nu in sorted({k for k in by_model[NEW_MODEL] if k[1] == slow}):
        row = {"phi": phi, "friction": mu, "poisson_ratio": nu}
        for m in (NEW_MODEL, *BASELINES):
            a, b = (by_model[m].get((phi, rate, mu, nu)) for rate in (slow, fast))
            if a and b and a["status"] == b["status"] == "done":
                r, e = _ratio(a["p_k_star"], a["p_k_star_err"], b["p_k_star"], b["p_k_star_err"])
                row[m] = {"ratio": r, "ratio_err": e, "steady": bool(a["steady"] and b["steady"])}
        if any(m in row for m in (NEW_MODEL, *BASELINES)):
            kinetic.append(row)

    nu_effect = []
    phis = sorted({k[0] for k in by_model[NEW_MODEL]})
    for m in (NEW_MODEL, *BASELINES):
        pts = new if m == NEW_MODEL else [p for p in base if p["model"] == m]
        plat = _plateaus(pts, m, NU_FRICTION)
        rows_m = [{"poisson": p["poisson_ratio"], "e_scale": p.get("e_scale")} for p in pts]
        ref = plat.get(_NU_REF, {})
        for phi in phis:
            for nu, qs in plat.items():
                if nu == _NU_REF or phi not in qs or phi not in ref:
                    continue
                a, q = ref[phi], qs[phi]
                r, e = _ratio(q["p_qs"], q["p_qs_err"], a["p_qs"], a["p_qs_err"])
                mod = estar_scale(rows_m, nu) / estar_scale(rows_m, _NU_REF)
                nu_effect.append(
                    {
                        "model": m,
                        "phi": phi,
                        "poisson_ratio": nu,
                        "p_qs": q["p_qs"],
                        "p_qs_err": q["p_qs_err"],
                        "p_qs_ref": a["p_qs"],
                        "p_qs_ref_err": a["p_qs_err"],
                        "ratio": r,
                        "ratio_err": e,
                        "modulus_ratio": mod,
                        "ratio_beyond_modulus": None if r is None else r / mod,
                        "ratio_beyond_modulus_err": None if e is None else e / mod,
                    }
                )
    return {"states": states, "kinetic": kinetic, "nu_effect": nu_effect}


def _fmt(v, e=None, f=".4g") -> str:
    if v is None:
        return "–"
    return f"{v:{f}}" if e is None else f"{v:{f}} ± {e:.1g}"


def format_dense(doc: dict) -> str:
    """The comparison as Markdown: states, kinetic ratios, the nu effect."""
    ms = (doc["model"], *doc["baselines"])
    out = [
        f"# {doc['model']} at phi >= 0.8 against the shipped study",
        "",
        f"runs: {doc['cost']['done']} done, {doc['cost']['stopped']} stopped, "
        f"{doc['cost']['missing']} missing of {doc['cost']['n_runs']}; "
        f"{doc['cost']['worker_seconds'] / 3600:.2f} worker-hours",
        "",
        "| phi | rate* | mu | nu | " + " | ".join(f"p* {m}" for m in ms) + " | ratio to amc_cal |",
        "|---" * (5 + len(ms)) + "|",
    ]
    for s in doc["states"]:
        cells = []
        for m in ms:
            q = s.get(m)
            cells.append(
                "–" if q is None else (_fmt(q["p_star"]) if q["status"] == "done" else q["status"])
            )
        out.append(
            f"| {s['phi']:g} | {s['shear_rate_star']:g} | {s['friction']:g} | "
            f"{s['poisson_ratio']:g} | "
            + " | ".join(cells)
            + f" | {_fmt(s.get('p_ratio_to_amc_cal'), s.get('p_ratio_to_amc_cal_err'), '.3f')} |"
        )
    slow, fast = doc["kinetic_rates"]
    out += [
        "",
        f"p_k*({slow:g}) / p_k*({fast:g}):",
        "",
        "| phi | mu | nu | " + " | ".join(ms) + " |",
        "|---" * (3 + len(ms)) + "|",
    ]
    for k in doc["kinetic"]:
        cells = [_fmt(k[m]["ratio"], k[m]["ratio_err"], ".3f") if m in k else "–" for m in ms]
        out.append(
            f"| {k['phi']:g} | {k['friction']:g} | {k['poisson_ratio']:g} | "
            + " | ".join(cells)
            + " |"
        )
    out += ["", f"p_QS(nu) / p_QS({_NU_REF}) at mu {NU_FRICTION} (beyond the contact modulus):", ""]
    out += ["| model | phi | nu | p_QS(nu) / p_QS(0.3) | beyond the contact modulus |"]
    out += ["|---|---|---|---|---|"]
    for v in doc["nu_effect"]:
        out.append(
            f"| {v['model']} | {v['phi']:g} | {v['poisson_ratio']:g} | "
            f"{_fmt(v['ratio'], v['ratio_err'], '.3f')} | "
            f"{_fmt(v['ratio_beyond_modulus'], v['ratio_beyond_modulus_err'], '.3f')} |"
        )
    return "\n".join(out) + "\n"


def plot_dense(doc: dict, path: str | Path) -> Path:
    """p* (top) and p_k* (bottom) against the rate at mu 0.3, one column per phi, colour per
    model, marker per nu: the new closure beside the shipped study's; a dotted slope-2 guide
    on the kinetic panels (a quasi-static flow's p_k* ~ gamma_dot*^2)."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import NullFormatter

    plt = pyplot()
    ms = (doc["model"], *doc["baselines"])
    phis = sorted({s["phi"] for s in doc["states"] if s["friction"] == NU_FRICTION})
    nus = sorted({s["poisson_ratio"] for s in doc["states"]})
    colours = {doc["model"]: "k", "amc_cal": "C3", "hertz": "C0"}
    markers = dict(zip(nus, "os^Dv"))
    nc = max(len(phis), 1)
    fig, axs = plt.subplots(2, nc, figsize=(3.6 * nc, 6.4), squeeze=False, sharex=True)
    rates = sorted({s["shear_rate_star"] for s in doc["states"]})
    for j, phi in enumerate(phis):
        for m in ms:
            for nu in nus:
                pts = sorted(
                    (s["shear_rate_star"], s[m])
                    for s in doc["states"]
                    if s["phi"] == phi
                    and s["friction"] == NU_FRICTION
                    and s["poisson_ratio"] == nu
                    and m in s
                    and s[m]["status"] == "done"
                )
                if not pts:
                    continue
                x = [r for r, _ in pts]
                kw = dict(color=colours.get(m, "C2"), marker=markers[nu], ms=4, lw=1)
                axs[0, j].plot(x, [q["p_star"] for _, q in pts], **kw)
                axs[1, j].plot(x, [q["p_k_star"] for _, q in pts], **kw)
        ks = [
            (s[m]["p_k_star"], s["shear_rate_star"])
            for s in doc["states"]
            for m in ms
            if s["phi"] == phi and m in s and s[m]["status"] == "done" and s[m]["p_k_star"]
        ]
        if ks:  # the slope-2 guide through the lowest kinetic pressure, one decade up
            y0, x0 = min(ks)
            axs[1, j].plot([x0, 10 * x0], [y0, 100 * y0], ":", color="0.5", lw=1, zorder=0)
        axs[0, j].set_title(f"φ = {phi:g}, μ = {NU_FRICTION:g}")
        for ax in axs[:, j]:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            if rates:
                ax.set_xlim(0.6 * rates[0], 1.6 * rates[-1])
        axs[1, j].set_xlabel("γ̇*")
    axs[0, 0].set_ylabel("p*")
    axs[1, 0].set_ylabel("kinetic p_k*")
    handles = [Line2D([], [], color=colours.get(m, "C2"), lw=2, label=m) for m in ms]
    handles += [
        Line2D([], [], color="0.3", marker=markers[nu], lw=0, label=f"ν = {nu:g}") for nu in nus
    ]
    handles += [Line2D([], [], color="0.5", ls=":", label="∝ γ̇*²")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)
    fig.suptitle(f"{doc['model']} (φ ≥ 0.8 rerun) beside the shipped study, N = 2,000", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def store_dense(doc: dict, out: str | Path | None = None, store: bool = False) -> dict:
    """Write ``dense.json``, ``dense.md`` and ``dense.png`` into ``out``; ``store``: also the
    package copy (:data:`mcdem.rheology.DENSE_PATH`). Returns the paths written."""
    paths = {}
    if out is not None:
        o = Path(out)
        o.mkdir(parents=True, exist_ok=True)
        write_json(o / "dense.json", doc)
        atomic_write_text(o / "dense.md", format_dense(doc))
        paths = {"json": o / "dense.json", "md": o / "dense.md"}
        paths["figure"] = plot_dense(doc, o / "dense.png")
    if store:
        write_json(DENSE_PATH, doc)
        paths["package"] = DENSE_PATH
    return {k: str(v) for k, v in paths.items()}
