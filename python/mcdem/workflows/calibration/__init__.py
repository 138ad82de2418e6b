"""The calibration workflow (``mcdem calibrate``): gamma(nu) and E(nu) of the multi-contact
models against the nonlocal quasi-static reference (results: docs/calibration.rst).

For each Poisson ratio nu the uniaxial compression of one packing (default: the measured
514-sphere hydrogel packing, no gravity, rigid frictionless walls, mu = 0) is run with

* the nonlocal quasi-static reference (:func:`mcdem.reference.compress_packing`; kernel
  ``sphere`` = the finite-sphere :class:`mcdem.reference.SphereKernel` by default, or
  ``halfspace``),
* Hertz DEM, standard MC-DEM (gamma = 1) and advanced MC-DEM (gamma = 1, MPR = 0.1),

all on the same packing, the same phi grid (the reference load steps) and the same stress
measure (piston force / box area; :func:`mcdem.workflows.verification.compare_with_reference` is the
same footing). Error: NRMSE = RMS(sigma - sigma_ref) / (max sigma_ref - min sigma_ref) over
the points where both curves exist (a run that stops early — standard MC runaway,
``info["failure"]`` — or a reference that loses equilibrium is compared over the common
range; the table says how many points were used).

The fit (per nu) of the advanced model: gamma, an effective E = e_scale * E and MPR.

* **E in closed form.** In the quasi-static limit the DEM stress is exactly proportional to
  E at fixed geometry (F = (4/3) E* sqrt(R) delta_eff^{3/2} and the multi-contact correction
  depends on F/E only, so F -> sF, E -> sE leaves delta_eff, and the MPR switch, unchanged).
  The NRMSE-optimal scale of one run is therefore the least-squares factor
  s = sum(sigma sigma_ref) / sum(sigma^2), and every DEM evaluation fits E for free. The
  result is checked by an actual run with the fitted E (``amc_cal``), which is what
  the table reports (inertia and damping break the scaling slightly at finite speed).
* **gamma and MPR** by a response surface (default): a grid of (gamma, MPR) runs, a
  quadratic surface fitted to NRMSE^2 (which is smooth: the residual is nearly linear in the
  parameters), minimised in the bounds, then verified by a run; or (``--optimizer scipy``)
  bounded Powell directly on the DEM evaluations (one optimiser thread per nu submitting
  to dask). The calibrated parameters are the best of the *actually run* candidates
  (verification run, best grid point re-run with its E, and the uncalibrated default), so
  calibrated AMC never has a larger NRMSE than uncalibrated AMC.

* **Ensembles.** The compression of a few hundred spheres is chaotic: rearrangements
  differ between runs that differ by round-off, so one DEM curve carries a run-to-run
  scatter that is not inertia (holding the piston before each sample does not remove it).
  Measured on hydrogel514, nu = 0.5, phi 0.587 -> 0.68, 0.004 m/s: dt changed by 1e-4
  (relative) moves the stress at phi = 0.68 by 3.7 % (s.d. of 6 runs), the fitted E by
  +-3 % and the NRMSE between 0.003 and 0.015 -- more than the gamma signal between grid
  points, which made gamma and E look unidentifiable. Each DEM evaluation is therefore the
  mean of ``replicas`` runs (default 4; run k > 0 starts from the packing with a seeded
  ``replica_jitter`` = 1e-6 mean radii perturbation of the positions; each replica is its
  own cached task), which makes NRMSE(gamma) smooth (8 replicas: 0.018, 0.010, 0.005,
  0.013, 0.043 at gamma 0.5 ... 1.5 in the case above). The per-nu standard errors of
  gamma and E come from a paired bootstrap over the replicas (surface refitted per
  resample, ``bootstrap`` = 200) and weight the linear fits.
* ``hold_steps`` > 0 switches to a stepwise protocol (sample at each reference height
  after a hold with the piston at rest).

Then gamma(nu), e_scale(nu) (= E_fit/E) and MPR(nu) are fitted as straight lines with
standard errors and R^2 (:func:`linear_fit`; with replicas: through the response-surface
optima, weighted by their bootstrap standard errors). With two or more packings
:mod:`.validate` also measures a per-nu table (each nu's best measured grid setting,
interpolated in nu) on held-out packings beside the lines, and the result names the one that
transfers better (``"parametrisation"``: ``"table"`` or ``"lines"``). It is stored in
``calibration.json`` (package copy: ``mcdem/data/calibration.json``, used by
:func:`mcdem.calibrated <mcdem.engine.presets.calibrated>` and ``mcdem compress --model amc_cal``).

Runs are tasks on dask.distributed (an embedded LocalCluster of 2 single-threaded workers
with OMP_NUM_THREADS=1 by default, ``--scheduler ADDRESS`` for an existing one,
``--scheduler inline`` to run in this process). Every finished evaluation (reference curve
or DEM run) is a JSON file in ``OUT/cache/`` named by a stable hash of all its parameters:
it is never recomputed, and an interrupted calibration resumes where it stopped.

Modules: :mod:`.spec` (the spec, kernel, packing, dt), :mod:`.tasks` (the reference and DEM
tasks, code hashes), :mod:`.evaluator` (submission, cache, replica ensembles), :mod:`.surface`
(response surface, bootstrap), :mod:`.fit` (the fit of one nu), :mod:`.validate` (leave one
packing out, lines and table), :mod:`.runner` (the whole calibration and its linear fits),
:mod:`.report` (table, summary, figures), :mod:`.closure` (the patch closure: fitted to the
lattice FEM, checked out of sample on the compression ensemble; ``mcdem calibrate --closure
sphere_patch``). The command line is :mod:`mcdem.cli.calibrate`; the
stored fit is read by :mod:`mcdem.engine.calibration`.
"""

from ...engine.calibration import DATA_PATH, SCHEMA, calibrated_parameters, load_calibration
from .closure import format_closure, run_closure_calibration
from .evaluator import Evaluator, dem_params, ref_params
from .report import format_table, make_plots, summary, table_rows
from .runner import run_calibration
from .spec import CalibrationSpec, dem_dt, load_packing, make_kernel
from .surface import curve_nrmse
from .tasks import MC_OPTION_DEFAULTS, code_hash, code_kind, dem_task, hash_sources, multicontact_of

__all__ = [
    "CalibrationSpec",
    "run_calibration",
    "run_closure_calibration",
    "format_closure",
    "Evaluator",
    "load_packing",
    "make_kernel",
    "format_table",
    "make_plots",
    "summary",
    "table_rows",
    "DATA_PATH",
    "SCHEMA",
    "calibrated_parameters",
    "load_calibration",
    # the scene, reference, error and task cache that the settings atlas
    # (mcdem.workflows.tradeoff) shares with the calibration: its interface to this package
    "dem_params",
    "ref_params",
    "dem_dt",
    "curve_nrmse",
    "MC_OPTION_DEFAULTS",
    "multicontact_of",
    "dem_task",
    "code_hash",
    "code_kind",
    "hash_sources",
]
