"""The one dask client factory of the campaigns (calibration, shear matrix).

``scheduler``:

* ``None`` (default) — an embedded :class:`distributed.LocalCluster` of ``n_workers``
  single-threaded worker processes with ``OMP_NUM_THREADS=1`` (one run per core);
* ``"inline"`` — no cluster: tasks run in this process, one after the other (tests, debugging);
* an address (``tcp://host:8786``) — an existing scheduler;
* ``"slurm"`` — a dask-jobqueue ``SLURMCluster`` held at ``n_workers`` jobs of one core
  (needs ``pip install 'mcdem[jobqueue]'``; ``slurm``: the options of :func:`slurm_options`);
  :func:`slurm_job_script` shows the batch script of one job without submitting it.
"""

from __future__ import annotations

import logging

from ..errors import InputError

__all__ = ["make_client", "close_client", "slurm_options", "slurm_job_script", "walltime_seconds"]


#: a worker retires this long before its job's wall clock ends (dask-jobqueue's advice for
#: walltime-limited jobs), plus up to LIFETIME_STAGGER_S [s]
LIFETIME_MARGIN_S = 900
#: the spread of the workers' retirement times, so that they do not all retire at once [s]
LIFETIME_STAGGER_S = 300


def walltime_seconds(walltime: str) -> int:
    """Seconds of a Slurm time limit: ``MM``, ``MM:SS``, ``HH:MM:SS``, ``D-HH``,
    ``D-HH:MM`` or ``D-HH:MM:SS``; :class:`~mcdem.InputError` otherwise."""
    try:
        days, _, rest = str(walltime).rpartition("-")
        parts = [int(x) for x in rest.split(":")]
        if days:
            h, m, sec = (parts + [0, 0])[:3]
            return ((int(days) * 24 + h) * 60 + m) * 60 + sec
        if len(parts) == 3:
            return (parts[0] * 60 + parts[1]) * 60 + parts[2]
        if len(parts) in (1, 2):
            return parts[0] * 60 + (parts[1] if len(parts) == 2 else 0)
    except ValueError:
        pass
    raise InputError(f"[cluster.slurm] walltime {walltime!r} is not a Slurm time limit")


def slurm_options(options: dict | None = None) -> dict:
    """The ``SLURMCluster`` keywords of one worker job: one core, one single-threaded worker
    process, 4 GB, ``OMP_NUM_THREADS=1`` in the job's prologue; ``options`` (a spec's
    ``[cluster.slurm]`` table: ``queue``, ``account``, ``walltime``, ``memory``,
    ``job_extra_directives``, ...) override or add to them. With a ``walltime`` and no
    ``worker_extra_args`` of the user's, the worker retires ``LIFETIME_MARGIN_S`` before
    the job ends (``--lifetime``, staggered): its run is rescheduled and resumes from its
    checkpoint on a worker of a fresh job (:func:`make_client` keeps the job count)."""
    kw = {
        "cores": 1,
        "processes": 1,
        "memory": "4GB",
        "job_script_prologue": ["export OMP_NUM_THREADS=1"],
        **(options or {}),
    }
    if "walltime" in kw and "worker_extra_args" not in kw:
        wall = walltime_seconds(kw["walltime"])
        life = max(wall - LIFETIME_MARGIN_S - LIFETIME_STAGGER_S, wall // 2)
        kw["worker_extra_args"] = [
            "--lifetime",
            f"{life}s",
            "--lifetime-stagger",
            f"{min(LIFETIME_STAGGER_S, wall // 10)}s",
        ]
    return kw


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
        # adaptive with a fixed job count: a job that ends (wall clock) is replaced
        cluster.adapt(minimum_jobs=int(n_workers), maximum_jobs=int(n_workers))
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
