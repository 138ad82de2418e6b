"""The design of the referee additions (issue #25, ``shear_referee.toml``) against the study it
extends: what its header promises is what its runs are."""

from __future__ import annotations

import collections

from mcdem.workflows.campaign import load_spec

QS = 1e-3  # the quasi-static rates the fits rest on: gamma_dot* <= QS


def _state(p, *fields):
    return tuple(getattr(p, f) for f in fields)


def test_the_referee_spec_extends_the_study_on_its_protocol():
    study, dense, ref = (load_spec(n).runs() for n in ("paper", "dense", "referee"))
    have = {p.key() for p in study + dense}
    assert not have & {p.key() for p in ref}  # only new runs
    proto = ("restitution", "pre_strain", "window_strain", "max_transient_strain")
    proto += ("sample_strain", "samples_per_strain", "steady_rtol", "dt_fraction")
    assert {_state(p, *proto) for p in ref} == {_state(p, *proto) for p in study}
    every = study + dense + ref

    # six friction values at nu 0.3 and 0.5 for the three models at every phi of the study
    mus = collections.defaultdict(set)
    for p in every:
        if p.n == 2000 and p.preparation == "grow" and p.seed == 0:
            mus[(p.model, p.phi, p.poisson)].add(p.friction)
    for model in ("hertz", "mc", "mc_patch_cal"):
        for phi in (0.625, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90):
            for nu in (0.3, 0.5):
                assert mus[(model, phi, nu)] == {0.0, 0.1, 0.2, 0.3, 0.5, 1.0}, (model, phi, nu)

    # the calibrated set-up at every state of the study's half-space advanced model
    cal = {
        _state(p, "phi", "shear_rate_star", "friction", "poisson", "preparation")
        for p in every
        if p.model == "mc_patch_cal" and p.seed == 0
    }
    for p in study:
        if p.model == "amc_cal" and p.preparation == "grow":
            assert _state(p, "phi", "shear_rate_star", "friction", "poisson", "preparation") in cal

    # three packings at every quasi-static state of Hertz and mc_patch_cal at nu 0.3 / 0.5
    seeds = collections.defaultdict(set)
    for p in every:
        if p.n == 2000 and p.preparation == "grow":
            seeds[_state(p, "model", "phi", "shear_rate_star", "friction", "poisson")].add(p.seed)
    qs = [
        k for k in seeds if k[0] in ("hertz", "mc_patch_cal") and k[2] <= QS and k[4] in (0.3, 0.5)
    ]
    assert len(qs) > 100 and all(seeds[k] == {0, 1, 2} for k in qs)
    for phi in (0.65, 0.75, 0.85, 0.90):  # and of the half-space MC at the four phi
        mc = [
            k
            for k in seeds
            if k[0] == "mc"
            and k[1] == phi
            and k[2] <= QS
            and k[4] in (0.3, 0.5)
            and k[3] in (0.0, 0.3, 1.0)
        ]
        assert mc and all(seeds[k] == {0, 1, 2} for k in mc)

    # the paper's size: 24 runs, Hertz and the calibrated set-up, each with its N = 2,000 twin
    big = [p for p in ref if p.n == 20000]
    assert len(big) == 24 and {p.model for p in big} == {"hertz", "mc_patch_cal"}
    small = {
        _state(p, "model", "phi", "shear_rate_star", "friction", "poisson")
        for p in every
        if p.n == 2000 and p.seed == 0 and p.preparation == "grow"
    }
    assert all(
        _state(p, "model", "phi", "shear_rate_star", "friction", "poisson") in small for p in big
    )
    # the transient check and the second protocol at high friction
    assert sum(p.max_sample_strain > p.sample_strain for p in ref) == 24
    comp = [p for p in ref if p.preparation == "compress"]
    assert {p.friction for p in comp} == {0.5, 1.0} and {p.seed for p in comp} == {0, 1, 2}
