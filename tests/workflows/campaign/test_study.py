"""The shear study on a synthetic campaign table (rows made from a known surface on the
study's cross design of mu and nu, 2 % noise, standard MC stopped at dense slow points, four
slow frictionless Hertz runs crystallised with half the pressure): analyze fits every model,
leaves the ordered runs out, reports the preparation spread and the runaways, writes the
package-data document, and mcdem.rheology evaluates it (domain enforced)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mcdem
from mcdem.analysis.rheology import PARAMS, surface
from mcdem.io import write_csv
from mcdem.rheology import load_study, pressure
from mcdem.workflows.campaign import analyze
from mcdem.workflows.campaign.table import COLUMNS

THETA = {
    "hertz": [0.64, -0.12, 0.02, -1.8, 0.6, -0.5, 1.55, 0.4, -1.2, 0.3, 0.55, 0.5, 0.8],
    "mc": [0.63, -0.10, 0.00, -1.5, 0.5, 0.3, 1.7, 0.2, -1.1, 0.3, 0.55, 0.5, 0.8],
    "amc_cal": [0.63, -0.10, 0.01, -1.4, 0.5, 0.6, 1.8, 0.5, -1.1, 0.3, 0.55, 0.5, 0.8],
}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    rng = np.random.default_rng(4)
    rows = []
    cross = [(0.3, 0.3), (0.3, 0.45), (0.3, 0.5), (0.0, 0.5), (1.0, 0.5), (0.0, 0.3), (1.0, 0.3)]
    for model, phi, rate, (mu, nu) in itertools.product(
        THETA, [0.625, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9], [1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 1e-1], cross
    ):
        p = float(surface(THETA[model], phi, rate, mu, nu)) * float(np.exp(rng.normal(0, 0.02)))
        stopped = model == "mc" and phi >= 0.85 and rate <= 1e-3
        row = {c: "" for c, _ in COLUMNS}
        row.update(
            key=f"k{len(rows)}",
            phi=phi,
            shear_rate_star=rate,
            model=model,
            friction=mu,
            poisson=nu,
            restitution=0.7,
            n=2000,
            seed=0,
            preparation="grow",
            status="stopped" if stopped else "done",
            steady=not stopped,
            p_star=np.nan if stopped else p,
            p_star_err=0.02 * p,
            p_k_star=0.01 * p,
            p_k_star_err=0.001 * p,
            Z=5.0,
            Z_nr=5.5,
            mu_eff=0.3,
            mu_eff_err=0.01,
            inertial_number=rate / np.sqrt(p),
            failure_kind="multicontact" if stopped else "",
            failure_strain=0.2 if stopped else "",
        )
        if model == "hertz" and mu == 0.0 and phi == 0.75 and rate <= 3e-4:
            # crystallised (monodisperse, frictionless, slow): another material, p halved
            row.update(p_star=0.5 * p, ordered=True, q6=0.45, crystalline_fraction=0.6)
        rows.append(row)
    for phi, model in itertools.product([0.85, 0.9], ["hertz", "amc_cal"]):  # second protocol
        g = next(
            r
            for r in rows
            if r["model"] == model
            and r["phi"] == phi
            and r["shear_rate_star"] == 3e-4
            and r["friction"] == 0.3
            and r["poisson"] == 0.5
        )
        rows.append(
            {**g, "key": g["key"] + "c", "preparation": "compress", "p_star": 1.08 * g["p_star"]}
        )
    write_csv(d / "results.csv", COLUMNS, [[r[c] for c, _ in COLUMNS] for r in rows])
    return d, analyze(d)


def test_surface_quality_and_spread(campaign):
    d, res = campaign
    assert set(res["rheology"]) == {"hertz", "mc", "amc_cal"}
    for m, f in res["rheology"].items():
        q = f["quality"]
        assert q["rms_relative_error_all"] < 0.05 and q["rms_relative_error_held_out"] < 0.06, m
        assert q["n_held_out"] > 0
    assert res["preparation_spread"]["relative"] == pytest.approx(0.08, rel=1e-6)
    assert res["runs"]["stopped"] == 2 * 3 * 7 and len(res["stopped"]) == res["runs"]["stopped"]
    assert (d / "analysis" / "surface.png").is_file() and (
        d / "analysis" / "runaway_map.png"
    ).is_file()
    assert "| model | mu | nu |" in (d / "analysis" / "qs_table.md").read_text()


def test_findings_report_the_nu_effect_and_the_runaways(campaign):
    """The headline numbers: the p_QS ratio nu 0.5 / 0.3 at phi 0.85 is the synthetic
    surface's at the plateau rates (the low-rate mean; 2 % noise), the modulus ratio is
    Hertz's E* ratio, and the runaways are the standard-MC points made to stop."""
    d, res = campaign
    f = res["findings"]
    for model in ("hertz", "amc_cal"):
        e = f["models"][model]["nu_effect"]
        want = float(
            surface(THETA[model], 0.85, 1e-4, 0.3, 0.5)
            / surface(THETA[model], 0.85, 1e-4, 0.3, 0.3)
        )
        assert e["ratio"] == pytest.approx(want, rel=0.05), model
        assert e["modulus_ratio"] == pytest.approx((1 - 0.09) / (1 - 0.25), rel=1e-12)
        assert e["ratio_beyond_modulus"] == pytest.approx(e["ratio"] / e["modulus_ratio"])
        by_phi = {float(k): v for k, v in f["models"][model]["nu_ratio_by_phi"].items()}
        assert by_phi[0.85] == pytest.approx(e["ratio"], rel=1e-12) and len(by_phi) >= 4
        want = float(
            surface(THETA[model], 0.75, 1e-4, 0.3, 0.5)
            / surface(THETA[model], 0.75, 1e-4, 0.3, 0.3)
        )
        assert by_phi[0.75] == pytest.approx(want, rel=0.05), model
        assert f["models"][model]["runaways"]["n_stopped"] == 0
    r = f["models"]["mc"]["runaways"]
    assert r["n_stopped"] == 2 * 3 * 7 and r["kinds"] == ["multicontact"]
    assert r["lowest_phi_stopped"] == 0.85 and r["phis_all_ran"] == [0.625, 0.65, 0.7, 0.75, 0.8]
    assert "nu_effect" not in f["models"]["mc"]  # no plateau: its slow points all stopped
    md = (d / "analysis" / "findings.md").read_text()
    assert "| hertz |" in md and "multicontact" in md and "per phi" in md


def test_rheology_module_reads_the_document(campaign):
    d, _ = campaign
    path = d / "analysis" / "rheology.json"
    study = load_study(path)
    assert {p["model"] for p in study["points"]} == {"hertz", "mc", "amc_cal"}
    need = {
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
    assert need <= set(study["points"][0])
    f = study["fit"]["amc_cal"]
    theta = [f["coefficients"][k] for k in PARAMS]
    phi, rate = np.array([0.7, 0.8, 0.9]), np.array([1e-3, 3e-4, 1e-2])
    np.testing.assert_allclose(
        pressure(phi, rate, 0.3, 0.45, path=path), surface(theta, phi, rate, 0.3, 0.45), rtol=1e-12
    )
    assert isinstance(pressure(0.8, 1e-3, 0.3, 0.5, path=path), float)
    # the fitted surface is close to the true one
    assert pressure(0.8, 1e-3, 0.3, 0.5, path=path) == pytest.approx(
        float(surface(THETA["amc_cal"], 0.8, 1e-3, 0.3, 0.5)), rel=0.03
    )
    for bad in (
        dict(phi=0.95),
        dict(poisson_ratio=0.2),
        dict(friction=1.5),
        dict(shear_rate_star=1.0),
    ):
        args = {"phi": 0.8, "shear_rate_star": 1e-3, "friction": 0.3, "poisson_ratio": 0.5, **bad}
        with pytest.raises(mcdem.InputError, match=next(iter(bad))):
            pressure(**args, path=path)
    with pytest.raises(mcdem.InputError, match="unknown model"):
        pressure(0.8, 1e-3, 0.3, 0.5, model="hooke", path=path)


def test_ordered_runs_are_counted_and_left_out(campaign):
    from mcdem.workflows.campaign.study import usable_runs
    from mcdem.workflows.campaign.table import read_table

    d, res = campaign
    assert res["runs"]["ordered"] == 4
    assert {(r["phi"], r["friction"]) for r in res["ordered"]} == {(0.75, 0.0)}
    assert all(r["crystalline_fraction"] == 0.6 for r in res["ordered"])
    rows = read_table(d)
    keys = {r["key"] for r in res["ordered"]}
    assert keys and not keys & {r["key"] for r in usable_runs(rows)}
    # their halved pressure would show in the fit if they entered it: 4 of the ~290 Hertz
    # runs 50 % off put the rms error above the 5 % test_surface_quality_and_spread allows
    assert res["rheology"]["hertz"]["quality"]["rms_relative_error_all"] < 0.05


def surface_rows(theta, grid_points, rng, factor=None, noise=0.02, mu_scale=1.0) -> list[dict]:
    """Hertz runs drawn from the closed form (friction variable mu / (mu_scale + mu)) at
    ``grid_points`` (phi, rate, mu, nu) with relative noise and errors ``noise``, times
    ``factor(mu)`` if given."""
    out = []
    for phi, rate, mu, nu in grid_points:
        p = float(surface(theta, phi, rate, mu, nu, mu_scale))
        p *= 1 + noise * rng.standard_normal()
        p *= factor(mu) if factor is not None else 1.0
        out.append(
            dict(
                model="hertz",
                phi=phi,
                shear_rate_star=rate,
                friction=mu,
                poisson=nu,
                p_star=p,
                p_star_err=noise * p,
                status="done",
                steady=True,
            )
        )
    return out


def test_held_out_values_measure_interpolation_to_a_whole_value():
    """Runs drawn from the surface itself (2 % noise): leaving out every run at mu = 0.3 or at
    phi = 0.75, the refitted surface predicts them within 5 %. The same runs with those at
    mu = 0.3 made 30 % stronger (a friction dependence the closed form cannot follow): the
    held-out error at mu = 0.3 shows it (> 20 %) while the fit without them stays good."""
    from mcdem.workflows.campaign.study import held_out_values

    f = load_study()["fit"]["hertz"]
    theta = [f["coefficients"][k] for k in PARAMS]
    rng = np.random.default_rng(1)
    grid_points = list(
        itertools.product((0.65, 0.75, 0.85), (1e-4, 1e-3, 1e-2), (0.0, 0.3, 1.0), (0.3, 0.5))
    )

    def rows(bump):
        return surface_rows(theta, grid_points, rng, lambda mu: bump if mu == 0.3 else 1.0)

    leave = (("friction", 0.3), ("phi", 0.75))
    res = {r["variable"]: r for r in held_out_values(rows(1.0), None, leave=leave)}
    assert res["friction"]["n_held_out"] == res["phi"]["n_held_out"] == 18
    assert res["friction"]["n_fitted"] == 36
    for r in res.values():
        assert r["rms_fitted"] < 0.03 and r["rms_held_out"] < 0.05
    bumped = held_out_values(rows(1.3), None, leave=leave[:1])[0]
    assert bumped["rms_held_out"] > 0.2 and bumped["rms_fitted"] < 0.03


def test_friction_independent_jamming_is_told_from_a_friction_dependent_one():
    """Runs drawn from the Hertz surface (2 % noise) with the intermediate branch made
    friction-independent (i1 = 0, Chialvo, Sun & Sundaresan's finding at phi_C) or not
    (i1 = -0.5): the comparison finds i1 within its error of 0 and no gain from freeing it in
    the first case, i1 many errors from 0 and a large likelihood-ratio statistic in the
    second."""
    from mcdem.workflows.campaign.study import friction_independent_jamming

    f = load_study()["fit"]["hertz"]
    grid_points = list(
        itertools.product(
            (0.6, 0.65, 0.75, 0.85), (1e-4, 1e-3, 1e-2, 1e-1), (0.0, 0.3, 1.0), (0.3, 0.5)
        )
    )

    def rows(i1):
        c = dict(f["coefficients"], i1=i1)
        theta = [c[k] for k in PARAMS]
        return surface_rows(theta, grid_points, np.random.default_rng(4))

    (flat,) = friction_independent_jamming(rows(0.0), None)
    assert abs(flat["i1"]) < 3 * flat["i1_err"] and flat["dchi2_scaled"] < 9
    (dep,) = friction_independent_jamming(rows(-0.5), None)
    assert abs(dep["i1"] + 0.5) < 3 * dep["i1_err"] and dep["i1"] < -3 * dep["i1_err"]
    assert dep["dchi2_scaled"] > 9 and dep["chi2_red_i1_0"] > dep["chi2_red"]


def test_friction_scale_profile_finds_a_saturating_friction_dependence():
    """Runs drawn from the Hertz surface with the friction variable mu / (0.2 + mu) at six
    friction values: the profile over mu_s has its least chi^2 near 0.2 and the shipped
    mu / (1 + mu) fits them clearly worse."""
    from mcdem.workflows.campaign.study import friction_scale_profile

    f = load_study()["fit"]["hertz"]
    theta = [f["coefficients"][k] for k in PARAMS]
    grid_points = itertools.product(
        (0.65, 0.75, 0.85), (1e-3, 1e-2), (0.0, 0.1, 0.2, 0.3, 0.5, 1.0), (0.3, 0.5)
    )
    rows = surface_rows(theta, grid_points, np.random.default_rng(5), noise=0.01, mu_scale=0.2)
    (res,) = friction_scale_profile(rows, None, scales=(0.1, 0.2, 0.3, 1.0), models=("hertz",))
    assert res["frictions"] == [0.0, 0.1, 0.2, 0.3, 0.5, 1.0]
    assert 0.12 < res["mu_scale_best"] < 0.3
    chi2 = {q["mu_scale"]: q["chi2"] for q in res["profile"]}
    assert chi2[1.0] > 3 * chi2[0.2]
