"""``mcdem calibrate``: gamma(nu) and E(nu) of the multi-contact models against the nonlocal
quasi-static reference (design.md section 1.5).

For each Poisson ratio nu the uniaxial compression of one packing (default: the measured
514-sphere hydrogel packing, no gravity, rigid frictionless walls, mu = 0) is run with

* the nonlocal quasi-static reference (:func:`mcdem.reference.compress_packing`; kernel
  ``sphere`` = finite-sphere when :class:`mcdem.reference.SphereKernel` is importable, else
  ``halfspace``),
* Hertz DEM, standard MC-DEM (gamma = 1) and advanced MC-DEM (gamma = 1, MPR = 0.1),

all on the same packing, the same phi grid (the reference load steps) and the same stress
measure (piston force / box area; :func:`mcdem.verification.compare_with_reference` is the
same footing). Error: NRMSE = RMS(sigma - sigma_ref) / (max sigma_ref - min sigma_ref) over
the points where both curves exist (a run that stops early — standard MC runaway,
``info["failure"]`` — or a reference that loses equilibrium is compared over the common
range; the table says how many points were used).

The fit (per nu) of the advanced model: gamma, an effective E = e_scale * E and MPR.

* **E in closed form.** In the quasi-static limit the DEM stress is exactly proportional to
  E at fixed geometry (F = (4/3) E* sqrt(R) delta_eff^{3/2} and the multi-contact correction
  depends on F/E only, so F -> sF, E -> sE leaves delta_eff, and the MPR switch, unchanged).
  The NRMSE-optimal scale of one run is therefore the least-squares factor
  s = sum(sigma sigma_ref) / sum(sigma^2), and every DEM evaluation fits E for free. The
  result is checked by an actual run with the fitted E (``amc_calibrated``), which is what
  the table reports (inertia and damping break the scaling slightly at finite speed).
* **gamma and MPR** by a response surface (default): a grid of (gamma, MPR) runs, a
  quadratic surface fitted to NRMSE^2 (which is smooth: the residual is nearly linear in the
  parameters), minimised in the bounds, then verified by a run; or (``--optimizer scipy``)
  bounded Powell directly on the DEM evaluations (one optimiser thread per nu submitting
  to dask). The calibrated parameters are the best of the *actually run* candidates
  (verification run, best grid point re-run with its E, and the uncalibrated default), so
  calibrated AMC never has a larger NRMSE than uncalibrated AMC.

* **Ensembles.** The compression of a few hundred spheres is chaotic: rearrangements
  differ between runs that differ by round-off, so one DEM curve carries a run-to-run
  scatter that is not inertia (holding the piston before each sample does not remove it).
  Measured on hydrogel514, nu = 0.5, phi 0.587 -> 0.68, 0.004 m/s: dt changed by 1e-4
  (relative) moves the stress at phi = 0.68 by 3.7 % (s.d. of 6 runs), the fitted E by
  +-3 % and the NRMSE between 0.003 and 0.015 -- more than the gamma signal between grid
  points, which made gamma and E look unidentifiable. Each DEM evaluation is therefore the
  mean of ``replicas`` runs (default 8; run k > 0 starts from the packing with a seeded
  ``replica_jitter`` = 1e-6 mean radii perturbation of the positions; each replica is its
  own cached task), which makes NRMSE(gamma) smooth (8 replicas: 0.018, 0.010, 0.005,
  0.013, 0.043 at gamma 0.5 ... 1.5 in the case above). The per-nu standard errors of
  gamma and E come from a paired bootstrap over the replicas (surface refitted per
  resample, ``bootstrap`` = 200) and weight the linear fits.
* ``hold_steps`` > 0 switches to a stepwise protocol (sample at each reference height
  after a hold with the piston at rest).

Then gamma(nu), e_scale(nu) (= E_fit/E) and MPR(nu) are fitted as straight lines with
standard errors and R^2 (:func:`linear_fit`; with replicas: through the response-surface
optima, weighted by their bootstrap standard errors), stored in ``calibration.json`` (package copy:
``mcdem/data/calibration.json``, used by :meth:`mcdem.MultiContact.calibrated` and
``mcdem compress --model amc --calibrated``).

Runs are tasks on dask.distributed (an embedded LocalCluster of 2 single-threaded workers
with OMP_NUM_THREADS=1 by default, ``--scheduler ADDRESS`` for an existing one,
``--scheduler inline`` to run in this process). Every finished evaluation (reference curve
or DEM run) is a JSON file in ``OUT/cache/`` named by a stable hash of all its parameters:
it is never recomputed, and an interrupted calibration resumes where it stopped.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import os
import subprocess
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["CalibrationSpec", "linear_fit", "stable_hash", "optimal_scale", "run_calibration",
           "calibrated_multicontact", "load_calibration", "DATA_PATH", "Evaluator"]

DATA_PATH = Path(__file__).resolve().parent / "data" / "calibration.json"
SCHEMA = "mcdem.calibration/1"
HYDROGEL_Z0 = 0.1676430125  # initial piston height of the measured packing [m]


# ----------------------------------------------------------------------------- statistics

def linear_fit(x, y, sigma=None) -> dict:
    """Least squares y = a x + b with standard errors and R^2.

    Returns ``{"slope", "intercept", "slope_se", "intercept_se", "r2", "n"}``; the standard
    errors use the residual variance s^2 = SSR / (n - 2) (NaN for n = 2, where the line
    interpolates), R^2 = 1 - SSR/SST (1 when y is constant and fitted exactly).

    With ``sigma`` (the standard error of each y, all finite and > 0): weighted least
    squares, weights 1/sigma^2; the covariance (X^T W X)^-1 is scaled by the reduced
    chi^2 when that exceeds 1 (scatter beyond the stated errors widens the errors, never
    narrows them), R^2 is the weighted one; ``chi2_red`` is added.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if sigma is not None:
        sg = np.array([np.nan if v is None else v for v in sigma], float)
        ok &= np.isfinite(sg) & (sg > 0)
        if ok.sum() >= 3 and np.ptp(x[ok]) > 0:
            return _weighted_linear_fit(x[ok], y[ok], sg[ok])
    x, y = x[ok], y[ok]
    n = x.size
    if n < 2 or np.ptp(x) == 0:
        raise InputError(f"linear_fit: need >= 2 distinct x values, got {n}")
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    a = float(np.sum((x - xm) * (y - ym)) / sxx)
    b = float(ym - a * xm)
    res = y - (a * x + b)
    ssr, sst = float(np.sum(res**2)), float(np.sum((y - ym) ** 2))
    if n > 2:
        s2 = ssr / (n - 2)
        a_se = math.sqrt(s2 / sxx)
        b_se = math.sqrt(s2 * (1.0 / n + xm**2 / sxx))
    else:
        a_se = b_se = float("nan")
    r2 = 1.0 - ssr / sst if sst > 0 else 1.0
    return {"slope": a, "intercept": b, "slope_se": a_se, "intercept_se": b_se, "r2": r2, "n": n}


def _weighted_linear_fit(x, y, sigma) -> dict:
    w = 1.0 / sigma**2
    X = np.stack([x, np.ones_like(x)], -1)
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    a, b = cov @ (X.T @ (w * y))
    res = y - (a * x + b)
    n = x.size
    chi2_red = float(np.sum(w * res**2) / (n - 2))
    cov = cov * max(1.0, chi2_red)
    ym = float(np.sum(w * y) / np.sum(w))
    sst = float(np.sum(w * (y - ym) ** 2))
    r2 = 1.0 - float(np.sum(w * res**2)) / sst if sst > 0 else 1.0
    return {"slope": float(a), "intercept": float(b), "slope_se": float(math.sqrt(cov[0, 0])),
            "intercept_se": float(math.sqrt(cov[1, 1])), "r2": r2, "n": int(n),
            "chi2_red": chi2_red, "weighted": True}


def optimal_scale(model, reference) -> float:
    """The factor s minimising RMS(s model - reference) over the finite pairs."""
    m, r = np.asarray(model, float), np.asarray(reference, float)
    ok = np.isfinite(m) & np.isfinite(r)
    den = float(np.sum(m[ok] ** 2))
    return float(np.sum(m[ok] * r[ok]) / den) if den > 0 else float("nan")


def stable_hash(obj) -> str:
    """A hash of a JSON-able object that does not depend on dict order or the session
    (floats by their repr, so 0.1 and 0.1000000001 differ)."""
    s = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)
    return hashlib.sha256(s.encode()).hexdigest()[:16]


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON-able: {type(x)}")


# ----------------------------------------------------------------------------- spec

@dataclass(frozen=True)
class CalibrationSpec:
    """Everything a calibration depends on (units SI).

    ``packing``: ``"hydrogel514"`` (the measured packing, read from ``packing_path`` or the
    shared data folder) or ``"fcc:NX,NY,NZ"`` (a jittered fcc block of
    ``mcdem.reference.jittered_fcc_packing``, radius 1 cm, seed 1; for tests).
    ``phi_end``/``n_phi``: the reference load steps (evenly spaced in phi from the initial
    packing); for ``fcc`` blocks ``phi_end`` is replaced by the height ratio ``fcc_strain``.
    """

    poisson: tuple = (0.3, 0.35, 0.4, 0.45, 0.49, 0.5)
    youngs_modulus: float = 23.3e3
    density: float = 1000.0
    packing: str = "hydrogel514"
    packing_path: str | None = None
    fcc_strain: float = 0.07
    phi_end: float = 0.70
    n_phi: int = 10
    kernel: str = "sphere"            # reference kernel: sphere | halfspace
    contact_points: str = "lens"
    speed: float = 0.004              # piston speed [m/s] (sensitivity: benchmarks/README_calibration.md)
    steps_per_period: float = 50.0    # dt = hertz_dt(r_min, rho, E, nu, 15 % overlap, this)
    samples_per_step: int = 4         # DEM samples per reference load step (hold_steps = 0)
    hold_steps: int = 0               # > 0: quasi-static DEM, sampled at the reference heights
                                      # after a hold of this many steps (piston at rest)
    replicas: int = 8                 # DEM runs per evaluation (ensemble mean, see module doc)
    replica_jitter: float = 1e-6      # position perturbation of replicas 1.. [mean radii]
    bootstrap: int = 200              # resamples of the replicas for the per-nu uncertainty
    settle_steps: int = 2000
    restitution: float = 0.3
    mode: str = "explicit"            # MC force lag of the calibrated models
    gamma0: float = 1.0               # standard / uncalibrated advanced MC
    mpr0: float = 0.1
    gamma_grid: tuple = (0.4, 0.7, 1.0, 1.3, 1.6)
    mpr_grid: tuple = (0.03, 0.1, 0.3)
    gamma_bounds: tuple = (0.3, 2.0)
    mpr_bounds: tuple = (0.01, 0.3)
    optimizer: str = "surface"        # surface | scipy
    max_evals: int = 40               # scipy: DEM evaluations per nu

    def __post_init__(self):
        if not self.poisson or any(not (0.0 <= nu <= 0.5) for nu in self.poisson):
            raise InputError(f"poisson values must lie in [0, 0.5], got {self.poisson}")
        if self.n_phi < 2:
            raise InputError("n_phi must be >= 2")
        if self.optimizer not in ("surface", "scipy"):
            raise InputError(f"optimizer must be 'surface' or 'scipy', got {self.optimizer!r}")
        if self.kernel not in ("sphere", "halfspace"):
            raise InputError(f"kernel must be 'sphere' or 'halfspace', got {self.kernel!r}")
        if not (self.speed > 0 and self.steps_per_period > 0):
            raise InputError("speed and steps_per_period must be > 0")
        if self.replicas < 1 or self.bootstrap < 0:
            raise InputError(f"replicas must be >= 1 and bootstrap >= 0, got {self.replicas}, "
                             f"{self.bootstrap}")
        if not (0.0 < self.replica_jitter < 1e-2):
            raise InputError(f"replica_jitter must be in (0, 1e-2) mean radii, got {self.replica_jitter}")

    @classmethod
    def quick(cls, **kw) -> "CalibrationSpec":
        """The reduced calibration: 2 nu values, 5 load steps to phi 0.68, a 2x faster piston
        (0.008 m/s), a 3x2 grid, 4 replicas."""
        base = dict(poisson=(0.3, 0.5), n_phi=5, phi_end=0.68, speed=0.008, settle_steps=1000,
                    gamma_grid=(0.7, 1.0, 1.3), mpr_grid=(0.03, 0.1), max_evals=15, replicas=4)
        base.update(kw)
        return cls(**base)


def sphere_kernel_available() -> bool:
    try:
        from .reference import sphere_kernel  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_kernel(name: str) -> str:
    """``sphere`` falls back to ``halfspace`` (with a warning) when SphereKernel is absent."""
    if name == "sphere" and not sphere_kernel_available():
        warnings.warn("mcdem.reference.SphereKernel is not available: the reference uses the "
                      "half-space kernel", stacklevel=2)
        return "halfspace"
    return name


def make_kernel(name: str, nu: float):
    from . import reference

    if name == "halfspace":
        return reference.HalfSpaceKernel(1.0)
    from .reference.sphere_kernel import SphereKernel

    return SphereKernel(1.0)  # gamma = 1: the elastic response itself (nu comes per call)


# ----------------------------------------------------------------------------- packing

def load_packing(spec: CalibrationSpec) -> dict:
    """``{"positions", "radii", "lengths_xy", "h0", "heights", "sha"}`` of the spec's packing
    (heights: the reference load steps, piston height above the bottom wall)."""
    if spec.packing == "hydrogel514":
        from .compress import BOX_XY
        from .io import read_lammps_data
        from .reference import find_hydrogel514

        path = find_hydrogel514(spec.packing_path)
        if path is None or not Path(path).is_file():
            raise InputError("the hydrogel514 packing was not found (give --packing-path FILE)")
        d = read_lammps_data(path)
        x, r, lxy, h0 = d.positions, d.radii, BOX_XY, HYDROGEL_Z0
        vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
        phi0 = vol / (lxy[0] * lxy[1] * h0)
        if not (spec.phi_end > phi0):
            raise InputError(f"phi_end = {spec.phi_end} must exceed the initial phi {phi0:.4f}")
        phis = np.linspace(phi0, spec.phi_end, spec.n_phi)
        heights = vol / (lxy[0] * lxy[1] * phis)
        heights[0] = h0
    elif spec.packing.startswith("fcc:"):
        from .reference import jittered_fcc_packing

        try:
            cells = tuple(int(c) for c in spec.packing[4:].split(","))
            assert len(cells) == 3 and min(cells) > 0
        except (ValueError, AssertionError):
            raise InputError(f"packing {spec.packing!r}: expected fcc:NX,NY,NZ") from None
        x, r, box = jittered_fcc_packing(cells, 0.01, seed=1)
        lxy, h0 = (float(box.lengths[0]), float(box.lengths[1])), float(box.upper[2])
        heights = np.linspace(h0, (1.0 - spec.fcc_strain) * h0, spec.n_phi)
    else:
        raise InputError(f"unknown packing {spec.packing!r} (hydrogel514 or fcc:NX,NY,NZ)")
    x, r = np.ascontiguousarray(x, float), np.ascontiguousarray(r, float)
    sha = hashlib.sha256(x.tobytes() + r.tobytes() + np.asarray(lxy, float).tobytes()).hexdigest()[:16]
    heights = np.asarray(heights, float)
    phi = float(np.sum(4.0 / 3.0 * np.pi * r**3)) / (lxy[0] * lxy[1] * heights)
    return {"positions": x, "radii": r, "lengths_xy": tuple(map(float, lxy)), "h0": float(h0),
            "heights": heights, "phi": phi, "sha": sha}


def _dem_dt(spec: CalibrationSpec, radii, nu: float) -> float:
    """One dt per (spec, nu), from the nominal E: every evaluation of a nu uses the same dt
    (E-scaled runs too), so the fit compares like with like."""
    from .materials import Material
    from .protocols import hertz_dt

    mat = Material(spec.youngs_modulus, nu, spec.density)
    return hertz_dt(float(np.min(radii)), spec.density, mat, steps_per_period=spec.steps_per_period)


# ----------------------------------------------------------------------------- tasks

def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, default=_jsonable))
    os.replace(tmp, path)


def reference_task(params: dict, packing: dict, cache_file: str, code: str | None = None) -> dict:
    """The nonlocal reference curve of one nu (a dask task; writes its cache file)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from .reference import ReferenceBox, compress_packing

    t0 = time.perf_counter()
    lx, ly = packing["lengths_xy"]
    heights = np.asarray(packing["heights"], float)
    box = ReferenceBox([0.0, 0.0, 0.0], [lx, ly, heights[0]])
    ref = compress_packing(np.asarray(packing["positions"]), np.asarray(packing["radii"]), box,
                           params["youngs_modulus"], params["poisson"],
                           make_kernel(params["kernel"], params["poisson"]), heights,
                           contact_points=params["contact_points"], on_lost="stop")
    out = {"kind": "reference", "params": params, "code": code, "phi": ref.phi.tolist(),
           "stress": ref.stress.tolist(), "lost": ref.lost, "lost_step": ref.lost_step,
           "kernel": ref.kernel, "seconds": ref.seconds.tolist(),
           "wall_time_s": time.perf_counter() - t0}
    _write_json(Path(cache_file), out)
    return out


def dem_task(params: dict, packing: dict, phi_grid, cache_file: str, code: str | None = None) -> dict:
    """One DEM compression (a dask task; writes its cache file). ``params``: model
    (hertz | mc | amc), gamma, mpr, e_scale, poisson, dt, speed, ... ; the stress is
    returned on ``phi_grid`` (NaN past a truncated end)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        return _dem_run(params, packing, phi_grid, cache_file, code)
    except Exception as exc:  # noqa: BLE001 - reported in the row, not cached (a rerun retries)
        import traceback

        return {"kind": "dem", "params": params, "stress": [float("nan")] * len(phi_grid),
                "failure": {"kind": "error", "message": f"{type(exc).__name__}: {exc}",
                            "traceback": traceback.format_exc()}, "max_correction": None}


def _dem_run(params: dict, packing: dict, phi_grid, cache_file: str, code) -> dict:
    from . import parallel
    from .contact import ContactModel, MultiContact
    from .materials import Material
    from .protocols import compression_scene, uniaxial_compression

    t0 = time.perf_counter()
    p = params
    if p["model"] == "hertz":
        mc = None
    elif p["model"] == "mc":
        mc = MultiContact(gamma=p["gamma"], mode=p["mode"])
    elif p["model"] == "amc":
        mc = MultiContact(gamma=p["gamma"], mode=p["mode"], mpr=p["mpr"])
    else:
        raise InputError(f"unknown model {p['model']!r}")
    model = ContactModel(restitution=p["restitution"], friction=0.0, multicontact=mc)
    mat = Material(p["youngs_modulus"] * p["e_scale"], p["poisson"], p["density"])
    heights = np.asarray(packing["heights"], float)
    x = np.asarray(packing["positions"], float)
    radii = np.asarray(packing["radii"], float)
    if p.get("replica"):   # ensemble member k: a seeded sub-micron jitter of the positions
        rng = np.random.default_rng([int(p["replica"]), 20261214])
        x = x + p["replica_jitter"] * float(radii.mean()) * rng.standard_normal(x.shape)
    with parallel.num_threads(1):
        scene = compression_scene(x, radii,
                                  packing["lengths_xy"], heights[0], mat, model, p["dt"])
        hold = int(p.get("hold_steps", 0))
        if hold:   # quasi-static: one sample at each reference height, after the hold
            res = uniaxial_compression(scene, speed=p["speed"], sample_heights=heights[1:],
                                       hold_steps=hold, settle_steps=p["settle_steps"],
                                       model_name=p["model"], on_failure="truncate")
            s = np.full(len(heights), np.nan)
            s[: res.stress.size] = res.stress
        else:
            res = uniaxial_compression(scene, end_height=float(heights[-1]), speed=p["speed"],
                                       samples=p["samples_per_step"] * (len(heights) - 1),
                                       settle_steps=p["settle_steps"], model_name=p["model"],
                                       on_failure="truncate")
            s = res.at_phi(np.asarray(phi_grid, float))
            s[0] = res.stress[0]
    out = {"kind": "dem", "params": params, "code": code, "stress": s.tolist(), "phi_raw": res.phi.tolist(),
           "stress_raw": res.stress.tolist(), "max_correction": float(np.max(res.max_correction)),
           "max_overlap": float(np.max(res.max_overlap)), "failure": res.info.get("failure"),
           "steps": res.info["steps"], "wall_time_s": time.perf_counter() - t0}
    _write_json(Path(cache_file), out)
    return out


# ----------------------------------------------------------------------------- evaluator

class Evaluator:
    """Submits reference and DEM evaluations to dask (or runs them inline), each cached in
    ``cache_dir`` under the stable hash of its parameters; counts what was computed."""

    def __init__(self, cache_dir: Path, packing: dict, client=None, bar=None,
                 recompute_stale: bool = False):
        self.cache_dir = Path(cache_dir)
        self.recompute_stale = recompute_stale
        self.stale = 0
        self.packing = packing
        self.client = client
        self.bar = bar
        self.computed = 0
        self.cached = 0
        self._pk_future = None
        self._pk_payload = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                            for k, v in packing.items() if k != "phi"}

    def _file(self, params: dict) -> Path:
        return self.cache_dir / params["kind"] / f"{stable_hash(params)}.json"

    def _packing_arg(self):
        if self.client is None:
            return self._pk_payload
        if self._pk_future is None:
            self._pk_future = self.client.scatter([self._pk_payload], broadcast=True)[0]
        return self._pk_future

    def lookup(self, params: dict):
        f = self._file(params)
        if f.exists():
            try:
                return json.loads(f.read_text())
            except json.JSONDecodeError:  # a torn write of a killed run: recompute
                f.unlink()
        return None

    def submit(self, params: dict, *args):
        """A future-like object with ``.result()`` (a cached result when there is one).
        A DEM evaluation with ``replicas`` > 1 fans out into one cached task per replica
        (replica 0 is the unperturbed run) and its result is the ensemble mean."""
        if params["kind"] == "dem" and params.get("replicas", 1) > 1:
            base = {k: v for k, v in params.items() if k not in ("replicas", "replica_jitter")}
            members = [self._submit_one(base, *args)]
            members += [self._submit_one({**base, "replica": k,
                                          "replica_jitter": params["replica_jitter"]}, *args)
                        for k in range(1, params["replicas"])]
            return _Ensemble(members)
        return self._submit_one(params, *args)

    def _submit_one(self, params: dict, *args):
        hit = self.lookup(params)
        code = code_hash(_code_kind(params))
        if hit is not None and hit.get("code") != code:
            if self.recompute_stale:
                hit = None
            else:
                self.stale += 1
        if hit is not None:
            self.cached += 1
            if self.bar is not None:
                self.bar.update(1)
            return _Done(hit)
        self.computed += 1
        fn = reference_task if params["kind"] == "reference" else dem_task
        f = str(self._file(params))
        if self.client is None:
            out = fn(params, self._pk_payload, *args, f, code)
            if self.bar is not None:
                self.bar.update(1)
            return _Done(out)
        fut = self.client.submit(fn, params, self._packing_arg(), *args, f, code, pure=False)
        if self.bar is not None:
            fut.add_done_callback(lambda _f: self.bar.update(1))
        return fut


class _Done:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def _nanmax(values):
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return max(v) if v else float("nan")


class _Ensemble:
    """The mean of several DEM replicas: ``stress`` is the per-point mean over the
    replicas that reached the point, ``stress_replicas`` the members (NaN where one stopped),
    ``stress_sem`` the standard error of the mean; a failure of any member is reported."""

    def __init__(self, members):
        self.members = members

    def result(self):
        rs = [m.result() for m in self.members]
        S = np.array([r["stress"] for r in rs], float)
        n = np.sum(np.isfinite(S), axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(n > 0, np.nansum(S, axis=0) / np.maximum(n, 1), np.nan)
            sem = np.where(n > 1, np.nanstd(S, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)), np.nan)
        fails = [r.get("failure") for r in rs if r.get("failure")]
        return {"kind": "dem", "params": rs[0]["params"], "stress": mean.tolist(),
                "stress_replicas": S.tolist(), "stress_sem": sem.tolist(),
                "replicas": len(rs), "failure": fails[0] if fails else None,
                "failures": len(fails),
                "max_correction": _nanmax(r.get("max_correction") for r in rs),
                "max_overlap": _nanmax(r.get("max_overlap") for r in rs),
                "wall_time_s": sum(r.get("wall_time_s", 0.0) for r in rs)}


# ----------------------------------------------------------------------------- calibration

_CODE_HASHES: dict = {}


def _code_kind(params: dict) -> str:
    if params["kind"] == "dem":
        return "dem"
    return "reference-sphere" if params.get("kernel") == "sphere" else "reference"


def code_hash(kind: str) -> str:
    """A hash of the code an evaluation runs, stored with its result (not part of the key:
    in a tree where the engine and the solver are rebuilt often, a key on the code would
    make every rebuild discard the cache). Results of other code versions are used and
    counted as ``evaluations_stale``; ``--recompute-stale`` recomputes them.
    ``reference`` (half-space path: solver,
    kernels, protocol, packing), ``reference-sphere`` (every reference source: the sphere
    kernel rests on the FEM), ``dem`` (the compiled engine and the Python protocol)."""
    if kind not in _CODE_HASHES:
        h = hashlib.sha256()
        if kind.startswith("reference"):
            from . import reference

            d = Path(reference.__file__).parent
            files = sorted(d.glob("*.py")) if kind == "reference-sphere" else [
                d / f for f in ("nonlocal_solver.py", "kernels.py", "compress_packing.py", "packing.py")]
        else:
            from . import _core, protocols

            files = [Path(_core.__file__), Path(protocols.__file__)]
        for f in files:
            h.update(f.name.encode() + f.read_bytes())
        _CODE_HASHES[kind] = h.hexdigest()[:16]
    return _CODE_HASHES[kind]


def _ref_params(spec: CalibrationSpec, nu: float, sha: str, heights) -> dict:
    return {"kind": "reference", "packing": sha, "heights": [float(h) for h in heights],
            "youngs_modulus": spec.youngs_modulus, "poisson": float(nu), "kernel": spec.kernel,
            "contact_points": spec.contact_points}


def _dem_params(spec: CalibrationSpec, nu: float, sha: str, heights, dt: float, model: str,
                gamma=None, mpr=None, e_scale=1.0) -> dict:
    return {"kind": "dem", "packing": sha, "heights": [float(h) for h in heights], "model": model,
            "gamma": None if gamma is None else float(gamma),
            "mpr": None if mpr is None else float(mpr), "e_scale": float(e_scale),
            "youngs_modulus": spec.youngs_modulus, "poisson": float(nu), "density": spec.density,
            "dt": float(dt), "speed": spec.speed, "samples_per_step": spec.samples_per_step,
            "settle_steps": spec.settle_steps, "restitution": spec.restitution,
            "mode": spec.mode if model != "hertz" else None,
            **({"hold_steps": int(spec.hold_steps)} if spec.hold_steps else {}),
            **({"replicas": int(spec.replicas), "replica_jitter": float(spec.replica_jitter)}
               if spec.replicas > 1 else {})}


def _nrmse(stress, ref) -> tuple[float, int]:
    from .verification import nrmse

    s, r = np.asarray(stress, float), np.asarray(ref, float)
    return nrmse(s, r), int(np.sum(np.isfinite(s) & np.isfinite(r)))


def _best_scaled(stress, ref) -> tuple[float, float]:
    """(e_scale, NRMSE of e_scale * stress)."""
    s = optimal_scale(stress, ref)
    return s, _nrmse(s * np.asarray(stress, float), ref)[0]


def _quadratic_surface(g, m, y, bounds_g, bounds_m) -> tuple[float, float, dict]:
    """Least-squares quadratic y(g, m) (m on a log scale), minimised in the bounds
    (restricted to the sampled box: no extrapolation)."""
    from scipy.optimize import minimize

    g, m, y = map(lambda a: np.asarray(a, float), (g, m, y))
    lm = np.log(m)
    ug, um = np.unique(g), np.unique(lm)

    def basis(gg, ll):
        cols = [np.ones_like(gg), gg]
        if ug.size >= 3:
            cols.append(gg**2)
        if um.size >= 2:
            cols.append(ll)
            cols.append(gg * ll)
        if um.size >= 3:
            cols.append(ll**2)
        return np.stack(cols, -1)

    coef, *_ = np.linalg.lstsq(basis(g, lm), y, rcond=None)
    lo_g, hi_g = max(bounds_g[0], ug.min()), min(bounds_g[1], ug.max())
    lo_m, hi_m = max(math.log(bounds_m[0]), um.min()), min(math.log(bounds_m[1]), um.max())
    k = int(np.argmin(y))
    x0 = np.array([np.clip(g[k], lo_g, hi_g), np.clip(lm[k], lo_m, hi_m)])
    fun = lambda v: float((basis(np.array([v[0]]), np.array([v[1]])) @ coef)[0])  # noqa: E731
    opt = minimize(fun, x0, method="L-BFGS-B", bounds=[(lo_g, hi_g), (lo_m, hi_m)])
    pred = basis(g, lm) @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    info = {"coefficients": coef.tolist(), "predicted_min": float(opt.fun),
            "r2": 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else 1.0}
    return float(opt.x[0]), float(math.exp(opt.x[1])), info


def _surface_optimum(g, m, nrmse2, scales, spec) -> tuple[float, float, float, dict]:
    """``(gamma, mpr, e_scale, info)`` at the minimum of the quadratic NRMSE^2 surface; the E
    scale there is interpolated from the runs' fitted scales (a plane in gamma, ln MPR:
    they are nearly linear in gamma)."""
    g_opt, m_opt, info = _quadratic_surface(g, m, nrmse2, spec.gamma_bounds, spec.mpr_bounds)
    A = np.stack([np.ones(len(g)), np.asarray(g, float), np.log(np.asarray(m, float))], -1)
    cs, *_ = np.linalg.lstsq(A, np.asarray(scales, float), rcond=None)
    return g_opt, m_opt, float(cs @ [1.0, g_opt, math.log(m_opt)]), info


def _calibrate_nu(spec, nu, ev: Evaluator, ctx: dict, ref: dict, futures: dict) -> dict:
    """The fit of one nu (runs in a client thread; blocks on its own futures only)."""
    heights, dt, sha = ctx["heights"], ctx["dt"][nu], ctx["sha"]
    phi = np.asarray(ctx["phi"], float)
    dp = lambda model, **kw: _dem_params(spec, nu, sha, heights, dt, model, **kw)  # noqa: E731
    if spec.optimizer == "surface":  # the grid does not need the reference: submit it first
        grid = [(g, m) for g in spec.gamma_grid for m in spec.mpr_grid]
        grid_futs = [ev.submit(dp("amc", gamma=g, mpr=m), list(phi)) for g, m in grid]
    ref = ref.result()
    sref = np.asarray(ref["stress"], float)
    base = {k: f.result() for k, f in futures.items()}
    row = {"poisson": nu, "phi": phi.tolist(), "reference": sref.tolist(),
           "reference_lost": ref.get("lost"), "curves": {}, "nrmse": {}, "n_points": {},
           "failure": {}}
    for k, r in base.items():
        row["curves"][k] = r["stress"]
        row["nrmse"][k], row["n_points"][k] = _nrmse(r["stress"], sref)
        row["failure"][k] = r.get("failure")
    evals = []

    replica_curves = []

    def record(r, gamma, mpr):
        s, e = _best_scaled(r["stress"], sref)
        evals.append({"gamma": gamma, "mpr": mpr, "e_scale": s, "nrmse": e,
                      "nrmse_unscaled": _nrmse(r["stress"], sref)[0], "failure": r.get("failure")})
        replica_curves.append(r.get("stress_replicas"))
        return e

    if spec.optimizer == "surface":
        for (g, m), f in zip(grid, grid_futs):
            record(f.result(), g, m)
        ok = [e for e in evals if np.isfinite(e["nrmse"])]
        if len(ok) < 3:
            raise InputError(f"calibrate: nu = {nu}: fewer than 3 finite evaluations "
                             f"({[e['failure'] for e in evals]}); reference lost: {ref.get('lost')}")
        g_opt, m_opt, s_opt, sinfo = _surface_optimum(
            [e["gamma"] for e in ok], [e["mpr"] for e in ok], [e["nrmse"] ** 2 for e in ok],
            [e["e_scale"] for e in ok], spec)
        k_opt = {"gamma": g_opt, "mpr": m_opt}
        row["surface"] = sinfo
        row["gamma_opt"], row["e_scale_opt"], row["mpr_opt"] = g_opt, s_opt, m_opt
        row.update(_bootstrap_optimum(spec, evals, replica_curves, sref, nu))
    else:
        from scipy.optimize import minimize

        cache = {}

        def objective(v):
            g, m = float(v[0]), float(math.exp(v[1]))
            key = (round(g, 6), round(m, 8))
            if key not in cache:
                cache[key] = record(ev.submit(dp("amc", gamma=g, mpr=m), list(phi)).result(), g, m)
                if len(cache) >= spec.max_evals:
                    raise _Budget
            v_ = cache[key]
            return v_ ** 2 if np.isfinite(v_) else 1e3

        try:
            minimize(objective, [spec.gamma0, math.log(spec.mpr0)], method="Powell",
                     bounds=[spec.gamma_bounds, tuple(map(math.log, spec.mpr_bounds))],
                     options={"xtol": 1e-2, "ftol": 1e-4, "maxfev": spec.max_evals})
        except _Budget:
            pass
        ok = [e for e in evals if np.isfinite(e["nrmse"])]
        best = min(ok, key=lambda e: e["nrmse"])
        k_opt = {"gamma": best["gamma"], "mpr": best["mpr"]}
        s_opt = best["e_scale"]
    # candidates actually run: surrogate optimum, best evaluation with its E, the default
    best_eval = min(ok, key=lambda e: e["nrmse"])
    if not np.isfinite(s_opt):
        k_opt, s_opt = {"gamma": best_eval["gamma"], "mpr": best_eval["mpr"]}, best_eval["e_scale"]
    cands = [("optimum", k_opt["gamma"], k_opt["mpr"], s_opt),
             ("best_evaluation", best_eval["gamma"], best_eval["mpr"], best_eval["e_scale"])]
    futs = [ev.submit(dp("amc", gamma=g, mpr=m, e_scale=s), list(phi)) for _, g, m, s in cands]
    tried = []
    for (name, g, m, s), f in zip(cands, futs):
        r = f.result()
        tried.append({"candidate": name, "gamma": g, "mpr": m, "e_scale": s,
                      "nrmse": _nrmse(r["stress"], sref)[0], "stress": r["stress"],
                      "stress_sem": r.get("stress_sem"),
                      "failure": r.get("failure"), "max_correction": r.get("max_correction")})
    tried.append({"candidate": "default", "gamma": spec.gamma0, "mpr": spec.mpr0, "e_scale": 1.0,
                  "nrmse": row["nrmse"]["amc"], "stress": base["amc"]["stress"],
                  "failure": base["amc"].get("failure"),
                  "max_correction": base["amc"].get("max_correction")})
    fin = [t for t in tried if np.isfinite(t["nrmse"])]
    win = min(fin, key=lambda t: t["nrmse"]) if fin else tried[-1]
    # the MPR switch acts only where a correction exceeds MPR r: if it never did, the data
    # bound MPR from below only (any value above max_correction gives the same curve)
    # (the run with MPR = max(fitted, default) is then bitwise the same run): store that value,
    # so the calibrated model keeps the default switch beyond the calibrated phi range
    mca = win.get("max_correction")
    row["mpr_active"] = bool(mca is None or mca > 0.9 * win["mpr"])  # sampled: 10 % margin
    row["max_correction"] = mca
    row["mpr_fitted"] = win["mpr"]
    mpr = win["mpr"] if row["mpr_active"] else max(win["mpr"], spec.mpr0)
    row.update(gamma=win["gamma"], mpr=mpr, e_scale=win["e_scale"], chosen=win["candidate"],
               candidates=[{k: v for k, v in t.items() if k not in ("stress", "stress_sem")}
                           for t in tried],
               evaluations=evals, n_evaluations=len(evals) + len(cands))
    row["curves"]["amc_calibrated"] = win["stress"]
    # noise floor: RMS standard error of the calibrated ensemble mean over the reference range
    sem = np.asarray(win.get("stress_sem") or [np.nan], float)
    rng_ref = float(np.nanmax(sref) - np.nanmin(sref))
    row["nrmse_floor"] = float(np.sqrt(np.nanmean(sem**2)) / rng_ref) \
        if np.any(np.isfinite(sem)) and rng_ref > 0 else None
    row["nrmse"]["amc_calibrated"] = win["nrmse"]
    row["n_points"]["amc_calibrated"] = _nrmse(win["stress"], sref)[1]
    row["failure"]["amc_calibrated"] = win["failure"]
    # sensitivity of the fitted E to the model: mc and hertz scaled as well (for the report)
    row["e_scale_hertz"] = optimal_scale(base["hertz"]["stress"], sref)
    return row


class _Budget(Exception):
    pass


def _bootstrap_optimum(spec, evals, replica_curves, sref, nu) -> dict:
    """Per-nu uncertainty of the response-surface optimum: the replicas of every grid point
    are resampled with replacement (paired: replica k of every grid point started from the
    same perturbed packing), the ensemble means, their optimal E scales and NRMSE, the
    surface and its optimum are recomputed; the standard deviations over ``spec.bootstrap``
    resamples are the standard errors of gamma, e_scale (and log MPR)."""
    ok = [k for k, e in enumerate(evals) if np.isfinite(e["nrmse"]) and replica_curves[k] is not None]
    if spec.bootstrap < 2 or len(ok) < 3:
        return {"gamma_se": None, "e_scale_se": None, "mpr_log_se": None, "bootstrap": 0}
    S = [np.asarray(replica_curves[k], float) for k in ok]
    m = S[0].shape[0]
    g = [evals[k]["gamma"] for k in ok]
    mpr = [evals[k]["mpr"] for k in ok]
    rng = np.random.default_rng([int(round(1000 * nu)), 7])
    out = []
    for _ in range(spec.bootstrap):
        idx = rng.integers(0, m, m)
        sc, y = [], []
        for Sk in S:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(Sk[idx], axis=0)
            s_, e_ = _best_scaled(mean, sref)
            sc.append(s_)
            y.append(e_ ** 2)
        y = np.asarray(y)
        if not np.all(np.isfinite(y)):
            continue
        gb, mb, sb, _ = _surface_optimum(g, mpr, y, sc, spec)
        out.append((gb, sb, math.log(mb)))
    if len(out) < 2:
        return {"gamma_se": None, "e_scale_se": None, "mpr_log_se": None, "bootstrap": len(out)}
    o = np.asarray(out)
    sd = o.std(axis=0, ddof=1)
    return {"gamma_se": float(sd[0]), "e_scale_se": float(sd[1]), "mpr_log_se": float(sd[2]),
            "bootstrap": len(out),
            "gamma_boot_range": [float(np.percentile(o[:, 0], 5)), float(np.percentile(o[:, 0], 95))]}


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                              capture_output=True, text=True, timeout=5).stdout.strip() or None
    except Exception:  # noqa: BLE001
        return None


def make_client(scheduler: str | None, n_workers: int = 2):
    """(client, cluster): ``None`` client for ``scheduler == "inline"``; an existing scheduler
    for an address; otherwise an embedded LocalCluster of single-threaded workers."""
    if scheduler == "inline":
        return None, None
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           env={"OMP_NUM_THREADS": "1"})
    return Client(cluster), cluster


def run_calibration(spec: CalibrationSpec, out: str | Path, scheduler: str | None = None,
                    n_workers: int = 2, progress: bool = True, plots: bool = True,
                    recompute_stale: bool = False) -> dict:
    """Run (or resume) a calibration; writes ``OUT/calibration.json`` (+ PNGs) and returns
    its content."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kernel = resolve_kernel(spec.kernel)
    spec = replace(spec, kernel=kernel)
    pk = load_packing(spec)
    nus = [float(v) for v in spec.poisson]
    ctx = {"heights": pk["heights"], "sha": pk["sha"], "phi": pk["phi"],
           "dt": {nu: _dem_dt(spec, pk["radii"], nu) for nu in nus}}
    n_grid = len(spec.gamma_grid) * len(spec.mpr_grid) if spec.optimizer == "surface" else spec.max_evals
    total = len(nus) * (1 + (3 + n_grid + 2) * spec.replicas)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="eval", desc="calibrate", dynamic_ncols=True)
    client, cluster = make_client(scheduler, n_workers)
    try:
        ev = Evaluator(out / "cache", pk, client, bar, recompute_stale)
        refs = {nu: ev.submit(_ref_params(spec, nu, pk["sha"], pk["heights"])) for nu in nus}
        phi = pk["phi"].tolist()  # the reference phi grid (same definition), known up front
        base_futs = {}
        for nu in nus:
            dp = lambda model, **kw: _dem_params(spec, nu, pk["sha"], pk["heights"],  # noqa: E731
                                                 ctx["dt"][nu], model, **kw)
            base_futs[nu] = {"hertz": ev.submit(dp("hertz"), phi),
                             "mc": ev.submit(dp("mc", gamma=spec.gamma0), phi),
                             "amc": ev.submit(dp("amc", gamma=spec.gamma0, mpr=spec.mpr0), phi)}
        with ThreadPoolExecutor(max_workers=len(nus)) as pool:
            rows = list(pool.map(lambda nu: _calibrate_nu(spec, nu, ev, ctx, refs[nu],
                                                          base_futs[nu]), nus))
        ref_res = {nu: refs[nu].result() for nu in nus}
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    fits = {}
    if len(nus) >= 2:
        # with replicas the lines go through the response-surface optima (the estimator the
        # bootstrap errors belong to); the per-nu winner of the verification runs (lowest
        # NRMSE among optimum / best grid point / default) can jump between nearly equal
        # candidates by noise and is what the table's calibrated curve shows
        ens = spec.replicas > 1 and all(r.get("gamma_opt") is not None for r in rows)
        gk, ek = ("gamma_opt", "e_scale_opt") if ens else ("gamma", "e_scale")
        fits = {"gamma_fit": linear_fit(nus, [r[gk] for r in rows],
                                        [r.get("gamma_se") for r in rows] if ens else None),
                "E_fit": linear_fit(nus, [r[ek] for r in rows],
                                    [r.get("e_scale_se") for r in rows] if ens else None),
                "fit_of": "parameters_opt" if ens else "parameters",
                "mpr_fit": linear_fit(nus, [r["mpr"] for r in rows])}
    wall = time.perf_counter() - t0
    ref_wall = sum(r.get("wall_time_s", 0.0) for r in ref_res.values())
    result = {
        "schema": SCHEMA,
        "description": "MC-DEM (advanced, MPR switch) parameters fitted per Poisson ratio to the "
                       "nonlocal quasi-static reference; E_fit is E_eff/E (e_scale) vs nu.",
        "provenance": {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "git_commit": _git_commit(),
                       "command": " ".join(sys.argv), "packing": spec.packing,
                       "packing_sha": pk["sha"], "n_particles": int(pk["radii"].size),
                       "wall_time_s": wall, "evaluations_computed": ev.computed,
                       "evaluations_cached": ev.cached, "evaluations_stale": ev.stale,
                       "code": {k: code_hash(k) for k in ("dem", _code_kind({"kind": "reference",
                                                                               "kernel": kernel}))},
                       "reference_cpu_s": ref_wall,
                       "dt": {str(k): v for k, v in ctx["dt"].items()},
                       "scheduler": scheduler or f"LocalCluster({n_workers}x1)"},
        "spec": asdict(spec),
        "mode": spec.mode,
        "kernel": kernel,
        "per_nu": rows,
        **fits,
        "nrmse": dict(rows[int(np.argmax(nus))]["nrmse"]),
        "nrmse_nu": max(nus),
    }
    (out / "calibration.json").write_text(json.dumps(_clean(result), indent=1, default=_jsonable))
    if plots:
        make_plots(result, out)
    return _clean(result)


def _clean(x):
    """NaN/inf -> None (valid JSON), numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


# ----------------------------------------------------------------------------- stored fit

def load_calibration(path: str | Path | None = None) -> dict:
    p = Path(path) if path is not None else DATA_PATH
    if not p.is_file():
        raise InputError(f"no stored calibration at {p} (run: mcdem calibrate --store)")
    d = json.loads(p.read_text())
    if d.get("schema") != SCHEMA:
        raise InputError(f"{p}: unknown calibration schema {d.get('schema')!r}")
    return d


def calibrated_parameters(poisson_ratio: float, path: str | Path | None = None) -> dict:
    """``{"gamma", "mpr", "e_scale", "mode", "extrapolated"}`` from the linear fits."""
    nu = float(poisson_ratio)
    if not (0.0 <= nu <= 0.5):
        raise InputError(f"calibrated: poisson_ratio must lie in [0, 0.5], got {poisson_ratio}")
    d = load_calibration(path)
    nus = [r["poisson"] for r in d["per_nu"]]
    if "gamma_fit" not in d:
        raise InputError("the stored calibration has a single nu and no fit")
    line = lambda f: f["slope"] * nu + f["intercept"]  # noqa: E731
    lo, hi = d["spec"]["mpr_bounds"]
    extrap = not (min(nus) - 1e-12 <= nu <= max(nus) + 1e-12)
    if extrap:
        warnings.warn(f"calibrated: nu = {nu} is outside the calibrated range "
                      f"[{min(nus)}, {max(nus)}] (linear extrapolation)", stacklevel=3)
    return {"gamma": line(d["gamma_fit"]), "e_scale": line(d["E_fit"]),
            "mpr": float(np.clip(line(d["mpr_fit"]), lo, hi)), "mode": d["mode"],
            "extrapolated": extrap}


def calibrated_multicontact(poisson_ratio: float, mode: str = "explicit",
                            path: str | Path | None = None):
    """``(MultiContact, e_scale)``: the advanced model with gamma(nu) and MPR(nu) of the stored
    fit, and the factor by which the particle E must be multiplied (E_fit(nu)/E)."""
    from .contact import MCMode, MultiContact

    p = calibrated_parameters(poisson_ratio, path)
    if MCMode(getattr(mode, "value", mode)).value != p["mode"]:
        warnings.warn(f"calibrated: the stored fit was made in {p['mode']} mode, used in "
                      f"{mode} mode", stacklevel=2)
    return MultiContact(gamma=p["gamma"], mode=mode, mpr=p["mpr"]), p["e_scale"]


# ----------------------------------------------------------------------------- output

def table_rows(result: dict) -> list[dict]:
    return [{"poisson": r["poisson"], **{f"nrmse_{k}": r["nrmse"].get(k)
                                         for k in ("hertz", "mc", "amc", "amc_calibrated")},
             "gamma": r["gamma"], "e_scale": r["e_scale"], "mpr": r["mpr"],
             "gamma_se": r.get("gamma_se"), "e_scale_se": r.get("e_scale_se"),
             "gamma_opt": r.get("gamma_opt"), "e_scale_opt": r.get("e_scale_opt"),
             "chosen": r.get("chosen"),
             "nrmse_floor": r.get("nrmse_floor"),
             "n_evaluations": r["n_evaluations"], "points": r["n_points"].get("mc")}
            for r in result["per_nu"]]


def format_table(result: dict) -> str:
    f = lambda v, w=8, p=4: f"{v:{w}.{p}f}" if v is not None else f"{'-':>{w}}"  # noqa: E731
    lines = [f"{'nu':>5} {'Hertz':>8} {'MC':>8} {'AMC':>8} {'AMC cal':>8} {'floor':>7} {'gamma':>7} {'+-':>6} "
             f"{'E/E0':>7} {'+-':>6} {'MPR':>7} {'evals':>5}  (NRMSE; MC over its points; gamma, E/E0: "
             f"surface optimum +- bootstrap s.e.; AMC cal: best verified run)"]
    for t, r in zip(table_rows(result), result["per_nu"]):
        lines.append(f"{t['poisson']:5.3f} {f(t['nrmse_hertz'])} {f(t['nrmse_mc'])} "
                     f"{f(t['nrmse_amc'])} {f(t['nrmse_amc_calibrated'])} {f(t['nrmse_floor'], 7)} "
                     f"{f(t['gamma_opt'] if t['gamma_opt'] is not None else t['gamma'], 7, 3)} "
                     f"{f(t['gamma_se'], 6, 3)} "
                     f"{f(t['e_scale_opt'] if t['e_scale_opt'] is not None else t['e_scale'], 7, 3)} "
                     f"{f(t['e_scale_se'], 6, 3)} "
                     f"{f(t['mpr'], 7, 3)} {t['n_evaluations']:5d}  "
                     f"{t['points']}/{len(r['phi'])}" + (" MC stopped" if r["failure"].get("mc") else ""))
    for name in ("gamma_fit", "E_fit", "mpr_fit"):
        if name in result:
            q = result[name]
            lines.append(f"{name:9s}: {q['slope']:.4g} (+-{_fmt(q['slope_se'])}) nu + "
                         f"{q['intercept']:.4g} (+-{_fmt(q['intercept_se'])}),  R^2 = {_fmt(q['r2'])}")
    return "\n".join(lines)


def _fmt(v):
    return "nan" if v is None else f"{v:.3g}"


def make_plots(result: dict, out: Path) -> list[Path]:
    from ._plot import pyplot, save_figure

    plt = pyplot()

    rows = result["per_nu"]
    nus = np.array([r["poisson"] for r in rows])
    names = [("hertz", "Hertz"), ("mc", "standard MC"), ("amc", "advanced MC"),
             ("amc_calibrated", "advanced MC, calibrated")]
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, lab in names:
        ax.plot(nus, [r["nrmse"].get(k) if r["nrmse"].get(k) is not None else np.nan for r in rows],
                "o-", label=lab)
    ax.plot(nus, [r.get("nrmse_floor") if r.get("nrmse_floor") is not None else np.nan
                  for r in rows], "k:", label="s.e. of the ensemble mean (noise floor)")
    ax.set_xlabel(r"Poisson ratio $\nu$")
    ax.set_ylabel("NRMSE vs nonlocal reference")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"reference kernel: {result['kernel']}")
    paths.append(save_figure(fig, out / "nrmse.png"))
    show = [r for r in rows if any(abs(r["poisson"] - v) < 1e-9 for v in (0.3, 0.5))] or [rows[0], rows[-1]]
    fig, axs = plt.subplots(1, len(show), figsize=(5.2 * len(show), 4), squeeze=False)
    for ax, r in zip(axs[0], show):
        phi = np.array(r["phi"])
        ax.plot(phi, np.array(r["reference"], float), "k-", lw=2.2, label="nonlocal reference")
        for k, lab in names:
            ax.plot(phi, np.array(r["curves"][k], float), "o--" if k == "amc_calibrated" else ".-",
                    ms=4, label=f"{lab} ({_fmt(r['nrmse'][k])})")
        ax.set_title(rf"$\nu$ = {r['poisson']}")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(r"piston stress $\sigma_{zz}$ [Pa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(save_figure(fig, out / "stress_phi.png"))
    if "gamma_fit" in result:
        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        xx = np.linspace(nus.min(), nus.max(), 50)
        for ax, key, fit, lab in ((axs[0], "gamma", "gamma_fit", r"$\gamma$"),
                                  (axs[1], "e_scale", "E_fit", r"$E_{fit}/E$")):
            q = result[fit]
            err = [r.get(f"{key}_se") for r in rows]
            err = np.array([np.nan if e is None else e for e in err], float)
            opt = result.get("fit_of") == "parameters_opt"
            ax.errorbar(nus, [r[f"{key}_opt" if opt else key] for r in rows],
                        yerr=np.where(np.isfinite(err), err, 0.0), fmt="o", capsize=3,
                        label="surface optimum per $\\nu$ (bootstrap s.e.)" if opt
                        else "fitted per $\\nu$")
            if opt:
                ax.plot(nus, [r[key] for r in rows], "x", color="0.4",
                        label="best verified run (table's calibrated curve)")
            ax.plot(xx, q["slope"] * xx + q["intercept"], "-",
                    label=f"{q['slope']:.3g}$\\nu$ + {q['intercept']:.3g}, $R^2$ = {_fmt(q['r2'])}")
            ax.set_xlabel(r"$\nu$")
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        paths.append(save_figure(fig, out / "gamma_E_fit.png"))
    return paths


# ----------------------------------------------------------------------------- CLI

def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="fit gamma(nu), E(nu) of MC-DEM to the nonlocal reference",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--poisson", default=None, help="comma-separated nu values (default 0.3,...,0.5)")
    p.add_argument("--quick", action="store_true",
                   help="reduced calibration: nu 0.3, 0.5; 5 load steps to phi 0.68; 2x faster piston; 4 replicas")
    p.add_argument("--kernel", choices=("sphere", "halfspace"), default="sphere",
                   help="reference kernel (sphere falls back to halfspace when unavailable)")
    p.add_argument("--packing", default=None, help="hydrogel514 (default) or fcc:NX,NY,NZ")
    p.add_argument("--packing-path", default=None, help="LAMMPS data file of the hydrogel514 packing")
    p.add_argument("--phi-end", type=float, default=None, help="last phi of the grid")
    p.add_argument("--n-phi", type=int, default=None, help="reference load steps (phi grid points)")
    p.add_argument("--speed", type=float, default=None, help="DEM piston speed [m/s]")
    p.add_argument("--steps-per-period", type=float, default=None,
                   help="DEM dt: steps per period of a contact at 15%% overlap (default 50)")
    p.add_argument("--mode", choices=("explicit", "implicit"), default="explicit")
    p.add_argument("--replicas", type=int, default=None,
                   help="DEM runs per evaluation, averaged (default 8, --quick 4; 1 = single run)")
    p.add_argument("--hold-steps", type=int, default=None,
                   help="quasi-static DEM: sample at the reference heights after a hold of N steps")
    p.add_argument("--bootstrap", type=int, default=None,
                   help="replica resamples for the per-nu uncertainty (default 200)")
    p.add_argument("--optimizer", choices=("surface", "scipy"), default=None)
    p.add_argument("--gamma-grid", default=None, help="comma-separated gamma values (surface)")
    p.add_argument("--mpr-grid", default=None, help="comma-separated MPR values (surface)")
    p.add_argument("--scheduler", default=None,
                   help="dask scheduler address; 'inline' runs in this process (default: LocalCluster)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (1 thread each)")
    p.add_argument("--out", type=Path, default=Path("out/calibrate"), help="output + cache folder")
    p.add_argument("--store", action="store_true",
                   help=f"also write the fit to the package ({DATA_PATH.name}, used by MultiContact.calibrated)")
    p.add_argument("--recompute-stale", action="store_true",
                   help="recompute cached evaluations made by another engine/solver version")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the table")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=run)


def _floats(s):
    return tuple(float(v) for v in s.split(",") if v.strip())


def spec_from_args(args) -> CalibrationSpec:
    kw = {"kernel": args.kernel, "mode": args.mode}
    for name in ("poisson", "gamma_grid", "mpr_grid"):
        if getattr(args, name):
            kw[name] = _floats(getattr(args, name))
    for name in ("packing", "packing_path", "phi_end", "n_phi", "speed", "steps_per_period",
                 "optimizer", "replicas", "hold_steps", "bootstrap"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    return CalibrationSpec.quick(**kw) if args.quick else CalibrationSpec(**kw)


def summary(result: dict) -> dict:
    keys = ("hertz", "mc", "amc", "amc_calibrated")
    out = {"nrmse": {k: result["nrmse"].get(k) for k in keys}, "nrmse_nu": result["nrmse_nu"],
           "kernel": result["kernel"], "mode": result["mode"],
           "table": table_rows(result),
           "wall_time_s": result["provenance"]["wall_time_s"],
           "evaluations_computed": result["provenance"]["evaluations_computed"],
           "evaluations_cached": result["provenance"]["evaluations_cached"],
           "evaluations_stale": result["provenance"].get("evaluations_stale", 0)}
    for name in ("gamma_fit", "E_fit", "mpr_fit"):
        if name in result:
            out[name] = result[name]
    return out


def run(args) -> int:
    spec = spec_from_args(args)
    with warnings.catch_warnings():
        if args.json:
            warnings.simplefilter("ignore")
        result = run_calibration(spec, args.out, scheduler=args.scheduler, n_workers=args.workers,
                                 progress=not (args.no_progress or args.json), plots=not args.no_plots,
                                 recompute_stale=args.recompute_stale)
    if args.store:
        DATA_PATH.parent.mkdir(parents=True, exist_ok=True)
        DATA_PATH.write_text((Path(args.out) / "calibration.json").read_text())
    if args.json:
        print(json.dumps(summary(result), indent=1))
    else:
        print(format_table(result))
        print(f"\nkernel {result['kernel']}, mode {result['mode']}; "
              f"{result['provenance']['evaluations_computed']} evaluations computed, "
              f"{result['provenance']['evaluations_cached']} from the cache; "
              f"wall {result['provenance']['wall_time_s']:.0f} s\nwrote {args.out}/calibration.json, "
              f"nrmse.png, stress_phi.png, gamma_E_fit.png" + (f"; stored {DATA_PATH}" if args.store else ""))
    return 0
