"""The dense rerun's comparison (mcdem.workflows.campaign.dense): identities on a rerun made
from the shipped study's own runs, and the package reader."""

from __future__ import annotations

import json

import pytest

import mcdem
from mcdem.io.files import to_jsonable
from mcdem.rheology import load_dense, load_study
from mcdem.workflows.campaign.dense import NEW_MODEL, compare_dense, format_dense

SCALE_P, SCALE_PK = 1.1, 2.0


def _times(a, x):
    return None if x is None else a * x


@pytest.fixture(scope="module")
def fake():
    """A 'rerun' that is the shipped amc_cal runs at phi >= 0.8 with p* x 1.1 and p_k* x 2."""
    pts = load_study()["points"]
    new = [
        {
            **p,
            "model": NEW_MODEL,
            "p_star": _times(SCALE_P, p["p_star"]),
            "p_star_err": _times(SCALE_P, p["p_star_err"]),
            "p_k_star": _times(SCALE_PK, p["p_k_star"]),
            "p_k_star_err": _times(SCALE_PK, p["p_k_star_err"]),
            "e_scale": 1.0 - 0.1 * p["poisson_ratio"],  # its own modulus scale per nu
        }
        for p in pts
        if p["model"] == "amc_cal" and p["phi"] >= 0.8
    ]
    return new, pts, compare_dense(new, pts)


def test_states_pair_the_same_run(fake):
    new, pts, doc = fake
    done = [s for s in doc["states"] if s["amc_cal"]["status"] == "done"]
    assert len(doc["states"]) == len([p for p in new if p.get("preparation", "grow") == "grow"])
    assert len(done) > 50
    for s in done:
        assert s["p_ratio_to_amc_cal"] == pytest.approx(SCALE_P, rel=1e-12)
        assert s[NEW_MODEL]["z"] == s["amc_cal"]["z"]
        raw = next(
            p
            for p in pts
            if p["model"] == "hertz"
            and p.get("preparation", "grow") == "grow"
            and (p["phi"], p["shear_rate_star"], p["friction"], p["poisson_ratio"])
            == (s["phi"], s["shear_rate_star"], s["friction"], s["poisson_ratio"])
        )
        assert s["hertz"]["p_star"] == raw["p_star"] and s["hertz"]["z"] == raw["z"]


def test_kinetic_ratio_is_slow_over_fast(fake):
    new, pts, doc = fake
    assert doc["kinetic"]
    for k in doc["kinetic"]:
        if "amc_cal" not in k:
            continue
        # the scale cancels: the same ratio as the shipped model's
        assert k[NEW_MODEL]["ratio"] == pytest.approx(k["amc_cal"]["ratio"], rel=1e-12)
        # and it is the 3e-4 run over the 3e-3 run of that state, from the raw points
        want = {
            p["shear_rate_star"]: p["p_k_star"]
            for p in pts
            if p["model"] == "hertz"
            and p.get("preparation", "grow") == "grow"
            and (p["phi"], p["friction"], p["poisson_ratio"])
            == (k["phi"], k["friction"], k["poisson_ratio"])
        }
        assert k["hertz"]["ratio"] == pytest.approx(want[3e-4] / want[3e-3], rel=1e-12)
    # the shipped study's heating (issue #24): amc_cal at nu 0.5, mu 0.3, phi 0.85 far above
    # Hertz's quasi-static ~0.01-0.02
    k = next(
        k
        for k in doc["kinetic"]
        if (k["phi"], k["friction"], k["poisson_ratio"]) == (0.85, 0.3, 0.5)
    )
    assert k["amc_cal"]["ratio"] > 0.2 and k["hertz"]["ratio"] < 0.05


def test_nu_effect_matches_the_study_findings(fake):
    new, pts, doc = fake
    ne = {(v["model"], v["phi"], v["poisson_ratio"]): v for v in doc["nu_effect"]}
    # the scale cancels in a ratio: the rerun's nu effect is amc_cal's, at every phi and nu
    adv = [k for k in ne if k[0] == "amc_cal"]
    assert {k[2] for k in adv} == {0.4, 0.45, 0.5} and {k[1] for k in adv} >= {0.8, 0.85}
    for k in adv:
        mine = ne[(NEW_MODEL, *k[1:])]
        assert mine["ratio"] == pytest.approx(ne[k]["ratio"], rel=1e-12)
        # ... but divided by its own contact modulus (e_scale 1 - 0.1 nu of the fake)
        nu = k[2]
        want = (1 - 0.1 * nu) / (1 - nu**2) / ((1 - 0.03) / (1 - 0.09))
        assert mine["modulus_ratio"] == pytest.approx(want, rel=1e-12)
    # Hertz beyond its contact modulus: (1 - 0.3^2) / (1 - 0.5^2) divided out
    h = ne[("hertz", 0.85, 0.5)]
    assert h["modulus_ratio"] == pytest.approx(0.91 / 0.75, rel=1e-12)
    assert h["ratio_beyond_modulus"] == pytest.approx(h["ratio"] / h["modulus_ratio"])
    assert h["ratio"] == pytest.approx(h["p_qs"] / h["p_qs_ref"], rel=1e-12)
    # the study's own headline at phi 0.85 (findings of rheology.json) is the same number
    f = load_study()["findings"]["models"]["amc_cal"]["nu_effect"]
    assert ne[("amc_cal", 0.85, 0.5)]["ratio"] == pytest.approx(f["ratio"], rel=1e-9)
    # the document survives JSON (flat rows, no float keys) and formats
    doc = json.loads(json.dumps(doc))
    md = format_dense(
        {
            "model": NEW_MODEL,
            "baselines": ["amc_cal", "hertz"],
            "kinetic_rates": [3e-4, 3e-3],
            "cost": {"done": 1, "stopped": 0, "missing": 0, "n_runs": 1, "worker_seconds": 1.0},
            **doc,
        }
    )
    assert "| hertz | 0.85 | 0.5 |" in md and "| 0.85 | 0.0003 | 0.3 | 0.5 |" in md


def test_load_dense_errors(tmp_path):
    with pytest.raises(mcdem.InputError, match="mcdem analyze dense"):
        load_dense(tmp_path / "none.json")
    f = tmp_path / "other.json"
    f.write_text(json.dumps({"schema": "x"}))
    with pytest.raises(mcdem.InputError, match="unknown schema"):
        load_dense(f)


def test_the_dense_spec_pairs_every_run_with_the_study():
    """Every run of spec ``dense`` has an amc_cal and a Hertz run of the same state and
    protocol in the shipped study."""
    from mcdem.workflows.campaign import load_spec

    runs = load_spec("dense").runs()
    assert len(runs) == 120 and {p.model for p in runs} == {NEW_MODEL}
    study = {
        (p["model"], p["phi"], p["shear_rate_star"], p["friction"], p["poisson_ratio"], p["n"])
        for p in load_study()["points"]
        if p.get("preparation", "grow") == "grow"
    }
    for p in runs:
        assert p.n == 2000 and p.preparation == "grow"
        for m in ("amc_cal", "hertz"):
            assert (m, p.phi, p.shear_rate_star, p.friction, p.poisson, 2000.0) in study


def test_the_shipped_rerun():
    """The package's dense rerun (mcdem.rheology.load_dense): its comparison recomputes from
    its own points and today's study, every finished run pairs with the study, and the
    calibrated closure's kinetic pressure falls with the rate as a quasi-static flow's
    (issue #24's bar: p_k*(3e-4) / p_k*(3e-3) <= 0.05 at mu 0.3, phi >= 0.8)."""
    d = load_dense()
    study = load_study()
    assert d["model"] == NEW_MODEL and d["cost"]["done"] == len(
        [p for p in d["points"] if p["status"] == "done"]
    )
    again = json.loads(json.dumps(to_jsonable(compare_dense(d["points"], study["points"]))))
    for k in ("states", "kinetic", "nu_effect"):
        assert again[k] == d[k], k
    assert all("amc_cal" in s and "hertz" in s for s in d["states"])
    rows = [k for k in d["kinetic"] if k["friction"] == 0.3 and NEW_MODEL in k]
    assert rows
    for k in rows:
        assert k[NEW_MODEL]["ratio"] <= 0.05, k
    # the shipped half-space model does not meet it at nu 0.5 where it was measured (heating)
    assert any(k["amc_cal"]["ratio"] > 0.2 for k in rows if k["poisson_ratio"] == 0.5)
