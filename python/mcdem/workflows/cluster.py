"""The one dask client factory of the campaigns (calibration, shear matrix).

``scheduler``:

* ``None`` (default) — an embedded :class:`distributed.LocalCluster` of ``n_workers``
  single-threaded worker processes with ``OMP_NUM_THREADS=1`` (one run per core);
* ``"inline"`` — no cluster: tasks run in this process, one after the other (tests, debugging);
* an address (``tcp://host:8786``) — an existing scheduler;
* ``"slurm"`` — a dask-jobqueue ``SLURMCluster`` scaled to ``n_workers`` jobs of one core
  (needs ``pip install 'mcdem[jobqueue]'``; ``slurm_options`` go to its constructor).
"""

from __future__ import annotations

import logging

from ..errors import InputError

__all__ = ["make_client", "close_client"]


def make_client(
    scheduler: str | None = None, n_workers: int = 2, slurm_options: dict | None = None
):
    """``(client, cluster)`` for ``scheduler`` (module docstring); ``client`` is ``None`` for
    ``"inline"``, ``cluster`` is ``None`` unless this call started one. Close both when done."""
    if scheduler == "inline":
        return None, None
    from distributed import Client, LocalCluster

    if scheduler == "slurm":
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError:
            raise InputError(
                "--jobqueue slurm needs dask-jobqueue (pip install 'mcdem[jobqueue]' "
                "or pip install dask-jobqueue)"
            ) from None
        kw = {
            "cores": 1,
            "processes": 1,
            "memory": "4GB",
            "job_script_prologue": ["export OMP_NUM_THREADS=1"],
            **(slurm_options or {}),
        }
        cluster = SLURMCluster(**kw)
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
