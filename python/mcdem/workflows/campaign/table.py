"""The gathered campaign table: one row per run (``results.csv`` and ``results.h5``)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ...io.files import atomic_path, write_csv
from ...scenes.shear import ShearParams
from ...scenes.shear.series import read_series, sample_halves

__all__ = ["TABLE_COLUMNS", "COLUMNS", "TEXT_COLUMNS", "gather_table", "read_table"]

#: (column, unit) of results.csv; reduced units: p* = p d / k, gamma_dot* = gamma_dot
#: sqrt(rho d^3 / k), times in units of sqrt(rho d^3 / k) ("t*"); "-" dimensionless, "" text
COLUMNS = (
    ("key", ""),
    ("phi", "-"),
    ("shear_rate_star", "-"),
    ("model", ""),
    ("friction", "-"),
    ("poisson", "-"),
    ("restitution", "-"),
    ("gamma", "-"),
    ("mpr", "-"),
    ("e_scale", "-"),
    ("preparation", ""),
    ("conservative", ""),
    ("mc_mode", ""),
    ("mc_onset", ""),
    ("n", "-"),
    ("seed", "-"),
    ("status", ""),
    ("steady", ""),
    ("steady_transient", ""),
    ("drift", "-"),
    ("sample_moved_strain", "-"),
    ("failure_kind", ""),
    ("failure_strain", "-"),
    ("p_star", "-"),
    ("p_star_err", "-"),
    ("p_star_err_halves", "-"),
    ("p_k_star", "-"),
    ("p_k_star_err", "-"),
    ("tau_star", "-"),
    ("tau_star_err", "-"),
    ("mu_eff", "-"),
    ("mu_eff_err", "-"),
    ("Z", "-"),
    ("Z_err", "-"),
    ("Z_nr", "-"),
    ("Z_nr_err", "-"),
    ("rattler_fraction", "-"),
    ("T_star", "-"),
    ("T_star_err", "-"),
    ("inertial_number", "-"),
    ("normal_stress_diff_1", "-"),
    ("normal_stress_diff_2", "-"),
    ("max_overlap_ratio", "-"),
    ("total_strain", "-"),
    ("dt", "t*"),
    ("wall_time_s", "s"),
    ("wall_per_unit_strain_s", "s"),
    ("atom_steps_per_s", "1/s"),
    ("q6", "-"),
    ("crystalline_fraction", "-"),
    ("ordered", ""),
    ("energy", ""),
    ("energy_dissipation_ratio", "-"),
    ("energy_mc_work_ratio", "-"),
    ("energy_imbalance", "-"),
)
TABLE_COLUMNS = tuple(c for c, _ in COLUMNS)
TEXT_COLUMNS = ("key", "model", "status", "preparation", "failure_kind", "mc_mode", "mc_onset")


def gather_table(directory: Path, runs: list[ShearParams]) -> list[dict]:
    """Collect the summaries of ``runs`` into results.csv and results.h5. ``status``:
    ``done``, ``stopped`` (the run ended on a numerical failure, e.g. a multi-contact
    runaway: ``failure_kind``, ``failure_strain``) or ``missing``.

    Stationarity, judged on the sampled interval itself (``series.h5``,
    :func:`~mcdem.scenes.shear.series.sample_halves`): ``drift`` is the relative difference
    of the mean pressure between its second and first half, and ``steady`` is True when
    ``|drift| <= steady_rtol`` (the run's relative tolerance, 5 % by default).
    ``steady_transient`` is the run's own on-line detection, which decided when sampling
    began (two windows within two blocking errors *and* steady_rtol) and, for runs with
    ``max_sample_strain``, when it ended (the same test on the sample's halves;
    ``sample_moved_strain`` is how far the sample moved on for it, 0 without); it is stricter than
    its purpose where the pressure fluctuates slowly, because the blocking error of a
    0.2-strain window is then too small. ``p_star_err`` is the blocking error and
    ``p_star_err_halves`` the two-batch error (absolute, p* units) that carries the slow
    fluctuations. ``q6``, ``crystalline_fraction`` and ``ordered``: the bond order of the
    sampled flow (:mod:`mcdem.analysis.order`; the larger crystalline fraction of the
    sampling's first and last state; empty for runs made before it). Runs with ``energy``
    on add their ledger's ratios to the shear work: ``energy_dissipation_ratio``,
    ``energy_mc_work_ratio`` (the multi-contact closure's own work) and
    ``energy_imbalance`` (``mcdem.scenes.shear.series.energy_summary``)."""
    rows = []
    for p in runs:
        sp = directory / "runs" / p.key() / "summary.json"
        row = {**p.to_dict(), "key": p.key()}
        if sp.exists():
            s = json.loads(sp.read_text())
            row.update({k: s[k] for k in TABLE_COLUMNS if k in s and s[k] is not None})
            row["status"] = s.get("status", "done")
            fail = s.get("failure") or {}
            row["failure_kind"] = fail.get("kind", "")
            row["failure_strain"] = fail.get("strain", "")
            row["steady_transient"] = bool(s.get("steady"))
            row["sample_moved_strain"] = (
                s["sample_start_strain"] - s["sampling_began_strain"]
                if s.get("sample_drift")
                else 0.0
            )
            for k, v in (s.get("energy") or {}).items():  # the ledger (ShearParams.energy)
                if k in ("dissipation_ratio", "mc_work_ratio", "imbalance"):
                    row["energy_" + k] = v
            row.update(_stationarity(directory / "runs" / p.key() / "series.h5", p, row))
        else:
            row["status"] = "missing"
        rows.append({k: ("" if row.get(k) is None else row.get(k, "")) for k in TABLE_COLUMNS})
    write_csv(
        directory / "results.csv",
        COLUMNS,
        rows,
        [
            f"mcdem campaign: {len(rows)} runs; status done | stopped (failure_kind, "
            "failure_strain) | missing; steady: |drift| (p, second vs first half of the "
            "sample) <= steady_rtol; steady_transient: the run's own detection"
        ],
    )
    import h5py

    with atomic_path(directory / "results.h5") as tmp:
        with h5py.File(tmp, "w") as f:
            for k, unit in COLUMNS:
                vals = [r[k] for r in rows]
                if k not in TEXT_COLUMNS and all(
                    isinstance(v, (int, float, bool)) and not isinstance(v, str) for v in vals
                ):
                    f[k] = np.asarray(vals, dtype=float)
                else:
                    f[k] = np.asarray([str(v) for v in vals], dtype=h5py.string_dtype())
                f[k].attrs["units"] = unit
    return rows


def _stationarity(series_path: Path, params: ShearParams, row: dict) -> dict:
    """``steady``, ``drift`` and ``p_star_err_halves`` of a run from its sampled interval."""
    if row["status"] != "done" or not series_path.is_file():
        return {"steady": False, "drift": math.nan, "p_star_err_halves": math.nan}
    h = sample_halves(read_series(series_path, math.inf))
    p = row.get("p_star", math.nan)
    return {
        "steady": bool(abs(h["drift"]) <= params.steady_rtol),
        "drift": h["drift"],
        "p_star_err_halves": h["err_halves"] * abs(p),
    }


def read_table(directory: str | Path) -> list[dict]:
    """results.csv as a list of dicts with numbers converted (``#`` lines skipped)."""
    out = []
    with open(Path(directory) / "results.csv", newline="") as f:
        for r in csv.DictReader(line for line in f if not line.startswith("#")):
            row = {}
            for k, v in r.items():
                if k in TEXT_COLUMNS:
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
