"""``mcdem campaign shear SPEC``, ``mcdem analyze shear DIR`` and ``mcdem analyze dense DIR``
(see :mod:`mcdem.workflows.campaign`).

Examples::

    mcdem campaign shear paper --dir runs/shear_paper            # the paper's study, N = 2,000
    mcdem campaign shear default --dir runs/shear_default        # packaged reduced-N spec
    mcdem campaign shear my.toml --scheduler tcp://host:8786     # an existing dask cluster
    mcdem campaign shear full --jobqueue slurm                   # dask-jobqueue on Slurm
    mcdem campaign shear full --jobqueue slurm --dry-run         # its job script, submits nothing
    mcdem campaign shear full --estimate                         # cost only, runs nothing
    mcdem analyze shear runs/shear_default
    mcdem campaign shear dense --dir runs/shear_dense            # phi >= 0.8, mcdem.calibrated
    mcdem analyze dense runs/shear_dense --store                 # against the shipped study
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..workflows.campaign import (
    analyze,
    estimate_cost,
    load_spec,
    plan_campaign,
    run_campaign,
)
from ..workflows.campaign.dense import __doc__ as dense_doc
from ..workflows.campaign.dense import dense_rerun, format_dense, store_dense
from ..workflows.campaign.spec import measure_throughput, packaged_specs
from ._help import HelpFormatter


def add_parser(subparsers) -> None:
    c = subparsers.add_parser("campaign", help="parameter campaigns on dask.distributed")
    cs = c.add_subparsers(dest="campaign_command", metavar="KIND")
    p = cs.add_parser(
        "shear",
        help="the dense-shear matrix phi x rate x model x mu x nu",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "spec", help="TOML spec path, or a packaged spec: " + " | ".join(packaged_specs())
    )
    p.add_argument("--dir", default=None, help="campaign directory (default ./campaign_<name>)")
    p.add_argument("--scheduler", default=None, help="address of an existing dask scheduler")
    p.add_argument("--jobqueue", default=None, choices=["slurm"], help="dask-jobqueue cluster")
    p.add_argument("--workers", type=int, default=None, help="workers (default spec, 2)")
    p.add_argument(
        "--estimate",
        action="store_true",
        help="print the estimated cost (a short measured run) and exit",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print what would run (finished, resumable and new runs; with --jobqueue slurm "
        "the job options and the batch script of one worker job) and submit nothing",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(
        func=_campaign,
        resume_hint="Finished runs are kept and unfinished ones resume "
        "from their checkpoints: rerun the same command ({cmd}).",
    )
    c.set_defaults(func=lambda a: (c.print_help(), 2)[1])

    a = subparsers.add_parser("analyze", help="analysis of campaign results")
    asub = a.add_subparsers(dest="analyze_command", metavar="KIND")
    q = _analyze_parser(
        asub,
        "shear",
        "figures + quasi-static fit of a shear campaign",
        __doc__,
        "figure directory (default DIR/analysis)",
        "also write the study table and response surface into the package "
        "(mcdem/data/rheology.json, read by mcdem.rheology)",
    )
    q.add_argument(
        "--group-figures",
        action="store_true",
        help="one figure per quantity for every (model, mu, nu) group, also where an overview "
        "shows it",
    )
    q.set_defaults(func=_analyze)
    dn = _analyze_parser(
        asub,
        "dense",
        "the dense rerun (spec dense) against the shipped study",
        dense_doc,
        "output directory (default DIR/analysis)",
        "also write it into the package (mcdem/data/rheology_dense.json, read by "
        "mcdem.rheology.load_dense)",
    )
    dn.set_defaults(func=_analyze_dense)
    a.set_defaults(func=lambda a_: (a.print_help(), 2)[1])


def _analyze_parser(asub, name, help_, description, out_help, store_help):
    """``mcdem analyze NAME DIR [--out OUT] [--store]``."""
    q = asub.add_parser(name, help=help_, description=description, formatter_class=HelpFormatter)
    q.add_argument("dir", help="campaign directory")
    q.add_argument("--out", default=None, help=out_help)
    q.add_argument("--store", action="store_true", help=store_help)
    return q


def _campaign(args) -> int:
    spec = load_spec(args.spec)
    if args.estimate:
        rates = measure_throughput({p.model for p in spec.runs()}, n=max(p.n for p in spec.runs()))
        est = estimate_cost(spec, rates, args.workers or spec.cluster.get("n_workers", 2))
        est["measured_atom_steps_per_s_1thread"] = rates
        print(json.dumps(est, indent=1))
        return 0
    d = Path(args.dir or f"campaign_{spec.name}")
    if args.dry_run:
        plan = plan_campaign(
            spec, d, scheduler=args.scheduler, jobqueue=args.jobqueue, n_workers=args.workers
        )
        script = plan.pop("job_script", None)
        print(json.dumps(plan, indent=1))
        if script is not None:
            print(f"# the batch script of each of the {plan['workers']} worker jobs:")
            print(script)
        return 0
    rep = run_campaign(
        spec,
        d,
        scheduler=args.scheduler,
        jobqueue=args.jobqueue,
        n_workers=args.workers,
        progress=not args.no_progress,
        echo=lambda s: print(s, file=sys.stderr),
    )
    print(
        f"{spec.name}: {rep['n_runs']} runs, {len(rep['computed'])} computed, "
        f"{len(rep['skipped'])} already done, {len(rep['retried'])} retried, "
        f"{len(rep['failed'])} failed; table {rep['table']} "
        f"({rep['wall_time_s']:.1f} s)"
    )
    return 1 if rep["failed"] else 0


def value_pm(v, err, fmt: str) -> str:
    """``v +- err`` in ``fmt``; the error is left out when it is unknown (None or NaN: a fit
    through as many points as parameters has no error estimate)."""
    if err is None or not math.isfinite(err):
        return f"{v:{fmt}} (no error estimate)"
    return f"{v:{fmt}} +- {err:.2g}"


def _analyze_dense(args) -> int:
    doc = dense_rerun(args.dir)
    paths = store_dense(doc, args.out or Path(args.dir) / "analysis", store=args.store)
    print(format_dense(doc))
    print("\n".join(f"{k}: {v}" for k, v in paths.items()))
    return 0


def _analyze(args) -> int:
    res = analyze(args.dir, args.out, store=args.store, group_figures=args.group_figures)
    for g in res["groups"]:
        f = g["fit"]
        head = f"{g['model']:7s} mu={g['friction']:g} nu={g['poisson']:g}:"
        if f.get("ok"):
            print(
                f"{head} p_QS/k = alpha |phi - phi_C|^beta: alpha = "
                f"{value_pm(f['alpha_qs'], f.get('alpha_qs_err'), '.4g')}, phi_C = "
                f"{value_pm(f['phi_c'], f.get('phi_c_err'), '.4f')}, beta = "
                f"{value_pm(f['beta'], f.get('beta_err'), '.3f')} ({f['n']} plateau points"
                + (f"; {f['note']}" if f.get("phi_c_at_bound") else "")
                + ")"
            )
        else:
            print(f"{head} no fit ({f.get('reason')})")
    runs = res["runs"]
    print(
        f"runs: {runs['done']} done, {runs['stopped']} stopped (numerical failure), "
        f"{runs['missing']} missing; {runs['not_steady']} not steady (the sample drifts by more "
        "than steady_rtol; hollow in the figures)"
    )
    for m, f in res.get("rheology", {}).items():
        q = f["quality"]
        print(
            f"surface {m}: RMS relative error {q['rms_relative_error_all']:.3f} over {f['n']} runs"
            + (
                f", {q['rms_relative_error_held_out']:.3f} on {q['n_held_out']} held-out runs "
                f"({q['held_out']})"
                if "rms_relative_error_held_out" in q
                else ""
            )
        )
    sp = res.get("preparation_spread", {})
    if sp.get("pairs"):
        print(
            f"preparation spread (compress vs grow, phi >= {sp['from_phi']}): RMS "
            f"{100 * sp['relative']:.1f} % over {len(sp['pairs'])} pairs"
        )
    print(
        f"figures and fit.json in {args.out or Path(args.dir) / 'analysis'}"
        + ("  [reduced N]" if res["reduced_n"] else "")
        + (f"; stored {res['stored']}" if "stored" in res else "")
    )
    return 0
