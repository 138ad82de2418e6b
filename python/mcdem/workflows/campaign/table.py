"""The gathered campaign table: one row per run (``results.csv`` and ``results.h5``)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ...io.files import atomic_path
from ...scenes.shear import ShearParams

__all__ = ["TABLE_COLUMNS", "gather_table", "read_table"]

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

    with atomic_path(directory / "results.h5") as tmp:
        with h5py.File(tmp, "w") as f:
            for k in TABLE_COLUMNS:
                vals = [r[k] for r in rows]
                if all(isinstance(v, (int, float, bool)) and not isinstance(v, str) for v in vals):
                    f[k] = np.asarray(vals, dtype=float)
                else:
                    f[k] = np.asarray([str(v) for v in vals], dtype=h5py.string_dtype())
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
