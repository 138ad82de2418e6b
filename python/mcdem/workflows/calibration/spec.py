"""The calibration spec (everything a calibration depends on), its reference kernel and its
packing (the hydrogel514 set-up or a jittered fcc block), and the DEM time step per nu."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ...engine import Material
from ...engine.timestep import hertz_dt
from ...errors import InputError
from ...reference import HalfSpaceKernel, SphereKernel, jittered_fcc_packing
from ...scenes import hydrogel514

__all__ = ["CalibrationSpec", "make_kernel", "load_packing", "dem_dt"]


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
    youngs_modulus: float = hydrogel514.YOUNGS_MODULUS
    density: float = hydrogel514.DENSITY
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


def make_kernel(name: str, nu: float):
    """The reference kernel ``name`` (``halfspace`` | ``sphere``) with gamma = 1: the elastic
    response itself (nu comes per call)."""
    if name == "halfspace":
        return HalfSpaceKernel(1.0)
    return SphereKernel(1.0)


def load_packing(spec: CalibrationSpec) -> dict:
    """``{"positions", "radii", "lengths_xy", "h0", "heights", "sha"}`` of the spec's packing
    (heights: the reference load steps, piston height above the bottom wall)."""
    if spec.packing == "hydrogel514":
        x, r, _ = hydrogel514.load(spec.packing_path)
        lxy, h0 = hydrogel514.BOX_XY, hydrogel514.PISTON_START
        vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
        phi0 = vol / (lxy[0] * lxy[1] * h0)
        if not (spec.phi_end > phi0):
            raise InputError(f"phi_end = {spec.phi_end} must exceed the initial phi {phi0:.4f}")
        phis = np.linspace(phi0, spec.phi_end, spec.n_phi)
        heights = vol / (lxy[0] * lxy[1] * phis)
        heights[0] = h0
    elif spec.packing.startswith("fcc:"):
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


def dem_dt(spec: CalibrationSpec, radii, nu: float) -> float:
    """One dt per (spec, nu), from the nominal E: every evaluation of a nu uses the same dt
    (E-scaled runs too), so the fit compares like with like."""
    mat = Material(spec.youngs_modulus, nu, spec.density)
    return hertz_dt(float(np.min(radii)), spec.density, mat, steps_per_period=spec.steps_per_period)
