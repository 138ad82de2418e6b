"""Why a multi-contact closure does work of its own (``energy_balance()["mc_work"]``): its
normal force depends on where the particle's other contacts are, and no force is conjugate to
that dependence, so the force field is not a gradient.

Quasi-static loop (forces evaluated at prescribed positions, implicit mode: no lag): a sphere
held at the origin between two equal spheres at distance d along directions +-theta/2; the
loop compresses at theta_1 = 100 deg, turns to theta_2 = 170 deg, decompresses, turns back.
The forces are central, so the turning legs do no work (asserted); the work of the loop is
then -2 \\oint F(delta, theta) d delta, zero only if F does not depend on theta. Measured
(nu 0.45, delta/R 0.02-0.12): Hertz 1.5e-15 of the loading work (quadrature), the half-space
closure +3.6 % (it does net work on the spheres), the patch closure -5.8 % (it takes work
out): the sign the sheared box shows (``test_energy_ledger``) comes from how the kernel
changes with the angle between contacts."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.45, density=1000.0)
R = 0.01


def place(sim, dist: float, theta: float):
    h = 0.5 * theta
    x = np.array(
        [
            [0, 0, 0],
            [dist * np.cos(h), dist * np.sin(h), 0],
            [dist * np.cos(h), -dist * np.sin(h), 0],
        ]
    )
    with sim.state.edit() as s:
        s.positions[:] = x
    sim.evaluate_forces()
    return x, np.array(sim.state.forces)


def loop_work(mc, n: int = 200) -> tuple[float, list[float], float]:
    """(work of the loop, work of each leg, the loading leg's work scale F_max Delta d)."""
    box = mcdem.Box((-1, -1, -1), (1, 1, 1), (False,) * 3)
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=1.0, multicontact=mc), dt=1e-6)
    sim.add_particles([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], [R] * 3, MAT)
    d1, d2 = 2 * R * (1 - 0.01), 2 * R * (1 - 0.06)
    t1, t2 = np.radians(100), np.radians(170)
    s = np.linspace(0, 1, n)
    legs = [
        [(d1 + (d2 - d1) * u, t1) for u in s],
        [(d2, t1 + (t2 - t1) * u) for u in s],
        [(d2 + (d1 - d2) * u, t2) for u in s],
        [(d1, t2 + (t1 - t2) * u) for u in s],
    ]
    works = []
    for leg in legs:
        prev, w = place(sim, *leg[0]), 0.0
        for pt in leg[1:]:
            cur = place(sim, *pt)
            w += 0.5 * float(np.sum((prev[1] + cur[1]) * (cur[0] - prev[0])))
            prev = cur
        works.append(w)
    f_max = float(np.linalg.norm(place(sim, d2, t1)[1][1]))
    return sum(works), works, f_max * (d1 - d2)


def test_hertz_loop_does_no_work():
    w, legs, scale = loop_work(None)
    assert abs(w) <= 1e-12 * scale
    assert legs[0] < 0 < legs[2]  # it stores on loading and gives it all back


@pytest.mark.parametrize(
    "kernel, sign", [("halfspace", +1), ("sphere_patch", -1)], ids=["halfspace", "patch"]
)
def test_multicontact_loop_does_work(kernel, sign):
    mc = mcdem.MultiContact(gamma=1.0, mode="implicit", kernel=kernel)
    w, legs, scale = loop_work(mc)
    for turn in (legs[1], legs[3]):
        assert abs(turn) <= 1e-5 * scale  # central forces: turning does no work
    assert sign * w >= 0.02 * scale, (w / scale, legs)
