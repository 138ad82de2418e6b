"""Large overlaps: a periodic random packing compressed affinely to phi = 0.9 (issue requirement).

Advanced MC (MPR cap) reaches phi = 0.9 with bounded corrections (max w <= MPR r) and finite
forces; standard MC has no solution at large compression and the engine stops with
SimulationError(kind="multicontact") before, never with a non-finite state. The full map over
dt/t_c and modes is benchmarks/mc_tradeoff.py --stability (README_mc.md)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import mcdem

_spec = importlib.util.spec_from_file_location(
    "mc_tradeoff", Path(__file__).resolve().parents[2] / "benchmarks" / "mc_tradeoff.py")
B = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(B)


@pytest.mark.parametrize("mc, dt", [(mcdem.MultiContact(mpr=0.1, action="cap"), 0.02),
                                    (mcdem.MultiContact(mpr=0.1, action="cap", mode="implicit",
                                                        tolerance=1e-6), 0.1)])
def test_advanced_cap_reaches_phi_09_with_bounded_corrections(mc, dt):
    r = B.compress(mc, dt)
    assert r["outcome"] == "ok" and r["phi_reached"] == pytest.approx(0.9)
    assert r["max_mc_ratio"] <= 0.1 * (1 + 1e-12)
    assert np.isfinite(r["max_force"]) and r["max_force"] < 1.0   # E R^2 ~ 0.25: bounded


@pytest.mark.parametrize("mode", ["explicit", "implicit"])
def test_standard_mc_stops_with_multicontact_error_before_phi_09(mode):
    r = B.compress(mcdem.MultiContact(mode=mode, tolerance=1e-6), 0.02)
    assert r["outcome"] == "multicontact"
    assert 0.6 < r["phi_reached"] < 0.9


def test_too_large_dt_is_caught_never_nan():
    for mc in (None, mcdem.MultiContact(), mcdem.MultiContact(mpr=0.1, action="cap")):
        r = B.compress(mc, 0.3)
        assert r["outcome"] in ("overlap", "multicontact", "nan") and r["outcome"] != "nan"
