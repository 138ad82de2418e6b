"""Calibration recovery: against a synthetic "reference" made by the engine itself with known
parameters (advanced MC at gamma = 1.3, E x 0.9, the switch inactive), the fit must find those
parameters — from its optimum between the grid runs, not by falling back on the default
candidate — and the stored calibration must be what it claims to be."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.engine.calibration import DATA_PATH, load_calibration, parameters_from_fits
from mcdem.io.files import write_json
from mcdem.workflows.calibration import CalibrationSpec, run_calibration
from mcdem.workflows.calibration.evaluator import Evaluator, dem_params, ref_params
from mcdem.workflows.calibration.spec import dem_dt, load_packing

GAMMA, E_SCALE = 1.3, 0.9


def synthetic_calibration(tmp_path, packing, replicas, bootstrap, poisson=0.4):
    spec = CalibrationSpec.quick(
        packings=(packing,),
        poisson=(poisson,),
        n_phi=5,
        speed=0.004,
        settle_steps=1000,
        kernel="halfspace",
        replicas=replicas,
        gamma_grid=(0.7, 1.0, 1.3, 1.6, 1.9),
        mpr_grid=(0.1, 0.3),
        bootstrap=bootstrap,
    )
    pk = load_packing(spec, packing, tmp_path / "packings")
    ev = Evaluator(tmp_path / "cache", [pk])
    dt = dem_dt(spec, pk["radii"], poisson)
    truth = ev.submit(
        dem_params(
            spec,
            poisson,
            pk["sha"],
            pk["heights"],
            dt,
            "amc",
            gamma=GAMMA,
            mpr=0.3,
            e_scale=E_SCALE,
        ),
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
            "stress": truth["stress"],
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
    the check is on the estimator's bias (the NRMSE^2-surface estimator it replaced was off by
    0.17 in gamma and 0.06 in E here)."""
    row = synthetic_calibration(tmp_path, "fcc:3,3,3", replicas=2, bootstrap=20)
    assert row["gamma_opt"] == pytest.approx(GAMMA, abs=0.03)
    assert row["e_scale_opt"] == pytest.approx(E_SCALE, abs=0.01)
    # the optimum beats the uncalibrated model by far; the chosen run is not the default
    assert row["chosen"] != "default"
    assert row["nrmse"]["amc_calibrated"] < 0.1 * row["nrmse"]["amc"]


@pytest.mark.validate
def test_recovers_a_synthetic_reference_within_its_bootstrap_errors(tmp_path):
    """A disordered 514-sphere packing (chaotic: replicas differ), 6 replicas: the truth lies
    within 3 bootstrap standard errors of the optimum (plus the 0.02 the quadratic curve model
    can leave at this grid spacing)."""
    row = synthetic_calibration(tmp_path, "box:1", replicas=6, bootstrap=100)
    assert row["gamma_se"] > 0 and row["e_scale_se"] > 0
    assert abs(row["gamma_opt"] - GAMMA) <= 3 * row["gamma_se"] + 0.02
    assert abs(row["e_scale_opt"] - E_SCALE) <= 3 * row["e_scale_se"] + 0.005


@pytest.mark.skipif(not DATA_PATH.is_file(), reason="no stored calibration")
def test_stored_lines_go_through_the_stored_optima():
    d = load_calibration()
    rows = d["per_nu"]
    for key, fit in (("gamma", "gamma_fit"), ("e_scale", "E_fit")):
        q = d[fit]
        resid = [
            (q["slope"] * r["poisson"] + q["intercept"] - r[f"{key}_opt"]) / r[f"{key}_se"]
            for r in rows
            if r.get(f"{key}_se")
        ]
        assert np.sqrt(np.mean(np.square(resid))) <= 3 * max(1.0, np.sqrt(q.get("chi2_red", 1.0)))
    for r in rows:  # calibrated beats Hertz in sample at every nu
        assert r["nrmse"]["amc_calibrated"] < r["nrmse"]["hertz"]
    p = mcdem.calibrated_parameters(0.45)
    assert p == {**parameters_from_fits(d, 0.45), "mode": d["mode"], "extrapolated": False}


@pytest.mark.validate
@pytest.mark.skipif(not DATA_PATH.is_file(), reason="no stored calibration")
def test_stored_fit_reproduces_its_nrmse_on_hydrogel514(tmp_path, hydrogel_path):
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
    assert err <= row["nrmse"]["amc_calibrated"] + 3 * floor + 0.01
