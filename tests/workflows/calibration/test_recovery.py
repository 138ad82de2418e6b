"""Calibration recovery: against a synthetic "reference" made by the engine itself with known
parameters (advanced MC at gamma = 1.2, MPR = 0.2, E x 0.9, between the grid nodes; the
switch inactive), the fit must find those parameters — from its optimum between the grid
runs, not by falling back on a grid point or the default candidate — and the stored
calibration must be what a refit of its own stored data gives."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mcdem
from mcdem.engine.calibration import DATA_PATH, load_calibration, parameters_from_fits
from mcdem.io.files import write_json
from mcdem.workflows.calibration import CalibrationSpec, run_calibration
from mcdem.workflows.calibration.evaluator import Evaluator, dem_params, ref_params
from mcdem.workflows.calibration.spec import dem_dt, load_packing

#: the default test's truth, off the grid nodes in gamma and MPR (the nearest gamma node is 0.1
#: away, 3x the tolerance): an estimator that returns the best grid point fails
GAMMA, MPR, E_SCALE = 1.2, 0.2, 0.9
GAMMA_GRID, MPR_GRID = (0.7, 1.0, 1.3, 1.6), (0.1, 0.3)


def synthetic_calibration(
    tmp_path,
    packing,
    replicas,
    bootstrap,
    poisson=0.4,
    truth=(GAMMA, MPR, E_SCALE),
    gamma_grid=GAMMA_GRID,
    mpr_grid=MPR_GRID,
):
    """The calibration row of one nu whose reference is the engine's own curve at ``truth``
    = (gamma, MPR, e_scale)."""
    spec = CalibrationSpec.quick(
        packings=(packing,),
        poisson=(poisson,),
        n_phi=5,
        speed=0.004,
        settle_steps=1000,
        kernel="halfspace",
        replicas=replicas,
        gamma_grid=gamma_grid,
        mpr_grid=mpr_grid,
        bootstrap=bootstrap,
    )
    pk = load_packing(spec, packing, tmp_path / "packings")
    ev = Evaluator(tmp_path / "cache", [pk])
    dt = dem_dt(spec, pk["radii"], poisson)
    g, m, e = truth
    truth_run = ev.submit(
        dem_params(spec, poisson, pk["sha"], pk["heights"], dt, "amc", gamma=g, mpr=m, e_scale=e),
        list(pk["phi"]),
    ).result()
    rp = ref_params(spec, poisson, pk["sha"], pk["heights"])
    # the cache is the interface: the "reference" of this packing and nu is the synthetic curve
    write_json(
        ev._file(rp),
        {
            "kind": "reference",
            "params": rp,
            "code": "synthetic",
            "phi": pk["phi"].tolist(),
            "stress": truth_run["stress"],
            "lost": None,
            "lost_step": None,
            "kernel": "synthetic",
            "seconds": [],
            "wall_time_s": 0.0,
        },
        indent=None,
    )
    return run_calibration(spec, tmp_path, scheduler="inline", progress=False, plots=False)[
        "per_nu"
    ][0]


def test_recovers_a_synthetic_reference(tmp_path):
    """108 jittered fcc spheres: replicas barely differ, so the bootstrap errors are ~1e-7 and
    the check is on the estimator's bias. The truth lies between the gamma nodes 1.0 and 1.3:
    the best grid point is 0.1 off in gamma and 0.04 in E, and the estimator must interpolate.
    (On the wider grid 0.7 ... 1.9 the quadratic curve model is itself biased off the grid's
    centre: +0.075 in gamma at a truth of 1.15, +0.13 at 1.0; it recovered the truth of 1.3
    there because 1.3 was the centre node.)"""
    row = synthetic_calibration(tmp_path, "fcc:3,3,3", replicas=2, bootstrap=20)
    assert row["gamma_opt"] == pytest.approx(GAMMA, abs=0.03)
    assert row["e_scale_opt"] == pytest.approx(E_SCALE, abs=0.01)
    # the verification run of that optimum is the one kept: it beats the best grid point and
    # the uncalibrated model by far
    assert row["chosen"] == "optimum"
    assert row["gamma"] == pytest.approx(GAMMA, abs=0.03)
    assert row["nrmse"]["amc_cal"] < 0.1 * row["nrmse"]["amc"]


#: the validation run's truth and grid: the default test's, off the nodes (gamma 0.1 from the
#: nearest node, MPR between 0.1 and 0.3), so that the best grid point is not the answer
VALIDATE_TRUTH, VALIDATE_GRID = (GAMMA, MPR, E_SCALE), GAMMA_GRID


@pytest.mark.validate
def test_recovers_a_synthetic_reference_within_its_bootstrap_errors(tmp_path, validation):
    """A disordered 514-sphere packing (chaotic: replicas differ), 6 replicas, the truth off the
    grid nodes: it lies within 3 bootstrap standard errors of the optimum (plus 0.03 in gamma,
    the bias the default test bounds for the quadratic curve model at this grid spacing)."""
    row = synthetic_calibration(
        tmp_path,
        "box:1",
        replicas=6,
        bootstrap=100,
        truth=VALIDATE_TRUTH,
        gamma_grid=VALIDATE_GRID,
        mpr_grid=MPR_GRID,
    )
    g, _, e = VALIDATE_TRUTH
    validation.value(
        "gamma_opt - truth", row["gamma_opt"] - g, "within", 3 * row["gamma_se"] + 0.03
    )
    validation.value(
        "e_scale_opt - truth", row["e_scale_opt"] - e, "within", 3 * row["e_scale_se"] + 0.005
    )
    assert row["gamma_se"] > 0 and row["e_scale_se"] > 0
    assert abs(row["gamma_opt"] - g) <= 3 * row["gamma_se"] + 0.03
    assert abs(row["gamma_opt"] - g) < 0.1  # closer than the nearest grid node
    assert abs(row["e_scale_opt"] - e) <= 3 * row["e_scale_se"] + 0.005


# ---- the stored calibration, refitted from its own stored data --------------------------
# The table and the lines are deterministic functions of numbers the file stores (the grid
# evaluations of every nu, the per-packing curves of the default run, the per-nu optima and
# their bootstrap errors): a refit must reproduce them to round-off, rel 1e-9.
REFIT_REL = 1e-9
needs_stored = pytest.mark.skipif(not DATA_PATH.is_file(), reason="no stored calibration")


def _common_scale(curves, refs):
    """The E scale s minimising sum_p NRMSE_p(s curve_p)^2 and that ensemble NRMSE, written out
    here from the objective: d/ds = 0 gives s = sum_p w_p (c.r) / sum_p w_p (c.c), with
    w_p = 1 / (n_p span_p^2) over each packing's finite pairs."""
    num = den = 0.0
    pairs = []
    for c, r in zip(curves, refs):
        c, r = np.asarray(c, float), np.asarray(r, float)
        ok = np.isfinite(c) & np.isfinite(r)
        c, r = c[ok], r[ok]
        w = 1.0 / (c.size * (r.max() - r.min()) ** 2)
        num, den = num + w * (c @ r), den + w * (c @ c)
        pairs.append((c, r))
    s = num / den
    per = [np.sqrt(np.mean((s * c - r) ** 2)) / (r.max() - r.min()) for c, r in pairs]
    return s, float(np.sqrt(np.mean(np.square(per))))


@needs_stored
def test_stored_table_is_the_best_grid_point_of_the_stored_evaluations():
    """The shipped parametrisation (the per-nu table) refitted: per nu the grid evaluation with
    the lowest ensemble NRMSE (the first of equal ones, in grid order: with the switch inactive
    MPR = 0.1 and 0.3 are the same run), with its closed-form E scale. The default grid point
    (gamma0, MPR0) is also the uncalibrated ``amc`` run, whose per-packing curves the file
    stores: its E scale and NRMSE are recomputed here from those curves, so the table's E
    wherever it is that point (4 of the 6 nu) comes from the curves, not from a copied record."""
    d = load_calibration()
    assert d["parametrisation"] == "table"
    table = {t["poisson"]: t for t in d["table"]}
    assert sorted(table) == sorted(r["poisson"] for r in d["per_nu"])
    g0, m0 = d["spec"]["gamma0"], d["spec"]["mpr0"]
    n_pk = len(d["provenance"]["packings"])
    from_curves = 0
    for r in d["per_nu"]:
        evals = r["evaluations"]
        grid = [(g, m) for g in d["spec"]["gamma_grid"] for m in d["spec"]["mpr_grid"]]
        assert [(e["gamma"], e["mpr"]) for e in evals] == grid
        for e in evals:  # each ensemble NRMSE is the RMS of its per-packing NRMSE
            assert len(e["nrmse_packings"]) == n_pk
            assert e["nrmse"] == pytest.approx(
                np.sqrt(np.mean(np.square(e["nrmse_packings"]))), rel=REFIT_REL
            )
        best = min(evals, key=lambda e: e["nrmse"])  # min(): the first of equal values
        t = table[r["poisson"]]
        assert (t["gamma"], t["mpr"]) == (best["gamma"], best["mpr"]), r["poisson"]
        assert t["e_scale"] == pytest.approx(best["e_scale"], rel=REFIT_REL)
        # the default grid point from the stored per-packing curves of the amc run
        e0 = next(e for e in evals if (e["gamma"], e["mpr"]) == (g0, m0))
        s, err = _common_scale(
            [p["curves"]["amc"] for p in r["packings"]], [p["reference"] for p in r["packings"]]
        )
        assert e0["e_scale"] == pytest.approx(s, rel=REFIT_REL)
        assert e0["nrmse"] == pytest.approx(err, rel=REFIT_REL)
        if (t["gamma"], t["mpr"]) == (g0, m0):
            assert t["e_scale"] == pytest.approx(s, rel=REFIT_REL)
            from_curves += 1
        # calibrated beats Hertz in sample at every nu
        assert r["nrmse"]["amc_cal"] < r["nrmse"]["hertz"]
    assert from_curves >= 1


@needs_stored
def test_stored_lines_are_the_weighted_fit_of_the_stored_optima():
    """The lines (kept beside the table) refitted: weighted least squares (weights 1/se^2,
    numpy's polyfit, not the package's linear_fit) through the stored per-nu response-surface
    optima reproduce the stored slope, intercept and reduced chi^2; the MPR line is the
    unweighted fit of the stored per-nu MPR."""
    d = load_calibration()
    assert d["fit_of"] == "parameters_opt"
    rows = d["per_nu"]
    nu = np.array([r["poisson"] for r in rows], float)
    for key, fit in (("gamma", "gamma_fit"), ("e_scale", "E_fit")):
        y = np.array([r[f"{key}_opt"] for r in rows], float)
        se = np.array([r[f"{key}_se"] for r in rows], float)
        assert np.all(se > 0)
        a, b = np.polyfit(nu, y, 1, w=1.0 / se)
        chi2_red = np.sum(((y - (a * nu + b)) / se) ** 2) / (nu.size - 2)
        q = d[fit]
        assert (q["slope"], q["intercept"]) == pytest.approx((a, b), rel=REFIT_REL), fit
        assert q["chi2_red"] == pytest.approx(chi2_red, rel=1e-6), fit
        assert q["n"] == nu.size and q["weighted"]
    a, b = np.polyfit(nu, [r["mpr"] for r in rows], 1)
    q = d["mpr_fit"]
    assert (q["slope"], q["intercept"]) == pytest.approx((a, b), rel=REFIT_REL)


@needs_stored
def test_calibrated_parameters_are_the_stored_table_interpolated():
    """``mcdem.calibrated_parameters(nu)`` against the table, with the interpolation written
    out here: the entries at the nodes, np.interp at 1/4 and 1/2 of every segment, and below
    the first node the first segment extended (with a warning and ``extrapolated``)."""
    d = load_calibration()
    assert d["parametrisation"] == "table"
    t = sorted(d["table"], key=lambda r: r["poisson"])
    x = np.array([r["poisson"] for r in t], float)
    keys = ("gamma", "e_scale", "mpr")
    y = {k: np.array([r[k] for r in t], float) for k in keys}

    def check(nu, want, extrapolated=False):
        p = mcdem.calibrated_parameters(nu, closure="advanced")
        assert p["mode"] == d["mode"] and p["extrapolated"] is extrapolated
        for k in keys:
            assert p[k] == pytest.approx(want[k], rel=1e-12, abs=1e-12), (nu, k)

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # inside the range: no warning
        for i, nu in enumerate(x):
            check(float(nu), {k: y[k][i] for k in keys})
        for lo, hi in zip(x[:-1], x[1:]):
            for f in (0.25, 0.5):
                nu = float(lo + f * (hi - lo))
                check(nu, {k: float(np.interp(nu, x, y[k])) for k in keys})
    nu = float(x[0] - 0.01)
    with pytest.warns(UserWarning, match="outside the calibrated range"):
        check(
            nu,
            {k: y[k][0] + (nu - x[0]) * (y[k][1] - y[k][0]) / (x[1] - x[0]) for k in keys},
            extrapolated=True,
        )


@pytest.mark.validate
@pytest.mark.skipif(not DATA_PATH.is_file(), reason="no stored calibration")
def test_stored_fit_reproduces_its_nrmse_on_hydrogel514(tmp_path, hydrogel_path, validation):
    """The stored line at nu = 0.5 run again on hydrogel514 (4 replicas): its NRMSE against the
    stored reference curve is within the stored in-sample value + 3 noise floors."""
    d = load_calibration()
    row = next(r for r in d["per_nu"] if r["poisson"] == 0.5)
    import dataclasses

    known = {f.name for f in dataclasses.fields(CalibrationSpec)}
    spec = CalibrationSpec(
        **{
            **{
                k: tuple(v) if isinstance(v, list) else v
                for k, v in d["spec"].items()
                if k in known
            },
            "packings": ("hydrogel514",),
            "poisson": (0.5,),
            "replicas": 4,
            "packing_path": str(hydrogel_path),
        }
    )
    pk = load_packing(spec, "hydrogel514")
    prm = parameters_from_fits(d, 0.5)
    ev = Evaluator(tmp_path / "cache", [pk])
    r = ev.submit(
        dem_params(
            spec, 0.5, pk["sha"], pk["heights"], dem_dt(spec, pk["radii"], 0.5), "amc", **prm
        ),
        list(pk["phi"]),
    ).result()
    from mcdem.analysis.stats import nrmse

    err = nrmse(np.asarray(r["stress"], float), np.asarray(row["reference"], float))
    floor = row.get("nrmse_floor") or 0.005
    validation.value(
        "NRMSE on hydrogel514 (nu 0.5)",
        err,
        "<=",
        row["nrmse"]["amc_cal"] + 3 * floor + 0.01,
    )
    assert err <= row["nrmse"]["amc_cal"] + 3 * floor + 0.01
