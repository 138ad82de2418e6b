"""The shear protocol of mcdem.scenes.shear: statistics, steady state, resume, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mcdem.analysis.stats import blocking_error, ratio_mean
from mcdem.errors import InputError
from mcdem.scenes.shear import ShearParams, run_shear, shear_timestep, steady_state_reached
from mcdem.scenes.shear.series import SERIES, SERIES_UNITS


def _ar1(n, rho, seed=0):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - rho**2)
    for k in range(1, n):
        x[k] = rho * x[k - 1] + e[k]
    return x


def test_blocking_error_of_correlated_series():
    """AR(1) with rho = 0.9: the exact standard error of the mean is
    sqrt((1+rho)/(1-rho)) sigma / sqrt(n), 4.36x the naive one; blocking recovers it."""
    rho, n = 0.9, 2**16
    x = _ar1(n, rho)
    sigma = 1.0 / math.sqrt(1 - rho**2)
    exact = sigma * math.sqrt((1 + rho) / (1 - rho) / n)
    err, levels = blocking_error(x)
    assert levels >= 6
    assert err == pytest.approx(exact, rel=0.25)
    assert err > 3 * np.std(x) / math.sqrt(n)


def test_ratio_error_and_steady_criterion():
    rng = np.random.default_rng(1)
    p = 1.0 + 0.01 * rng.normal(size=4000)
    tau = 0.4 * p + 0.002 * rng.normal(size=4000)
    mu, err = ratio_mean(tau, p)
    assert mu == pytest.approx(0.4, abs=4 * err) and err < 1e-3
    ok, _ = steady_state_reached(p[:2000], p[2000:], rtol=0.05)
    assert ok
    ok, _ = steady_state_reached(p[:2000], p[2000:] + 0.01, rtol=0.05)
    assert not ok


def test_timestep_rule_resolves_contacts():
    """dt = t_c / 50 at the expected overlap; denser packings get smaller steps."""
    a = shear_timestep(ShearParams(phi=0.65, shear_rate_star=1e-3))
    b = shear_timestep(ShearParams(phi=0.9, shear_rate_star=1e-3))
    assert b < a
    assert shear_timestep(
        ShearParams(phi=0.65, shear_rate_star=1e-3, model="hooke")
    ) == pytest.approx(math.pi * math.sqrt(0.5 * math.pi / 6) / 50)


TINY = dict(
    phi=0.7,
    shear_rate_star=0.02,
    n=200,
    pre_strain=0.2,
    window_strain=0.1,
    max_transient_strain=0.2,
    sample_strain=0.3,
    samples_per_strain=50,
)


def test_resume_from_checkpoint_is_bit_identical(tmp_path):
    p = ShearParams(**TINY)
    ref = run_shear(p, tmp_path / "a", checkpoint_strain=0.1)

    class Stop(Exception):
        pass

    def stop(strain, phase, sample):
        if strain > 0.37:
            raise Stop

    with pytest.raises(Stop):
        run_shear(p, tmp_path / "b", checkpoint_strain=0.1, log=stop)
    assert not (tmp_path / "b" / "summary.json").exists()
    res = run_shear(p, tmp_path / "b", checkpoint_strain=0.1)
    assert res["resumed"]
    import h5py

    with (
        h5py.File(tmp_path / "a" / "series.h5") as fa,
        h5py.File(tmp_path / "b" / "series.h5") as fb,
    ):
        for k in ("strain", "p", "tau", "Z"):
            np.testing.assert_array_equal(fa[k][...], fb[k][...])
        # every dataset says its unit; the file says the physics that made it
        assert sorted(fa) == sorted(SERIES)
        assert all(fa[k].attrs["units"] == SERIES_UNITS[k] for k in fa)
        assert fa.attrs["units"].startswith("reduced")
        physics = json.loads(fa.attrs["physics"])
        assert physics["box"]["shear_rate"] > 0 and physics["model"]["friction"] == p.friction
    for k in ("p_star", "tau_star", "mu_eff", "Z", "Z_nr"):
        assert res[k] == ref[k]
    # a finished run is not recomputed; other parameters in the same directory are refused
    again = run_shear(p, tmp_path / "a")
    assert again["p_star"] == ref["p_star"]
    with pytest.raises(InputError, match="other parameters"):
        run_shear(ShearParams(**{**TINY, "phi": 0.75}), tmp_path / "a")


def test_summary_physics_and_cli(tmp_path, capsys):
    """End to end through ``mcdem shear --json``: positive p and tau, mu_eff in a sane
    range, Z above the frictional isostatic 4 at phi = 0.7 > phi_J."""
    from mcdem.cli import main

    rc = main(
        [
            "shear",
            "--phi",
            "0.7",
            "--shear-rate-star",
            "0.02",
            "--n",
            "200",
            "--pre-strain",
            "0.2",
            "--window-strain",
            "0.1",
            "--max-transient-strain",
            "0.2",
            "--strain",
            "0.3",
            "--samples-per-strain",
            "50",
            "--out",
            str(tmp_path / "c"),
            "--json",
            "--no-progress",
        ]
    )
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["p_star"] > 0 and s["tau_star"] > 0
    assert 0.05 < s["mu_eff"] < 1.0
    assert s["Z"] > 4.0 and s["Z_nr"] >= s["Z"] - 1e-12
    assert s["p_k_star"] < s["p_star"]
    assert s["inertial_number"] > 0 and s["n_samples"] >= 10
    for k in ("p_star", "p_k_star", "tau_star", "mu_eff", "Z", "Z_nr", "T_star"):
        assert s[k + "_err"] >= 0
    # frictional: the contact stress is not symmetric contact by contact, but its
    # antisymmetric part is the mean particle spin-up torque, zero in steady flow (noise)
    assert abs(s["sigma_xy_asym"]) < 4 * s["sigma_xy_asym_err"] + 0.01 * s["tau_star"]


@pytest.mark.parametrize("model", ["mc", "amc", "hooke"])
def test_other_models_run(model):
    """The multi-contact and Hooke variants run through the same protocol (kept apart from
    the Hertz tests so that a failure of the MC model never hides them)."""
    base = dict(
        TINY, pre_strain=0.1, window_strain=0.05, max_transient_strain=0.1, sample_strain=0.1
    )
    s = run_shear(ShearParams(**base, model=model))
    h = run_shear(ShearParams(**base, model="hertz"))
    assert s["p_star"] > 0 and s["Z"] > 4
    if model in ("mc", "amc"):
        assert s["p_star"] > h["p_star"]  # the MC correction stiffens crowded particles


def test_energy_ledger_of_the_sampling_phase():
    """``energy=True``: the summary's shear work per unit strain and volume is the window's
    mean shear stress (the ledger integrates the same stress every step; the series samples
    it), Hertz closes its balance, and the option is part of the key only when on."""
    base = dict(TINY, pre_strain=0.1, window_strain=0.05, max_transient_strain=0.1)
    assert ShearParams(**base).key() == ShearParams(**base, energy=False).key()
    p = ShearParams(**base, energy=True)
    assert p.key() != ShearParams(**base).key()
    s = run_shear(p)
    e = s["energy"]
    assert e["strain"] == pytest.approx(p.sample_strain, rel=0.05)
    assert e["shear_work"] > 0
    assert e["shear_work"] == pytest.approx(s["tau_star"], rel=0.05)
    assert abs(e["mc_work_ratio"]) < 2e-3 and abs(e["imbalance"]) < 2e-3
    assert abs(e["residual_ratio"]) < 1e-4
    # a short run is not steady: part of the input is still being stored
    assert e["dissipation"] > 0
    assert e["dissipation"] + e["delta_energy"] == pytest.approx(e["input"], rel=2e-3)
    plain = run_shear(ShearParams(**base))
    assert "energy" not in plain
    # every finished run records its bond order at the sampling's start and end
    for r in (s, plain):
        assert r["order_start"]["n"] == r["order"]["n"] == 200
        assert 0.1 < r["q6"] < 0.35 and r["ordered"] is False
        assert r["crystalline_fraction"] >= r["order"]["crystalline_fraction"]


def test_a_drifting_sample_moves_on_until_its_halves_agree(tmp_path):
    """``max_sample_strain``: sampling from the start-up (no pre-shear, no transient) puts
    the rising pressure in the sample; its halves disagree, so the sample moves on by
    ``window_strain`` at fixed length until they agree; the averages are those of the
    accepted interval only, a resumed run takes the same decisions, and the option is in the
    key only when on."""
    base = dict(TINY, pre_strain=0.0, max_transient_strain=0.0)
    assert ShearParams(**base).key() == ShearParams(**base, max_sample_strain=0.0).key()
    p = ShearParams(**base, max_sample_strain=1.2)
    assert p.key() != ShearParams(**base).key()
    with pytest.warns(RuntimeWarning, match="did not reach a steady state"):
        plain = run_shear(ShearParams(**base))
    assert plain["steady"] is False and "sample_drift" not in plain
    s = run_shear(p, tmp_path / "a", checkpoint_strain=0.1)
    tests = s["sample_drift"]
    assert len(tests) >= 2 and not tests[0]["ok"] and tests[-1]["ok"] and s["steady"]
    assert all(not t["ok"] for t in tests[:-1])
    # the sample kept its length and moved on by whole windows from where sampling began
    moved = s["sample_start_strain"] - s["sampling_began_strain"]
    assert moved == pytest.approx((len(tests) - 1) * p.window_strain)
    assert abs(s["n_samples"] - plain["n_samples"]) <= 1
    assert s["total_strain"] == pytest.approx(tests[-1]["strain"])
    # the start-up rise is out of the accepted mean: it is above the first sample's
    assert s["p_star"] > 1.2 * plain["p_star"]
    import h5py

    with h5py.File(tmp_path / "a" / "series.h5") as f:
        st, ph, pp = f["strain"][...], f["phase"][...], f["p"][...]
    from mcdem.analysis.stats import block_mean
    from mcdem.scenes.shear.series import PHASES

    sel = ph == PHASES["sample"]
    assert st[sel].min() > s["sample_start_strain"] and block_mean(pp[sel])[0] == s["p_star"]

    class Stop(Exception):
        pass

    def stop(strain, phase, sample):
        if strain > tests[0]["strain"] + 0.15:  # inside the extension
            raise Stop

    with pytest.raises(Stop):
        run_shear(p, tmp_path / "b", checkpoint_strain=0.1, log=stop)
    r = run_shear(p, tmp_path / "b", checkpoint_strain=0.1)
    assert r["resumed"] and r["sample_drift"] == tests and r["p_star"] == s["p_star"]
    with pytest.raises(InputError, match="max_sample_strain"):
        ShearParams(**base, max_sample_strain=0.1)


def test_a_sample_that_never_settles_is_flagged_at_the_limit():
    """A limit one window beyond the sample: two halves tests on the start-up rise, both
    failing, then the run stops flagged steady = False with a warning naming the limit."""
    p = ShearParams(
        **{**TINY, "pre_strain": 0.0, "max_transient_strain": 0.0}, max_sample_strain=0.4
    )
    with pytest.warns(RuntimeWarning, match="halves still disagreed after 0.4"):
        s = run_shear(p)
    assert s["steady"] is False and [t["ok"] for t in s["sample_drift"]] == [False, False]
    assert s["total_strain"] - s["sampling_began_strain"] == pytest.approx(0.4, abs=0.03)


def test_the_conservative_patch_closure_and_the_mode_reach_the_model():
    """``conservative`` and ``mc_mode``: in the key only when set, carried to the engine's
    multi-contact model, refused where they do not apply."""
    from mcdem.scenes.shear.params import make_model

    base = dict(TINY, model="mc_patch")
    assert ShearParams(**base).key() == ShearParams(**base, conservative=False).key()
    assert ShearParams(**base).key() != ShearParams(**base, conservative=True).key()
    mc = make_model(ShearParams(**base, conservative=True, mc_mode="implicit")).multicontact
    assert mc.conservative and mc.mode.value == "implicit" and mc.kernel.value == "sphere_patch"
    deformed = ShearParams(**base, conservative=True, mc_onset="deformed")
    assert make_model(deformed).multicontact.onset.value == "deformed"
    assert deformed.key() != ShearParams(**base, conservative=True).key()
    cal = ShearParams.resolve(**{**base, "model": "mc_patch_cal"}, conservative=True)
    assert make_model(cal).multicontact.conservative and cal.e_scale != 1.0
    with pytest.raises(InputError, match="patch model"):
        ShearParams(**TINY, model="mc", conservative=True)
    with pytest.raises(InputError, match="multi-contact models"):
        ShearParams(**TINY, mc_mode="implicit")
    with pytest.raises(InputError, match="mc_mode"):
        ShearParams(**base, mc_mode="lagged")
