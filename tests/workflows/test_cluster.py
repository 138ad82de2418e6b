"""The cluster path of the campaigns without a cluster: the Slurm worker job that
``--jobqueue slurm`` would submit (dask-jobqueue builds it; nothing is submitted) and the
plan of ``mcdem campaign shear SPEC --dry-run``."""

from __future__ import annotations

import json
import sys

import pytest

import mcdem
from mcdem.cli import main
from mcdem.workflows.campaign import load_spec, plan_campaign
from mcdem.workflows.cluster import slurm_job_script, slurm_options, walltime_seconds

pytest.importorskip("dask_jobqueue", reason="the Slurm path needs dask-jobqueue ([test] extra)")


def test_job_script_of_one_worker():
    s = slurm_job_script({"queue": "compute", "account": "proj", "walltime": "02:00:00"})
    lines = s.splitlines()
    for want in (
        "#SBATCH -p compute",
        "#SBATCH -A proj",
        "#SBATCH -t 02:00:00",
        "#SBATCH -n 1",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH --mem=4G",
        "export OMP_NUM_THREADS=1",
    ):
        assert want in lines, want
    worker = next(ln for ln in lines if "dask_worker" in ln)
    # this interpreter, one single-threaded worker process per job, retiring 15 + 5 min
    # before the wall clock ends (its run then resumes on a fresh job's worker)
    assert worker.startswith(sys.executable) and "--nthreads 1" in worker
    assert worker.endswith("--lifetime 6000s --lifetime-stagger 300s")
    assert walltime_seconds("1-02:03:04") == 93784 and walltime_seconds("90") == 5400
    assert walltime_seconds("02:00:00") == walltime_seconds("120:00") == 7200
    with pytest.raises(mcdem.InputError, match="walltime"):
        walltime_seconds("two hours")
    # the user's own worker arguments are kept as given
    assert (
        slurm_options({"walltime": "1:00:00", "worker_extra_args": []})["worker_extra_args"] == []
    )
    # the user's options win over the defaults
    assert slurm_options({"memory": "2GB"})["memory"] == "2GB"
    assert "#SBATCH --mem=2G" in slurm_job_script({"memory": "2GB"}).splitlines()
    with pytest.raises(mcdem.InputError, match=r"\[cluster.slurm\]"):
        slurm_job_script({"no_such_option": 1})


def test_plan_of_the_full_spec(tmp_path):
    spec = load_spec("full")
    assert spec.cluster["slurm"]["walltime"] == "24:00:00"
    d = tmp_path / "c"
    runs = spec.runs()
    # one finished run, one with a checkpoint only
    for p, f in ((runs[0], "summary.json"), (runs[1], "checkpoint.h5")):
        (d / "runs" / p.key()).mkdir(parents=True)
        (d / "runs" / p.key() / f).write_text("{}")
    plan = plan_campaign(spec, d, jobqueue="slurm", n_workers=64)
    assert (plan["n_runs"], plan["done"], plan["resume"], plan["start"]) == (844, 1, 1, 842)
    assert sum(plan["by_model"].values()) == 843 and plan["workers"] == 64
    assert "#SBATCH -t 24:00:00" in plan["job_script"].splitlines()
    assert "--lifetime 85200s" in plan["job_script"] and plan["cluster"] == "slurm"
    local = plan_campaign(spec, d, scheduler="tcp://host:8786")
    assert local["cluster"] == "tcp://host:8786" and "job_script" not in local
    assert not (d / "spec.toml").exists()  # a dry run writes nothing
    with pytest.raises(mcdem.InputError, match="only 'slurm'"):
        plan_campaign(spec, d, jobqueue="pbs")


def test_cli_dry_run(tmp_path, capsys):
    assert (
        main(
            [
                "campaign",
                "shear",
                "full",
                "--jobqueue",
                "slurm",
                "--dry-run",
                "--dir",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    head, script = out.split("# the batch script", 1)
    assert json.loads(head)["start"] == 844
    assert "#!/usr/bin/env bash" in script and "dask_worker" in script
    assert not (tmp_path / "c").exists()
