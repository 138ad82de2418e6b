"""Property-based tests of the input gate (hypothesis): random shapes, dtypes, NaN/inf,
negative, zero and huge values for particles, walls, materials, boxes, models and the time
step give an InputError — or a run whose state stays finite — never another exception, a
crash or a silent NaN.

The acceptance side (``test_valid_particles_are_accepted_and_run``,
``test_stable_time_step_is_accepted_and_runs``): valid input — finite float64 positions inside
the box, positive radii, the right shapes, a valid material, a time step within
``Simulation.stable_dt`` — must be accepted, stored exactly and run; without it a gate that
rejects everything would pass the tests above. Under ``CI`` the examples are derandomized
(the ``ci`` profile of tests/conftest.py)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import mcdem
from mcdem.engine.materials import effective_modulus
from mcdem.engine.timestep import hertz_collision_time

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


# -- valid input: must be accepted ----------------------------------------------------
H = 0.25  # cell of the 8^3 grid over the box (-1, 1)^3: one particle per cell, no overlaps
JIT, R_MAX = 0.05, 0.07  # |jitter| per axis, radius: gaps >= H - 2 JIT - 2 R_MAX = 0.01 > 0
FINITE = {"allow_nan": False, "allow_infinity": False, "width": 64}
MATERIALS = st.builds(
    mcdem.Material,
    youngs_modulus=st.floats(1e3, 1e11, **FINITE),
    poisson_ratio=st.floats(0.0, 0.5, **FINITE),
    density=st.floats(10.0, 2e4, **FINITE),
)
LAYOUTS = st.sampled_from(["C", "F", "strided", "list"])


def _layout(a: np.ndarray, how: str):
    """The same float64 values as a C array, a Fortran array, a strided view or a list."""
    if how == "F":
        return np.asfortranarray(a)
    if how == "strided":
        big = np.zeros((a.shape[0], 2 * a.shape[1]) if a.ndim == 2 else (2 * a.shape[0],))
        view = big[:, ::2] if a.ndim == 2 else big[::2]
        view[...] = a
        return view
    return a.tolist() if how == "list" else np.ascontiguousarray(a)


@st.composite
def valid_particles(draw):
    n = draw(st.integers(1, 12))
    cells = draw(st.lists(st.integers(0, 8**3 - 1), min_size=n, max_size=n, unique=True))
    ijk = np.array([(c // 64, (c // 8) % 8, c % 8) for c in cells], float)
    vec = hnp.arrays(np.float64, (n, 3), elements=st.floats(-JIT, JIT, **FINITE))
    x = -1.0 + (ijk + 0.5) * H + draw(vec)
    r = draw(hnp.arrays(np.float64, (n,), elements=st.floats(1e-4, R_MAX, **FINITE)))
    speed = hnp.arrays(np.float64, (n, 3), elements=st.floats(-1.0, 1.0, **FINITE))
    spin = hnp.arrays(np.float64, (n, 3), elements=st.floats(-100.0, 100.0, **FINITE))
    v = draw(st.none() | speed)
    w = draw(st.none() | spin)
    return x, r, v, w, draw(MATERIALS), draw(LAYOUTS)


@SETTINGS
@given(valid_particles())
def test_valid_particles_are_accepted_and_run(case):
    """Separated spheres inside the box: accepted, stored bit for bit, and one step moves
    them by v dt exactly as a free flight (no contact, no gravity, zero force)."""
    x, r, v, w, mat, how = case
    sim = _box_sim()
    args = [_layout(a, how) if a is not None else None for a in (x, r, v, w)]
    sim.add_particles(args[0], args[1], mat, velocities=args[2], angular_velocities=args[3])
    n = r.shape[0]
    s = sim.state
    assert s.n == n
    assert np.array_equal(s.positions, x) and np.array_equal(s.radii, r)
    v0 = np.zeros((n, 3)) if v is None else v
    w0 = np.zeros((n, 3)) if w is None else w
    assert np.array_equal(s.velocities, v0) and np.array_equal(s.angular_velocities, w0)
    assert np.allclose(s.masses, mat.density * 4 / 3 * np.pi * r**3, rtol=1e-14, atol=0)
    sim.run(1)
    assert sim.step == 1 and sim.observables()["n_contacts"] == 0
    assert np.array_equal(s.forces, np.zeros((n, 3)))
    assert np.allclose(s.positions, x + v0 * sim.dt, rtol=0, atol=1e-15)
    assert np.array_equal(s.velocities, v0) and np.array_equal(s.angular_velocities, w0)


@settings(SETTINGS, max_examples=30)
@given(
    frac=st.floats(0.05, 1.0, **FINITE),
    mat=MATERIALS,
    overlap=st.floats(1e-3, 0.05, **FINITE),
)
def test_stable_time_step_is_accepted_and_runs(frac, mat, overlap):
    """Any dt up to ``Simulation.stable_dt`` passes the dt gate (no ``force_dt``) and runs
    a whole head-on collision of two touching spheres without a diagnosis: momentum is
    conserved and the spheres part again. The impact speed is the one of an elastic Hertz
    collision whose largest overlap is ``overlap`` r (a valid scene: within the overlap
    guard). dt >= 0.05 stable_dt keeps the runs short (smaller dt: more of the same steps)."""
    r = np.array([0.01, 0.01])
    probe = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)), mcdem.ContactModel(restitution=0.8), dt=1.0
    )
    dt = frac * probe.stable_dt(r, mat)
    sim = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)), mcdem.ContactModel(restitution=0.8), dt=dt
    )
    # (8/15) E* sqrt(R*) delta^(5/2) = m* v^2 / 2 with R* = r/2, m* = m/2, v = 2 speed
    m_eff = 0.5 * mat.density * 4 / 3 * np.pi * r[0] ** 3
    e_eff = effective_modulus(mat, mat)
    v_rel = math.sqrt(16 / 15 * e_eff * math.sqrt(r[0] / 2) * (overlap * r[0]) ** 2.5 / m_eff)
    speed = v_rel / 2
    v = [[speed, 0, 0], [-speed, 0, 0]]
    sim.add_particles([[-0.01, 0, 0], [0.01, 0, 0]], r, mat, velocities=v)
    assert sim.dt == dt
    t_c = hertz_collision_time(0.01, mat, v_rel)
    sim.run(int(math.ceil(3 * t_c / dt)))  # 3 collision times: contact, then apart
    _assert_finite(sim)
    u = sim.state.velocities
    assert abs(u[0, 0] + u[1, 0]) <= 1e-12 * speed  # equal masses: momentum stays 0
    assert u[0, 0] < 0 < u[1, 0] and sim.observables()["n_contacts"] == 0  # parted


def test_ci_examples_are_derandomized():
    """Under CI (CI=true) the ``ci`` profile of tests/conftest.py is loaded before this
    module builds SETTINGS: every CI run draws the same examples, with no example database."""
    if not os.environ.get("CI"):
        pytest.skip("CI is not set")
    assert SETTINGS.derandomize and SETTINGS.database is None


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
