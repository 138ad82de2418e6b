"""Property-based tests of the input gate (hypothesis): random shapes, dtypes, NaN/inf,
negative, zero and huge values for particles, walls, materials, boxes, models and the time
step give an InputError — or a run whose state stays finite — never another exception, a
crash or a silent NaN."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import mcdem

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, -0.0, 1e-3, 0.01, 0.5]),
)
DTYPES = st.sampled_from(
    [np.float64, np.float32, np.int64, np.int32, np.bool_, np.complex128, np.uint8, object]
)


def _array(shape_st, dtype_st=DTYPES):
    def build(shape, dtype):
        if dtype is object:
            return st.just(np.full(shape, "x", dtype=object))
        if dtype is np.complex128:
            return hnp.arrays(np.complex128, shape, elements=st.complex_numbers(max_magnitude=1.0))
        if dtype is np.bool_:
            return hnp.arrays(np.bool_, shape)
        if np.issubdtype(dtype, np.integer):
            return hnp.arrays(dtype, shape, elements=st.integers(0, 3))
        return hnp.arrays(
            dtype,
            shape,
            elements=st.floats(-2.0, 2.0, width=32) | WILD.map(lambda v: _cast(v, dtype)),
        )

    return st.tuples(shape_st, dtype_st).flatmap(lambda a: build(*a))


def _cast(v, dtype):
    with np.errstate(over="ignore"):  # 1e300 as float32 is inf: another bad value
        return float(np.asarray(v, dtype=dtype))


def _outcome(fn):
    """Run ``fn``; an InputError is an allowed outcome, anything else but success is a bug."""
    try:
        fn()
    except mcdem.InputError:
        return "rejected"
    return "accepted"


def _box_sim(dt=1e-5):
    return mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)),
        mcdem.ContactModel(restitution=0.8),
        dt=dt,
        force_dt=True,
    )


def _assert_finite(sim):
    for name, a in sim.state.snapshot().items():
        assert np.all(np.isfinite(np.asarray(a, float))), name


SHAPES = st.one_of(
    st.just((4, 3)),
    st.just((4,)),
    st.just((3, 4)),
    st.just((0, 3)),
    st.just((4, 3, 1)),
    st.tuples(st.integers(0, 5), st.integers(0, 4)),
)


@SETTINGS
@given(
    positions=_array(SHAPES),
    radii=_array(st.one_of(st.just((4,)), st.just((3,)), st.just((4, 1)))),
    velocities=st.none() | _array(SHAPES),
)
def test_add_particles(positions, radii, velocities):
    sim = _box_sim()

    def add():
        sim.add_particles(positions, radii, MAT, velocities=velocities)

    if _outcome(add) == "accepted":
        assert sim.state.n == np.asarray(radii).shape[0]
        try:
            sim.run(3)
        except mcdem.SimulationError:  # e.g. huge overlaps of random positions: a diagnosis
            return
        _assert_finite(sim)


@SETTINGS
@given(
    point=_array(st.sampled_from([(3,), (2,), (3, 1)])),
    normal=_array(st.sampled_from([(3,), (4,)])),
    velocity=_array(st.just((3,))),
)
def test_add_wall(point, normal, velocity):
    sim = _box_sim()
    if _outcome(lambda: sim.add_wall(point, normal, velocity)) == "accepted":
        n = np.asarray(sim._core.wall_normal(0))
        assert np.isfinite(n).all() and math.isclose(float(n @ n), 1.0, rel_tol=1e-12)


@SETTINGS
@given(e=WILD, nu=WILD, rho=WILD)
def test_material(e, nu, rho):
    if _outcome(lambda: mcdem.Material(e, nu, rho)) == "accepted":
        m = mcdem.Material(e, nu, rho)
        assert m.youngs_modulus > 0 and 0 <= m.poisson_ratio <= 0.5 and math.isfinite(m.density)


@SETTINGS
@given(
    lo=st.lists(WILD, min_size=3, max_size=3),
    hi=st.lists(WILD, min_size=3, max_size=3),
    rate=WILD,
    per=st.lists(st.booleans(), min_size=3, max_size=3),
)
def test_box(lo, hi, rate, per):
    if _outcome(lambda: mcdem.Box(lo, hi, per, shear_rate=rate)) == "accepted":
        b = mcdem.Box(lo, hi, per, shear_rate=rate)
        assert (
            np.all(np.isfinite(b.lengths)) and np.all(b.lengths > 0) and math.isfinite(b.shear_rate)
        )


@SETTINGS
@given(e=WILD, mu=WILD, gamma=WILD, mpr=st.none() | WILD, tol=WILD, kr=st.integers(-2, 4))
def test_models(e, mu, gamma, mpr, tol, kr):
    def build():
        mc = mcdem.MultiContact(gamma=gamma, mpr=mpr, tolerance=tol, kernel_refresh=kr)
        return mcdem.ContactModel(restitution=e, friction=mu, multicontact=mc)

    if _outcome(build) == "accepted":
        m = build()
        assert 0 < m.restitution <= 1 and math.isfinite(m.friction) and m.friction >= 0


@SETTINGS
@given(dt=WILD)
def test_time_step(dt):
    def build():
        sim = _box_sim(dt)
        sim.add_particles(
            [[0, 0, 0], [0.021, 0, 0]], [0.01, 0.01], MAT, velocities=[[0.1, 0, 0], [-0.1, 0, 0]]
        )
        return sim

    if _outcome(build) == "accepted":
        sim = build()
        try:
            sim.run(50)
        except mcdem.SimulationError:
            return
        _assert_finite(sim)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1.0, 0.0])
def test_dt_gate_names_the_value(bad):
    with pytest.raises(mcdem.InputError, match="dt"):
        _box_sim(bad)


@pytest.mark.parametrize("scale", [1e300, 1e-300, 1e-160, 1.0])
def test_add_wall_normal_of_any_finite_length_is_unit(scale):
    """Found by hypothesis: |n|^2 of (0, 0, 1e300) overflowed and a zero normal was stored."""
    sim = _box_sim()
    sim.add_wall((0.0, 0.0, 0.0), (0.0, 0.3 * scale, scale), (0.0, 0.0, 0.0))
    n = np.asarray(sim._core.wall_normal(0))
    assert np.isfinite(n).all() and math.isclose(float(n @ n), 1.0, rel_tol=1e-12)
