"""The engine on dense lattices whose exact answer is known.

A periodic simple-cubic (n^3 spheres, spacing 2 R (1 - d)) or body-centred-cubic (2 n^3
spheres, cube side 4 R (1 - d) / sqrt 3, 8 nearest contacts along <111>) lattice of equal
spheres is isotropically compressed: by symmetry every contact is a rigid frictionless plane
and every sphere sits still, so the contact force of each engine model can be set beside the
FEM of one sphere between its contact planes (:mod:`mcdem.reference.lattice_fem`, the stored
tables of :func:`mcdem.reference.lattice.load_lattice_table`) and beside the closures written
on the same lattice (:mod:`mcdem.reference.lattice`). In the body-centred lattice the FEM
sphere also touches its 6 second neighbours (<100>) at high nu and phi, by bulging; a DEM
sphere cannot (no overlap there below phi 1.05), so the comparison is made on the mean stress,
as the nearest-contact force that gives the FEM's stress (``F_eq``). The lattice is static, so
a force that keeps changing is the model's own iteration (the explicit lag, the MPR switch),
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

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..engine import Box, ContactModel, Hertz, Material, MultiContact, Simulation
from ..engine.presets import calibrated
from ..errors import SimulationError
from ..reference.lattice import CLOSURES, FINITE_TABLES, load_lattice_table, sc_closure_force
from ..reference.lattice_fem import equivalent_force, lattice_fem, lattice_phi, lattice_platens

__all__ = [
    "LATTICE_MODELS",
    "LatticeRun",
    "LATTICE_KINDS",
    "lattice_model",
    "lattice_positions",
    "lattice_run",
    "lattice_table",
    "FIT_CASES",
    "fit_gamma_on_lattices",
    "finite_strain_ratio",
    "plot_lattice",
]

#: the lattices of :func:`lattice_run`
LATTICE_KINDS = ("sc", "bcc")
_LATTICE_NAMES = {"sc": "simple cubic", "bcc": "body-centred cubic"}

#: the engine models of the lattice table: name -> (multicontact options or None, the
#: closure of :func:`mcdem.calibrated` for a calibrated model, else None; with both, the
#: options replace the calibrated closure's)
LATTICE_MODELS: dict[str, tuple[dict | None, str | None]] = {
    "hertz": (None, None),
    "mc": (dict(gamma=1.0), None),
    "mc_implicit": (dict(gamma=1.0, mode="implicit"), None),
    "amc_fallback": (dict(gamma=1.0, mpr=0.1, action="fallback"), None),
    "amc_cap": (dict(gamma=1.0, mpr=0.1, action="cap"), None),
    "amc_fallback_implicit": (dict(gamma=1.0, mpr=0.1, action="fallback", mode="implicit"), None),
    "amc_cap_implicit": (dict(gamma=1.0, mpr=0.1, action="cap", mode="implicit"), None),
    "amc_cal": (None, "advanced"),
    "mc_patch": (dict(gamma=1.0, kernel="sphere_patch"), None),
    "mc_patch_implicit": (dict(gamma=1.0, kernel="sphere_patch", mode="implicit"), None),
    "mc_patch_cal": (None, "sphere_patch"),
    "mc_patch_conservative": (dict(gamma=1.0, kernel="sphere_patch", conservative=True), None),
    # the calibrated patch closure (its stored gamma and E scale) made conservative
    "mc_patch_cal_conservative": (dict(conservative=True), "sphere_patch"),
}

RADIUS = 1.0e-3  # [m]
YOUNGS = 1.0e6  # [Pa]
DENSITY = 1000.0  # [kg/m^3]
HEAVY = 1.0e12  # mass factor that holds the lattice still (lattice_run)


def lattice_model(name: str, poisson_ratio: float) -> tuple[Material, ContactModel]:
    """The material and contact model of ``name`` (:data:`LATTICE_MODELS`) at ``poisson_ratio``:
    frictionless Hertz, restitution 0.5; the calibrated models (``amc_cal``, ``mc_patch_cal``)
    are :func:`mcdem.calibrated` with their closure (E scaled)."""
    if name not in LATTICE_MODELS:
        raise ValueError(f"unknown lattice model {name!r}; known: {sorted(LATTICE_MODELS)}")
    mat = Material(youngs_modulus=YOUNGS, poisson_ratio=poisson_ratio, density=DENSITY)
    mc, closure = LATTICE_MODELS[name]
    if closure is not None:
        mat, cm = calibrated(mat, restitution=0.5, friction=0.0, closure=closure)
        if mc:  # options over the calibrated closure's
            cm = dataclasses.replace(cm, multicontact=dataclasses.replace(cm.multicontact, **mc))
        return mat, cm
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
    lattice: str = "sc"
    loading: str = "isotropic"
    lateral_force: float = 0.0  # uniaxial: mean force of the lateral contacts (0: none)

    @property
    def phi(self) -> float:
        return float(lattice_phi(self.lattice, self.d, self.loading))


def _period(series: np.ndarray) -> int:
    x = series - series.mean()
    if not np.any(x):
        return 0
    ac = np.correlate(x, x, mode="full")[x.size :]  # lags 1 .. n-1
    lags = np.arange(1, x.size)
    keep = lags <= x.size // 2
    return int(lags[keep][np.argmax(ac[keep])])


def lattice_positions(
    lattice: str, d: float, n_cells: int, radius: float = RADIUS, loading: str = "isotropic"
):
    """``(positions (N, 3), box sides (3,))`` of the periodic ``lattice`` of n_cells^3 cubic
    cells whose nearest neighbours overlap by 2 d ``radius`` (``loading="uniaxial"``, sc only:
    along x only; the lateral neighbours just touch)."""
    lattice_platens(lattice, loading)  # ValueError naming a lattice or loading it lacks
    if lattice == "sc":
        a = np.full(3, 2.0 * radius)
        a[0 if loading == "uniaxial" else slice(None)] *= 1.0 - d
        basis = np.full((1, 3), 0.25)
    else:
        a = np.full(3, 4.0 * radius * (1.0 - d) / math.sqrt(3.0))
        basis = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]])
    g = np.arange(n_cells, dtype=float)
    cells = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 1, 3)
    pos = ((cells + basis[None] + 0.25) * a).reshape(-1, 3)  # sc: (k + 1/2) a
    return pos, n_cells * a


def lattice_run(
    model: str,
    poisson_ratio: float,
    d: float,
    lattice: str = "sc",
    n_cells: int = 3,
    steps: int = 300,
    loading: str = "isotropic",
    window: int = 100,
    settle_tol: float = 1e-6,
    multicontact: dict | None = None,
) -> LatticeRun:
    """Run ``model`` on the periodic ``lattice`` (``"sc"`` or ``"bcc"``, n_cells^3 cubic cells)
    at nearest-contact displacement ``d`` (pair overlap 2 d R) for ``steps`` steps from rest and
    classify the force series of the last ``window``. ``multicontact``: options of a
    :class:`~mcdem.MultiContact` run instead of the named model (``model`` is then its label;
    frictionless Hertz, restitution 0.5, E unscaled)."""
    if not (0.0 < d < 0.3):
        raise ValueError(f"d must be in (0, 0.3), got {d!r}")
    if window > steps:
        raise ValueError(f"window ({window}) must not exceed steps ({steps})")
    if multicontact is None:
        mat, cm = lattice_model(model, poisson_ratio)
    else:
        mat = Material(youngs_modulus=YOUNGS, poisson_ratio=poisson_ratio, density=DENSITY)
        cm = ContactModel(
            normal=Hertz(), restitution=0.5, multicontact=MultiContact(**multicontact)
        )
    pos, sides = lattice_positions(lattice, d, n_cells, loading=loading)
    box = Box(lower=(0, 0, 0), upper=tuple(sides), periodic=(True, True, True))
    # The exact problem is static, but a lattice of frictionless spheres is not held by its
    # contacts alone (simple cubic: no shear stiffness at all): round-off grows into a collapse
    # within ~10^3 steps. The spheres are therefore made HEAVY times heavier than the material
    # at the time step of the real one, so that they move by ~1/HEAVY of that in the same
    # number of steps; the force iteration (explicit lag, MPR switch, implicit fixed point)
    # does not depend on the mass.
    heavy = Material(mat.youngs_modulus, mat.poisson_ratio, mat.density * HEAVY)
    r = np.full(len(pos), RADIUS)
    dt = 0.1 * cm.normal.stable_dt(r, np.full(len(pos), mat.density), mat)
    sim = Simulation(box, cm, dt=dt, force_dt=True)
    sim.add_particles(pos, r, heavy)
    scale = YOUNGS * RADIUS**2
    forces, lateral, switched = [], [], []
    try:
        for _ in range(steps):
            sim.run(1)
            c = sim.contacts()
            fn = np.abs(np.einsum("ij,ij->i", c["force"], c["normal"]))
            if loading == "uniaxial":  # axial contacts (normal along x) and the lateral rest
                ax = np.abs(c["normal"][:, 0]) > 0.5
                lateral.append(fn[~ax].mean() / scale if np.any(~ax) else 0.0)
                fn = fn[ax]
            forces.append(fn.mean() / scale)
            switched.append(sim.diagnostics()["n_switched"])
    except SimulationError as e:
        nan = math.nan
        return LatticeRun(
            model, poisson_ratio, d, "runaway", nan, nan, nan, 0, nan, str(e), lattice, loading
        )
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
        "",
        lattice,
        loading,
        float(np.mean(lateral[-window:])) if lateral else 0.0,
    )


def lattice_table(
    poisson_ratios=(0.3, 0.4, 0.45, 0.49, 0.4999),
    ds=(0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18),
    models=tuple(LATTICE_MODELS),
    closures=CLOSURES,
    fem=None,
    progress=None,
    lattice="sc",
    loading="isotropic",
) -> dict:
    """Engine runs, lattice closures and the FEM on one grid: ``{"runs": [LatticeRun ...],
    "fem": {nu: array}, "closures": {(closure, nu): array}, "d": array, "lattice": str,
    "finite_strain": {nu: array}}`` (the last: :func:`finite_strain_ratio` on the grid).
    ``fem``: a dict nu -> FEM forces F_eq on ``ds`` to reuse (e.g. the stored table,
    :func:`~mcdem.reference.lattice.load_lattice_table`), else computed."""
    ds = np.asarray(ds, dtype=float)
    out = {"d": ds, "runs": [], "fem": {}, "closures": {}, "lattice": lattice, "loading": loading}
    out["finite_strain"] = {
        nu: r for nu, r in finite_strain_ratio(lattice, ds, loading).items() if nu in poisson_ratios
    }
    for nu in poisson_ratios:
        out["fem"][nu] = (
            np.asarray(fem[nu]) if fem is not None else _fem_equivalent(lattice, loading, nu, ds)
        )
        for cl in closures:
            out["closures"][(cl, nu)] = sc_closure_force(
                cl, nu, ds, lattice=lattice, loading=loading
            )
        for m in models:
            for d in ds:
                out["runs"].append(lattice_run(m, nu, float(d), lattice=lattice, loading=loading))
                if progress is not None:
                    progress()
    return out


#: the lattice references of a closure fit (those of ``mcdem calibrate --closure``)
FIT_CASES = (("sc", "isotropic"), ("bcc", "isotropic"), ("sc", "uniaxial"))


def fit_gamma_on_lattices(
    multicontact: dict,
    poisson_ratio: float,
    gammas=None,
    cases=FIT_CASES,
    phi_max: float = 0.935,
) -> dict:
    """gamma and the Young's-modulus factor of the engine's multi-contact model
    ``multicontact`` (options of :class:`~mcdem.MultiContact`, gamma replaced) fitted to the
    stored small-strain lattice FEM of ``cases`` at points up to ``phi_max``, by engine runs
    (:func:`lattice_run`): at each gamma of ``gammas`` (default 0.95 ... 1.10 step 0.01) the
    factor s minimising the RMS of s F/F_FEM - 1 is closed form, and the gamma of least RMS is
    refined by a parabola through its neighbours. For a closure whose lattice closed form
    :mod:`mcdem.reference.lattice` does not carry (the conservative patch closure); on the
    plain patch closure it reproduces that fit. Returns ``{"gamma", "e_scale", "rms",
    "max_error", "n_points", "grid": [{gamma, e_scale, rms, max_error} ...]}`` (the values
    at the refined gamma; a gamma where a run did not settle is left out of the grid)."""
    gammas = np.arange(0.95, 1.1005, 0.01) if gammas is None else np.asarray(gammas, float)
    nu = float(poisson_ratio)
    pts = []
    for lattice, loading in cases:
        d, fem, _ = load_lattice_table(lattice, loading=loading)
        keep = lattice_phi(lattice, d, loading) <= phi_max
        pts += [(lattice, loading, float(x), float(f)) for x, f in zip(d[keep], fem[nu][keep])]

    def evaluate(g):
        opts = {**multicontact, "gamma": float(g)}
        r = []
        for lattice, loading, x, f in pts:
            run = lattice_run("fit", nu, x, lattice=lattice, loading=loading, multicontact=opts)
            r.append(run.force / f if run.status == "settled" else math.nan)
        r = np.asarray(r)
        if not np.all(np.isfinite(r)):
            return None
        s = float(np.sum(r) / np.sum(r**2))
        e = s * r - 1.0
        return {
            "gamma": float(g),
            "e_scale": s,
            "rms": float(np.sqrt(np.mean(e**2))),
            "max_error": float(np.abs(e).max()),
        }

    grid = [row for row in map(evaluate, gammas) if row is not None]
    if not grid:
        raise SimulationError("fit_gamma_on_lattices: no gamma of the grid settles everywhere")
    k = int(np.argmin([row["rms"] for row in grid]))
    best = grid[k]
    if 0 < k < len(grid) - 1:
        (g0, y0), (g1, y1), (g2, y2) = (
            (grid[i]["gamma"], grid[i]["rms"]) for i in (k - 1, k, k + 1)
        )
        den = y0 - 2.0 * y1 + y2
        if den > 0 and math.isclose(g2 - g1, g1 - g0, rel_tol=1e-6):
            refined = evaluate(g1 + 0.5 * (y0 - y2) / den * (g1 - g0))
            if refined is not None and refined["rms"] <= best["rms"]:
                best = refined
    return {**best, "n_points": len(pts), "grid": grid}


def finite_strain_ratio(lattice: str, ds, loading: str = "isotropic") -> dict:
    """``{nu: ratio}``: the finite-strain (neo-Hookean) FEM force over the small-strain one on
    the same mesh (``F_eq`` of both; the stored tables of
    :func:`~mcdem.reference.lattice.load_lattice_table` with ``strain="finite"``), linearly
    interpolated onto ``ds`` (NaN outside the stored range; empty for a loading or lattice
    without a finite-strain table). Multiplied by the small-strain reference it is the
    finite-strain reference: where it leaves 1, linear elasticity is no longer the answer."""
    if loading != "isotropic" or lattice not in FINITE_TABLES:
        return {}
    d_fin, finite, doc = load_lattice_table(lattice, strain="finite")
    level = doc["reference_level"]
    out = {}
    for nu, f in finite.items():
        small = equivalent_force(lattice, doc["force_small"][f"level{level}/nu{nu:g}"], loading)
        out[nu] = np.interp(ds, d_fin, f / small, left=np.nan, right=np.nan)
    return out


def _fem_equivalent(lattice, loading, nu, ds):
    """The FEM force the nearest DEM contacts are compared with (``equivalent_force``)."""
    return equivalent_force(lattice, lattice_fem(lattice, nu, ds, loading=loading).force, loading)


#: models drawn apart from the marker cycle: the calibrated set-up (:func:`mcdem.calibrated`)
_MODEL_STYLES = {"mc_patch_cal": {"marker": "*", "ms": 8, "color": "k", "zorder": 5}}


def plot_lattice(table: dict, path, poisson_ratios=None, models=None):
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
    lattice = table.get("lattice", "sc")
    loading = table.get("loading", "isotropic")
    phi = lattice_phi(lattice, ds, loading)
    marks = "os^vD<>px"
    # one y range for all panels: the data's, within 0.3 ... 2.0 (beyond: off the scale)
    ratios = [
        r.force / table["fem"][r.poisson_ratio][int(np.argmin(np.abs(ds - r.d)))]
        for r in table["runs"]
        if r.status != "runaway"
    ]
    ratios += [v for (cl, nu), f in table["closures"].items() for v in f / table["fem"][nu]]
    ratios += [v for f in table.get("finite_strain", {}).values() for v in f]
    ratios = np.asarray([v for v in ratios if np.isfinite(v)] or [1.0])
    span = max(0.1, float(np.ptp(ratios)))
    ylim = (
        max(0.3, float(ratios.min()) - 0.08 * span),
        min(2.0, float(ratios.max()) + 0.08 * span),
    )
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
        if nu in table.get("finite_strain", {}):
            ax.plot(
                phi,
                table["finite_strain"][nu],
                "-",
                color="k",
                lw=2.2,
                alpha=0.35,
                label="FEM, finite strain (neo-Hookean)",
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
            style = _MODEL_STYLES.get(m, {"marker": marks[k % len(marks)], "ms": 4})
            line = ax.plot(x[~cyc], y[~cyc], ls="none", label=m, **style)[0]
            if cyc.any():
                ax.errorbar(
                    x[cyc],
                    y[cyc],
                    yerr=[y[cyc] - lo[cyc], hi[cyc] - y[cyc]],
                    fmt=style["marker"],
                    mfc="none",
                    ms=5,
                    color=line.get_color(),
                    capsize=2,
                    lw=0.8,
                )
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_xlabel(
            f"solid fraction φ ({_LATTICE_NAMES[lattice]}"
            + ("" if loading == "isotropic" else f", {loading}")
            + ")"
        )
        ax.set_title(f"ν = {nu:g}")
        ax.set_ylim(*ylim)
        ax.grid(alpha=0.3)
    for ax in grid[:, 0]:
        ax.set_ylabel(
            {"sc": "contact force / FEM", "bcc": "mean stress / FEM"}[lattice]
            if loading == "isotropic"
            else "axial contact force / FEM"
        )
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
        title="thin lines: closures on the lattice\nthick grey: finite-strain FEM\n"
        "markers: engine runs\nopen + bar: cycling (range)\nmissing: runaway stop",
        title_fontsize=8,
    )
    fig.suptitle(
        f"Sphere in a {_LATTICE_NAMES[lattice]} lattice, {loading} compression: "
        + ("mean stress" if lattice == "bcc" else "contact force")
        + " against the small-strain FEM",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
    return path
