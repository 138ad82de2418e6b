"""Large overlaps: a periodic random packing compressed affinely to phi = 0.9 (issue requirement).

Advanced MC (MPR cap) reaches phi = 0.9 with bounded corrections (max w <= MPR r) and finite
forces; standard MC has no solution at large compression and the engine stops with
SimulationError(kind="multicontact") before, never with a non-finite state. The protocol is
the stability map's (mcdem.workflows.tradeoff.stability.compress_periodic: 200 spheres,
nu = 0.5); the full map over nu, dt/t_c and models is ``mcdem tradeoff``
(tests/workflows/tradeoff/test_tradeoff.py)."""

import numpy as np
import pytest

import mcdem
from mcdem.workflows.tradeoff.stability import compress_periodic


@pytest.mark.parametrize(
    "mc, dt",
    [
        (mcdem.MultiContact(mpr=0.1, action="cap"), 0.02),
        (mcdem.MultiContact(mpr=0.1, action="cap", mode="implicit", tolerance=1e-6), 0.1),
    ],
)
def test_advanced_cap_reaches_phi_09_with_bounded_corrections(mc, dt):
    r = compress_periodic(mc, dt)
    assert r["stop_kind"] == "none" and r["phi_reached"] == pytest.approx(0.9)
    assert r["max_mc_ratio"] <= 0.1 * (1 + 1e-12)
    assert np.isfinite(r["max_force"]) and r["max_force"] < 1.0  # E R^2 ~ 0.25: bounded


@pytest.mark.parametrize("mode", ["explicit", "implicit"])
def test_standard_mc_stops_with_multicontact_error_before_phi_09(mode):
    r = compress_periodic(mcdem.MultiContact(mode=mode, tolerance=1e-6), 0.02)
    assert r["stop_kind"] == "multicontact"
    assert 0.6 < r["phi_reached"] < 0.9


def test_too_large_dt_is_caught_never_nan():
    """dt/t_c = 0.3 stops on a guard; a non-finite state the guard missed would raise
    UncaughtNonFinite inside compress_periodic (it checks the state after every step)."""
    for mc in (None, mcdem.MultiContact(), mcdem.MultiContact(mpr=0.1, action="cap")):
        r = compress_periodic(mc, 0.3)
        assert r["stop_kind"] in ("overlap", "multicontact")
