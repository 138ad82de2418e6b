"""Running a campaign: one dask task per run (packings first, shared by their runs), finished
runs skipped, failed runs retried once."""

from __future__ import annotations

import os
import time
import traceback
from collections import deque
from pathlib import Path

from ...engine import parallel
from ...errors import InputError
from ...io.files import atomic_write_text, write_json
from ...scenes.shear import ShearParams, load_packing, packing_path, run_shear
from ..cluster import close_client, make_client, slurm_job_script, slurm_options
from .spec import CampaignSpec
from .table import gather_table

__all__ = ["run_campaign", "plan_campaign"]


def _packing_task(params: dict, packing_dir: str) -> str:
    parallel.set_num_threads(1)
    p = ShearParams.from_dict(params)
    load_packing(p, Path(packing_dir))
    return str(packing_path(Path(packing_dir), p))


def _run_task(params: dict, run_dir: str, packing_dir: str, _packing: str | None = None) -> dict:
    os.environ["OMP_NUM_THREADS"] = "1"
    parallel.set_num_threads(1)
    return run_shear(ShearParams.from_dict(params), run_dir, packing_dir=packing_dir)


def _check_jobqueue(jobqueue: str | None) -> None:
    if jobqueue not in (None, "slurm"):
        raise InputError(f"--jobqueue: only 'slurm' is supported, got {jobqueue!r}")


def plan_campaign(
    spec: CampaignSpec,
    directory: str | Path,
    scheduler: str | None = None,
    jobqueue: str | None = None,
    n_workers: int | None = None,
) -> dict:
    """What :func:`run_campaign` would do, doing none of it (``--dry-run``): the runs of
    ``spec`` that ``directory`` has finished (``summary.json``), that would resume from a
    checkpoint, and that would start; the workers; with ``jobqueue="slurm"`` the
    ``SLURMCluster`` options (the spec's ``[cluster.slurm]`` over the defaults) and the batch
    script of one worker job (:func:`~mcdem.workflows.cluster.slurm_job_script`)."""
    _check_jobqueue(jobqueue)
    d = Path(directory)
    runs = spec.runs()
    state: dict = {"done": [], "resume": [], "start": []}
    for p in runs:
        rd = d / "runs" / p.key()
        kind = (
            "done"
            if (rd / "summary.json").exists()
            else "resume"
            if (rd / "checkpoint.h5").exists()
            else "start"
        )
        state[kind].append(p)
    workers = int(n_workers or spec.cluster.get("n_workers", 2))
    plan = {
        "campaign": spec.name,
        "directory": str(d),
        "n_runs": sum(len(v) for v in state.values()),
        **{k: len(v) for k, v in state.items()},
        "by_model": {
            m: sum(p.model == m for p in state["resume"] + state["start"])
            for m in sorted({p.model for p in runs})
        },
        "workers": workers,
        "cluster": jobqueue or scheduler or "local",
    }
    if jobqueue == "slurm":
        plan["slurm_options"] = slurm_options(spec.cluster.get("slurm"))
        plan["job_script"] = slurm_job_script(spec.cluster.get("slurm"))
    return plan


def run_campaign(
    spec: CampaignSpec,
    directory: str | Path,
    scheduler: str | None = None,
    jobqueue: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    echo=print,
) -> dict:
    """Run every unfinished run of ``spec`` in ``directory`` and gather the table.

    Returns ``{"computed": [...keys], "skipped": [...], "failed": {key: traceback},
    "retried": [...], "table": path, "wall_time_s": ...}``.
    """
    t0 = time.perf_counter()
    d = Path(directory)
    (d / "runs").mkdir(parents=True, exist_ok=True)
    (d / "packings").mkdir(exist_ok=True)
    atomic_write_text(d / "spec.toml", spec.source)
    runs = spec.runs()
    todo, skipped = [], []
    for p in runs:
        rd = d / "runs" / p.key()
        if (rd / "summary.json").exists():
            skipped.append(p.key())
        else:
            todo.append(p)
    report = {"n_runs": len(runs), "computed": [], "skipped": skipped, "failed": {}, "retried": []}
    _check_jobqueue(jobqueue)
    if todo:
        from distributed import as_completed

        workers = int(n_workers or spec.cluster.get("n_workers", 2))
        client, cluster = make_client(
            "slurm" if jobqueue == "slurm" else scheduler, workers, slurm=spec.cluster.get("slurm")
        )
        try:
            # Runs go in the spec's order (its block order is a priority: a campaign cut
            # short keeps the first blocks whole). Submitting everything at once does not
            # keep it (dask sends ready tasks to busy workers ahead of time, and runs two ready
            # tasks on one worker in either order), so one run per worker is in flight (the
            # workers asked for, or those an existing scheduler has, if more) and the next
            # one in order is submitted as one ends (a round trip of milliseconds against
            # runs of minutes). One packing task per packing file (the file name carries
            # everything the packing depends on: n, phi, std, seed and, for the second
            # protocol, its friction), submitted with its first run.
            queue = deque(todo)
            packs, futs = {}, {}
            ac = as_completed()

            def submit_next() -> None:
                p = queue.popleft()
                pk = packing_path(d / "packings", p).name
                if pk not in packs:
                    packs[pk] = client.submit(
                        _packing_task,
                        p.to_dict(),
                        str(d / "packings"),
                        key=f"packing-{p.key()}",
                        pure=False,
                    )
                f = client.submit(
                    _run_task,
                    p.to_dict(),
                    str(d / "runs" / p.key()),
                    str(d / "packings"),
                    packs[pk],
                    key=f"shear-{p.key()}",
                    pure=False,
                )
                futs[f] = (p, 0)
                ac.add(f)

            def fill() -> None:
                slots = max(workers, len(client.scheduler_info().get("workers", {})))
                while queue and len(futs) < slots:
                    submit_next()

            fill()
            bar = None
            if progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=len(todo), unit="run", desc=spec.name, dynamic_ncols=True)
            for f in ac:
                p, attempt = futs.pop(f)
                if f.status == "error":
                    exc = f.exception()
                    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
                    echo(
                        f"mcdem campaign: run {p.key()} (phi={p.phi}, rate*={p.shear_rate_star}, "
                        f"{p.model}, mu={p.friction}, nu={p.poisson}) failed "
                        f"(attempt {attempt + 1}): {type(exc).__name__}: {exc}"
                    )
                    if attempt == 0:
                        report["retried"].append(p.key())
                        g = client.submit(
                            _run_task,
                            p.to_dict(),
                            str(d / "runs" / p.key()),
                            str(d / "packings"),
                            key=f"shear-{p.key()}-retry",
                            pure=False,
                        )
                        futs[g] = (p, 1)
                        ac.add(g)
                        continue
                    report["failed"][p.key()] = tb
                else:
                    report["computed"].append(p.key())
                fill()
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            close_client(client, cluster)
    fails = d / "failures.json"
    if report["failed"]:
        write_json(fails, report["failed"])
    elif fails.exists():
        fails.unlink()
    rows = gather_table(d, runs)
    report["table"] = str(d / "results.csv")
    report["n_rows"] = len(rows)
    report["wall_time_s"] = time.perf_counter() - t0
    return report
