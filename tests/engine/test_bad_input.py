"""Bad input: one test per case; each asserts the error type AND that the message names the
offending particle index, wall or parameter. Nothing is silently clipped."""

from __future__ import annotations

import re

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
BOX = mcdem.Box(lower=(0, 0, 0), upper=(1, 1, 1))


def sim(**kw):
    return mcdem.Simulation(BOX, mcdem.ContactModel(restitution=0.8), dt=kw.pop("dt", 1e-6), **kw)


X3 = np.array([[0.2, 0.5, 0.5], [0.5, 0.5, 0.5], [0.8, 0.5, 0.5]])


def test_negative_radius():
    with pytest.raises(mcdem.InputError, match=r"particle 1\b.*radius"):
        sim().add_particles(X3, [0.01, -0.01, 0.01], MAT)


def test_zero_radius():
    with pytest.raises(mcdem.InputError, match=r"particle 2\b.*radius"):
        sim().add_particles(X3, [0.01, 0.01, 0.0], MAT)


def test_radius_index_counts_earlier_particles():
    s = sim()
    s.add_particles(X3[:1], [0.01], MAT)
    # array checks name the row of the array passed in (here row 1 of this call)
    with pytest.raises(mcdem.InputError, match=r"particle 1\b.*radius"):
        s.add_particles(X3[1:], [0.01, -1.0], MAT)
    assert s.state.n == 1


@pytest.mark.parametrize("nu", [-0.1, 0.5000001, 0.7])
def test_poisson_ratio_out_of_range(nu):
    with pytest.raises(mcdem.InputError, match=r"poisson_ratio"):
        mcdem.Material(youngs_modulus=1e6, poisson_ratio=nu)


def test_poisson_ratio_bounds_allowed():
    assert mcdem.Material(1e6, 0.0).poisson_ratio == 0.0
    assert mcdem.Material(1e6, 0.5).poisson_ratio == 0.5


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_position(bad):
    x = X3.copy()
    x[2, 1] = bad
    with pytest.raises(mcdem.InputError, match=r"positions.*particle 2\b"):
        sim().add_particles(x, [0.01] * 3, MAT)


def test_wall_added_behind_particle_centre():
    s = sim()
    s.add_particles(X3, [0.01] * 3, MAT)
    # plane x = 0.6, pointing -x: particle 2 (x = 0.8) has its centre behind it
    with pytest.raises(mcdem.InputError, match=r"wall 0.*particle 2\b"):
        s.add_wall(point=(0.6, 0, 0), normal=(-1, 0, 0))
    assert s.n_walls == 0  # nothing half-added


def test_particle_added_behind_wall():
    s = sim()
    s.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    s.add_wall(point=(0, 0, 0.6), normal=(0, 0, -1))
    x = X3.copy()
    x[1, 2] = 0.7
    with pytest.raises(mcdem.InputError, match=r"particle 1\b.*wall 1\b"):
        s.add_particles(x, [0.01] * 3, MAT)
    assert s.state.n == 0


def test_wall_overlap_less_than_radius_is_allowed():
    s = sim()
    s.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    s.add_particles([[0.5, 0.5, 0.005]], [0.01], MAT)  # overlaps by half a radius: allowed
    assert s.state.n == 1


def test_dt_above_stability_estimate():
    s = sim(dt=1.0)
    with pytest.raises(mcdem.InputError, match=r"dt .*stability.*force_dt"):
        s.add_particles(X3, [0.01] * 3, MAT)
    ok = sim(dt=1.0, force_dt=True)
    ok.add_particles(X3, [0.01] * 3, MAT)
    assert ok.state.n == 3
    assert sim().stable_dt([0.01], MAT) < 1.0


@pytest.mark.parametrize(
    "x, r, name",
    [
        (np.zeros((3, 2)), [0.01] * 3, "positions"),
        (np.zeros((3,)), [0.01] * 3, "positions"),
        (X3, [0.01] * 2, "positions"),
        (X3, np.full((3, 1), 0.01), "radii"),
    ],
)
def test_wrong_shapes(x, r, name):
    with pytest.raises(mcdem.InputError, match=rf"{name}.*shape"):
        sim().add_particles(x, r, MAT)


def test_wrong_velocity_shape():
    with pytest.raises(mcdem.InputError, match=r"velocities.*shape"):
        sim().add_particles(X3, [0.01] * 3, MAT, velocities=np.zeros((2, 3)))


@pytest.mark.parametrize("x", [X3.astype(complex), X3.astype(str)])
def test_wrong_dtype_positions(x):
    with pytest.raises(mcdem.InputTypeError, match=r"positions.*dtype"):
        sim().add_particles(x, [0.01] * 3, MAT)


def test_wrong_dtype_radii():
    with pytest.raises(mcdem.InputTypeError, match=r"radii.*dtype"):
        sim().add_particles(X3, np.array(["a", "b", "c"]), MAT)
    assert issubclass(mcdem.InputTypeError, TypeError) and issubclass(
        mcdem.InputTypeError, mcdem.InputError
    )


@pytest.mark.parametrize("e", [0.0, -0.5, 1.0001, float("nan")])
def test_restitution_out_of_range(e):
    with pytest.raises(mcdem.InputError, match=r"restitution"):
        mcdem.ContactModel(restitution=e)


@pytest.mark.parametrize("mu", [-0.1, float("inf"), float("nan")])
def test_negative_or_non_finite_friction(mu):
    with pytest.raises(mcdem.InputError, match=r"friction"):
        mcdem.ContactModel(friction=mu)


def test_unknown_multicontact_mode():
    with pytest.raises(mcdem.InputError, match=r"MultiContact\.mode.*'semi'") as info:
        mcdem.MultiContact(mode="semi")
    assert re.search(r"'explicit'.*'implicit'", str(info.value))  # lists the allowed values


@pytest.mark.parametrize("field", ["scope", "side", "sign", "action"])
def test_unknown_mpr_enum(field):
    with pytest.raises(mcdem.InputError, match=rf"MultiContact\.{field}"):
        mcdem.MultiContact(**{field: "bogus"})


def test_bad_wall_normal():
    with pytest.raises(mcdem.InputError, match=r"wall 0.*normal"):
        sim().add_wall(point=(0, 0, 0), normal=(0, 0, 0))
