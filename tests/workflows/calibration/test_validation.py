"""The packing-ensemble calibration and its leave-one-packing-out validation: the common E
scale, fold optima on synthetic data with known parameters, the lines, and a tiny run through
the whole workflow."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from mcdem.analysis.stats import bootstrap_rms, linear_fit
from mcdem.engine.calibration import parameters_from_fits
from mcdem.workflows.calibration import CalibrationSpec, run_calibration
from mcdem.workflows.calibration.fit import EnsembleResult
from mcdem.workflows.calibration.surface import curve_nrmse, ensemble_scaled
from mcdem.workflows.calibration.validate import (
    fit_lines,
    fold_optimum,
    table_from_optima,
)

RNG = np.random.default_rng(3)


def _refs(n_pk, n_phi=8):
    phi = np.linspace(0.0, 1.0, n_phi)
    return [50.0 * (1 + 0.3 * k) * (phi + 0.5 * phi**2) + 5.0 * k for k in range(n_pk)]


def test_common_scale_minimises_the_ensemble_error():
    refs = _refs(4)
    curves = [r * RNG.uniform(0.7, 1.3) + RNG.normal(0, 2.0, r.size) for r in refs]
    s, e, per = ensemble_scaled(curves, refs)
    obj = lambda t: np.mean([curve_nrmse(t * c, r)[0] ** 2 for c, r in zip(curves, refs)])  # noqa: E731
    best = minimize_scalar(obj, bounds=(0.1, 10.0), method="bounded", options={"xatol": 1e-10})
    assert s == pytest.approx(best.x, rel=1e-6)
    assert e == pytest.approx(np.sqrt(obj(s)), rel=1e-12)
    assert per == pytest.approx([curve_nrmse(s * c, r)[0] for c, r in zip(curves, refs)])
    # one packing: exactly the single-curve optimal scale
    s1, e1, _ = ensemble_scaled(curves[:1], refs[:1])
    r0, c0 = refs[0], curves[0]
    assert s1 == pytest.approx(np.sum(c0 * r0) / np.sum(c0**2), rel=1e-14)


def _synthetic_grid(gamma_star, s_true, n_pk=5, reps=6, noise=0.2):
    """Grid ensembles whose packings all have their best gamma at ``gamma_star`` and their
    best E scale at ``s_true`` (MPR does not matter), with replica noise."""
    spec = CalibrationSpec.quick(
        packings=tuple(f"fcc:2,2,2:{k}" for k in range(n_pk)),
        gamma_grid=(0.4, 0.7, 1.0, 1.3, 1.6),
        mpr_grid=(0.03, 0.1, 0.3),
        bootstrap=40,
    )
    refs = _refs(n_pk)
    shape = []  # a deviation orthogonal to the reference, 10 % of its norm:
    for r in refs:  # NRMSE^2 is then quadratic in gamma - gamma_star to 1 %
        u = np.sin(np.linspace(0, 3, r.size))
        u -= (u @ r) / (r @ r) * r
        shape.append(0.1 * np.linalg.norm(r) / np.linalg.norm(u) * u)
    evals, ens = [], []
    for g in spec.gamma_grid:
        for m in spec.mpr_grid:
            res = []
            for r, u in zip(refs, shape):
                mean = (r + (g - gamma_star) * u) / s_true
                R = mean + RNG.normal(0, noise, (reps, r.size))
                res.append(
                    {
                        "stress": R.mean(0).tolist(),
                        "stress_replicas": R.tolist(),
                        "failure": None,
                        "max_correction": 0.01,
                    }
                )
            e = EnsembleResult(res, refs)
            sc, err, _ = e.scaled()
            evals.append({"gamma": g, "mpr": m, "e_scale": sc, "nrmse": err})
            ens.append(e)
    return spec, evals, ens


@pytest.mark.parametrize("gamma_star,s_true", [(0.9, 0.95), (1.25, 1.1)])
def test_fold_optima_recover_known_parameters(gamma_star, s_true):
    spec, evals, ens = _synthetic_grid(gamma_star, s_true)
    n_pk = len(ens[0].results)
    for k in range(n_pk):  # every leave-one-out fold
        keep = [i for i in range(n_pk) if i != k]
        o = fold_optimum(spec, 0.4, evals, ens, keep)
        assert o["gamma_opt"] == pytest.approx(gamma_star, abs=0.03)
        assert o["e_scale_opt"] == pytest.approx(s_true, rel=0.01)
        assert o["gamma_se"] is not None and 0 < o["gamma_se"] < 0.05
    own = fold_optimum(spec, 0.4, evals, ens, [2])  # one packing alone
    assert own["gamma_opt"] == pytest.approx(gamma_star, abs=0.05)
    # the table's setting is the best grid point: the grid gamma nearest the truth, its E
    best = fold_optimum(spec, 0.4, evals, ens, list(range(n_pk)))["best_grid"]
    grid = sorted({e["gamma"] for e in evals})
    assert best["gamma"] == min(grid, key=lambda g: abs(g - gamma_star))
    assert best["nrmse"] == min(e["nrmse"] for e in evals)
    assert best["e_scale"] == pytest.approx(s_true, rel=0.05)


def test_fit_lines_weights_and_mpr_rule():
    nus = [0.3, 0.4, 0.5]
    optima = [
        {
            "gamma_opt": 1.0 - 0.5 * (nu - 0.3),
            "e_scale_opt": 1.0 + 0.1 * nu,
            "mpr_opt": 0.05,
            "gamma_se": 0.02,
            "e_scale_se": 0.01,
        }
        for nu in nus
    ]
    lines = fit_lines(nus, optima, [True, False, False], mpr0=0.1)
    assert lines["gamma_fit"]["slope"] == pytest.approx(-0.5)
    assert lines["E_fit"]["intercept"] == pytest.approx(1.0)
    # the switch never fired at 0.4 and 0.5: MPR there is only bounded below (the default)
    assert lines["mpr_fit"] == linear_fit(nus, [0.05, 0.1, 0.1])


def test_bootstrap_rms():
    rng = np.random.default_rng(0)
    v, se = bootstrap_rms([0.1, 0.2, np.nan, 0.3], rng)
    assert v == pytest.approx(np.sqrt((0.01 + 0.04 + 0.09) / 3))
    assert 0 < se < v
    assert bootstrap_rms([0.2], rng) == (0.2, None)


def test_tiny_ensemble_through_the_workflow(tmp_path):
    """Three jittered fcc blocks, half-space reference (the engine's own physics): every fold
    recovers E ~ E, the out-of-sample errors exist for every (nu, packing) and are of the size
    of the in-sample ones."""
    spec = CalibrationSpec.quick(
        packings=("fcc:2,2,2:1", "fcc:2,2,2:2", "fcc:2,2,2:3"),
        poisson=(0.3, 0.5),
        n_phi=3,
        speed=0.004,
        settle_steps=1000,
        kernel="halfspace",
        bootstrap=20,
    )
    res = run_calibration(spec, tmp_path, scheduler="inline", progress=False, plots=True)
    v = res["validation"]
    assert v["packings"] == list(spec.packings) and len(v["folds"]) == 3
    for f in v["folds"]:
        for p in f["parameters"]:
            assert p["e_scale"] == pytest.approx(1.0, abs=0.05)
    for r in v["per_nu"]:
        out = r["nrmse_packings"]["amc_cal_out_of_sample"]
        assert len(out) == 3 and all(np.isfinite(out))
        assert r["nrmse"]["amc_cal_out_of_sample"] < 3 * r["nrmse"]["amc_cal"] + 0.01
    assert len(res["per_nu"][0]["packings"]) == 3
    assert (tmp_path / "nrmse_validation.png").is_file()
    # both parametrisations measured out of sample; the stored one is the better of the two
    sm = v["summary"]
    assert all(
        np.isfinite(r["nrmse_packings"]["amc_table_out_of_sample"]).all() for r in v["per_nu"]
    )
    better = (
        "table"
        if sm["table_nrmse_out_of_sample_overall"] < sm["nrmse_out_of_sample_overall"]
        else "lines"
    )
    assert v["parametrisation"] == res["parametrisation"] == better
    if better == "table":
        assert res["table"] == v["table"] and len(res["table"]) == 2


def test_table_parametrisation_interpolates_and_extrapolates_linearly():
    table = [
        {"poisson": 0.3, "gamma": 1.2, "e_scale": 0.9, "mpr": 0.1},
        {"poisson": 0.5, "gamma": 0.8, "e_scale": 1.1, "mpr": 0.3},
        {"poisson": 0.4, "gamma": 1.0, "e_scale": 1.0, "mpr": 0.1},
    ]  # any order
    d = {"parametrisation": "table", "table": table}
    for r in table:  # the nodes are the table
        got = parameters_from_fits(d, r["poisson"])
        assert got == pytest.approx({k: r[k] for k in ("gamma", "e_scale", "mpr")})
    assert parameters_from_fits(d, 0.45) == pytest.approx(
        {"gamma": 0.9, "e_scale": 1.05, "mpr": 0.2}
    )
    # outside: the end segment continued (not clamped)
    assert parameters_from_fits(d, 0.2) == pytest.approx({"gamma": 1.4, "e_scale": 0.8, "mpr": 0.1})
    # table_from_optima takes each nu's best grid setting
    optima = [
        {
            "best_grid": {
                "gamma": r["gamma"],
                "e_scale": r["e_scale"],
                "mpr": r["mpr"],
                "nrmse": 0.01,
            }
        }
        for r in table
    ]
    assert table_from_optima([r["poisson"] for r in table], optima) == table
    # without a parametrisation key the lines are used (files stored before the table)
    lines = {
        "spec": {"mpr_bounds": [0.01, 0.3]},
        "gamma_fit": {"slope": -1.0, "intercept": 1.5},
        "E_fit": {"slope": 0.0, "intercept": 1.0},
        "mpr_fit": {"slope": 0.0, "intercept": 0.5},
    }
    assert parameters_from_fits(lines, 0.5) == pytest.approx(
        {"gamma": 1.0, "e_scale": 1.0, "mpr": 0.3}
    )
