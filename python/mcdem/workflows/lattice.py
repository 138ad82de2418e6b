"""The engine on a dense lattice whose exact answer is known.

A periodic simple-cubic lattice of n^3 equal spheres (radius R, spacing 2 R (1 - d)) is
isotropically compressed: by symmetry every contact is a rigid frictionless plane and every
sphere sits still, so the contact force of each engine model can be set beside the FEM of one
sphere between six platens (:func:`mcdem.reference.lattice.sc_fem_force`) and beside the
closures written on the same lattice (:mod:`mcdem.reference.lattice`). The lattice is static,
so a force that keeps changing is the model's own iteration (the explicit lag, the MPR switch),
not motion: each run is classified

* ``settled``: over the last ``window`` steps the mean contact force varies by less than
  ``settle_tol`` of its mean;
* ``cycling``: it does not settle; the run reports the force range and the period (the lag
  of the largest autocorrelation of the force series over the window);
* ``runaway``: the engine stopped the run (:class:`~mcdem.SimulationError`, a runaway
  correction or a failed implicit fixed point); its message is kept.

Forces are reported as F / (E R^2) with E the material's Young's modulus before any
calibration scaling (the FEM's modulus), so the calibrated model is judged on the force it
gives for the material it is meant to represent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..engine import Box, ContactModel, Hertz, Material, MultiContact, Simulation
from ..engine.presets import calibrated
from ..errors import SimulationError
from ..reference.lattice import CLOSURES, sc_closure_force, sc_fem_force, sc_phi

__all__ = [
    "LATTICE_MODELS",
    "LatticeRun",
    "lattice_model",
    "sc_lattice_run",
    "sc_lattice_table",
    "plot_sc_lattice",
]

#: the engine models of the lattice table: name -> (multicontact options or None, calibrated)
LATTICE_MODELS: dict[str, tuple[dict | None, bool]] = {
    "hertz": (None, False),
    "mc": (dict(gamma=1.0), False),
    "mc_implicit": (dict(gamma=1.0, mode="implicit"), False),
    "amc_fallback": (dict(gamma=1.0, mpr=0.1, action="fallback"), False),
    "amc_cap": (dict(gamma=1.0, mpr=0.1, action="cap"), False),
    "amc_fallback_implicit": (dict(gamma=1.0, mpr=0.1, action="fallback", mode="implicit"), False),
    "amc_cap_implicit": (dict(gamma=1.0, mpr=0.1, action="cap", mode="implicit"), False),
    "amc_cal": (None, True),
    "mc_patch": (dict(gamma=1.0, kernel="sphere_patch"), False),
    "mc_patch_implicit": (dict(gamma=1.0, kernel="sphere_patch", mode="implicit"), False),
}

RADIUS = 1.0e-3  # [m]
YOUNGS = 1.0e6  # [Pa]
DENSITY = 1000.0  # [kg/m^3]
HEAVY = 1.0e12  # mass factor that holds the lattice still (sc_lattice_run)


def lattice_model(name: str, poisson_ratio: float) -> tuple[Material, ContactModel]:
    """The material and contact model of ``name`` (:data:`LATTICE_MODELS`) at ``poisson_ratio``:
    frictionless Hertz, restitution 0.5; ``amc_cal`` is :func:`mcdem.calibrated` (E scaled)."""
    if name not in LATTICE_MODELS:
        raise ValueError(f"unknown lattice model {name!r}; known: {sorted(LATTICE_MODELS)}")
    mat = Material(youngs_modulus=YOUNGS, poisson_ratio=poisson_ratio, density=DENSITY)
    mc, cal = LATTICE_MODELS[name]
    if cal:
        return calibrated(mat, restitution=0.5, friction=0.0)
    multicontact = MultiContact(**mc) if mc is not None else None
    return mat, ContactModel(
        normal=Hertz(), restitution=0.5, friction=0.0, multicontact=multicontact
    )


@dataclass(frozen=True)
class LatticeRun:
    """One engine run on the lattice (forces F / (E R^2), E the uncalibrated modulus)."""

    model: str
    poisson_ratio: float
    d: float
    status: str  # settled | cycling | runaway
    force: float  # mean contact force over the window (NaN for a runaway)
    force_min: float
    force_max: float
    period: int  # steps of the cycle (0 when settled or runaway)
    switched: float  # mean contact sides switched by the MPR per step over the window
    message: str = ""

    @property
    def phi(self) -> float:
        return float(sc_phi(self.d))


def _period(series: np.ndarray) -> int:
    x = series - series.mean()
    if not np.any(x):
        return 0
    ac = np.correlate(x, x, mode="full")[x.size :]  # lags 1 .. n-1
    lags = np.arange(1, x.size)
    keep = lags <= x.size // 2
    return int(lags[keep][np.argmax(ac[keep])])


def sc_lattice_run(
    model: str,
    poisson_ratio: float,
    d: float,
    n_cells: int = 3,
    steps: int = 300,
    window: int = 100,
    settle_tol: float = 1e-6,
) -> LatticeRun:
    """Run ``model`` on the n^3 simple-cubic lattice at platen displacement ``d`` (pair overlap
    2 d R) for ``steps`` steps from rest and classify the force series of the last ``window``."""
    if not (0.0 < d < 0.3):
        raise ValueError(f"d must be in (0, 0.3), got {d!r}")
    if window > steps:
        raise ValueError(f"window ({window}) must not exceed steps ({steps})")
    mat, cm = lattice_model(model, poisson_ratio)
    a = 2.0 * RADIUS * (1.0 - d)
    g = (np.arange(n_cells) + 0.5) * a
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    box = Box(lower=(0, 0, 0), upper=(n_cells * a,) * 3, periodic=(True, True, True))
    # The exact problem is static, but a simple-cubic lattice of frictionless spheres has no
    # shear stiffness: round-off grows into a collapse within ~10^3 steps. The spheres are
    # therefore made HEAVY times heavier than the material at the time step of the real one,
    # so that they move by ~1/HEAVY of that in the same number of steps; the force iteration
    # (explicit lag, MPR switch, implicit fixed point) does not depend on the mass.
    heavy = Material(mat.youngs_modulus, mat.poisson_ratio, mat.density * HEAVY)
    r = np.full(len(pos), RADIUS)
    dt = 0.1 * cm.normal.stable_dt(r, np.full(len(pos), mat.density), mat)
    sim = Simulation(box, cm, dt=dt, force_dt=True)
    sim.add_particles(pos, r, heavy)
    scale = YOUNGS * RADIUS**2
    forces, switched = [], []
    try:
        for _ in range(steps):
            sim.run(1)
            c = sim.contacts()
            fn = np.abs(np.einsum("ij,ij->i", c["force"], c["normal"]))
            forces.append(fn.mean() / scale)
            switched.append(sim.diagnostics()["n_switched"])
    except SimulationError as e:
        nan = math.nan
        return LatticeRun(model, poisson_ratio, d, "runaway", nan, nan, nan, 0, nan, str(e))
    f = np.asarray(forces[-window:])
    spread = (f.max() - f.min()) / f.mean()
    status = "settled" if spread < settle_tol else "cycling"
    return LatticeRun(
        model,
        poisson_ratio,
        d,
        status,
        float(f.mean()),
        float(f.min()),
        float(f.max()),
        0 if status == "settled" else _period(f),
        float(np.mean(switched[-window:])),
    )


def sc_lattice_table(
    poisson_ratios=(0.3, 0.4, 0.45, 0.49, 0.4999),
    ds=(0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18),
    models=tuple(LATTICE_MODELS),
    closures=CLOSURES,
    fem=None,
    progress=None,
) -> dict:
    """Engine runs, lattice closures and the FEM on one grid: ``{"runs": [LatticeRun ...],
    "fem": {nu: array}, "closures": {(closure, nu): array}, "d": array}``. ``fem``: a dict
    nu -> FEM forces on ``ds`` to reuse (e.g. the stored table), else computed."""
    ds = np.asarray(ds, dtype=float)
    out = {"d": ds, "runs": [], "fem": {}, "closures": {}}
    for nu in poisson_ratios:
        out["fem"][nu] = np.asarray(fem[nu]) if fem is not None else sc_fem_force(nu, ds)
        for cl in closures:
            out["closures"][(cl, nu)] = sc_closure_force(cl, nu, ds)
        for m in models:
            for d in ds:
                out["runs"].append(sc_lattice_run(m, nu, float(d)))
                if progress is not None:
                    progress()
    return out


def plot_sc_lattice(table: dict, path, poisson_ratios=None, models=None):
    """Force / FEM force against phi, one panel per nu: engine models (markers; open for a
    cycling run, with its range as a bar; none for a runaway) and the lattice closures
    (lines)."""
    from .._plot import pyplot, save_figure

    plt = pyplot()
    nus = list(poisson_ratios or table["fem"])
    models = list(models or dict.fromkeys(r.model for r in table["runs"]))
    ncol = min(3, len(nus) + 1)
    nrow = -(-(len(nus) + 1) // ncol)
    fig, grid = plt.subplots(nrow, ncol, figsize=(3.9 * ncol, 3.4 * nrow), squeeze=False)
    flat = list(grid.ravel())
    axes, legend_ax = flat[: len(nus)], flat[len(nus)]
    for ax in flat[len(nus) + 1 :]:
        ax.set_axis_off()
    ds = table["d"]
    phi = sc_phi(ds)
    marks = "os^vD<>px"
    for ax, nu in zip(axes, nus):
        fem = table["fem"][nu]
        for cl, ls in zip(CLOSURES, ("-", "--", ":", "-.")):
            key = (cl, nu)
            if key in table["closures"]:
                ax.plot(
                    phi,
                    table["closures"][key] / fem,
                    ls,
                    color="0.4",
                    lw=1.2,
                    label=f"closure: {cl}",
                )
        fem_at = {float(d): f for d, f in zip(ds, fem)}
        for k, m in enumerate(models):
            rows = [r for r in table["runs"] if r.model == m and r.poisson_ratio == nu]
            ok = [r for r in rows if r.status != "runaway"]
            if not ok:
                continue
            x = np.array([r.phi for r in ok])
            y = np.array([r.force / fem_at[r.d] for r in ok])
            lo = np.array([r.force_min / fem_at[r.d] for r in ok])
            hi = np.array([r.force_max / fem_at[r.d] for r in ok])
            cyc = np.array([r.status == "cycling" for r in ok])
            line = ax.plot(x[~cyc], y[~cyc], marks[k % len(marks)], ms=4, label=m)[0]
            if cyc.any():
                ax.errorbar(
                    x[cyc],
                    y[cyc],
                    yerr=[y[cyc] - lo[cyc], hi[cyc] - y[cyc]],
                    fmt=marks[k % len(marks)],
                    mfc="none",
                    ms=5,
                    color=line.get_color(),
                    capsize=2,
                    lw=0.8,
                )
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_xlabel("solid fraction φ (simple cubic)")
        ax.set_title(f"ν = {nu:g}")
        ax.set_ylim(0.3, 2.0)
        ax.grid(alpha=0.3)
    for ax in grid[:, 0]:
        ax.set_ylabel("contact force / FEM")
    handles, labels = axes[0].get_legend_handles_labels()
    for ax in axes[1:]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    legend_ax.set_axis_off()
    legend_ax.legend(
        handles,
        labels,
        loc="center",
        fontsize=8,
        ncol=2,
        title="lines: closures on the lattice\nmarkers: engine runs\nopen + bar: "
        "cycling (range)\nmissing: runaway stop",
        title_fontsize=8,
    )
    fig.suptitle(
        "Sphere in a simple-cubic lattice, isotropic compression: contact force against the FEM",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
    return path
