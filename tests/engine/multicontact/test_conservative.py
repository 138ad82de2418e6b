"""The conservative patch closure (``MultiContact(kernel="sphere_patch", conservative=True)``):
its correction is the force-gradient of each sphere's complementary energy and the forces
conjugate to the angles between the contacts act on the spheres, so the force field is the
gradient of the stored energy (``observables()["normal_energy"]`` includes the closure's).

Checked against physics, not stored numbers: F = -dU/dx by central differences on a 3-D
cluster (every particle, every axis), Newton's third law and zero net torque of the three-body
forces, no work over a closed loop of configurations (where the plain closure does 5.8 % of
the loading work), and a sheared box whose energy ledger closes to the integrator's O(dt^2)
in the implicit mode."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.45, density=1000.0)
R = 0.01


def patch(conservative: bool = True, mode: str = "implicit", **kw) -> mcdem.MultiContact:
    return mcdem.MultiContact(
        gamma=1.0, mode=mode, kernel="sphere_patch", conservative=conservative, **kw
    )


def cluster(mc: mcdem.MultiContact):
    """A sphere with five neighbours near the octahedral directions (overlaps 1-3 % of d),
    two of which also touch each other: the centre has 5 contacts, non-planar."""
    rng = np.random.default_rng(3)
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    dirs += 0.1 * rng.normal(size=dirs.shape)
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    x = np.vstack([np.zeros(3), dirs * 2 * R * (1 - rng.uniform(0.01, 0.03, (5, 1)))])
    box = mcdem.Box((-1, -1, -1), (1, 1, 1), (False,) * 3)
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=1.0, multicontact=mc), dt=1e-6)
    sim.add_particles(x, [R] * len(x), MAT)
    return sim, x


def energy_and_forces(sim, x):
    with sim.state.edit() as s:
        s.positions[:] = x
    sim.evaluate_forces()
    return sim.observables()["normal_energy"], np.array(sim.state.forces)


def gradient_error(mc) -> tuple[float, np.ndarray, np.ndarray]:
    sim, x = cluster(mc)
    _, f = energy_and_forces(sim, x)
    h, grad = 1e-8, np.zeros_like(x)
    for p in range(len(x)):
        for a in range(3):
            xp, xm = x.copy(), x.copy()
            xp[p, a] += h
            xm[p, a] -= h
            grad[p, a] = (energy_and_forces(sim, xp)[0] - energy_and_forces(sim, xm)[0]) / (2 * h)
    return float(np.abs(f + grad).max() / np.abs(f).max()), f, x


def test_the_forces_are_the_gradient_of_the_stored_energy():
    assert len(cluster(patch())[0].contacts()["i"]) == 6
    err, f, x = gradient_error(patch(tolerance=1e-13))
    assert err < 1e-6, err  # measured 2.5e-10 (the differences' own error)
    plain, _, _ = gradient_error(patch(conservative=False, tolerance=1e-13))
    assert plain > 0.05  # the closure without its energy: 29 % off
    # the three-body forces obey Newton's third law and exert no net torque
    scale = np.abs(f).max()
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * scale
    assert np.abs(np.cross(x, f).sum(axis=0)).max() < 1e-12 * scale * R


def test_a_closed_loop_of_configurations_does_no_work():
    """The loop of ``test_closure_loop_work`` (compress at 100 deg, turn to 170 deg,
    decompress, turn back): the turning legs now do work (the conjugate forces are not
    central) and cancel the loading legs' difference; the net work converges as the
    quadrature's 1/n^2 (measured 3.5e-5, 8.8e-6 of the loading work at n = 100, 200)."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_closure_loop_work import loop_work

    w1, legs, scale = loop_work(patch(), n=100)
    w2, _, _ = loop_work(patch(), n=200)
    assert abs(legs[1]) > 0.02 * scale  # non-central forces: turning does work
    assert abs(w2) < 2e-5 * scale
    assert 3.0 < w1 / w2 < 5.0  # O(1/n^2): the trapezoid rule, nothing systematic
    plain, _, _ = loop_work(patch(conservative=False), n=100)
    assert abs(plain) > 0.05 * scale


def _ledger(mc, dt_factor: float, restitution: float = 0.7) -> dict:
    sys.path.insert(0, str(Path(__file__).parents[2] / "physics"))
    from test_energy_ledger import ledger_at

    model = mcdem.ContactModel(restitution=restitution, friction=0.3, multicontact=mc)
    b = ledger_at(model, dt_factor)
    return {k: b[k] / b["input"] for k in ("mc_work", "residual", "imbalance")}


def test_the_sheared_ledger_closes_in_the_implicit_mode():
    """216 frictional spheres sheared (the box of ``test_energy_ledger``): the implicit
    conservative closure's own work is the integration error, O(dt^2) like Hertz's (measured
    -9.4e-4 and -3.0e-4 of the input at dt and dt/2; the plain patch closure: -11 % at
    both); the explicit mode lags its sources a step and does O(dt) work (at e = 1: +25 %,
    +12 %, +5.7 % at dt, dt/2, dt/4)."""
    a, b = _ledger(patch(), 1.0), _ledger(patch(), 0.5)
    assert abs(a["mc_work"]) < 2e-3 and abs(b["mc_work"]) < 1e-3
    assert 2.0 < a["mc_work"] / b["mc_work"] < 6.5
    assert abs(_ledger(patch(conservative=False), 1.0)["mc_work"]) > 0.05
    e1, e2 = _ledger(patch(mode="explicit"), 1.0, 1.0), _ledger(patch(mode="explicit"), 0.5, 1.0)
    assert e1["mc_work"] > 0.05 and 1.6 < e1["mc_work"] / e2["mc_work"] < 2.6  # O(dt)


def test_the_stress_carries_the_three_body_forces():
    """The ledger's shear work (integrated from the contact and three-body forces' lever
    arms) equals the integral of -gamma_dot V sigma_yx from the observables' stress."""
    sys.path.insert(0, str(Path(__file__).parents[2] / "physics"))
    from test_energy_ledger import sheared_box, stress_work

    sim = sheared_box(mcdem.ContactModel(restitution=0.7, friction=0.3, multicontact=patch()))
    from_stress = stress_work(sim, 60)
    assert sim.energy_balance()["shear_work"] == pytest.approx(from_stress, rel=1e-9)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(kernel="halfspace"), "sphere_patch"),
        (dict(kernel="sphere_patch", mpr=0.1), "MPR"),
        (dict(kernel="sphere_patch", conservative="yes"), "True or False"),
    ],
)
def test_bad_combinations_are_refused(kw, match):
    kw.setdefault("conservative", True)
    with pytest.raises(mcdem.InputError, match=match):
        mcdem.MultiContact(**kw)


def test_off_by_default_and_out_of_the_records():
    mc = mcdem.MultiContact(kernel="sphere_patch")
    assert mc.conservative is False
    d = mcdem.ContactModel(multicontact=mc).to_dict()["multicontact"]
    assert "conservative" not in d  # records made before the option read the same
    assert mc.onset.value == "geometric" and "onset" not in d
    on = mcdem.ContactModel(multicontact=patch(onset="deformed"))
    assert mcdem.ContactModel.from_dict(on.to_dict()) == on
    with pytest.raises(mcdem.InputError, match="onset"):
        mcdem.MultiContact(onset="early")


def _nve_drift(onset: str, dt_factor: float, time_span: float = 4.0) -> float:
    """(E_end - E_0) / K_0 of an elastic (e = 1, frictionless) dense periodic box, 150 spheres
    at phi 0.85, nu 0.5, the conservative closure in the implicit mode, over ``time_span``."""
    from mcdem.scenes.packing import periodic_packing

    pk = periodic_packing(150, 0.85, seed=3)
    box = mcdem.Box(tuple(pk.lower), tuple(pk.upper), (True,) * 3)
    mat = mcdem.Material(youngs_modulus=1.0, poisson_ratio=0.5, density=1.0)
    model = mcdem.ContactModel(restitution=1.0, multicontact=patch(onset=onset))
    dt = 0.02 * dt_factor
    sim = mcdem.Simulation(box, model, dt=dt, skin=0.25, force_dt=True)
    rng = np.random.default_rng(1)
    sim.add_particles(pk.positions, pk.radii, mat, velocities=rng.normal(0, 0.02, (150, 3)))
    o = sim.observables(volume=box.volume)
    e0, k0 = o["kinetic_energy"] + o["normal_energy"], o["kinetic_energy"]
    sim.run(round(time_span / dt))
    o = sim.observables(volume=box.volume)
    return (o["kinetic_energy"] + o["normal_energy"] - e0) / k0


def test_contacts_that_start_where_the_deformed_surfaces_meet_conserve_energy():
    """With the default onset a contact starts at delta = 0 with its correction already on:
    its force jumps, and the elastic box gains energy at every contact that closes, the same
    at dt and dt/2 (measured +7.0 % of K_0 at both over 6 time units). With
    onset="deformed" it starts at delta + w = 0 at zero force and the energy error is
    velocity Verlet's O(dt^2) (measured 9.6e-5 and 2.4e-5 over 6 time units)."""
    g1, g2 = _nve_drift("geometric", 1.0), _nve_drift("geometric", 0.5)
    assert g1 > 0.02 and abs(g1 / g2 - 1.0) < 0.1  # a jump per event: no dt in it
    d1, d2 = _nve_drift("deformed", 1.0), _nve_drift("deformed", 0.5)
    assert abs(d1) < 1e-3 and 2.5 < d1 / d2 < 6.5  # O(dt^2)
