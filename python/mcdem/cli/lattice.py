"""``mcdem reference lattice``: every engine model and every lattice closure against the FEM of a
sphere in a simple-cubic or body-centred-cubic lattice under isotropic compression
(:mod:`mcdem.workflows.lattice`).

The FEM forces come from the stored tables (``reference/data/lattice_sc.json``,
``lattice_bcc.json``) unless ``--recompute-fem`` (~2-3 s per nu for sc, ~10 s for bcc). Writes
``lattice.json`` (every run: status, force, range, period, MPR switches; the FEM and the
closures), ``lattice.csv`` (force / FEM per model and state) and ``lattice.png`` into ``--out``
(``lattice_bcc.*`` for ``--lattice bcc``; there the comparison is on the mean stress). "FEM" is
the small-strain (linear-elastic) solve; the isotropic lattices also carry the finite-strain
(neo-Hookean) FEM of ``lattice_sc_finite.json`` / ``lattice_bcc_finite.json`` as rows
``fem:finite_strain`` and a thick grey line: where it leaves 1, linear elasticity is no longer
the answer.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.files import write_csv, write_json
from ..reference.lattice import CLOSURES, load_lattice_table
from ..reference.lattice_fem import LOADINGS, lattice_phi
from ..workflows.lattice import LATTICE_KINDS, LATTICE_MODELS, lattice_table, plot_lattice
from ._help import HelpFormatter

__all__ = ["add_parser", "main", "CSV_COLUMNS"]

#: lattice.csv: (column, unit); forces are F / (E R^2)
CSV_COLUMNS = (
    ("model", ""),
    ("nu", "-"),
    ("d", "-"),
    ("phi", "-"),
    ("status", ""),
    ("force", "-"),
    ("force_over_fem", "-"),
    ("range_over_fem", "-"),
    ("period", "steps"),
    ("switched", "-"),
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "lattice",
        help="engine models and closures against the FEM on a dense cubic lattice",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--poisson",
        type=float,
        nargs="+",
        default=None,
        help="Poisson ratios (default: those of the stored FEM table)",
    )
    p.add_argument(
        "--models",
        nargs="+",
        choices=sorted(LATTICE_MODELS),
        default=list(LATTICE_MODELS),
        help="engine models",
    )
    p.add_argument("--lattice", choices=LATTICE_KINDS, default="sc", help="the lattice (sc or bcc)")
    p.add_argument(
        "--loading",
        choices=LOADINGS,
        default="isotropic",
        help="isotropic, or uniaxial (sc only: compressed along x, the lateral planes held)",
    )
    p.add_argument(
        "--recompute-fem",
        action="store_true",
        help="solve the FEM instead of reading the stored table",
    )
    p.add_argument("--out", type=Path, required=True, help="directory for JSON, CSV, PNG")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=main)
    return p


def main(args) -> int:
    kind, loading = args.lattice, args.loading
    try:
        d, stored, doc = load_lattice_table(kind, loading=loading)
    except ValueError as e:
        raise InputError(f"mcdem reference lattice: {e}") from None
    stem = "lattice" + ("" if kind == "sc" else f"_{kind}")
    stem += "" if loading == "isotropic" else f"_{loading}"
    nus = tuple(args.poisson) if args.poisson else tuple(sorted(stored))
    missing = [nu for nu in nus if nu not in stored]
    fem = None if (args.recompute_fem or missing) else stored
    if missing and not args.recompute_fem:
        print(f"mcdem reference lattice: no stored FEM at nu = {missing}; solving it")
    total = len(nus) * len(args.models) * len(d)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc="lattice")
    table = lattice_table(
        nus,
        d,
        tuple(args.models),
        CLOSURES,
        fem=fem,
        progress=bar.update if bar else None,
        lattice=kind,
        loading=loading,
    )
    if bar:
        bar.close()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for r in table["runs"]:
        f_ref = table["fem"][r.poisson_ratio][int(np.argmin(np.abs(d - r.d)))]
        rows.append(
            {
                "model": r.model,
                "nu": r.poisson_ratio,
                "d": r.d,
                "phi": r.phi,
                "status": r.status,
                "force": r.force,
                "force_over_fem": r.force / f_ref,
                "range_over_fem": (r.force_max - r.force_min) / f_ref,
                "period": r.period,
                "switched": r.switched,
            }
        )

    def static_row(model, status, nu, x, force, fem_force):
        # a closure or reference curve: a static force, no range, period or switch
        return {
            "model": model,
            "nu": nu,
            "d": float(x),
            "phi": float(lattice_phi(kind, x, loading)),
            "status": status,
            "force": float(force),
            "force_over_fem": float(force / fem_force),
            "range_over_fem": 0.0,
            "period": 0,
            "switched": 0.0,
        }

    for (cl, nu), f in table["closures"].items():
        for x, fx, fr in zip(d, f, table["fem"][nu]):
            rows.append(static_row(f"closure:{cl}", "closure", nu, x, fx, fr))
    for nu, ratio in table["finite_strain"].items():
        for x, r, fr in zip(d, ratio, table["fem"][nu]):
            if np.isfinite(r):
                rows.append(static_row("fem:finite_strain", "reference", nu, x, r * fr, fr))
    what = {
        ("sc", "isotropic"): "simple-cubic lattice",
        ("bcc", "isotropic"): "body-centred-cubic lattice, FEM as F_eq (stress-equivalent)",
        ("sc", "uniaxial"): "simple-cubic lattice, uniaxial along x: axial contact force",
    }[(kind, loading)]
    write_csv(
        args.out / f"{stem}.csv",
        CSV_COLUMNS,
        rows,
        meta=(f"forces F / (E R^2); d = pair overlap / 2R; {what}",),
    )
    write_json(
        args.out / f"{stem}.json",
        {
            "lattice": kind,
            "loading": loading,
            "runs": [vars(r) for r in table["runs"]],
            "fem": {str(k): v for k, v in table["fem"].items()},
            "closures": {f"{k[0]}/nu{k[1]:g}": v for k, v in table["closures"].items()},
            "finite_strain_over_fem": {str(k): v for k, v in table["finite_strain"].items()},
            "d": d,
            "fem_source": "recomputed" if fem is None else f"stored table of {doc['created']}",
        },
    )
    plot_lattice(table, args.out / f"{stem}.png")
    print(json.dumps(Counter(r["status"] for r in rows if r["status"] in ("cycling", "runaway"))))
    print(f"wrote {args.out / stem}.csv, {stem}.json, {stem}.png")
    return 0
