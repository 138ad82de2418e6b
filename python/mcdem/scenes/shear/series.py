"""The time series of a shear run (one sample per recorded strain increment), its HDF5 file
and the time averages over the sampling phase with blocking errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ...analysis.stats import block_mean, ratio_mean
from ...io.files import atomic_path
from .params import ShearParams, stiffness_scale

__all__ = [
    "SERIES",
    "PHASES",
    "SERIES_UNITS",
    "sample_observables",
    "write_series",
    "read_series",
    "summarize",
    "sample_halves",
    "energy_summary",
    "plot_series",
]

SERIES = (
    "strain",
    "time",
    "phase",
    "p",
    "p_k",
    "tau",
    "sxx",
    "syy",
    "szz",
    "sxy",
    "syx",
    "sxz",
    "syz",
    "Z",
    "Z_nr",
    "rattlers",
    "T",
    "max_overlap",
)
PHASES = {"preshear": 0, "transient": 1, "sample": 2, "done": 3}

#: the unit of each series in the reduced units of the shear scene (d = 1 the mean diameter,
#: rho = 1, k = E d = 1): time t0 = sqrt(rho d^3 / k), stress k / d, temperature (d / t0)^2
SERIES_UNITS = {
    "strain": "-",
    "time": "sqrt(rho d^3/k)",
    "phase": "-",
    "p": "k/d",
    "p_k": "k/d",
    "tau": "k/d",
    "sxx": "k/d",
    "syy": "k/d",
    "szz": "k/d",
    "sxy": "k/d",
    "syx": "k/d",
    "sxz": "k/d",
    "syz": "k/d",
    "Z": "-",
    "Z_nr": "-",
    "rattlers": "-",
    "T": "k/(rho d)",
    "max_overlap": "-",
}


def sample_observables(sim, shear_rate: float) -> dict:
    """One sample of the shear observables of the current state."""
    o = sim.observables()
    s = o["stress"]
    m = np.asarray(sim.state.masses)
    temp = 2.0 * o["kinetic_energy"] / (3.0 * float(np.sum(m)))
    return {
        "p": o["pressure"],
        "p_k": o["kinetic_pressure"],
        "tau": -0.5 * (s[0, 1] + s[1, 0]),
        "sxx": s[0, 0],
        "syy": s[1, 1],
        "szz": s[2, 2],
        "sxy": s[0, 1],
        "syx": s[1, 0],
        "sxz": s[0, 2],
        "syz": s[1, 2],
        "Z": o["coordination"],
        "Z_nr": o["coordination_no_rattlers"],
        "rattlers": o["rattler_fraction"],
        "T": temp,
        "max_overlap": o["max_overlap_ratio"],
    }


def write_series(path: Path, series: dict, attrs: dict) -> None:
    """The series as one dataset each with its ``units`` attribute (:data:`SERIES_UNITS`;
    ``phase`` also names its codes), ``attrs`` as root attributes beside the units system."""
    import h5py

    with atomic_path(path, suffix=".h5.tmp") as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["units"] = "reduced: d = 1 (mean diameter), rho = 1, k = E d = 1"
            for k in SERIES:
                f[k] = np.asarray(series[k], dtype=float)
                f[k].attrs["units"] = SERIES_UNITS[k]
            f["phase"].attrs["codes"] = json.dumps(PHASES)
            for k, v in attrs.items():
                f.attrs[k] = v


def read_series(path: Path, max_strain: float) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        s = {k: list(np.asarray(f[k])) for k in SERIES}
    keep = [i for i, e in enumerate(s["strain"]) if e <= max_strain * (1 + 1e-12) + 1e-15]
    return {k: [v[i] for i in keep] for k, v in s.items()}


def summarize(params: ShearParams, series: dict, prog, extra: dict) -> dict:
    """Time averages over the sampling phase, with blocking errors (``prog``: the run's
    progress record, with ``steady``, ``sample_start`` and ``windows``)."""
    ph = np.asarray(series["phase"])
    sel = ph == PHASES["sample"]
    out: dict = {
        "params": params.to_dict(),
        "key": params.key(),
        "steady": prog.steady,
        "sample_start_strain": prog.sample_start,
        "n_samples": int(sel.sum()),
        "windows": prog.windows,
        **(
            {"sample_drift": prog.drift, "sampling_began_strain": prog.sampling_began}
            if prog.drift
            else {}
        ),
        **extra,
    }
    if not sel.any():
        return out
    order = extra.get("order") or {}
    if order:  # the flags a study filters on (analysis.order): the end state's, or the start's
        start = extra.get("order_start") or {}
        out["q6"] = order["q6"]
        out["crystalline_fraction"] = max(
            order["crystalline_fraction"], start.get("crystalline_fraction", 0.0)
        )
        out["ordered"] = bool(order["ordered"] or start.get("ordered", False))
    col = {k: np.asarray(series[k], float)[sel] for k in SERIES}
    k, d, rho, g = stiffness_scale(params.model), 1.0, 1.0, params.shear_rate_star
    for name, arr, scale in (
        ("p_star", col["p"], d / k),
        ("p_k_star", col["p_k"], d / k),
        ("tau_star", col["tau"], d / k),
        ("Z", col["Z"], 1.0),
        ("Z_nr", col["Z_nr"], 1.0),
        ("rattler_fraction", col["rattlers"], 1.0),
        ("T_star", col["T"], 1.0 / (g * d) ** 2),
        ("normal_stress_diff_1", col["sxx"] - col["syy"], d / k),
        ("normal_stress_diff_2", col["syy"] - col["szz"], d / k),
        ("sigma_xy_asym", col["sxy"] - col["syx"], d / k),
    ):
        m, e = block_mean(arr * scale)
        out[name], out[name + "_err"] = m, e
    out["mu_eff"], out["mu_eff_err"] = ratio_mean(col["tau"], col["p"])
    p = out["p_star"] * k / d
    out["inertial_number"] = g * d / math.sqrt(p / rho) if p > 0 else math.inf
    out["shear_rate_star"] = g
    out["max_overlap_ratio"] = float(np.max(col["max_overlap"]))
    return out


def energy_summary(balance: dict, volume: float, shear_rate: float) -> dict:
    """The energy ledger of the sampling phase (:meth:`mcdem.Simulation.energy_balance`) per
    unit strain and volume (k/d in reduced units: a stress): ``shear_work`` (= the mean of
    -sigma_xy over the window for a steady run), ``dissipation``, ``mc_work`` (the work of the
    multi-contact closure itself; 0 for Hertz up to the integration error), ``delta_energy``
    (kinetic, rotational and elastic change), their ratios to the shear work
    ``dissipation_ratio``, ``mc_work_ratio``, ``imbalance`` ((dissipation + delta - input) /
    input), ``residual_ratio`` (the ledger's own error) and the strain covered."""
    strain = balance["time"] * shear_rate
    if not (strain > 0 and balance["input"] != 0):
        return {"strain": strain}
    per = 1.0 / (strain * volume)
    return {
        "strain": strain,
        "shear_work": balance["shear_work"] * per,
        "input": balance["input"] * per,
        "dissipation": balance["dissipation"] * per,
        "mc_work": balance["mc_work"] * per,
        "delta_energy": balance["delta_energy"] * per,
        "dissipation_ratio": balance["dissipation"] / balance["input"],
        "mc_work_ratio": balance["mc_work"] / balance["input"],
        "imbalance": balance["imbalance"],
        "residual_ratio": balance["residual"] / balance["input"],
    }


def sample_halves(series: dict, key: str = "p") -> dict:
    """The stationarity of the sampled interval: the means of ``key`` over its first and its
    second half. ``drift`` = ``(m_2 - m_1) / |m|`` (m the mean over the whole interval) and
    ``err_halves`` = ``|m_2 - m_1| / 2 / |m|``, the batch-means standard error of m with two
    batches, as a relative error. The blocking error of a 0.8-strain sample underestimates
    the error where the pressure fluctuates on strain scales of 0.1-0.5 (near phi_C, and
    the slow decay after the overshoot at high rates): the half difference carries those
    slow fluctuations. NaN for fewer than 4 samples."""
    ph = np.asarray(series["phase"])
    x = np.asarray(series[key], float)[ph == PHASES["sample"]]
    if x.size < 4:
        return {"drift": math.nan, "err_halves": math.nan}
    h = x.size // 2
    m, m1, m2 = float(np.mean(x)), float(np.mean(x[:h])), float(np.mean(x[h:]))
    if m == 0.0:
        return {"drift": math.nan, "err_halves": math.nan}
    return {"drift": (m2 - m1) / abs(m), "err_halves": abs(m2 - m1) / 2.0 / abs(m)}


def plot_series(out: Path, params) -> Path:
    """p*, tau*, Z against strain of a run directory's series.h5 (the sampled, steady window
    shaded), written as ``out/series.png``."""
    import h5py

    from ..._plot import pyplot, save_figure

    plt = pyplot()
    with h5py.File(out / "series.h5", "r") as f:
        s = {k: np.asarray(f[k]) for k in ("strain", "phase", "p", "tau", "Z", "p_k")}
    fig, axs = plt.subplots(3, 1, figsize=(6.2, 7), sharex=True)
    for ax, (k, lab) in zip(axs, (("p", "p* = p d / k"), ("tau", "tau* = tau d / k"), ("Z", "Z"))):
        ax.plot(s["strain"], s[k], lw=0.8)
        if k == "p":
            ax.plot(s["strain"], s["p_k"], lw=0.8, label="kinetic p_k*")
            ax.legend(fontsize=7)
        sample = s["phase"] == 2
        if sample.any():
            ax.axvspan(s["strain"][sample][0], s["strain"][sample][-1], color="0.9", zorder=0)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("strain (shaded: sampled, steady window)")
    axs[0].set_title(
        f"{params.model}, phi={params.phi:g}, rate*={params.shear_rate_star:g}, "
        f"mu={params.friction:g}, nu={params.poisson:g}, N={params.n}",
        fontsize=9,
    )
    return save_figure(fig, out / "series.png", 120)
