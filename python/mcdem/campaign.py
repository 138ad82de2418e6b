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
    DIR/packings/*.npz        one packing per (n, phi, std, seed), shared by its runs
    DIR/runs/<key>/           one run (mcdem.shear.run_shear): checkpoint, series, summary
    DIR/results.csv, .h5      the gathered table (one row per run)
    DIR/failures.json         runs that failed twice (with their tracebacks)

``<key>`` is :meth:`ShearParams.key`, a stable hash of all run parameters: a run whose
``summary.json`` exists is never recomputed; an unfinished one resumes from its checkpoint;
a run that raises is reported and retried once.
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import math
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .shear import ShearParams, shear_timestep

__all__ = ["CampaignSpec", "load_spec", "run_campaign", "read_table", "analyze",
           "fit_quasistatic", "estimate_cost", "quasistatic_branch"]

MATRIX_KEYS = ("phi", "shear_rate_star", "model", "friction", "poisson")
FULL_N = 20000


@dataclass
class CampaignSpec:
    name: str
    base: dict
    matrix: dict
    cluster: dict = field(default_factory=dict)
    source: str = ""

    def runs(self) -> list[ShearParams]:
        keys = list(self.matrix)
        out = []
        for combo in itertools.product(*(self.matrix[k] for k in keys)):
            out.append(ShearParams.from_dict({**self.base, **dict(zip(keys, combo))}))
        return out


def _resolve_spec_path(path: str | Path) -> Path:
    p = Path(path)
    if p.exists():
        return p
    from importlib import resources

    name = str(path)
    for cand in (name, f"shear_{name}.toml", f"{name}.toml"):
        res = resources.files("mcdem") / "data" / cand
        if res.is_file():
            return Path(str(res))
    raise InputError(f"campaign spec {path!r} not found (a path, or 'default' / 'full' / "
                     "'tiny' for the packaged specs)")


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec (TOML)."""
    import tomllib

    p = _resolve_spec_path(path)
    with open(p, "rb") as f:
        d = tomllib.load(f)
    unknown = set(d) - {"campaign", "base", "matrix", "cluster"}
    if unknown:
        raise InputError(f"{p}: unknown tables {sorted(unknown)}")
    matrix = d.get("matrix", {})
    for k, v in matrix.items():
        if not isinstance(v, list) or not v:
            raise InputError(f"{p}: matrix.{k} must be a non-empty list")
    spec = CampaignSpec(name=d.get("campaign", {}).get("name", p.stem), base=d.get("base", {}),
                        matrix=matrix, cluster=d.get("cluster", {}), source=p.read_text())
    spec.runs()  # validates every combination (ShearParams checks)
    return spec


# ---- tasks (run on dask workers) ----------------------------------------------------------

def _packing_task(params: dict, packing_dir: str) -> str:
    from . import parallel
    from .shear import load_packing, packing_path

    parallel.set_num_threads(1)
    p = ShearParams.from_dict(params)
    load_packing(p, Path(packing_dir))
    return str(packing_path(Path(packing_dir), p))


def _run_task(params: dict, run_dir: str, packing_dir: str, _packing: str | None = None) -> dict:
    from . import parallel
    from .shear import run_shear

    os.environ["OMP_NUM_THREADS"] = "1"
    parallel.set_num_threads(1)
    return run_shear(ShearParams.from_dict(params), run_dir, packing_dir=packing_dir)


# ---- cluster ------------------------------------------------------------------------------

def make_client(spec: CampaignSpec, scheduler: str | None = None, jobqueue: str | None = None,
                n_workers: int | None = None):
    """A dask Client: an existing scheduler, a dask-jobqueue Slurm cluster, or (default) an
    embedded LocalCluster of ``n_workers`` single-threaded worker processes."""
    from distributed import Client, LocalCluster

    nw = int(n_workers or spec.cluster.get("n_workers", 2))
    if scheduler:
        return Client(scheduler), None
    if jobqueue:
        if jobqueue != "slurm":
            raise InputError(f"--jobqueue: only 'slurm' is supported, got {jobqueue!r}")
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError:
            raise InputError("--jobqueue slurm needs dask-jobqueue (pip install 'mcdem[jobqueue]' "
                             "or pip install dask-jobqueue)") from None
        kw = {"cores": 1, "processes": 1, "memory": "4GB",
              "job_script_prologue": ["export OMP_NUM_THREADS=1"], **spec.cluster.get("slurm", {})}
        cluster = SLURMCluster(**kw)
        cluster.scale(jobs=nw)
        return Client(cluster), cluster
    cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR,
                           env={"OMP_NUM_THREADS": "1"})
    return Client(cluster), cluster


# ---- the campaign -------------------------------------------------------------------------

def run_campaign(spec: CampaignSpec, directory: str | Path, scheduler: str | None = None,
                 jobqueue: str | None = None, n_workers: int | None = None,
                 progress: bool = True, echo=print) -> dict:
    """Run every unfinished run of ``spec`` in ``directory`` and gather the table.

    Returns ``{"computed": [...keys], "skipped": [...], "failed": {key: traceback},
    "retried": [...], "table": path, "wall_time_s": ...}``.
    """
    t0 = time.perf_counter()
    d = Path(directory)
    (d / "runs").mkdir(parents=True, exist_ok=True)
    (d / "packings").mkdir(exist_ok=True)
    (d / "spec.toml").write_text(spec.source)
    runs = spec.runs()
    todo, skipped = [], []
    for p in runs:
        rd = d / "runs" / p.key()
        if (rd / "summary.json").exists():
            skipped.append(p.key())
        else:
            todo.append(p)
    report = {"n_runs": len(runs), "computed": [], "skipped": skipped, "failed": {},
              "retried": []}
    if todo:
        from distributed import as_completed

        client, cluster = make_client(spec, scheduler, jobqueue, n_workers)
        try:
            packs = {}
            for p in todo:
                pk = (p.n, p.phi, p.std_diameter, p.seed)
                if pk not in packs:
                    packs[pk] = client.submit(_packing_task, p.to_dict(), str(d / "packings"),
                                              key=f"packing-{p.key()}", pure=False)
            futs = {}
            for p in todo:
                f = client.submit(_run_task, p.to_dict(), str(d / "runs" / p.key()),
                                  str(d / "packings"),
                                  packs[(p.n, p.phi, p.std_diameter, p.seed)],
                                  key=f"shear-{p.key()}", pure=False)
                futs[f] = (p, 0)
            bar = None
            if progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=len(todo), unit="run", desc=spec.name, dynamic_ncols=True)
            ac = as_completed(list(futs))
            for f in ac:
                p, attempt = futs.pop(f)
                if f.status == "error":
                    exc = f.exception()
                    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
                    echo(f"mcdem campaign: run {p.key()} (phi={p.phi}, rate*={p.shear_rate_star}, "
                         f"{p.model}, mu={p.friction}, nu={p.poisson}) failed "
                         f"(attempt {attempt + 1}): {type(exc).__name__}: {exc}")
                    if attempt == 0:
                        report["retried"].append(p.key())
                        g = client.submit(_run_task, p.to_dict(), str(d / "runs" / p.key()),
                                          str(d / "packings"), key=f"shear-{p.key()}-retry",
                                          pure=False)
                        futs[g] = (p, 1)
                        ac.add(g)
                        continue
                    report["failed"][p.key()] = tb
                else:
                    report["computed"].append(p.key())
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    fails = d / "failures.json"
    if report["failed"]:
        fails.write_text(json.dumps(report["failed"], indent=1))
    elif fails.exists():
        fails.unlink()
    rows = gather_table(d, runs)
    report["table"] = str(d / "results.csv")
    report["n_rows"] = len(rows)
    report["wall_time_s"] = time.perf_counter() - t0
    return report


TABLE_COLUMNS = ("key", "phi", "shear_rate_star", "model", "friction", "poisson", "restitution",
                 "n", "seed", "status", "steady", "p_star", "p_star_err", "p_k_star",
                 "p_k_star_err", "tau_star", "tau_star_err", "mu_eff", "mu_eff_err", "Z", "Z_err",
                 "Z_nr", "Z_nr_err", "rattler_fraction", "T_star", "T_star_err",
                 "inertial_number", "normal_stress_diff_1", "normal_stress_diff_2",
                 "max_overlap_ratio", "total_strain", "dt", "wall_time_s",
                 "wall_per_unit_strain_s", "atom_steps_per_s")


def gather_table(directory: Path, runs: list[ShearParams]) -> list[dict]:
    """Collect the summaries of ``runs`` into results.csv and results.h5."""
    rows = []
    for p in runs:
        sp = directory / "runs" / p.key() / "summary.json"
        row = {**p.to_dict(), "key": p.key()}
        if sp.exists():
            s = json.loads(sp.read_text())
            row.update({k: s[k] for k in TABLE_COLUMNS if k in s})
            row["status"] = "done"
        else:
            row["status"] = "missing"
        rows.append({k: row.get(k, "") for k in TABLE_COLUMNS})
    with open(directory / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=TABLE_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    import h5py

    tmp = directory / "results.h5.tmp"
    with h5py.File(tmp, "w") as f:
        for k in TABLE_COLUMNS:
            vals = [r[k] for r in rows]
            if all(isinstance(v, (int, float, bool)) and not isinstance(v, str) for v in vals):
                f[k] = np.asarray(vals, dtype=float)
            else:
                f[k] = np.asarray([str(v) for v in vals], dtype=h5py.string_dtype())
    os.replace(tmp, directory / "results.h5")
    return rows


def read_table(directory: str | Path) -> list[dict]:
    """results.csv as a list of dicts with numbers converted."""
    out = []
    with open(Path(directory) / "results.csv", newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                if k in ("key", "model", "status"):
                    row[k] = v
                elif v in ("True", "False"):
                    row[k] = v == "True"
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = math.nan
            out.append(row)
    return out


def estimate_cost(spec: CampaignSpec, atom_steps_per_s: float, n_workers: int = 2) -> dict:
    """Estimated worker time of a spec: sum over runs of N * (expected strain) /
    (gamma_dot* dt) / ``atom_steps_per_s`` (a measured single-thread rate); the expected
    strain is pre + 2 windows + sample (the minimum; a run that is slow to become steady
    costs up to pre + max_transient + sample)."""
    total = worst = 0.0
    for p in spec.runs():
        steps = 1.0 / (p.shear_rate_star * shear_timestep(p))
        total += p.n * steps * (p.pre_strain + 2 * p.window_strain + p.sample_strain)
        worst += p.n * steps * (p.pre_strain + max(p.max_transient_strain, 2 * p.window_strain)
                                + p.sample_strain)
    return {"runs": len(spec.runs()), "atom_steps": total,
            "worker_hours": total / atom_steps_per_s / 3600.0,
            "wall_hours": total / atom_steps_per_s / 3600.0 / n_workers,
            "wall_hours_worst": worst / atom_steps_per_s / 3600.0 / n_workers}


# ---- analysis -----------------------------------------------------------------------------

def qs_law(phi, alpha, phi_c, beta):
    """p_QS / k = alpha |phi - phi_C|^beta."""
    return alpha * np.abs(np.asarray(phi) - phi_c) ** beta


def quasistatic_branch(rows: list[dict], plateau_rtol: float = 0.25) -> list[dict]:
    """p_QS(phi) from the low-rate plateau: at each phi the two lowest rates must agree
    within ``plateau_rtol`` (relative; a rate-independent, quasi-static response; below
    phi_C p* falls ~ rate^2 instead); p_QS is then their error-weighted mean."""
    out = []
    by_phi: dict = {}
    for r in rows:
        if r.get("status") == "done" and r["p_star"] == r["p_star"]:
            by_phi.setdefault(r["phi"], []).append(r)
    for phi, rs in sorted(by_phi.items()):
        rs = sorted(rs, key=lambda r: r["shear_rate_star"])
        if len(rs) < 2:
            continue
        a, b = rs[0], rs[1]
        if not (a["p_star"] > 0 and b["p_star"] > 0):
            continue
        if abs(a["p_star"] - b["p_star"]) > plateau_rtol * max(a["p_star"], b["p_star"]):
            continue
        ea = max(a["p_star_err"], 1e-3 * a["p_star"])
        eb = max(b["p_star_err"], 1e-3 * b["p_star"])
        w = np.array([1 / ea**2, 1 / eb**2])
        m = float((w @ [a["p_star"], b["p_star"]]) / w.sum())
        # error: the larger of the statistical error and half the plateau difference
        err = max(1.0 / math.sqrt(w.sum()), 0.5 * abs(a["p_star"] - b["p_star"]))
        out.append({"phi": phi, "p_qs": m, "p_qs_err": err,
                    "rates": [a["shear_rate_star"], b["shear_rate_star"]]})
    return out


def fit_quasistatic(phi, p, err) -> dict:
    """Fit p_QS = alpha (phi - phi_C)^beta (phi > phi_C) with scipy curve_fit; the errors
    are the square roots of the covariance diagonal (scaled by the reduced chi^2, as the
    plateau values carry systematic as well as statistical error)."""
    from scipy.optimize import curve_fit

    phi, p, err = (np.asarray(v, float) for v in (phi, p, err))
    if phi.size < 3:
        return {"ok": False, "reason": f"{phi.size} plateau points (need >= 3)", "n": int(phi.size)}
    lo_c = 0.3
    hi_c = float(phi.min()) - 1e-4
    beta0 = 1.5
    phic0 = min(0.62, hi_c - 0.01) if hi_c - 0.01 > lo_c else 0.5 * (lo_c + hi_c)
    alpha0 = float(p.max() / (phi.max() - phic0) ** beta0)
    try:
        popt, pcov = curve_fit(qs_law, phi, p, p0=[alpha0, phic0, beta0], sigma=err,
                               absolute_sigma=False, bounds=([0, lo_c, 0.1], [np.inf, hi_c, 6.0]),
                               maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        return {"ok": False, "reason": str(exc), "n": int(phi.size)}
    perr = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(3, np.inf)
    chi2 = float(np.sum(((qs_law(phi, *popt) - p) / err) ** 2))
    return {"ok": True, "alpha_qs": popt[0], "alpha_qs_err": perr[0], "phi_c": popt[1],
            "phi_c_err": perr[1], "beta": popt[2], "beta_err": perr[2], "chi2": chi2,
            "dof": int(phi.size - 3), "n": int(phi.size),
            "note": "errors undetermined (dof = 0)" if phi.size == 3 else ""}


def _group_key(r) -> tuple:
    return (r["model"], r["friction"], r["poisson"])


def analyze(directory: str | Path, out: str | Path | None = None) -> dict:
    """Figures (PNG) and the quasi-static fit of a campaign directory; writes
    ``fit.json`` and returns its content."""
    from ._plot import pyplot, save_figure

    plt = pyplot()

    d = Path(directory)
    o = Path(out) if out is not None else d / "analysis"
    o.mkdir(parents=True, exist_ok=True)
    rows = [r for r in read_table(d) if r["status"] == "done"]
    if not rows:
        raise InputError(f"{d}: no finished runs in results.csv")
    n_min = int(min(r["n"] for r in rows))
    tag = f" (reduced N = {n_min})" if n_min < FULL_N else f" (N = {n_min})"
    groups: dict = {}
    for r in rows:
        groups.setdefault(_group_key(r), []).append(r)
    result = {"n": n_min, "reduced_n": n_min < FULL_N, "groups": [], "figures": []}
    cmap = plt.get_cmap("viridis")
    for gk, rs in sorted(groups.items()):
        model, mu, nu = gk
        label = f"{model}, mu={mu:g}, nu={nu:g}"
        slug = f"{model}_mu{mu:g}_nu{nu:g}"
        phis = sorted({r["phi"] for r in rs})
        for qty, ylab, logy in (("p_star", "p* = p d / k", True),
                                ("p_k_star", "p_k* = p_k d / k", True),
                                ("Z", "Z (all; dashed: without rattlers)", False),
                                ("mu_eff", "mu_eff = tau / p", False)):
            fig, ax = plt.subplots(figsize=(5.5, 4.2))
            for k, phi in enumerate(phis):
                sel = sorted((r for r in rs if r["phi"] == phi), key=lambda r: r["shear_rate_star"])
                x = [r["shear_rate_star"] for r in sel]
                c = cmap(k / max(1, len(phis) - 1))
                ax.errorbar(x, [r[qty] for r in sel], yerr=[r[qty + "_err"] for r in sel],
                            marker="o", ms=3, color=c, label=f"phi={phi:g}", capsize=2)
                if qty == "Z":
                    ax.plot(x, [r["Z_nr"] for r in sel], ls="--", color=c)
            ax.set_xscale("log")
            if logy:
                ax.set_yscale("log")
            ax.set_xlabel("gamma_dot* = gamma_dot sqrt(rho d^3 / k)")
            ax.set_ylabel(ylab)
            ax.set_title(label + tag, fontsize=9)
            ax.legend(fontsize=7)
            result["figures"].append(str(save_figure(fig, o / f"{qty}_vs_rate_{slug}.png", 120)))
        qs = quasistatic_branch(rs)
        fit = fit_quasistatic([q["phi"] for q in qs], [q["p_qs"] for q in qs],
                              [q["p_qs_err"] for q in qs]) if qs else {"ok": False,
                                                                      "reason": "no plateau"}
        result["groups"].append({"model": model, "friction": mu, "poisson": nu,
                                 "plateau": qs, "fit": fit})
    # p_QS vs nu, per (model, mu), one curve per phi
    by_mm: dict = {}
    for g in result["groups"]:
        by_mm.setdefault((g["model"], g["friction"]), []).append(g)
    for (model, mu), gs in sorted(by_mm.items()):
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        phis = sorted({q["phi"] for g in gs for q in g["plateau"]})
        for k, phi in enumerate(phis):
            pts = sorted((g["poisson"], q["p_qs"], q["p_qs_err"]) for g in gs
                         for q in g["plateau"] if q["phi"] == phi)
            if pts:
                ax.errorbar(*zip(*pts), marker="o", capsize=2, label=f"phi={phi:g}",
                            color=cmap(k / max(1, len(phis) - 1)))
        ax.set_xlabel("nu")
        ax.set_ylabel("p_QS* (low-rate plateau)")
        ax.set_yscale("log")
        ax.set_title(f"{model}, mu={mu:g}" + tag, fontsize=9)
        if phis:
            ax.legend(fontsize=7)
        result["figures"].append(str(save_figure(fig, o / f"p_qs_vs_nu_{model}_mu{mu:g}.png", 120)))
    # fit figure per group
    for g in result["groups"]:
        if not g["plateau"]:
            continue
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        q = g["plateau"]
        ax.errorbar([x["phi"] for x in q], [x["p_qs"] for x in q],
                    yerr=[x["p_qs_err"] for x in q], fmt="o", label="plateau")
        f = g["fit"]
        if f.get("ok"):
            xx = np.linspace(f["phi_c"] + 1e-3, max(x["phi"] for x in q), 100)
            ax.plot(xx, qs_law(xx, f["alpha_qs"], f["phi_c"], f["beta"]),
                    label=f"alpha={f['alpha_qs']:.3g}, phi_C={f['phi_c']:.3f}, beta={f['beta']:.2f}")
        ax.set_yscale("log")
        ax.set_xlabel("phi")
        ax.set_ylabel("p_QS / k")
        ax.set_title(f"{g['model']}, mu={g['friction']:g}, nu={g['poisson']:g}" + tag, fontsize=9)
        ax.legend(fontsize=7)
        name = f"qs_fit_{g['model']}_mu{g['friction']:g}_nu{g['poisson']:g}.png"
        result["figures"].append(str(save_figure(fig, o / name, 120)))
    result = _clean(result)
    (o / "fit.json").write_text(json.dumps(result, indent=1))
    shutil.copy(o / "fit.json", d / "fit.json")
    return result


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
