"""Cross-check of the dense simple-shear protocol (:mod:`mcdem.scenes.shear`) against LAMMPS
at two stored state points.

Two tests share one comparison (:func:`compare`: p*, tau*, mu_eff and Z), each run at both
points:

* ``test_steady_shear_matches_stored_lammps_run`` (default suite, no LAMMPS needed): mcdem
  runs now on the stored packing (``data/*_packing.npz``) and is compared with the stored
  LAMMPS series of the same system (``data/*_reference.json``: the full input script and every
  input number, the thermo series, and the provenance: UTC date, LAMMPS version and build
  (``lmp -h``), wheel, MPI ranks, the script and its arguments, the mcdem commit). The stored
  inputs must equal what the current protocol would pass to LAMMPS, so a change of the time
  step, sample spacing or damping mapping fails here and asks for new regression data.
* ``test_steady_shear_matches_live_lammps`` (``@pytest.mark.lammps``): both codes run now;
  skipped unless LAMMPS is available, either as ``import lammps`` in this interpreter or as a
  venv python holding the PyPI wheel at ``$MCDEM_LAMMPS_PYTHON`` (``python3 -m venv ../lmp &&
  ../lmp/bin/pip install "lammps[mpi]"``, see ``benchmarks/README.md``). With
  ``MCDEM_UPDATE_LAMMPS_REFERENCE=1`` it rewrites the stored data from its LAMMPS run and
  measures the allowances (below) on them.

State points (Hertz + Mindlin, mu = 0.3, nu = 0.3, e = 0.7, reduced units d = rho = E = 1, the
protocol's cached packing written with :func:`mcdem.io.write_lammps_data`; sampled over
strain 2-5 after 1 of pre-shear and 1 of transient, 100 samples per strain):

* ``dense_inertial``: N = 1000, phi = 0.65, gamma_dot* = 1e-2 (near jamming: p depends on the
  rate and the damping, not on E alone).
* ``quasi_static``: N = 500, phi = 0.70, gamma_dot* = 1e-3 (I = 0.013), where p* is
  proportional to E and nearly rate-independent: mcdem at gamma_dot* = 3e-4 gives p* =
  5.517(51)e-3 against 5.617(35)e-3 (-1.8 %, 1.6 sigma; start-up window -0.10 %), and the engine
  with 1.03 E gives 1.0300 p over the start-up window. N = 500 and 1e-3 fit the budgets: mcdem
  40-100 s for the 5 strain (47,880 steps) on 2 loaded cores, LAMMPS ~100 s (the live run of
  both, concurrently, with the spread runs: ~100 s); 1e-4 would need 478,800 steps, 7-16 min
  per code.

mcdem runs :func:`mcdem.scenes.shear.run_shear` (Lees–Edwards); LAMMPS runs
``benchmarks/lammps_shear.py`` (triclinic ``fix deform xy erate G remap v``, ``fix
nve/sphere``, ``pair_style granular``) on the same packing, time step, skin, initial velocity
profile and sample spacing, concurrently.

Two windows, one rule. Both codes start from the same state and follow the same trajectory
for a while: over the start-up window 0 < strain <= 0.2 their difference Delta_w is the model
difference itself, not noise (moving the start positions by 1e-4 d changes the window means by
s_w = 2e-5 relative in p; the codes differ by 2.8e-4 at the quasi-static point). Later the
trajectories decorrelate and the steady means differ by noise. The allowance of a quantity is
the model difference measured on the stored data, a = |Delta_w| + 3 s_w (p, tau relative;
mu_eff, Z absolute; rounded up to two digits; ``allowance_measured`` in the reference), and
the checks are

* start-up window: |Delta_w| <= a;
* steady state: |Delta| <= 3 sigma_c + a, sigma_c the combined blocking error.

Damping: mcdem's normal damping is F_d = -zeta sqrt(m* S_n) v_n, S_n = 2 E* a the tangent
stiffness, zeta solved so a head-on Hertz collision returns e exactly (0.2060 for e = 0.7).
LAMMPS ``damping tsuji`` is F_d = -alpha(e_L) sqrt(m* F_n/delta) v_n with F_n/delta =
(4/3) E* a and Tsuji's polynomial fit alpha(e_L): the *same functional form*, with
alpha = zeta sqrt(3/2). Tsuji's fit is not accurate enough to pass e = 0.7 directly
(alpha(0.7) = 0.178, which gives e = 0.778 in an exact integration of the collision), so we
pass the e_L that inverts the fit at alpha = zeta sqrt(3/2) (e_L = 0.601): the normal damping
is then identical in both codes, not approximately. Tangential damping: mcdem uses
c_t = zeta sqrt(m* k_t), k_t = 8 G* a; LAMMPS x_t * alpha sqrt(m* (4/3) E* a); equal for
x_t = sqrt(4 G*/E*) = sqrt(2 (1 - nu)/(2 - nu)) (0.9075 at nu = 0.3). Remaining model
differences: none known in the force law (both cap |F_t| at mu |F_n| with the total normal
force and rescale the spring on sliding); mcdem rotates the history into the tangent plane
keeping its length, as LAMMPS does. Measured nevertheless: at the dense point the start-up
window differs by +0.55 % in p and +1.4 % in tau (s_w 5e-5), at the quasi-static point by
+0.028 % and +0.13 %: a small difference that grows where damping and collisions matter.

Measured (LAMMPS 22 Jul 2025 - Update 4 PyPI wheel, 1 MPI rank; the stored data, see each
reference's ``comparison_when_stored``):

==============  ===========================  ===========================  =============
point           steady mcdem vs LAMMPS       Delta / sigma_c, tolerance   start-up (a)
==============  ===========================  ===========================  =============
dense p*        3.2857(26)e-3 vs 3.2219(30)  +2.0 %, 1.6, 4.3 %           +0.55 % (0.57)
dense tau*      1.3235(16)e-3 vs 1.3225(16)  +0.1 %, 0.0, 6.6 %           +1.45 % (1.5)
dense mu_eff    0.4028(31) vs 0.4105(35)     -0.0077, -1.6, 0.020         +0.0061 (0.0062)
dense Z         5.793(11) vs 5.786(7)        +0.007, 0.5, 0.045           -0.0019 (0.0051)
qs p*           5.6169(35)e-3 vs 5.5458(37)  +1.3 %, 1.4, 2.8 %           +0.028 % (0.036)
qs tau*         1.9802(33)e-3 vs 1.9533(29)  +1.4 %, 0.6, 6.9 %           +0.13 % (0.16)
qs mu_eff       0.3525(55) vs 0.3522(46)     +0.0003, 0.0, 0.022          +0.0005 (0.0006)
qs Z            6.895(11) vs 6.911(8)        -0.016, -1.3, 0.043          -0.0014 (0.0041)
==============  ===========================  ===========================  =============

(Before this rule the tolerances were 3 sigma_c + 3 % / 3 % / 0.02 / 0.05 at one point: p
6.6 %, and the engine with 1.03 E passed with p -0.6 %.) The stored dense-point series was
regenerated for its provenance: LAMMPS reproduces a given packing bit for bit, but the
packing generator's output has moved by up to 4.5e-12 d since the first data (#14), so the
steady means moved within their errors; the start-up window did not.

Sensitivity (the mutations that passed the old check): LAMMPS with the naive e_L = 0.7,
x_t = 1 at the dense point differs from mcdem in the start-up window by +0.79 % in p (a =
0.57 %), +2.2 % in tau (1.5 %), +0.0092 in mu_eff (0.0062), +0.0102 in Z (0.0051), and in the
steady p by +5.0 % (tolerance 4.2 %): the damping mapping is seen. The engine with 1.03 E
(particle modulus only; same dt, inputs and packing) fails at both points: start-up p +3.0 %
(a = 0.036 %) and tau +3.1 % (0.16 %) at the quasi-static point, where the steady p also fails
(+2.9 %, tolerance 2.5 %); start-up p +3.3 % (0.57 %) at the dense point, whose steady p moves
by only +0.8 %. With 0.97 E: start-up p -3.0 % / -2.2 %, steady qs p -3.7 % (tolerance 3.2 %).
The start-up check resolves E to better than 0.1 %; the steady check (sigma_c = 0.9 % at
N = 500 over 3 strain) only to ~3 %.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import mcdem
from mcdem.analysis.stats import block_mean, ratio_mean
from mcdem.io import write_lammps_data
from mcdem.scenes.shear import (
    ShearParams,
    build_simulation,
    load_packing,
    make_model,
    run_shear,
    sample_observables,
    shear_timestep,
)
from mcdem.scenes.shear.preparation import packing_path

ROOT = Path(__file__).resolve().parents[3]
SCRIPT = ROOT / "benchmarks" / "lammps_shear.py"
DATA = Path(__file__).resolve().parent / "data"

#: the start-up window (0, STARTUP_STRAIN] where both codes follow the same trajectory
STARTUP_STRAIN = 0.2
#: start-state perturbations that measure the start-up window's spread s_w (seeds, size / d)
SPREAD_SEEDS = (11, 12, 13, 14)
SPREAD_SIZE = 1e-4
#: relative quantities (the others are absolute: mu_eff, Z)
RELATIVE = ("p", "tau")
QUANTITIES = ("p", "tau", "mu_eff", "Z")


def lammps_python() -> str | None:
    """A python that can run ``benchmarks/lammps_shear.py`` with LAMMPS, or None."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
    from lammps_granular import find_lammps_python

    return find_lammps_python(include_current=True)


def tsuji_alpha(e: float) -> float:
    """LAMMPS' ``damping tsuji`` coefficient alpha(e) (Tsuji et al. 1992 polynomial fit)."""
    return (
        1.2728
        - 4.2783 * e
        + 11.087 * e**2
        - 22.348 * e**3
        + 27.467 * e**4
        - 18.022 * e**5
        + 4.8218 * e**6
    )


def tsuji_e_for(alpha: float) -> float:
    """The e_L with tsuji_alpha(e_L) = alpha (bisection; alpha(e) decreases on (0, 1))."""
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if tsuji_alpha(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_tsuji_mapping_reproduces_mcdem_damping():
    zeta = make_model(ShearParams(phi=0.65, shear_rate_star=1e-2)).damping_ratio()
    e_l = tsuji_e_for(zeta * math.sqrt(1.5))
    assert tsuji_alpha(e_l) == pytest.approx(zeta * math.sqrt(1.5), rel=1e-12)
    assert 0.55 < e_l < 0.65  # Tsuji's fit is off: alpha(0.7) would be e = 0.78


PARAMS = ShearParams(
    phi=0.65,
    shear_rate_star=1e-2,
    model="hertz",
    friction=0.3,
    poisson=0.3,
    restitution=0.7,
    n=1000,
    seed=0,
    pre_strain=1.0,
    window_strain=0.5,
    max_transient_strain=1.0,
    sample_strain=3.0,
    samples_per_strain=100,
)
QS_PARAMS = dataclasses.replace(PARAMS, phi=0.70, shear_rate_star=1e-3, n=500)


@dataclass(frozen=True)
class StatePoint:
    """One stored LAMMPS state point.

    ``allowance``: the model-difference allowance a of each quantity (p, tau relative;
    mu_eff, Z absolute), by the module's rule a = |Delta_w| + 3 s_w from the stored data
    (``allowance_measured`` in the reference), rounded up to two significant digits."""

    name: str
    params: ShearParams
    reference: Path
    packing: Path
    allowance: dict


DENSE = StatePoint(
    "dense_inertial",
    PARAMS,
    DATA / "lammps_shear_reference.json",
    DATA / "lammps_shear_packing.npz",
    {"p": 5.7e-3, "tau": 1.5e-2, "mu_eff": 6.2e-3, "Z": 5.1e-3},
)
QUASI_STATIC = StatePoint(
    "quasi_static",
    QS_PARAMS,
    DATA / "lammps_shear_qs_reference.json",
    DATA / "lammps_shear_qs_packing.npz",
    {"p": 3.6e-4, "tau": 1.6e-3, "mu_eff": 5.7e-4, "Z": 4.1e-3},
)
POINTS = (DENSE, QUASI_STATIC)
# the old names (one state point)
REFERENCE, PACKING = DENSE.reference, DENSE.packing


def lammps_inputs(p: ShearParams, length: float) -> dict:
    """The numbers passed to ``benchmarks/lammps_shear.py`` for the run of ``p`` (same time
    step, skin, sample spacing as :func:`run_shear`; damping mapped, module docstring)."""
    g, nu = p.shear_rate_star, p.poisson
    dt = shear_timestep(p)
    every = max(1, round(1.0 / (p.samples_per_strain * g * dt)))  # run_shear's spacing
    total = p.pre_strain + p.max_transient_strain + p.sample_strain
    zeta = make_model(p).damping_ratio()
    return {
        "length": length,
        "shear-rate": g,
        "dt": dt,
        "skin": 0.1,
        "steps": every * math.ceil(total / (g * dt * every) + 1),
        "every": every,
        "youngs": 1.0,
        "poisson": nu,
        "friction": p.friction,
        "tsuji-e": tsuji_e_for(zeta * math.sqrt(1.5)),
        "tangential-damping": math.sqrt(2 * (1 - nu) / (2 - nu)),
    }


def packing_sha(x, r) -> str:
    return hashlib.sha256(
        np.ascontiguousarray(x, "<f8").tobytes() + np.ascontiguousarray(r, "<f8").tobytes()
    ).hexdigest()


def lammps_summary(series: dict, start: float, end: float) -> dict:
    """Block means (value, error) of the LAMMPS series over mcdem's sampling window."""
    st = np.asarray(series["strain"])
    sel = (st > start + 1e-9) & (st <= end + 1e-9)
    p = np.asarray(series["p"])[sel]
    tau = -np.asarray(series["pxy"])[sel]
    return {
        "p": block_mean(p),
        "tau": block_mean(tau),
        "mu_eff": ratio_mean(tau, p),
        "Z": block_mean(np.asarray(series["Z"])[sel]),
        "n_samples": int(sel.sum()),
    }


def startup_means(strain, p, tau, z) -> dict:
    """Means of p, tau and Z over the start-up window (0, STARTUP_STRAIN], mu_eff = their
    ratio; with the sampled strains (both codes sample at the same steps)."""
    st = np.asarray(strain, float)
    sel = (st > 1e-9) & (st <= STARTUP_STRAIN + 1e-9)
    m = {k: float(np.mean(np.asarray(v, float)[sel])) for k, v in (("p", p), ("tau", tau))}
    m["mu_eff"] = m["tau"] / m["p"]
    m["Z"] = float(np.mean(np.asarray(z, float)[sel]))
    m["strain"] = [float(v) for v in st[sel]]
    return m


def lammps_startup(series: dict) -> dict:
    return startup_means(series["strain"], series["p"], -np.asarray(series["pxy"]), series["Z"])


def startup_difference(a: dict, b: dict) -> dict:
    """a - b in the start-up window: relative for p and tau, absolute for mu_eff and Z."""
    assert len(a["strain"]) == len(b["strain"]) > 0
    np.testing.assert_allclose(a["strain"], b["strain"], rtol=1e-9)  # the same samples
    return {k: a[k] / b[k] - 1.0 if k in RELATIVE else a[k] - b[k] for k in QUANTITIES}


def compare(point: StatePoint, mc: dict, mc_start: dict, series: dict) -> dict:
    """Assert mcdem equals LAMMPS at ``point`` by the module's rule: in the start-up window
    |Delta_w| <= a, in the steady state |Delta| <= 3 sigma_c + a (a relative for p, tau)."""
    lm = lammps_summary(series, mc["sample_start_strain"], mc["total_strain"])
    ours = {
        "p": (mc["p_star"], mc["p_star_err"]),
        "tau": (mc["tau_star"], mc["tau_star_err"]),
        "mu_eff": (mc["mu_eff"], mc["mu_eff_err"]),
        "Z": (mc["Z"], mc["Z_err"]),
    }
    dw = startup_difference(mc_start, lammps_startup(series))
    a = point.allowance
    steady = {}
    for k, (v, e) in ours.items():
        sigma_c = math.hypot(e, lm[k][1])
        allow = a[k] * abs(lm[k][0]) if k in RELATIVE else a[k]
        steady[k] = {
            "difference": v - lm[k][0],
            "sigma_c": sigma_c,
            "tolerance": 3 * sigma_c + allow,
            "difference_over_sigma_c": (v - lm[k][0]) / sigma_c,
        }
    report = {
        "point": point.name,
        "mcdem": ours,
        "lammps": lm,
        "strain_window": (mc["sample_start_strain"], mc["total_strain"]),
        "steady": steady,
        "startup_window": (0.0, STARTUP_STRAIN),
        "startup_difference": dw,
        "allowance": a,
    }
    print(json.dumps(report))
    assert abs(lm["n_samples"] - mc["n_samples"]) <= 1, report
    bad = [f"start-up {k}: {dw[k]:+.3g} vs a = {a[k]:.3g}" for k in QUANTITIES if abs(dw[k]) > a[k]]
    bad += [
        f"steady {k}: {s['difference']:+.4g} vs 3 sigma_c + a = {s['tolerance']:.4g}"
        for k, s in steady.items()
        if abs(s["difference"]) > s["tolerance"]
    ]
    assert not bad, (point.name, bad)
    return report


def run_mcdem(point: StatePoint, x, r, length, tmp_path, threads=None):
    """mcdem's run of ``point`` on the given packing (placed in a fresh packing cache): the
    summary and the start-up window's means (run_shear's own samples)."""
    cache = tmp_path / f"packings_{point.name}"
    cache.mkdir()
    np.savez(packing_path(cache, point.params), positions=x, radii=r, length=np.asarray(length))
    rows = []

    def log(strain, phase, smp):
        if strain <= STARTUP_STRAIN + 1e-9:
            rows.append((strain, smp["p"], smp["tau"], smp["Z"]))

    if threads is None:
        mc = run_shear(point.params, packing_dir=cache, log=log)
    else:
        with mcdem.parallel.num_threads(threads):
            mc = run_shear(point.params, packing_dir=cache, log=log)
    return mc, startup_means(*zip(*rows))


def startup_run(params: ShearParams, x, r, length) -> dict:
    """The start-up window alone: run_shear's start and sampling, stopped after it."""
    g = params.shear_rate_star
    sim = build_simulation(params, x, r, length)
    sim.evaluate_forces()
    every = max(1, round(1.0 / (params.samples_per_strain * g * sim.dt)))
    rows = []
    while sim.time * g <= STARTUP_STRAIN + 1e-9:
        sim.run(every)
        smp = sample_observables(sim, g)
        rows.append((sim.time * g, smp["p"], smp["tau"], smp["Z"]))
    return startup_means(*zip(*rows))


def startup_spread(point: StatePoint, x, r, length, mc_start: dict) -> dict:
    """s_w: the RMS change of the start-up window's means when the start positions move by
    SPREAD_SIZE d (Gaussian, per seed): what another trajectory of the same model gives."""
    base = startup_run(point.params, x, r, length)
    assert startup_difference(base, mc_start) == pytest.approx(
        dict.fromkeys(QUANTITIES, 0.0), abs=1e-12
    )  # the same start-up as the protocol's
    diffs = []
    for seed in SPREAD_SEEDS:
        dx = np.random.default_rng(seed).normal(0.0, SPREAD_SIZE, np.shape(x))
        diffs.append(startup_difference(startup_run(point.params, x + dx, r, length), base))
    return {k: float(np.sqrt(np.mean([d[k] ** 2 for d in diffs]))) for k in QUANTITIES}


def mcdem_provenance() -> dict:
    def git(*args):
        res = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
        return res.stdout.strip() if res.returncode == 0 else None

    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "mcdem_version": mcdem.__version__,
        "mcdem_commit": git("rev-parse", "HEAD"),
        "mcdem_uncommitted_changes": git(
            "status", "--porcelain", "--untracked-files=no", "--", "cpp", "python", "reference"
        )
        or "",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}",
        "python": platform.python_version(),
        "mcdem_threads": 1,
        "generated_by": "MCDEM_UPDATE_LAMMPS_REFERENCE=1 pytest -m lammps "
        "tests/scenes/shear/test_lammps_crosscheck.py::test_steady_shear_matches_live_lammps",
    }


# PARAMS samples after a fixed 2 strain (max_transient_strain = 1) in both codes, steady or not
NOT_STEADY = "ignore:shear run .* did not reach a steady state"


def test_quasi_static_point_resolves_one_percent_of_the_stiffness():
    """The start-up p allowance of the quasi-static point is far below the 3 % a stiffness
    error gives there (p is proportional to E: p(1.03 E) / p(E) = 1.0300 over the window)."""
    assert QUASI_STATIC.allowance["p"] < 0.01
    assert QUASI_STATIC.allowance["tau"] < 0.01


@pytest.mark.parametrize("point", POINTS, ids=[p.name for p in POINTS])
@pytest.mark.filterwarnings(NOT_STEADY)
def test_steady_shear_matches_stored_lammps_run(point, tmp_path):
    ref = json.loads(point.reference.read_text())
    with np.load(point.packing) as z:
        x, r, length = z["positions"], z["radii"], float(z["length"])
    assert packing_sha(x, r) == ref["packing_sha256"]
    assert ShearParams.from_dict(ref["params"]) == point.params  # fields added since: defaults
    now = lammps_inputs(point.params, length)
    assert now == pytest.approx(ref["inputs"], rel=1e-12), (
        "the shear protocol changed what LAMMPS would be given: regenerate the stored run "
        "(MCDEM_UPDATE_LAMMPS_REFERENCE=1 pytest -m lammps "
        "tests/scenes/shear/test_lammps_crosscheck.py)"
    )
    assert ref["series"]["n"] == point.params.n and ref["lammps_version"]
    prov = ref["provenance"]
    assert prov["lammps"]["mpi_ranks"] >= 1 and prov["lammps"]["date_utc"]
    assert prov["mcdem"]["mcdem_commit"] and prov["lammps"]["arguments"]
    # the allowances are the rule's value on the stored data (not padded)
    for k in QUANTITIES:
        measured = ref["allowance_measured"][k]
        assert measured <= point.allowance[k] <= 1.1 * measured + 1e-6, (k, measured)
    mc, start = run_mcdem(point, x, r, length, tmp_path)
    compare(point, mc, start, ref["series"])


@pytest.mark.lammps
@pytest.mark.parametrize("point", POINTS, ids=[p.name for p in POINTS])
@pytest.mark.filterwarnings(NOT_STEADY)
def test_steady_shear_matches_live_lammps(point, tmp_path):
    lmp_py = lammps_python()
    if lmp_py is None:
        pytest.skip("LAMMPS not available (import lammps, $MCDEM_LAMMPS_PYTHON)")
    x, r, length = load_packing(point.params, tmp_path)
    x = np.mod(x, length)
    data = tmp_path / "packing.data"
    write_lammps_data(data, x, r, 1.0, (0.0,) * 3, (length,) * 3)
    inputs = lammps_inputs(point.params, length)
    out = tmp_path / "lammps.json"
    cmd = [lmp_py, str(SCRIPT), "--data", str(data), "--out", str(out)]
    for k, v in inputs.items():
        cmd += [f"--{k}", repr(v) if isinstance(v, float) else str(v)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    try:
        mc, start = run_mcdem(point, x, r, length, tmp_path, threads=1)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, err
    series = json.loads(out.read_text())
    assert series["n"] == point.params.n
    update = os.environ.get("MCDEM_UPDATE_LAMMPS_REFERENCE") == "1"
    if update:  # the rule's measurement first: a new allowance is shown even if it fails
        spread = startup_spread(point, x, r, length, start)
        dw = startup_difference(start, lammps_startup(series))
        measured = {k: abs(dw[k]) + 3 * spread[k] for k in QUANTITIES}
        print(json.dumps({"startup_spread": spread, "allowance_measured": measured}))
    report = compare(point, mc, start, series)
    if update:
        DATA.mkdir(exist_ok=True)
        np.savez_compressed(point.packing, positions=x, radii=r, length=np.asarray(length))
        version, script = series.pop("lammps_version"), series.pop("input")
        lmp_prov = series.pop("provenance")
        point.reference.write_text(
            json.dumps(
                {
                    "what": "LAMMPS side of tests/scenes/shear/test_lammps_crosscheck.py, "
                    f"state point {point.name!r} (regression data: compared with a fresh "
                    "mcdem run in the default suite)",
                    "lammps_version": version,
                    "generated_by": "benchmarks/lammps_shear.py",
                    "provenance": {
                        "lammps": lmp_prov,
                        "mcdem": {**mcdem_provenance(), "mcdem_wall_s": mc["wall_time_s"]},
                        "wall_s_both_codes": wall,
                    },
                    "params": point.params.to_dict(),
                    "inputs": inputs,
                    "packing": point.packing.name,
                    "packing_sha256": packing_sha(x, r),
                    "lammps_input": script,
                    "startup_spread": spread,
                    "startup_spread_rule": f"RMS over seeds {list(SPREAD_SEEDS)} of the change "
                    f"of the (0, {STARTUP_STRAIN}] window means when the start positions move "
                    f"by N(0, {SPREAD_SIZE} d)",
                    "allowance_measured": measured,
                    "allowance_rule": "a = |mcdem - LAMMPS| in the start-up window + 3 s_w "
                    "(p, tau relative; mu_eff, Z absolute)",
                    "comparison_when_stored": report,
                    "series": series,
                },
                indent=0,
            )
        )
