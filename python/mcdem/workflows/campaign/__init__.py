"""The dense-shear campaign: the matrix phi x rate x model x mu x nu on dask.distributed,
and its analysis (figures and the quasi-static fit).

Spec (TOML, read with :mod:`tomllib`)::

    [campaign]
    name = "shear_default"
    [base]                      # ShearParams fields shared by every run
    n = 2000
    pre_strain = 0.5
    [matrix]                    # lists; the runs are their Cartesian product
    phi = [0.625, 0.65, 0.7]
    shear_rate_star = [1e-4, 1e-3, 1e-2]
    model = ["hertz"]
    friction = [0.3]
    poisson = [0.3]
    [cluster]
    n_workers = 2               # embedded LocalCluster (1 thread each, OMP_NUM_THREADS=1)

Layout of a campaign directory::

    DIR/spec.toml             copy of the spec
    DIR/packings/*.npz        one packing per (n, phi, std, seed, protocol), shared by its runs
    DIR/runs/<key>/           one run (mcdem.scenes.shear.run_shear): checkpoint, series, summary
    DIR/results.csv, .h5      the gathered table (one row per run)
    DIR/failures.json         runs that failed twice (with their tracebacks)

``<key>`` is :meth:`ShearParams.key`, a stable hash of all run parameters: a run whose
``summary.json`` exists is never recomputed; an unfinished one resumes from its checkpoint;
a run that raises is reported and retried once.
"""

from .analysis import analyze, quasistatic_branch
from .runner import plan_campaign, run_campaign
from .spec import FULL_N, CampaignSpec, estimate_cost, load_spec
from .table import TABLE_COLUMNS, gather_table, read_table

__all__ = [
    "CampaignSpec",
    "load_spec",
    "run_campaign",
    "plan_campaign",
    "read_table",
    "analyze",
    "estimate_cost",
    "quasistatic_branch",
    "gather_table",
    "TABLE_COLUMNS",
    "FULL_N",
]
