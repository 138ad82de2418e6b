"""The shear study's results on top of a campaign table: the quasi-static parameters
alpha_QS, phi_C, beta per (model, mu, nu); the spread between two preparation protocols at
dense phi; the response surface p*(phi, gamma_dot*, mu, nu) per model
(:mod:`mcdem.analysis.rheology`) with its quality on fitted and held-out runs; and the
package data of :mod:`mcdem.rheology` (``--store``).

Which runs enter the surface: finished (``status = done``), steady (the sampled interval's
halves agree within steady_rtol, :func:`~mcdem.workflows.campaign.table.gather_table`), the
study's preparation (``grow``), p* > 0, not crystallised (``ordered``: the bond order of
:mod:`mcdem.analysis.order`, recorded by runs made since; an ordered flow is another
material). Their weights: the error of p* (:func:`p_star_error`:
the larger of the blocking and the two-batch error) and, at phi >= ``SPREAD_PHI``, the
measured relative preparation spread in quadrature (the dense steady state remembers the
preparation: docs/results_shear.rst). Held out from the fit that measures the quality: every run at
gamma_dot* = 3e-3 (interpolation in rate) and every run at nu = 0.45 (interpolation in nu);
the stored surface is then refitted on all runs.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ...analysis.rheology import PARAMS, fit_surface, rms_relative_error
from ...engine.presets import PRESETS
from ...rheology import SCHEMA as RHEOLOGY_SCHEMA

__all__ = [
    "STUDY_MODELS",
    "model_label",
    "p_star_error",
    "findings",
    "format_findings",
    "qs_table",
    "format_qs_table",
    "preparation_spread",
    "fit_rheology",
    "study_points",
    "usable_runs",
    "run_arrays",
    "held_out_values",
    "LEAVE_OUT",
    "friction_independent_jamming",
    "friction_scale_profile",
    "MU_SCALES",
    "HELD_OUT_RATE",
    "HELD_OUT_NU",
    "SPREAD_PHI",
    "QS_REL_FLOOR",
    "qs_errors",
    "estar_scale",
]

#: the study's models, by their preset names (mcdem.engine.presets), which are also their
#: names in the campaign table and in mcdem.rheology's data
STUDY_MODELS = ("hertz", "mc", "amc_cal")
HELD_OUT_RATE = 3e-3
HELD_OUT_NU = 0.45
#: the preparation spread enters the errors from this phi on
SPREAD_PHI = 0.8
#: relative error floor of every plateau point in the quasi-static fits (fits.fit_quasistatic)
QS_REL_FLOOR = 0.05


def qs_table(groups: list[dict]) -> list[dict]:
    """One row per (model, mu, nu) group with its quasi-static fit (``analyze``'s groups)."""
    out = []
    for g in groups:
        f = g["fit"]
        row = {
            "model": g["model"],
            "friction": g["friction"],
            "poisson": g["poisson"],
            "n_plateau": len(g["plateau"]),
            "ok": bool(f.get("ok")),
        }
        for k in ("alpha_qs", "phi_c", "beta"):
            row[k] = f.get(k)
            row[k + "_err"] = f.get(k + "_err")
        out.append(row)
    return out


def format_qs_table(rows: list[dict]) -> str:
    """The table as Markdown (value +- error)."""

    def cell(r, k, fmt):
        v, e = r.get(k), r.get(k + "_err")
        if v is None:
            return "-"
        err = "" if e is None or not math.isfinite(e) else f" ± {e:{fmt}}"
        return f"{v:{fmt}}{err}"

    lines = [
        "| model | mu | nu | alpha_QS | phi_C | beta | plateau points |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['friction']:g} | {r['poisson']:g} | {cell(r, 'alpha_qs', '.3g')} "
            f"| {cell(r, 'phi_c', '.4f')} | {cell(r, 'beta', '.3f')} | {r['n_plateau']} |"
        )
    return "\n".join(lines)


def _match_key(r) -> tuple:
    return (r["model"], r["phi"], r["shear_rate_star"], r["friction"], r["poisson"])


def preparation_spread(rows: list[dict]) -> dict:
    """The relative difference of p* between the ``compress`` and the ``grow`` preparation of
    otherwise identical runs: ``{"pairs": [...], "relative": RMS of (p_c - p_g) / p_g}``."""
    grow = {
        _match_key(r): r
        for r in rows
        if r.get("preparation", "grow") == "grow" and r["status"] == "done"
    }
    pairs = []
    for r in rows:
        if r.get("preparation") != "compress" or r["status"] != "done":
            continue
        g = grow.get(_match_key(r))
        if g is None or not (g["p_star"] > 0):
            continue
        rel = (r["p_star"] - g["p_star"]) / g["p_star"]
        pairs.append(
            {
                "model": r["model"],
                "phi": r["phi"],
                "shear_rate_star": r["shear_rate_star"],
                "friction": r["friction"],
                "poisson": r["poisson"],
                "p_star_grow": g["p_star"],
                "p_star_compress": r["p_star"],
                "p_star_err_grow": g["p_star_err"],
                "p_star_err_compress": r["p_star_err"],
                "z_grow": g["Z"],
                "z_compress": r["Z"],
                "relative": rel,
            }
        )
    rel = [p["relative"] for p in pairs if math.isfinite(p["relative"])]
    return {
        "pairs": pairs,
        "relative": float(np.sqrt(np.mean(np.square(rel)))) if rel else None,
        "from_phi": SPREAD_PHI,
    }


def _with_spread(phi, p, err, spread: float | None) -> np.ndarray:
    """err with the relative preparation spread added in quadrature at phi >= SPREAD_PHI
    (None: not measured, nothing added); the one rule of the surface and the QS fits."""
    s = float(spread or 0.0)
    return np.sqrt(err**2 + np.where(phi >= SPREAD_PHI, (s * p) ** 2, 0.0))


def qs_errors(plateau: list[dict], spread: float | None) -> np.ndarray:
    """The errors the quasi-static fit weighs the plateau points with: the statistical error
    and, at phi >= ``SPREAD_PHI``, the relative preparation spread in quadrature (the
    surface's rule); ``fit_quasistatic`` then adds the ``QS_REL_FLOOR`` floor."""
    return _with_spread(
        np.array([q["phi"] for q in plateau], float),
        np.array([q["p_qs"] for q in plateau], float),
        np.array([q["p_qs_err"] for q in plateau], float),
        spread,
    )


def p_star_error(r: dict) -> float:
    """The study's standard error of a run's p*: the larger of the blocking error and the
    two-batch (half-difference) error, which carries fluctuations slower than the blocking
    can resolve in 0.8 strain (NaN parts are ignored; NaN when both are)."""
    es = [
        e
        for e in (r.get("p_star_err"), r.get("p_star_err_halves"))
        if isinstance(e, (int, float)) and math.isfinite(e)
    ]
    return max(es) if es else math.nan


def model_label(model: str) -> str:
    """How figures and tables name a model (its preset label)."""
    return PRESETS[model].label if model in PRESETS else model


def usable_runs(rows):
    """The runs that enter the response surface (module docstring)."""
    return [
        r
        for r in rows
        if r["status"] == "done"
        and r.get("steady") is True
        and r.get("preparation", "grow") == "grow"
        and r["p_star"] > 0
        and r["model"] in STUDY_MODELS
        and r.get("ordered") is not True  # crystallised: another material (analysis.order)
    ]


def run_arrays(rs, spread):
    """phi, gamma_dot*, mu, nu, p* and the error of p* (with the preparation spread) of runs."""
    phi = np.array([r["phi"] for r in rs])
    rate = np.array([r["shear_rate_star"] for r in rs])
    mu = np.array([r["friction"] for r in rs])
    nu = np.array([r["poisson"] for r in rs])
    p = np.array([r["p_star"] for r in rs])
    err = np.array([p_star_error(r) for r in rs])
    err = _with_spread(phi, p, np.where(np.isfinite(err), err, 0.0), spread)
    return phi, rate, mu, nu, p, err


def fit_rheology(rows: list[dict], spread: float) -> dict:
    """Per study model: the surface fitted on the usable runs, its RMS relative error over
    them, and the RMS relative error on the held-out runs of a fit made without them."""
    fits = {}
    for model in STUDY_MODELS:
        rs = [r for r in usable_runs(rows) if r["model"] == model]
        if len(rs) < len(PARAMS) + 5:
            continue
        phi, rate, mu, nu, p, err = run_arrays(rs, spread)
        held = np.isclose(rate, HELD_OUT_RATE) | np.isclose(nu, HELD_OUT_NU)
        quality = {"n_fitted": int((~held).sum()), "n_held_out": int(held.sum())}
        if held.any() and (~held).sum() > len(PARAMS) + 5:
            part = fit_surface(phi[~held], rate[~held], mu[~held], nu[~held], p[~held], err[~held])
            theta = [part["coefficients"][k] for k in PARAMS]
            quality["rms_relative_error_fitted"] = part["rms_relative_error"]
            quality["rms_relative_error_held_out"] = rms_relative_error(
                theta, phi[held], rate[held], mu[held], nu[held], p[held]
            )
            quality["held_out"] = f"gamma_dot* = {HELD_OUT_RATE:g} and nu = {HELD_OUT_NU:g}"
        full = fit_surface(phi, rate, mu, nu, p, err)
        quality["rms_relative_error_all"] = full["rms_relative_error"]
        quality["chi2_red"] = full["chi2_red"]
        fits[model] = {
            "coefficients": full["coefficients"],
            "errors": full["errors"],
            "covariance": full["covariance"],
            "n": full["n"],
            "ok": full["ok"],
            "at_bounds": full["at_bounds"],
            "quality": quality,
            "domain": {
                "phi": [float(phi.min()), float(phi.max())],
                "shear_rate_star": [float(rate.min()), float(rate.max())],
                "friction": [float(mu.min()), float(mu.max())],
                "poisson_ratio": [float(nu.min()), float(nu.max())],
            },
            "preparation_spread": spread,
        }
    return fits


#: the whole values held out one at a time by :func:`held_out_values`: an interior friction,
#: an interior phi, two interior nu and one interior rate of the study's grid
LEAVE_OUT = (
    ("friction", 0.3),
    ("phi", 0.75),
    ("poisson", 0.4),
    ("poisson", 0.45),
    ("shear_rate_star", 3e-3),
)


def held_out_values(rows: list[dict], spread: dict | float | None, leave=LEAVE_OUT) -> list[dict]:
    """Per study model and held-out (variable, value): the surface refitted without every
    usable run at that value, and its RMS relative error on those runs (``rms_held_out``: what
    the surface gives at a whole value it never saw, the way a user queries it) beside its RMS
    on the runs it was fitted to (``rms_fitted``). ``rows``: campaign rows (or
    :func:`mcdem.rheology.load_study` points with ``poisson`` added); ``spread``: the
    preparation spread per model (a dict) or one for all."""
    out = []
    for model in STUDY_MODELS:
        rs = [r for r in usable_runs(rows) if r["model"] == model]
        if not rs:
            continue
        sp = spread.get(model) if isinstance(spread, dict) else spread
        cols = dict(
            zip(("phi", "shear_rate_star", "friction", "poisson", "p", "err"), run_arrays(rs, sp))
        )
        for var, value in leave:
            held = np.isclose(cols[var], value)
            if not held.any() or (~held).sum() < len(PARAMS) + 5:
                continue
            keep = ~held
            args = [cols[k] for k in ("phi", "shear_rate_star", "friction", "poisson")]
            part = fit_surface(*(a[keep] for a in args), cols["p"][keep], cols["err"][keep])
            theta = [part["coefficients"][k] for k in PARAMS]
            out.append(
                {
                    "model": model,
                    "variable": var,
                    "value": value,
                    "n_held_out": int(held.sum()),
                    "n_fitted": int(keep.sum()),
                    "rms_fitted": part["rms_relative_error"],
                    "rms_held_out": rms_relative_error(
                        theta, *(a[held] for a in args), cols["p"][held]
                    ),
                }
            )
    return out


def _model_arrays(rows: list[dict], spread, models=STUDY_MODELS):
    """Per model with enough usable runs to fit the surface: ``(model, runs, arrays)``, the
    arrays of :func:`run_arrays` with the model's preparation spread (``spread``: per model,
    or one for all)."""
    for model in models:
        rs = [r for r in usable_runs(rows) if r["model"] == model]
        if len(rs) < len(PARAMS) + 5:
            continue
        sp = spread.get(model) if isinstance(spread, dict) else spread
        yield model, rs, run_arrays(rs, sp)


def friction_independent_jamming(rows: list[dict], spread: dict | float | None) -> list[dict]:
    """Chialvo, Sun & Sundaresan (PRE 85 (2012) 021305) found the pressure at the jamming point
    independent of friction for a given shear rate: in this closed form, whose pressure at
    phi = phi_C is the intermediate branch a_int gamma_dot*^n, that is i1 = 0. Per study model:
    the surface refitted with i1 held at 0 beside the full fit, the fitted i1 with its error,
    the chi^2 of both and the likelihood-ratio statistic dchi2 = chi2(i1 = 0) - chi2(full) in
    units of the full fit's chi2_red (one coefficient fewer: ~1 if the data cannot tell)."""
    out = []
    for model, _, (phi, rate, mu, nu, p, err) in _model_arrays(rows, spread):
        full = fit_surface(phi, rate, mu, nu, p, err)
        css = fit_surface(phi, rate, mu, nu, p, err, fixed={"i1": 0.0})
        out.append(
            {
                "model": model,
                "n": full["n"],
                "i1": full["coefficients"]["i1"],
                "i1_err": full["errors"]["i1"],
                "chi2_red": full["chi2_red"],
                "chi2_red_i1_0": css["chi2_red"],
                "rms": full["rms_relative_error"],
                "rms_i1_0": css["rms_relative_error"],
                "dchi2_scaled": (css["chi2"] - full["chi2"]) / max(1.0, full["chi2_red"]),
            }
        )
    return out


#: the mu_s of :func:`friction_scale_profile` (1: the shipped form mu / (1 + mu))
MU_SCALES = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0)


def friction_scale_profile(rows: list[dict], spread, scales=MU_SCALES, models=STUDY_MODELS):
    """Can the friction dependence saturate sooner than mu / (1 + mu)? Per model, the surface
    refitted with the friction variable mu / (mu_s + mu) at each mu_s of ``scales`` (the 13
    coefficients refitted each time): chi^2 and the RMS relative error per mu_s, and the
    mu_s of least chi^2 (refined by a parabola in ln mu_s through its neighbours). A profile
    that is flat says the runs' friction values cannot tell (three values, two of them at
    the ends, fit any mu_s); the cross-code point of issue #25 (p saturating between mu 0.3
    and 0.5) asks for mu_s well below 1."""
    out = []
    for model, rs, (phi, rate, mu, nu, p, err) in _model_arrays(rows, spread, models):
        prof = []
        for ms in scales:
            f = fit_surface(phi, rate, mu, nu, p, err, mu_scale=float(ms))
            prof.append({"mu_scale": float(ms), "chi2": f["chi2"], "rms": f["rms_relative_error"]})
        k = int(np.argmin([q["chi2"] for q in prof]))
        best = prof[k]["mu_scale"]
        if 0 < k < len(prof) - 1:
            x = np.log([prof[i]["mu_scale"] for i in (k - 1, k, k + 1)])
            y = np.array([prof[i]["chi2"] for i in (k - 1, k, k + 1)])
            a, b, _ = np.polyfit(x, y, 2)
            if a > 0:
                best = float(np.exp(-b / (2 * a)))
        out.append(
            {
                "model": model,
                "n": len(rs),
                "frictions": sorted({float(v) for v in mu}),
                "profile": prof,
                "mu_scale_best": best,
            }
        )
    return out


def study_points(rows: list[dict], models=STUDY_MODELS) -> list[dict]:
    """The study's table as :func:`mcdem.rheology.load_study` returns it (the runs of
    ``models``)."""
    out = []
    for r in rows:
        if r["model"] not in models or r["status"] == "missing":
            continue
        out.append(
            {
                "model": r["model"],
                "phi": r["phi"],
                "shear_rate_star": r["shear_rate_star"],
                "friction": r["friction"],
                "poisson_ratio": r["poisson"],
                "p_star": r["p_star"],
                "p_star_err": p_star_error(r),
                "p_star_err_blocking": r.get("p_star_err_blocking", r["p_star_err"]),
                "p_k_star": r["p_k_star"],
                "p_k_star_err": r["p_k_star_err"],
                "z": r["Z"],
                "z_no_rattlers": r["Z_nr"],
                "mu_eff": r["mu_eff"],
                "mu_eff_err": r["mu_eff_err"],
                "inertial_number": r["inertial_number"],
                "steady": bool(r.get("steady")),
                "steady_transient": bool(r.get("steady_transient")),
                "drift": r.get("drift"),
                "status": r["status"],
                "preparation": r.get("preparation", "grow"),
                "failure": r.get("failure_kind") or None,
                "failure_strain": r.get("failure_strain"),
                "n": r["n"],
                "gamma": r.get("gamma"),
                "mpr": r.get("mpr"),
                "e_scale": r.get("e_scale"),
            }
        )
    return out


def estar_scale(model_rows: list[dict], nu: float) -> float:
    """E*/E of the runs at ``nu``: e_scale / (2 (1 - nu^2)) (e_scale: the calibrated E_fit/E
    of the advanced MC, 1 otherwise)."""
    es = [r.get("e_scale") for r in model_rows if r["poisson"] == nu]
    e = next((v for v in es if isinstance(v, (int, float)) and math.isfinite(v)), 1.0)
    return e / (2.0 * (1.0 - nu * nu))


def findings(
    groups: list[dict],
    rows: list[dict],
    spread: dict,
    phi: float = 0.85,
    nu_pair: tuple = (0.3, 0.5),
    friction: float = 0.3,
) -> dict:
    """The study's headline numbers (docs/results_shear.rst), per model:

    * ``nu_effect``: p_QS at ``phi`` (the low-rate plateau) at the two Poisson ratios of
      ``nu_pair`` and mu = ``friction``, their ratio, and the ratio left after dividing out
      the contact modulus E* = e_scale E / (2 (1 - nu^2)) (what a Hertz contact alone would
      give; > 1 means the pressure rises with nu beyond the modulus);
    * ``nu_ratio_by_phi``: that ratio at every phi with a plateau at both Poisson ratios;
    * ``runaways``: runs that stopped (kind, phi, rate), the lowest phi that stopped, and the
      densest phi every rate of which ran to the end;
    * ``qs``: (mu, nu) -> alpha_QS, phi_C, beta with errors (fitted groups only);
    * ``preparation_spread``: the RMS relative p* difference between the two protocols."""
    out: dict = {
        "phi": phi,
        "nu_pair": list(nu_pair),
        "friction": friction,
        "models": {},
        "preparation_spread": spread.get("relative"),
    }
    for model in STUDY_MODELS:
        mrows = [r for r in rows if r["model"] == model and r.get("preparation", "grow") == "grow"]
        if not mrows:
            continue
        m: dict = {}
        plateau = {
            g["poisson"]: {q["phi"]: q for q in g["plateau"]}
            for g in groups
            if g["model"] == model and g["friction"] == friction
        }
        mod = estar_scale(mrows, nu_pair[1]) / estar_scale(mrows, nu_pair[0])

        def nu_effect(at, plateau=plateau, mod=mod):  # bound: only called in this iteration
            a, b = (plateau.get(nu, {}).get(at) for nu in nu_pair)
            if not (a and b):
                return None
            ratio = b["p_qs"] / a["p_qs"]
            err = ratio * math.hypot(a["p_qs_err"] / a["p_qs"], b["p_qs_err"] / b["p_qs"])
            return {
                "p_qs": [a["p_qs"], b["p_qs"]],
                "p_qs_err": [a["p_qs_err"], b["p_qs_err"]],
                "ratio": ratio,
                "ratio_err": err,
                "modulus_ratio": mod,
                "ratio_beyond_modulus": ratio / mod,
                "ratio_beyond_modulus_err": err / mod,
            }

        effect = nu_effect(phi)
        if effect:
            m["nu_effect"] = effect
        # the same ratio at every phi with a plateau at both Poisson ratios
        m["nu_ratio_by_phi"] = {
            at: nu_effect(at)["ratio"]
            for at in sorted(set(plateau.get(nu_pair[0], {})) & set(plateau.get(nu_pair[1], {})))
        }
        stopped = [r for r in mrows if r["status"] == "stopped"]
        done = [r for r in mrows if r["status"] == "done"]
        clean = sorted({r["phi"] for r in done} - {r["phi"] for r in stopped})
        m["runaways"] = {
            "n_stopped": len(stopped),
            "n_done": len(done),
            "kinds": sorted({r.get("failure_kind") or "?" for r in stopped}),
            "lowest_phi_stopped": min((r["phi"] for r in stopped), default=None),
            "phis_all_ran": clean,
            "stopped": [
                {
                    k: r.get(k)
                    for k in (
                        "phi",
                        "shear_rate_star",
                        "friction",
                        "poisson",
                        "failure_kind",
                        "failure_strain",
                    )
                }
                for r in sorted(stopped, key=lambda r: (r["phi"], r["shear_rate_star"]))
            ],
        }
        m["qs"] = [
            {
                k: g["fit"].get(k)
                for k in ("alpha_qs", "alpha_qs_err", "phi_c", "phi_c_err", "beta", "beta_err")
            }
            | {"friction": g["friction"], "poisson": g["poisson"]}
            for g in groups
            if g["model"] == model and g["fit"].get("ok")
        ]
        out["models"][model] = m
    return out


def format_findings(f: dict) -> str:
    """The findings as Markdown (the tables of docs/results_shear.rst are taken from this)."""
    lines = [
        f"p_QS at phi = {f['phi']:g}, mu = {f['friction']:g}: nu = {f['nu_pair'][0]:g} -> "
        f"{f['nu_pair'][1]:g}",
        "",
        "| model | p_QS* (nu lo) | p_QS* (nu hi) | ratio | E* ratio | ratio / E* ratio |",
        "|---|---|---|---|---|---|",
    ]
    for label, m in f["models"].items():
        e = m.get("nu_effect")
        if e:
            lines.append(
                f"| {label} | {e['p_qs'][0]:.4g} ± {e['p_qs_err'][0]:.2g} | {e['p_qs'][1]:.4g} ± "
                f"{e['p_qs_err'][1]:.2g} | {e['ratio']:.3f} ± {e['ratio_err']:.3f} | "
                f"{e['modulus_ratio']:.3f} | {e['ratio_beyond_modulus']:.3f} ± "
                f"{e['ratio_beyond_modulus_err']:.3f} |"
            )
        else:
            lines.append(f"| {label} | - | - | - | - | - |")
    phis = sorted({float(p) for m in f["models"].values() for p in m.get("nu_ratio_by_phi", {})})
    if phis:
        labels = list(f["models"])
        lines += [
            "",
            f"p_QS(nu = {f['nu_pair'][1]:g}) / p_QS(nu = {f['nu_pair'][0]:g}) at mu = "
            f"{f['friction']:g} per phi ('-': no plateau at one of them)",
            "",
            "| phi | " + " | ".join(labels) + " |",
            "|---|" + "---|" * len(labels),
        ]
        # keys are floats in memory, strings once the findings went through JSON
        ratios = {
            label: {float(k): v for k, v in f["models"][label].get("nu_ratio_by_phi", {}).items()}
            for label in labels
        }
        for at in phis:
            cells = [
                "-" if ratios[label].get(at) is None else f"{ratios[label][at]:.3f}"
                for label in labels
            ]
            lines.append(f"| {at:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| model | runs done | stopped | kinds | lowest phi stopped | phi where every run ran |",
        "|---|---|---|---|---|---|",
    ]
    for label, m in f["models"].items():
        r = m["runaways"]
        lo = "-" if r["lowest_phi_stopped"] is None else f"{r['lowest_phi_stopped']:g}"
        lines.append(
            f"| {label} | {r['n_done']} | {r['n_stopped']} | {', '.join(r['kinds']) or '-'} | {lo} "
            f"| {', '.join(f'{x:g}' for x in r['phis_all_ran'])} |"
        )
    sp = f.get("preparation_spread")
    lines += [
        "",
        "preparation spread (RMS relative p*, compress vs grow): "
        + (
            "not measured (no pair of finished compress and grow runs)"
            if sp is None
            else f"{sp:.3f}"
        ),
    ]
    return "\n".join(lines)


def store_document(points, fits, qs, spread, tag, directory) -> dict:
    """The package data of :mod:`mcdem.rheology`."""
    return {
        "schema": RHEOLOGY_SCHEMA,
        "description": "Dense simple shear (Lees-Edwards) of monodisperse soft spheres: the "
        "study table and the response surface p*(phi, gamma_dot*, mu, nu) per "
        "model (mcdem.analysis.rheology).",
        "provenance": {
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "campaign": Path(directory).resolve().name,  # its name, not a path of this machine
            "size": tag.strip(" ()"),
            "units": "p* = p d / k, k = E d (nominal E); gamma_dot* = gamma_dot sqrt(rho d^3 / k)",
        },
        "points": points,
        "fit": fits,
        "quasistatic": qs,
        "preparation_spread": spread,
    }
