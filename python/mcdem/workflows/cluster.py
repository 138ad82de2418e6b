"""The one dask client factory of the campaigns (calibration, shear matrix).

``scheduler``:

* ``None`` (default) — an embedded :class:`distributed.LocalCluster` of ``n_workers``
  single-threaded worker processes with ``OMP_NUM_THREADS=1`` (one run per core);
* ``"inline"`` — no cluster: tasks run in this process, one after the other (tests, debugging);
* an address (``tcp://host:8786``) — an existing scheduler;
* ``"slurm"`` — a dask-jobqueue ``SLURMCluster`` scaled to ``n_workers`` jobs of one core
  (needs ``pip install 'mcdem[jobqueue]'``; ``slurm``: the options of :func:`slurm_options`);
  :func:`slurm_job_script` shows the batch script of one job without submitting it.
"""

from __future__ import annotations

import logging

from ..errors import InputError

__all__ = ["make_client", "close_client", "slurm_options", "slurm_job_script"]


def slurm_options(options: dict | None = None) -> dict:
    """The ``SLURMCluster`` keywords of one worker job: one core, one single-threaded worker
    process, 4 GB, ``OMP_NUM_THREADS=1`` in the job's prologue; ``options`` (a spec's
    ``[cluster.slurm]`` table: ``queue``, ``account``, ``walltime``, ``memory``,
    ``job_extra_directives``, ...) override or add to them."""
    return {
        "cores": 1,
        "processes": 1,
        "memory": "4GB",
        "job_script_prologue": ["export OMP_NUM_THREADS=1"],
        **(options or {}),
    }


def _slurm_cluster(options: dict | None):
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise InputError(
            "--jobqueue slurm needs dask-jobqueue (pip install 'mcdem[jobqueue]' "
            "or pip install dask-jobqueue)"
        ) from None
    try:
        return SLURMCluster(**slurm_options(options))
    except (TypeError, ValueError) as exc:
        raise InputError(f"[cluster.slurm] options {options}: {exc}") from None


def slurm_job_script(options: dict | None = None) -> str:
    """The batch script dask-jobqueue would submit (``sbatch``) for each worker job with
    these options (:func:`slurm_options`); submits nothing (the scheduler address in it is
    the one of a scheduler started and closed for the purpose)."""
    cluster = _slurm_cluster(options)
    try:
        return cluster.job_script()
    finally:
        cluster.close()


def make_client(scheduler: str | None = None, n_workers: int = 2, slurm: dict | None = None):
    """``(client, cluster)`` for ``scheduler`` (module docstring); ``client`` is ``None`` for
    ``"inline"``, ``cluster`` is ``None`` unless this call started one. Close both when done."""
    if scheduler == "inline":
        return None, None
    from distributed import Client, LocalCluster

    if scheduler == "slurm":
        cluster = _slurm_cluster(slurm)
        cluster.scale(jobs=int(n_workers))
        return Client(cluster), cluster
    if scheduler:
        return Client(scheduler), None
    if int(n_workers) < 1:
        raise InputError(f"workers must be >= 1, got {n_workers}")
    cluster = LocalCluster(
        n_workers=int(n_workers),
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
        env={"OMP_NUM_THREADS": "1"},
    )
    return Client(cluster), cluster


def close_client(client, cluster) -> None:
    """Close what :func:`make_client` returned (either may be ``None``): the client first, then
    the cluster this process started."""
    if client is not None:
        client.close()
    if cluster is not None:
        cluster.close()
