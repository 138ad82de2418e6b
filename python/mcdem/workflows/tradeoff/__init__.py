"""The speed/accuracy atlas (``mcdem tradeoff``, issue #15): what each setting that trades
speed for accuracy costs and what it gets wrong, measured against a reference, and where
each model stops being numerically stable.

Every knob is varied one at a time around a **default setting** — the settings
``mcdem compress`` uses (piston 0.002 m/s, e = 0.5, frictionless, dt by the compression
rule of 50 steps per period at 15 % overlap = dt/t_c 0.0242, explicit multi-contact, lens
contact points, kernel_refresh 1) with the model users run at the scene's nu: the
calibrated advanced MC (:func:`mcdem.calibrated <mcdem.engine.presets.calibrated>`, ``mcdem
compress --model amc_cal``; the stored per-nu table, at nu = 0.5 gamma 1.0, MPR 0.1,
E x 0.878, fallback). t_c is :func:`mcdem.engine.timestep.contact_time` (two equal spheres at 1 %
overlap).

Scenes, references and knobs (values of the full run; ``--quick`` keeps at least three):

* **compression** — the measured 514-sphere hydrogel packing (``hydrogel514``, nu = 0.5,
  phi 0.587 -> 0.70 in 10 reference load steps; ``--quick``: to 0.66 in 5) compressed by
  the piston; error = NRMSE of the piston stress-phi curve against the **nonlocal
  finite-sphere reference** (:func:`mcdem.reference.compress_packing`, the calibration's
  reference task and NRMSE); each setting the mean of ``replicas`` runs from positions
  jittered by 1e-6 radii (the curve is chaotic at the 2-4 % level: see ARCHITECTURE.md,
  "Calibration compares ensembles"; the s.e. of the mean is the error noise, ``error_se``).
  Knobs: ``model`` (hertz, mc, amc, amc_cal), ``mode`` (explicit, implicit tol 1e-4,
  implicit tol 1e-10), ``kernel_refresh`` (1, 2, 5, 10, 20), ``mpr`` (0.03, 0.06, 0.11,
  0.2, 0.3), ``mpr_action`` (fallback, cap, off = no switch), ``contact_points`` (lens,
  surface: the only two), ``piston_speed`` (0.5 ... 16 mm/s), ``dt_over_tc`` (0.012 ... 0.2).
* **single_sphere** — one hydrogel sphere (R = 10.75 mm) between two platens compressed to
  delta/R = 0.1 at the strain rate of the piston; error = relative platen force error
  against the **quasi-static fixed point** of the same model (the engine's implicit solve
  at tolerance 1e-12 at the final platen positions, at rest: no damping, no lag, no
  chaos). Knobs: ``dt_over_tc`` (0.0242 ... 0.3), ``implicit_tolerance`` (1e-2 ... 1e-10,
  implicit mode), ``piston_speed`` (as above, platen speed = piston speed x R / H0).
* **fem** (reference side) — the axisymmetric single-sphere FEM
  (:func:`mcdem.reference.sphere_compression`, simple compression, nu = 0.5, d/R = 0.01,
  0.05, 0.1); knob ``fem_level`` (0 ... 4, default 3); error = largest relative force error
  against the **finest level** (5; ``--quick``: levels 1-3 against 4); cost = the FEM's CPU
  time relative to level 3.
* **nonlocal** (reference side) — the nonlocal packing reference on the compression's
  packing; knob ``reference_kernel`` (none = plain Hertz, halfspace, sphere); error = NRMSE
  against the **finite-sphere kernel's curve** (the finest; its own point has error 0); cost
  = the solver's CPU time relative to the finite-sphere kernel's.

**Cost** (``cost_measure`` in the JSON): CPU time (:func:`time.process_time`) of the measured
part (the DEM run, the FEM solve, the nonlocal solve) in a single-threaded worker
(``OMP_NUM_THREADS=1``), relative to the default setting of the same scene measured in the
same campaign; the default is run ``repeats`` times (its cost ratios and their relative
s.d. are ``scenes[...]["cost_noise"]``; the default point is the first repeat against their
mean, so it lies at 1 within that noise).

**Stability map** (:mod:`.stability`): a periodic box of random spheres compressed from
phi = 0.6 toward 0.9, for each model (Hertz, standard MC explicit / implicit, advanced MC
fallback / cap), nu in {0, 0.25, 0.4, 0.49, 0.5} and dt/t_c in {0.02, 0.05, 0.1, 0.2, 0.3}:
the phi reached and the kind of stop (``SimulationError.kind``, ``"none"`` at the target);
a non-finite state the engine does not catch is reported as a bug (``bugs``), never
recorded.

**JSON** (``OUT/tradeoff.json``; ``mcdem tradeoff --json`` prints it)::

    {"points":    [{"knob", "value", "cost_ratio", "error", "reference",      # contract
                    "scene", "label", "default", "setting", "cost_s", "error_se"}, ...],
     "pareto":    [the non-dominated points of each scene (a subset of "points")],
     "stability": [{"model", "nu", "dt_over_tc", "phi_reached", "stop_kind",  # contract
                    "max_mc_ratio", "steps", "message"}, ...],
     "failed":    [{"scene", "knob", "value", "stop_kind", "message", "phi_reached"}],
     "errors": [...], "bugs": [...],
     "scenes":    {scene: {"title", "error_measure", "reference", "cost_base", "default",
                           "default_cost_s", "cost_noise", "error_floor"}},
     "cost_measure", "knobs", "stability_setup", "default_dt_over_tc", "compress_defaults",
     "schema": "mcdem.tradeoff/1", "size", "spec", "provenance", "figures"}

``error`` >= 0 and ``cost_ratio`` > 0 are finite for every point; a setting that did not
finish (the engine stopped it) is in ``failed``, not in ``points``. The Pareto front is
computed per scene (the scenes have different references and cost bases).

Runs are tasks on dask.distributed (:func:`mcdem.workflows.cluster.make_client`: a local
cluster of single-threaded workers by default), each cached as JSON in ``OUT/cache/`` under
the stable hash of its parameters with the hash of the code it ran (the calibration's
:class:`~mcdem.workflows.calibration.Evaluator`): a rerun computes nothing, an interrupted
run resumes. Modules: :mod:`.spec` (sizes, defaults), :mod:`.knobs` (the knob table),
:mod:`.tasks` (single sphere, FEM), :mod:`.stability`, :mod:`.evaluation` (parameters,
errors, Pareto front), :mod:`.runner`, :mod:`.plot`, :mod:`.report`.
"""

from .knobs import KNOBS, SCENES, Knob
from .report import contract, format_table
from .runner import COST_MEASURE, SCHEMA, run_tradeoff
from .spec import SIZES, TradeoffSpec

__all__ = [
    "TradeoffSpec",
    "run_tradeoff",
    "format_table",
    "contract",
    "KNOBS",
    "SCENES",
    "Knob",
    "SIZES",
    "SCHEMA",
    "COST_MEASURE",
]
