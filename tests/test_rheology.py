"""The shear study shipped as package data (python/mcdem/data/rheology.json, written by
``mcdem analyze shear DIR --store``): its contract, and that ``mcdem.rheology.pressure``
evaluated over the stored runs reproduces the quality the analysis recorded (a change of the
closed form or of the coefficient order without a refit fails here)."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.rheology import DATA_PATH, load_study, pressure
from mcdem.workflows.campaign.study import STUDY_MODELS

NEED = {
    "model",
    "phi",
    "shear_rate_star",
    "friction",
    "poisson_ratio",
    "p_star",
    "p_star_err",
    "p_k_star",
    "z",
    "mu_eff",
    "steady",
}


def test_the_package_ships_the_paper_study():
    assert DATA_PATH.is_file(), "mcdem/data/rheology.json is package data of this repository"
    s = load_study()
    assert s["schema"] == "mcdem.rheology/2"
    pts = s["points"]
    assert len(pts) >= 844 and all(NEED <= set(p) for p in pts)
    assert {p["model"] for p in pts} == set(STUDY_MODELS)
    assert {p["poisson_ratio"] for p in pts} >= {0.3, 0.4, 0.45, 0.5}
    assert {p["friction"] for p in pts} >= {0.0, 0.3, 1.0}
    # a run that ran away is a result, kept with its kind and strain
    stopped = [p for p in pts if p["status"] == "stopped"]
    assert stopped and all(p["failure"] and p["failure_strain"] is not None for p in stopped)
    assert {p["failure"] for p in stopped if p["model"] == "mc"} == {"multicontact"}


def fitted_runs(study, model):
    """The runs of ``model`` that entered its surface (workflows.campaign.study.usable_runs)."""
    return [
        p
        for p in study["points"]
        if p["model"] == model
        and p["status"] == "done"
        and p["steady"] is True
        and p.get("preparation", "grow") == "grow"
        and p["p_star"] > 0
    ]


@pytest.mark.parametrize("model", sorted(set(STUDY_MODELS)))
def test_pressure_reproduces_the_recorded_quality(model):
    s = load_study()
    f = s["fit"][model]
    used = fitted_runs(s, model)
    assert len(used) == f["n"]
    cols = {
        k: np.array([p[k] for p in used])
        for k in ("phi", "shear_rate_star", "friction", "poisson_ratio")
    }
    pred = pressure(
        cols["phi"], cols["shear_rate_star"], cols["friction"], cols["poisson_ratio"], model=model
    )
    rms = float(np.sqrt(np.mean((pred / np.array([p["p_star"] for p in used]) - 1.0) ** 2)))
    assert rms == pytest.approx(f["quality"]["rms_relative_error_all"], rel=1e-9)
    assert rms < 0.25
    # monotone in phi on the quasi-static branch at the study's reference point
    phi = np.linspace(max(0.7, f["domain"]["phi"][0]), f["domain"]["phi"][1], 12)
    assert np.all(np.diff(pressure(phi, 3e-4, 0.3, 0.5, model=model)) > 0)
    lo, hi = f["domain"]["phi"]
    with pytest.raises(mcdem.InputError, match="phi"):
        pressure(hi + 0.02, 3e-4, 0.3, 0.5, model=model)
    with pytest.raises(mcdem.InputError, match="phi"):
        pressure(lo - 0.02, 3e-4, 0.3, 0.5, model=model)


def test_schema_1_files_read_with_the_current_model_names(tmp_path):
    """Schema 1 called the calibrated advanced model "amc" (the uncalibrated preset's name):
    such a file is read with it renamed, and ``model="amc"`` still answers, with a warning."""
    import json

    doc = json.loads(DATA_PATH.read_text())
    names = {"amc_cal": "amc"}
    doc["schema"] = "mcdem.rheology/1"
    doc["points"] = [dict(p, model=names.get(p["model"], p["model"])) for p in doc["points"]]
    doc["fit"] = {names.get(k, k): v for k, v in doc["fit"].items()}
    doc["findings"]["models"] = {names.get(k, k): v for k, v in doc["findings"]["models"].items()}
    old = tmp_path / "rheology_v1.json"
    old.write_text(json.dumps(doc))
    s = load_study(old)
    assert s["schema"] == "mcdem.rheology/2" and set(s["fit"]) == set(STUDY_MODELS)
    assert {p["model"] for p in s["points"]} == set(STUDY_MODELS)
    assert set(s["findings"]["models"]) <= set(STUDY_MODELS)
    want = pressure(0.8, 1e-3, 0.3, 0.5, model="amc_cal")
    with pytest.warns(FutureWarning, match="amc_cal"):
        assert pressure(0.8, 1e-3, 0.3, 0.5, model="amc", path=old) == want


@pytest.mark.parametrize("model", sorted(set(STUDY_MODELS)))
def test_pressure_std_combines_fit_and_misfit(model):
    """std is at least the misfit the runs show at that phi, more than the fit's own part alone
    where the misfit is small, broadcast like p*, and the misfit per phi is what the runs give
    (RMS of ln(p_fit / p) less their measured variance)."""
    from mcdem.rheology import model_error

    phi = np.array([0.7, 0.8, 0.9])
    p, sd = pressure(phi, 1e-3, 0.3, 0.5, model=model, return_std=True)
    assert p.shape == sd.shape == (3,)
    np.testing.assert_array_less(p * model_error(phi, model) * (1 - 1e-12), sd)
    assert np.all(sd < 0.5 * p)
    p1, sd1 = pressure(0.8, 1e-3, 0.3, 0.5, model=model, return_std=True)
    assert isinstance(sd1, float) and p1 == pytest.approx(p[1])
    s = load_study()
    f = s["fit"][model]
    theta = [f["coefficients"][k] for k in mcdem.analysis.rheology.PARAMS]
    pts = [q for q in fitted_runs(s, model) if q["phi"] == 0.85]
    col = lambda k: np.array([q[k] for q in pts])  # noqa: E731
    fit = mcdem.analysis.rheology.surface(
        theta, col("phi"), col("shear_rate_star"), col("friction"), col("poisson_ratio")
    )
    r2 = np.mean(np.log(fit / col("p_star")) ** 2)
    s2 = np.mean((col("p_star_err") / col("p_star")) ** 2)
    assert model_error(0.85, model) == pytest.approx(np.sqrt(max(0.0, r2 - s2)), rel=1e-12)


@pytest.mark.parametrize("model", ["amc", "hertz", "mc"])
@pytest.mark.parametrize("phi,rate,mu,nu", [(0.75, 1e-3, 0.3, 0.3), (0.85, 3e-4, 0.6, 0.5)])
def test_inverse_round_trips(model, phi, rate, mu, nu):
    """solve_friction and solve_phi invert pressure, and their std is the surface's std carried
    through the slope: moving p* by its std moves the solution by about the std."""
    from mcdem.rheology import solve_friction, solve_phi

    m = "amc_cal" if model == "amc" else model
    p, sd = pressure(phi, rate, mu, nu, model=m, return_std=True)
    mu_s, sd_mu = solve_friction(p, phi, rate, nu, model=model)
    assert mu_s == pytest.approx(mu, abs=1e-9) and 0 < sd_mu < np.inf
    phi_s, sd_phi = solve_phi(p, rate, mu, nu, model=model)
    assert phi_s == pytest.approx(phi, abs=1e-9) and 0 < sd_phi < 0.1
    shifted, _ = solve_phi(p + 0.1 * sd, rate, mu, nu, model=model)
    assert shifted - phi_s == pytest.approx(0.1 * sd_phi, rel=0.05)


def test_inverse_errors_name_the_variable():
    from mcdem.rheology import solve_friction, solve_phi

    with pytest.raises(mcdem.InputError, match="no friction .* gives p_star"):
        solve_friction(1.0, 0.8, 1e-3, 0.5)
    with pytest.raises(mcdem.InputError, match="no phi .* gives p_star"):
        solve_phi(10.0, 1e-3, 0.3, 0.5)
    with pytest.raises(mcdem.InputError, match="p_star must be"):
        solve_phi(-1.0, 1e-3, 0.3, 0.5)
    with pytest.raises(mcdem.InputError, match="shear_rate_star"):
        solve_friction(0.03, 0.8, 1.0, 0.5)
    with pytest.raises(mcdem.InputError, match="unknown model"):
        solve_phi(0.03, 1e-3, 0.3, 0.5, model="dem")
