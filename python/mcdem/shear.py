"""Dense simple shear with Lees–Edwards boundaries: protocol, observables, error bars.

One run (:func:`run_shear`) shears a cubic periodic packing of soft spheres at a constant
rate and returns time-averaged rheology with autocorrelation-aware error bars.

Units and dimensionless groups
------------------------------
Runs are made in reduced units: particle diameter d = 1, particle density rho = 1 and
stiffness scale k = 1. The stiffness scale is

* Hertz (and the multi-contact models built on it): k = E d, with E the particles' Young's
  modulus (so the material has E = k / d);
* Hooke: k = the spring constant.

Every reported quantity is then already dimensionless, but the conversion is written out
(:func:`reduced_groups`) so that runs in other units report the same numbers:

* p* = p d / k, p_k* = p_k d / k, tau* = tau d / k      (stresses)
* gamma_dot* = gamma_dot sqrt(rho d^3 / k)               (shear rate)
* I = gamma_dot d / sqrt(p / rho)                        (inertial number)
* T* = T / (gamma_dot d)^2,  T = sum m |v'|^2 / (3 sum m)  (granular temperature)

Flow and sign conventions
-------------------------
The imposed flow is u = gamma_dot (y - y_lo) e_x (flow x, gradient y, vorticity z; the
:class:`mcdem.Box` Lees–Edwards convention). Stresses are compression positive (the engine's
sigma = (1/V)[sum m v' v' + sum l_c f_c], v' the peculiar velocity). A sheared material then
has sigma_xy < 0, and we report the shear stress as **tau = -(sigma_xy + sigma_yx) / 2 > 0**,
the effective friction mu_eff = tau / p, p = tr(sigma) / 3 and p_k = tr(sigma_kinetic) / 3.

Protocol
--------
1. Packing: :func:`mcdem.packing.periodic_packing` (random insertion + radius growth) at
   the target phi, cached on disk per (n, phi, std, seed).
2. Start: lab-frame velocities on the linear profile v_x = gamma_dot (y - y_lo).
3. Pre-shear: ``pre_strain`` of strain (observables are recorded but not averaged).
4. Steady-state detection on the pressure series, in windows of ``window_strain``: the run
   is steady when the means of the last two windows agree within two combined standard
   errors, |m_1 - m_2| <= 2 sqrt(e_1^2 + e_2^2) (errors by blocking, below) *and* within
   ``steady_rtol`` relative (a guard against noisy windows with huge error bars). If not
   steady after ``max_transient_strain``, sampling starts anyway and the result is flagged
   ``steady = False``.
5. Sampling: ``sample_strain`` of strain, ``samples_per_strain`` samples per unit strain.
   Means carry Flyvbjerg–Petersen blocking errors (:func:`blocking_error`).

Time step rule
--------------
dt = t_c / ``dt_fraction`` (default 50) with t_c = pi sqrt(m* / S_n) the half period of the
linearised contact at the expected overlap delta_e, m* = m / 2, and S_n the contact
stiffness there (Hertz: 2 E* sqrt(R* delta_e); Hooke: k). delta_e is the largest of

* the affine estimate of a compressed packing, d (1 - (phi_J / phi)^(1/3)), phi_J = 0.64;
* the Hertz collision overlap at the impact speed gamma_dot d (energy balance);
* 0.01 d (floor: dilute, slow flows).

Example:
    >>> p = ShearParams(phi=0.75, shear_rate_star=1e-3, n=200)
    >>> round(shear_timestep(p), 4) > 0
    True
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .box import Box
from .contact import ContactModel, Hertz, Hooke, MultiContact
from .errors import InputError
from .materials import Material, effective_modulus

__all__ = ["ShearParams", "run_shear", "make_model", "shear_timestep", "blocking_error",
           "block_mean", "reduced_groups", "steady_state_reached", "load_packing", "MODELS",
           "PHI_J"]

#: the contact models of the campaign
MODELS = ("hertz", "mc", "amc", "hooke")
#: jamming fraction used only by the time-step rule
PHI_J = 0.64


@dataclass(frozen=True)
class ShearParams:
    """Parameters of one shear run (reduced units: d = 1, rho = 1, k = 1).

    Attributes:
        phi: solid fraction [-].
        shear_rate_star: gamma_dot* = gamma_dot sqrt(rho d^3 / k) [-].
        model: ``"hertz"`` (pairwise Hertz–Mindlin), ``"mc"`` (Hertz + standard
            multi-contact, gamma = 1), ``"amc"`` (advanced MC, gamma = 1, MPR = 0.1) or
            ``"hooke"`` (linear spring, k = 1).
        friction: Coulomb mu [-]. poisson: nu [-]. restitution: e [-].
        n: number of spheres. std_diameter: polydispersity (std of d / d) [-].
        seed: packing seed.
        pre_strain, window_strain, max_transient_strain, sample_strain: strains [-] of
            the protocol phases (module docstring).
        samples_per_strain: recorded samples per unit strain.
        steady_rtol: relative agreement the two last windows also need [-].
        dt_fraction: dt = t_c / dt_fraction.
    """

    phi: float
    shear_rate_star: float
    model: str = "hertz"
    friction: float = 0.3
    poisson: float = 0.3
    restitution: float = 0.7
    n: int = 2000
    std_diameter: float = 0.0
    seed: int = 0
    pre_strain: float = 1.0
    window_strain: float = 0.5
    max_transient_strain: float = 3.0
    sample_strain: float = 2.0
    samples_per_strain: int = 100
    steady_rtol: float = 0.05
    dt_fraction: float = 50.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise InputError(f"ShearParams.model must be one of {MODELS}, got {self.model!r}")
        if not (0.05 <= self.phi <= 0.95):
            raise InputError(f"ShearParams.phi must be in [0.05, 0.95], got {self.phi}")
        if not (self.shear_rate_star > 0 and math.isfinite(self.shear_rate_star)):
            raise InputError(f"ShearParams.shear_rate_star must be > 0, got {self.shear_rate_star}")
        if int(self.n) != self.n or self.n < 10:
            raise InputError(f"ShearParams.n must be an integer >= 10, got {self.n}")
        for name in ("pre_strain", "window_strain", "max_transient_strain", "sample_strain"):
            if not getattr(self, name) >= 0:
                raise InputError(f"ShearParams.{name} must be >= 0")
        if self.sample_strain <= 0 or self.samples_per_strain < 1:
            raise InputError("ShearParams: sample_strain and samples_per_strain must be > 0")
        if not (0 <= self.poisson <= 0.5):
            raise InputError(f"ShearParams.poisson must be in [0, 0.5], got {self.poisson}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ShearParams:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InputError(f"unknown shear parameters: {sorted(unknown)}")
        return cls(**d)

    def key(self) -> str:
        """Stable 16-hex-digit hash of the parameters (canonical JSON, floats by repr)."""
        s = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(s.encode()).hexdigest()[:16]


# ---- model, units, time step ------------------------------------------------------------

def stiffness_scale(model: str) -> float:
    """k of the reduced units (1 by construction; Hertz: k = E d, Hooke: the spring)."""
    return 1.0


def material_for(params: ShearParams) -> Material:
    """The particle material in reduced units: E = k / d = 1, rho = 1."""
    return Material(youngs_modulus=1.0, poisson_ratio=params.poisson, density=1.0)


def make_model(params: ShearParams) -> ContactModel:
    """hertz / mc / amc / hooke as documented on :class:`ShearParams`."""
    mc = None
    normal: Hertz | Hooke = Hertz()
    if params.model == "mc":
        mc = MultiContact(gamma=1.0)
    elif params.model == "amc":
        mc = MultiContact(gamma=1.0, mpr=0.1)
    elif params.model == "hooke":
        normal = Hooke(stiffness=1.0)
    return ContactModel(normal=normal, restitution=params.restitution, friction=params.friction,
                        multicontact=mc)


def expected_overlap(params: ShearParams) -> float:
    """delta_e / d of the time-step rule (module docstring)."""
    d, rho = 1.0, 1.0
    affine = 1.0 - (PHI_J / params.phi) ** (1.0 / 3.0) if params.phi > PHI_J else 0.0
    m_eff = 0.5 * rho * math.pi / 6.0 * d**3
    v = params.shear_rate_star * d
    if params.model == "hooke":
        coll = v * math.sqrt(m_eff / 1.0)
    else:
        mat = material_for(params)
        e_eff = effective_modulus(mat, mat)
        coll = (15.0 * m_eff * v**2 / (16.0 * e_eff * math.sqrt(0.25 * d))) ** 0.4
    return max(affine * d, coll, 0.01 * d)


def shear_timestep(params: ShearParams) -> float:
    """dt = t_c / dt_fraction at the expected overlap (module docstring) [reduced time]."""
    d, rho = 1.0, 1.0
    m_eff = 0.5 * rho * math.pi / 6.0 * d**3
    if params.model == "hooke":
        s_n = 1.0
    else:
        mat = material_for(params)
        s_n = 2.0 * effective_modulus(mat, mat) * math.sqrt(0.25 * d * expected_overlap(params))
    return math.pi * math.sqrt(m_eff / s_n) / params.dt_fraction


def reduced_groups(p: float, shear_rate: float, d: float, rho: float, k: float) -> dict:
    """p*, gamma_dot* and the inertial number I from dimensional values."""
    return {"p_star": p * d / k, "shear_rate_star": shear_rate * math.sqrt(rho * d**3 / k),
            "inertial_number": shear_rate * d / math.sqrt(p / rho) if p > 0 else math.inf}


# ---- statistics ------------------------------------------------------------------------

def blocking_error(x, min_blocks: int = 16) -> tuple[float, int]:
    """Standard error of the mean of a correlated series by Flyvbjerg–Petersen blocking
    (J. Chem. Phys. 91 (1989) 461): the series is halved repeatedly by averaging
    neighbours; at each level l the naive estimate s_l^2 / (n_l - 1) is computed. It grows
    with l until blocks are longer than the correlation time, then plateaus. We return the
    largest estimate over levels that still have >= ``min_blocks`` blocks (a conservative
    reading of the plateau) and the number of levels used. Series shorter than
    ``min_blocks`` get the naive estimate."""
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    n = a.size
    if n < 2:
        return (math.nan, 0)
    best = float(np.std(a, ddof=1) / math.sqrt(n))
    levels = 0
    while a.size >= 2 * min_blocks:
        m = a.size // 2
        a = 0.5 * (a[: 2 * m : 2] + a[1 : 2 * m : 2])
        levels += 1
        best = max(best, float(np.std(a, ddof=1) / math.sqrt(a.size)))
    return best, levels


def block_mean(x) -> tuple[float, float]:
    """(mean, blocking standard error)."""
    a = np.asarray(x, dtype=float)
    return float(np.mean(a)), blocking_error(a)[0]


def ratio_mean(num, den) -> tuple[float, float]:
    """<num>/<den> with the delta-method error: the blocking error of num - r den divided by
    <den> (keeps the correlation of numerator and denominator)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    r = float(np.mean(num) / np.mean(den))
    return r, blocking_error(num - r * den)[0] / abs(float(np.mean(den)))


def steady_state_reached(p_window_a, p_window_b, rtol: float) -> tuple[bool, dict]:
    """The steady-state criterion on two successive pressure windows (module docstring)."""
    ma, ea = block_mean(p_window_a)
    mb, eb = block_mean(p_window_b)
    diff = abs(mb - ma)
    tol = 2.0 * math.sqrt(ea**2 + eb**2)
    ok = bool(diff <= tol and diff <= rtol * max(abs(ma), abs(mb), 1e-300))
    return ok, {"mean_a": ma, "err_a": ea, "mean_b": mb, "err_b": eb}


# ---- packings ------------------------------------------------------------------------------

def packing_path(directory: Path, params: ShearParams) -> Path:
    return Path(directory) / (f"packing_n{params.n}_phi{params.phi:.4f}_sd{params.std_diameter:g}"
                              f"_seed{params.seed}.npz")


def load_packing(params: ShearParams, directory: Path | None = None, progress: bool = False):
    """(positions, radii, L) of the packing of ``params``, generated with
    :func:`mcdem.packing.periodic_packing` (d = 1) and cached as .npz in ``directory``."""
    from .packing import periodic_packing

    path = packing_path(directory, params) if directory is not None else None
    if path is not None and path.exists():
        z = np.load(path)
        return z["positions"], z["radii"], float(z["length"])
    pk = periodic_packing(int(params.n), float(params.phi), diameter=1.0,
                          std_diameter=float(params.std_diameter), seed=int(params.seed),
                          progress=progress)
    out = (np.asarray(pk.positions), np.asarray(pk.radii), float(pk.upper[0] - pk.lower[0]))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz")
        os.close(fd)
        np.savez(tmp, positions=out[0], radii=out[1], length=out[2])
        os.replace(tmp, path)
    return out


# ---- the run ------------------------------------------------------------------------------

SERIES = ("strain", "time", "phase", "p", "p_k", "tau", "sxx", "syy", "szz", "sxy", "syx",
          "sxz", "syz", "Z", "Z_nr", "rattlers", "T", "max_overlap")
PHASES = {"preshear": 0, "transient": 1, "sample": 2, "done": 3}


def sample_observables(sim, shear_rate: float) -> dict:
    """One sample of the shear observables of the current state."""
    o = sim.observables()
    s = o["stress"]
    m = np.asarray(sim.state.masses)
    temp = 2.0 * o["kinetic_energy"] / (3.0 * float(np.sum(m)))
    return {"p": o["pressure"], "p_k": o["kinetic_pressure"], "tau": -0.5 * (s[0, 1] + s[1, 0]),
            "sxx": s[0, 0], "syy": s[1, 1], "szz": s[2, 2], "sxy": s[0, 1], "syx": s[1, 0],
            "sxz": s[0, 2], "syz": s[1, 2], "Z": o["coordination"],
            "Z_nr": o["coordination_no_rattlers"], "rattlers": o["rattler_fraction"], "T": temp,
            "max_overlap": o["max_overlap_ratio"]}


@dataclass
class _Progress:
    phase: str = "preshear"
    sample_start: float = math.nan
    steady: bool = False
    windows: list = field(default_factory=list)
    wall_time: float = 0.0


def build_simulation(params: ShearParams, positions, radii, length: float):
    """A Lees–Edwards :class:`mcdem.Simulation` on the linear velocity profile."""
    from .simulation import Simulation

    g = params.shear_rate_star  # reduced units: gamma_dot = gamma_dot*
    box = Box(lower=(0.0, 0.0, 0.0), upper=(length,) * 3, periodic=(True, True, True),
              shear_rate=g)
    sim = Simulation(box, make_model(params), dt=shear_timestep(params), skin=0.1,
                     max_overlap_ratio=0.9, force_dt=True)
    sim.add_particles(positions, radii, material_for(params))
    sim.state.velocities[:, 0] += g * (np.asarray(sim.state.positions)[:, 1] - box.lower[1])
    return sim


def _write_series(path: Path, series: dict, attrs: dict) -> None:
    import h5py

    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".h5.tmp")
    os.close(fd)
    with h5py.File(tmp, "w") as f:
        for k in SERIES:
            f[k] = np.asarray(series[k], dtype=float)
        for k, v in attrs.items():
            f.attrs[k] = v
    os.replace(tmp, path)


def _read_series(path: Path, max_strain: float) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        s = {k: list(np.asarray(f[k])) for k in SERIES}
    keep = [i for i, e in enumerate(s["strain"]) if e <= max_strain * (1 + 1e-12) + 1e-15]
    return {k: [v[i] for i in keep] for k, v in s.items()}


def summarize(params: ShearParams, series: dict, prog: _Progress, extra: dict) -> dict:
    """Time averages over the sampling phase, with blocking errors."""
    ph = np.asarray(series["phase"])
    sel = ph == PHASES["sample"]
    out: dict = {"params": params.to_dict(), "key": params.key(), "steady": prog.steady,
                 "sample_start_strain": prog.sample_start, "n_samples": int(sel.sum()),
                 "windows": prog.windows, **extra}
    if not sel.any():
        return out
    col = {k: np.asarray(series[k], float)[sel] for k in SERIES}
    k, d, rho, g = stiffness_scale(params.model), 1.0, 1.0, params.shear_rate_star
    for name, arr, scale in (("p_star", col["p"], d / k), ("p_k_star", col["p_k"], d / k),
                             ("tau_star", col["tau"], d / k), ("Z", col["Z"], 1.0),
                             ("Z_nr", col["Z_nr"], 1.0), ("rattler_fraction", col["rattlers"], 1.0),
                             ("T_star", col["T"], 1.0 / (g * d) ** 2),
                             ("normal_stress_diff_1", col["sxx"] - col["syy"], d / k),
                             ("normal_stress_diff_2", col["syy"] - col["szz"], d / k),
                             ("sigma_xy_asym", col["sxy"] - col["syx"], d / k)):
        m, e = block_mean(arr * scale)
        out[name], out[name + "_err"] = m, e
    out["mu_eff"], out["mu_eff_err"] = ratio_mean(col["tau"], col["p"])
    p = out["p_star"] * k / d
    out["inertial_number"] = g * d / math.sqrt(p / rho) if p > 0 else math.inf
    out["shear_rate_star"] = g
    out["max_overlap_ratio"] = float(np.max(col["max_overlap"]))
    return out


def run_shear(params: ShearParams, out_dir: str | Path | None = None, progress: bool = False,
              checkpoint_strain: float = 0.25, packing_dir: str | Path | None = None,
              log=None) -> dict:
    """Run (or resume) one shear run and return its summary dict.

    With ``out_dir``: ``checkpoint.h5`` (:meth:`Simulation.save`), ``series.h5`` (the time
    series, consistent with the checkpoint), ``progress.json`` and, at the end,
    ``summary.json`` are written there; a second call with the same directory resumes from
    the checkpoint (or returns the summary of a finished run). Parameters must match.
    """
    from .simulation import Simulation

    t_start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        pfile = out / "params.json"
        if pfile.exists():
            old = json.loads(pfile.read_text())
            if old != params.to_dict():
                raise InputError(f"{out}: holds a run with other parameters "
                                 f"(key {ShearParams.from_dict(old).key()} != {params.key()}); "
                                 "use another --out directory")
        else:
            pfile.write_text(json.dumps(params.to_dict(), indent=1))
        if (out / "summary.json").exists():
            return json.loads((out / "summary.json").read_text())
    g = params.shear_rate_star
    ckpt = out / "checkpoint.h5" if out is not None else None
    prog = _Progress()
    series: dict = {k: [] for k in SERIES}
    resumed = False
    t_pack = 0.0
    if ckpt is not None and ckpt.exists():
        sim = Simulation.load(ckpt)
        pj = json.loads((out / "progress.json").read_text())
        prog = _Progress(**pj)
        series = _read_series(out / "series.h5", sim.time * g)
        resumed = True
    else:
        t0 = time.perf_counter()
        x, r, length = load_packing(params, Path(packing_dir) if packing_dir else out,
                                    progress=progress)
        t_pack = time.perf_counter() - t0
        sim = build_simulation(params, x, r, length)
        sim.evaluate_forces()
    wall_before = prog.wall_time
    dt = sim.dt
    steps_per_sample = max(1, round(1.0 / (params.samples_per_strain * g * dt)))
    ckpt_every = max(1, round(checkpoint_strain * params.samples_per_strain))
    strain_per_sample = steps_per_sample * dt * g
    n_atoms = sim.state.n

    def strain() -> float:
        return sim.time * g

    def save() -> None:
        if out is None:
            return
        prog.wall_time = wall_before + (time.perf_counter() - t_start)
        _write_series(out / "series.h5", series, {"key": params.key(),
                                                  "params": json.dumps(params.to_dict())})
        sim.save(ckpt)
        (out / "progress.json").write_text(json.dumps(dataclasses.asdict(prog)))

    planned = params.pre_strain + params.sample_strain
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=round(planned, 6), initial=round(min(strain(), planned), 6),
                   unit="strain", unit_scale=False, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} strain "
                              "[{elapsed}<{remaining}, {rate_fmt}] {postfix}")
    n_since_ckpt = 0
    t_steps = 0.0
    steps_done = 0
    try:
        while prog.phase != "done":
            t0 = time.perf_counter()
            sim.run(steps_per_sample)
            t_steps += time.perf_counter() - t0
            steps_done += steps_per_sample
            smp = sample_observables(sim, g)
            e = strain()
            series["strain"].append(e)
            series["time"].append(sim.time)
            series["phase"].append(PHASES[prog.phase])
            for k, v in smp.items():
                series[k].append(float(v))
            if bar is not None:
                bar.update(strain_per_sample)
                bar.set_postfix_str(f"{prog.phase} p*={smp['p']:.3g} Z={smp['Z']:.2f}")
            # phase transitions
            if prog.phase == "preshear" and e >= params.pre_strain - 0.5 * strain_per_sample:
                prog.phase = "transient"
            elif prog.phase == "transient":
                st = np.asarray(series["strain"])
                ph = np.asarray(series["phase"])
                trans = ph == PHASES["transient"]
                t_start_e = st[trans][0] - strain_per_sample if trans.any() else e
                done_tr = e - t_start_e
                w = params.window_strain
                if done_tr >= 2 * w - 0.5 * strain_per_sample:
                    a = np.asarray(series["p"])[(st > e - 2 * w + 1e-12) & (st <= e - w + 1e-12)]
                    b = np.asarray(series["p"])[st > e - w + 1e-12]
                    ok, info = steady_state_reached(a, b, params.steady_rtol)
                    info["strain"] = e
                    if len(prog.windows) == 0 or prog.windows[-1]["strain"] <= e - w + 1e-9:
                        prog.windows.append(info)
                        if ok or done_tr >= params.max_transient_strain - 0.5 * strain_per_sample:
                            prog.steady = ok
                            prog.phase = "sample"
                            prog.sample_start = e
                            if bar is not None:
                                bar.total = round(e + params.sample_strain, 6)
                                bar.refresh()
                if params.max_transient_strain < 2 * w and prog.phase == "transient" and \
                        done_tr >= params.max_transient_strain - 0.5 * strain_per_sample:
                    prog.phase, prog.sample_start, prog.steady = "sample", e, False
            elif prog.phase == "sample" and e >= prog.sample_start + params.sample_strain - \
                    0.5 * strain_per_sample:
                prog.phase = "done"
            n_since_ckpt += 1
            if n_since_ckpt >= ckpt_every and prog.phase != "done":
                save()
                n_since_ckpt = 0
            if log is not None:
                log(e, prog.phase, smp)
    finally:
        if bar is not None:
            bar.close()
    prog.wall_time = wall_before + (time.perf_counter() - t_start)
    rate = n_atoms * steps_done / t_steps if t_steps > 0 else math.nan
    extra = {"n": n_atoms, "box_length": float(sim.box.lengths[0]), "dt": dt,
             "steps_per_unit_strain": 1.0 / (g * dt), "total_strain": strain(),
             "steps": int(sim.step), "wall_time_s": prog.wall_time, "packing_time_s": t_pack,
             "atom_steps_per_s": rate,
             "wall_per_unit_strain_s": n_atoms / rate / (g * dt) if rate == rate else math.nan,
             "resumed": resumed, "stiffness_scale": "k = E d (Hertz)" if params.model != "hooke"
             else "k = spring constant (Hooke)", "tau_sign": "tau = -(sigma_xy + sigma_yx)/2, "
             "sigma compression positive"}
    summary = summarize(params, series, prog, extra)
    if out is not None:
        _write_series(out / "series.h5", series, {"key": params.key(),
                                                  "params": json.dumps(params.to_dict())})
        (out / "progress.json").write_text(json.dumps(dataclasses.asdict(prog)))
        fd, tmp = tempfile.mkstemp(dir=out, suffix=".json")
        os.close(fd)
        Path(tmp).write_text(json.dumps(_jsonable(summary), indent=1))
        os.replace(tmp, out / "summary.json")
    return _jsonable(summary)


def _jsonable(d):
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if isinstance(d, (np.floating, np.integer, np.bool_)):
        return d.item()
    return d
