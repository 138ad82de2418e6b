"""Cross-check of the dense simple-shear protocol (:mod:`mcdem.scenes.shear`) against LAMMPS.

Two tests share one comparison (:func:`compare`: p*, tau*, mu_eff and Z):

* ``test_steady_shear_matches_stored_lammps_run`` (default suite, no LAMMPS needed): mcdem
  runs now on the stored packing (``data/lammps_shear_packing.npz``) and is compared with the
  stored LAMMPS series of the same system (``data/lammps_shear_reference.json``: LAMMPS
  version, the full input script and every input number, the thermo series). The stored
  inputs must equal what the current protocol would pass to LAMMPS, so a change of the time
  step, sample spacing or damping mapping fails here and asks for new regression data.
* ``test_steady_shear_matches_live_lammps`` (``@pytest.mark.lammps``): both codes run now;
  skipped unless LAMMPS is available, either as ``import lammps`` in this interpreter or as a
  venv python holding the PyPI wheel at ``$MCDEM_LAMMPS_PYTHON`` (``python3 -m venv ../lmp &&
  ../lmp/bin/pip install "lammps[mpi]"``, see ``benchmarks/README.md``). With
  ``MCDEM_UPDATE_LAMMPS_REFERENCE=1`` it rewrites the stored data from its LAMMPS run.

System: N = 1000 monodisperse spheres at phi = 0.65 (the protocol's cached packing, written
with :func:`mcdem.io.write_lammps_data`), Hertz + Mindlin, mu = 0.3, nu = 0.3, e = 0.7,
gamma_dot* = 1e-2, reduced units (d = rho = E = 1). mcdem runs :func:`mcdem.scenes.shear.run_shear`
(Lees–Edwards); LAMMPS runs ``benchmarks/lammps_shear.py`` (triclinic ``fix deform xy erate
G remap v``, ``fix nve/sphere``, ``pair_style granular``) on the same packing, time step,
skin, initial velocity profile and sample spacing, concurrently. Both are sampled over the
same strain window (mcdem's sampling phase); steady p*, tau*, mu_eff = tau/p and Z must agree
within 3 combined blocking errors plus a stated extra tolerance.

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
keeping its length, as LAMMPS does. The extra tolerance (3 % of p and tau, 0.02 in mu_eff,
0.05 in Z) covers the different integration/neighbour details and blocking's own uncertainty
on short series.

Measured (LAMMPS 22 Jul 2025 - Update 4 PyPI wheel, strain 2.0-5.0, 303 samples, ~15 s on 2
loaded cores; the stored data): p* = 3.282(28)e-3 mcdem vs 3.217(27)e-3 LAMMPS (1.7 combined
sigma, 2.0 %), tau* = 1.338(18)e-3 vs 1.297(16)e-3 (1.7 sigma, 3.2 %), mu_eff = 0.4078(30) vs
0.4033(37) (0.9 sigma), Z = 5.788(11) vs 5.794(9) (0.4 sigma). A longer exploratory run
(strain 2-10): p* 3.246(23)e-3 vs 3.202(20)e-3 (1.5 sigma), Z 5.795(7) vs 5.792(7); LAMMPS
with the naive e_L = 0.7, x_t = 1 instead gave p* 3.169(22)e-3 and Z 5.770(7) (2.5 sigma
low in Z): the mapping matters at this resolution.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mcdem
from mcdem.analysis.stats import block_mean, ratio_mean
from mcdem.io import write_lammps_data
from mcdem.scenes.shear import ShearParams, load_packing, make_model, run_shear, shear_timestep
from mcdem.scenes.shear.preparation import packing_path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "lammps_shear.py"
DATA = Path(__file__).resolve().parent / "data"
REFERENCE = DATA / "lammps_shear_reference.json"
PACKING = DATA / "lammps_shear_packing.npz"

#: extra tolerances for what the blocking errors do not cover (module docstring)
P_RTOL = 0.03
TAU_RTOL = 0.03
MU_ATOL = 0.02
Z_ATOL = 0.05


def lammps_python() -> str | None:
    """A python that can run ``benchmarks/lammps_shear.py`` with LAMMPS, or None."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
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


def compare(mc: dict, lm: dict) -> dict:
    """Assert mcdem's steady state equals LAMMPS' within 3 combined errors + the extras."""
    ours = {
        "p": (mc["p_star"], mc["p_star_err"]),
        "tau": (mc["tau_star"], mc["tau_star_err"]),
        "mu_eff": (mc["mu_eff"], mc["mu_eff_err"]),
        "Z": (mc["Z"], mc["Z_err"]),
    }
    report = {
        "mcdem": ours,
        "lammps": lm,
        "strain_window": (mc["sample_start_strain"], mc["total_strain"]),
    }
    print(json.dumps(report))
    assert abs(lm["n_samples"] - mc["n_samples"]) <= 1, report
    extra = {
        "p": P_RTOL * abs(lm["p"][0]),
        "tau": TAU_RTOL * abs(lm["tau"][0]),
        "mu_eff": MU_ATOL,
        "Z": Z_ATOL,
    }
    for k, (v, e) in ours.items():
        tol = 3 * math.hypot(e, lm[k][1]) + extra[k]
        assert abs(v - lm[k][0]) <= tol, (k, report)
    return report


def run_mcdem(x, r, length, tmp_path, threads=None) -> dict:
    """mcdem's run of PARAMS on the given packing (placed in a fresh packing cache)."""
    cache = tmp_path / "packings"
    cache.mkdir()
    np.savez(packing_path(cache, PARAMS), positions=x, radii=r, length=np.asarray(length))
    if threads is None:
        return run_shear(PARAMS, packing_dir=cache)
    with mcdem.parallel.num_threads(threads):
        return run_shear(PARAMS, packing_dir=cache)


# PARAMS samples after a fixed 2 strain (max_transient_strain = 1) in both codes, steady or not
NOT_STEADY = "ignore:shear run .* did not reach a steady state"


@pytest.mark.filterwarnings(NOT_STEADY)
def test_steady_shear_matches_stored_lammps_run(tmp_path):
    ref = json.loads(REFERENCE.read_text())
    with np.load(PACKING) as z:
        x, r, length = z["positions"], z["radii"], float(z["length"])
    assert packing_sha(x, r) == ref["packing_sha256"]
    now = lammps_inputs(PARAMS, length)
    assert now == pytest.approx(ref["inputs"], rel=1e-12), (
        "the shear protocol changed what LAMMPS would be given: regenerate the stored run "
        "(MCDEM_UPDATE_LAMMPS_REFERENCE=1 pytest -m lammps tests/shear/test_lammps_crosscheck.py)"
    )
    assert ref["series"]["n"] == PARAMS.n and ref["lammps_version"]
    mc = run_mcdem(x, r, length, tmp_path)
    compare(mc, lammps_summary(ref["series"], mc["sample_start_strain"], mc["total_strain"]))


@pytest.mark.lammps
@pytest.mark.filterwarnings(NOT_STEADY)
def test_steady_shear_matches_live_lammps(tmp_path):
    lmp_py = lammps_python()
    if lmp_py is None:
        pytest.skip("LAMMPS not available (import lammps, $MCDEM_LAMMPS_PYTHON)")
    x, r, length = load_packing(PARAMS, tmp_path)
    x = np.mod(x, length)
    data = tmp_path / "packing.data"
    write_lammps_data(data, x, r, 1.0, (0.0,) * 3, (length,) * 3)
    inputs = lammps_inputs(PARAMS, length)
    out = tmp_path / "lammps.json"
    cmd = [lmp_py, str(SCRIPT), "--data", str(data), "--out", str(out)]
    for k, v in inputs.items():
        cmd += [f"--{k}", repr(v) if isinstance(v, float) else str(v)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        mc = run_mcdem(x, r, length, tmp_path, threads=1)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    series = json.loads(out.read_text())
    assert series["n"] == PARAMS.n
    report = compare(mc, lammps_summary(series, mc["sample_start_strain"], mc["total_strain"]))
    if os.environ.get("MCDEM_UPDATE_LAMMPS_REFERENCE") == "1":
        DATA.mkdir(exist_ok=True)
        np.savez_compressed(PACKING, positions=x, radii=r, length=np.asarray(length))
        version, script = series.pop("lammps_version"), series.pop("input")
        REFERENCE.write_text(
            json.dumps(
                {
                    "what": "LAMMPS side of tests/shear/test_lammps_crosscheck.py "
                    "(regression data: compared with a fresh mcdem run in the default suite)",
                    "lammps_version": version,
                    "generated_by": "benchmarks/lammps_shear.py",
                    "params": PARAMS.to_dict(),
                    "inputs": inputs,
                    "packing": PACKING.name,
                    "packing_sha256": packing_sha(x, r),
                    "lammps_input": script,
                    "comparison_when_stored": report,
                    "series": series,
                },
                indent=0,
            )
        )
