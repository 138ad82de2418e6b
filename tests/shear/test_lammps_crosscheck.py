"""Cross-check of the dense simple-shear protocol (:mod:`mcdem.scenes.shear`) against LAMMPS.

Optional (``@pytest.mark.lammps``): skipped unless LAMMPS is available, either as
``import lammps`` in this interpreter or as a venv python holding the PyPI wheel at
``$MCDEM_LAMMPS_PYTHON`` (a venv with the PyPI wheel: ``python3 -m venv ../lmp &&
../lmp/bin/pip install "lammps[mpi]"``, see ``benchmarks/README.md``).

System: N = 1000 monodisperse spheres at phi = 0.65 (the protocol's cached packing, written
with :func:`mcdem.io.write_lammps_data`), Hertz + Mindlin, mu = 0.3, nu = 0.3, e = 0.7,
gamma_dot* = 1e-2, reduced units (d = rho = E = 1). mcdem runs :func:`mcdem.scenes.shear.run_shear`
(Lees–Edwards); LAMMPS runs ``benchmarks/lammps_shear.py`` (triclinic ``fix deform xy erate
G remap v``, ``fix nve/sphere``, ``pair_style granular``) on the same packing, time step,
skin, initial velocity profile and sample spacing, concurrently. Both are sampled over the
same strain window (mcdem's sampling phase); steady pressure p* and coordination Z must agree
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
keeping its length, as LAMMPS does. The extra tolerance (3 % of p, 0.05 in Z) covers the
different integration/neighbour details and blocking's own uncertainty on short series.

Measured (LAMMPS 22 Jul 2025 PyPI wheel, strain 2.0-5.0, 303 samples, ~18 s on 2 loaded
cores): p* = 3.282(28)e-3 mcdem vs 3.217(27)e-3 LAMMPS (1.7 combined sigma, 2.0 %),
Z = 5.788(11) vs 5.794(9), tau* = 1.338(18)e-3 vs 1.297(16)e-3. A longer exploratory run
(strain 2-10): p* 3.246(23)e-3 vs 3.202(20)e-3 (1.5 sigma), Z 5.795(7) vs 5.792(7); LAMMPS
with the naive e_L = 0.7, x_t = 1 instead gave p* 3.169(22)e-3 and Z 5.770(7) (2.5 sigma
low in Z): the mapping matters at this resolution.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mcdem
from mcdem.io import write_lammps_data
from mcdem.analysis.stats import block_mean
from mcdem.scenes.shear import ShearParams, load_packing, make_model, run_shear, shear_timestep

pytestmark = pytest.mark.lammps

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "lammps_shear.py"

#: extra tolerances for what the blocking errors do not cover (module docstring)
P_RTOL = 0.03
Z_ATOL = 0.05


def lammps_python() -> str | None:
    """A python that can run ``benchmarks/lammps_shear.py`` with LAMMPS, or None."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from lammps_granular import find_lammps_python

    return find_lammps_python(include_current=True)


def tsuji_alpha(e: float) -> float:
    """LAMMPS' ``damping tsuji`` coefficient alpha(e) (Tsuji et al. 1992 polynomial fit)."""
    return (1.2728 - 4.2783 * e + 11.087 * e**2 - 22.348 * e**3 + 27.467 * e**4
            - 18.022 * e**5 + 4.8218 * e**6)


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


PARAMS = ShearParams(phi=0.65, shear_rate_star=1e-2, model="hertz", friction=0.3, poisson=0.3,
                     restitution=0.7, n=1000, seed=0, pre_strain=1.0, window_strain=0.5,
                     max_transient_strain=1.0, sample_strain=3.0, samples_per_strain=100)


def test_steady_pressure_and_coordination_match_lammps(tmp_path):
    lmp_py = lammps_python()
    if lmp_py is None:
        pytest.skip("LAMMPS not available (import lammps, $MCDEM_LAMMPS_PYTHON)")
    p = PARAMS
    g, nu = p.shear_rate_star, p.poisson
    x, r, length = load_packing(p, tmp_path)
    data = tmp_path / "packing.data"
    write_lammps_data(data, np.mod(x, length), r, 1.0, (0.0,) * 3, (length,) * 3)
    dt = shear_timestep(p)
    every = max(1, round(1.0 / (p.samples_per_strain * g * dt)))      # run_shear's spacing
    total = p.pre_strain + p.max_transient_strain + p.sample_strain
    steps = every * math.ceil(total / (g * dt * every) + 1)
    zeta = make_model(p).damping_ratio()
    out = tmp_path / "lammps.json"
    cmd = [lmp_py, str(SCRIPT), "--data", str(data), "--length", repr(length),
           "--shear-rate", repr(g), "--dt", repr(dt), "--skin", "0.1", "--steps", str(steps),
           "--every", str(every), "--youngs", "1.0", "--poisson", repr(nu),
           "--friction", repr(p.friction), "--tsuji-e", repr(tsuji_e_for(zeta * math.sqrt(1.5))),
           "--tangential-damping", repr(math.sqrt(2 * (1 - nu) / (2 - nu))), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with mcdem.parallel.num_threads(1):
            mc = run_shear(p, packing_dir=tmp_path)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    lm = json.loads(out.read_text())
    assert lm["n"] == p.n
    st = np.asarray(lm["strain"])
    start, end = mc["sample_start_strain"], mc["total_strain"]
    sel = (st > start + 1e-9) & (st <= end + 1e-9)
    assert abs(sel.sum() - mc["n_samples"]) <= 1
    lp, lp_err = block_mean(np.asarray(lm["p"])[sel])
    lz, lz_err = block_mean(np.asarray(lm["Z"])[sel])
    ltau, ltau_err = block_mean(-np.asarray(lm["pxy"])[sel])
    report = {"mcdem": {"p": (mc["p_star"], mc["p_star_err"]), "Z": (mc["Z"], mc["Z_err"]),
                        "tau": (mc["tau_star"], mc["tau_star_err"])},
              "lammps": {"p": (lp, lp_err), "Z": (lz, lz_err), "tau": (ltau, ltau_err)},
              "strain_window": (start, end), "n_samples": int(sel.sum())}
    print(json.dumps(report))
    tol_p = 3 * math.hypot(mc["p_star_err"], lp_err) + P_RTOL * abs(lp)
    tol_z = 3 * math.hypot(mc["Z_err"], lz_err) + Z_ATOL
    assert abs(mc["p_star"] - lp) <= tol_p, report
    assert abs(mc["Z"] - lz) <= tol_z, report
