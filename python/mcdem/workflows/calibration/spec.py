"""The calibration spec (everything a calibration depends on), its reference kernel and its
packing (the hydrogel514 set-up or a jittered fcc block), and the DEM time step per nu."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...engine import Material
from ...engine.timestep import hertz_dt
from ...errors import InputError
from ...reference import HalfSpaceKernel, SphereKernel, jittered_fcc_packing
from ...scenes import hydrogel514
from ...scenes.packing import box_packing, cached_arrays

__all__ = [
    "CalibrationSpec",
    "make_kernel",
    "load_packing",
    "dem_dt",
    "BOX_N",
    "BOX_MEAN_DIAMETER",
    "BOX_STD_DIAMETER",
    "BOX_PHI0",
]


@dataclass(frozen=True)
class CalibrationSpec:
    """Everything a calibration depends on (units SI).

    ``packings``: the ensemble the fit minimises the error over (mean NRMSE^2), each one of

    * ``"hydrogel514"`` — the measured packing (read from ``packing_path``, else the dataset
      fetched on first use, :func:`mcdem.scenes.hydrogel514.load`);
    * ``"box:SEED"`` — a packing of the same statistics generated in the same container:
      514 spheres, diameters ~ N(21.49 mm, 1.20 mm) truncated at 3 s.d., at the measured
      packing's initial phi = 0.5870 (:func:`mcdem.scenes.packing.box_packing`, seed SEED);
      ``"box:SEED:STD"`` gives the diameter s.d. in mm (a second size distribution);
    * ``"fcc:NX,NY,NZ"`` or ``"fcc:NX,NY,NZ:SEED"`` — a jittered fcc block of
      :func:`mcdem.reference.jittered_fcc_packing`, radius 1 cm, seed 1 (tests).

    With two or more packings the calibration also reports the error on packings the fit
    never saw (leave one packing out). ``phi_end``/``n_phi``: the reference load steps
    (evenly spaced in phi from each packing's initial phi); for ``fcc`` blocks ``phi_end`` is
    replaced by the height ratio ``fcc_strain``.
    """

    poisson: tuple = (0.3, 0.35, 0.4, 0.45, 0.49, 0.5)
    youngs_modulus: float = hydrogel514.YOUNGS_MODULUS
    density: float = hydrogel514.DENSITY
    packings: tuple = ("hydrogel514", "box:1", "box:2", "box:3", "box:4", "box:5")
    packing_path: str | None = None
    fcc_strain: float = 0.07
    phi_end: float = 0.70
    n_phi: int = 10
    kernel: str = "sphere"  # reference kernel: sphere | halfspace
    contact_points: str = "lens"
    speed: float = 0.004  # piston speed [m/s] (sensitivity: benchmarks/README_calibration.md)
    steps_per_period: float = 50.0  # dt = hertz_dt(r_min, rho, E, nu, 15 % overlap, this)
    samples_per_step: int = 4  # DEM samples per reference load step (hold_steps = 0)
    hold_steps: int = 0  # > 0: quasi-static DEM, sampled at the reference heights
    # after a hold of this many steps (piston at rest)
    replicas: int = 4  # DEM runs per evaluation and packing (mean, module doc)
    replica_jitter: float = 1e-6  # position perturbation of replicas 1.. [mean radii]
    bootstrap: int = 200  # resamples (packings, replicas) for the uncertainties
    settle_steps: int = 2000
    restitution: float = 0.3
    mode: str = "explicit"  # MC force lag of the calibrated models
    gamma0: float = 1.0  # standard / uncalibrated advanced MC
    mpr0: float = 0.1
    gamma_grid: tuple = (0.4, 0.7, 1.0, 1.3, 1.6)
    mpr_grid: tuple = (0.03, 0.1, 0.3)
    gamma_bounds: tuple = (0.3, 2.0)
    mpr_bounds: tuple = (0.01, 0.3)
    optimizer: str = "surface"  # surface | scipy
    max_evals: int = 40  # scipy: DEM evaluations per nu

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
            raise InputError(
                f"replicas must be >= 1 and bootstrap >= 0, got {self.replicas}, {self.bootstrap}"
            )
        if isinstance(self.packings, str) or not self.packings:
            raise InputError(f"packings must be a non-empty tuple of names, got {self.packings!r}")
        if len(set(self.packings)) != len(self.packings):
            raise InputError(f"packings: duplicate names in {self.packings}")
        for name in self.packings:
            check_packing_name(name)
        object.__setattr__(self, "packings", tuple(self.packings))
        if not (0.0 < self.replica_jitter < 1e-2):
            raise InputError(
                f"replica_jitter must be in (0, 1e-2) mean radii, got {self.replica_jitter}"
            )

    @classmethod
    def quick(cls, **kw) -> CalibrationSpec:
        """The reduced calibration: 2 nu values, 5 load steps to phi 0.68, a 2x faster piston
        (0.008 m/s), a 3x2 grid, 2 packings (hydrogel514 and one generated) x 2 replicas."""
        base = dict(
            poisson=(0.3, 0.5),
            n_phi=5,
            phi_end=0.68,
            speed=0.008,
            settle_steps=1000,
            gamma_grid=(0.7, 1.0, 1.3),
            mpr_grid=(0.03, 0.1),
            max_evals=15,
            replicas=2,
            packings=("hydrogel514", "box:1"),
        )
        base.update(kw)
        return cls(**base)

    @classmethod
    def paper(cls, **kw) -> CalibrationSpec:
        """The calibration of the paper's set-up: the measured hydrogel514 packing only, 8
        replicas per evaluation (the calibration stored before the packing ensemble)."""
        base = dict(packings=("hydrogel514",), replicas=8)
        base.update(kw)
        return cls(**base)


def make_kernel(name: str, nu: float):
    """The reference kernel ``name`` (``halfspace`` | ``sphere`` | ``none``) with gamma = 1:
    the elastic response itself (nu comes per call); ``none`` is plain Hertz (no nonlocal
    coupling, ``None``)."""
    if name == "none":
        return None
    if name == "halfspace":
        return HalfSpaceKernel(1.0)
    return SphereKernel(1.0)


#: the generated stand-ins of hydrogel514 (``box:SEED``): its measured statistics
#: (the dataset hydrogel514: 514 spheres, diameters 21.49 +- 1.20 mm) at its
#: initial solid fraction in its container
BOX_N = 514
BOX_MEAN_DIAMETER = 0.02149
BOX_STD_DIAMETER = 0.00120
BOX_PHI0 = 0.5870


def _box_args(name: str) -> tuple[int, float]:
    """``(seed, diameter s.d. [m])`` of a ``box:SEED[:STD_MM]`` name."""
    parts = name.split(":")
    try:
        seed = int(parts[1])
        std = float(parts[2]) * 1e-3 if len(parts) > 2 else BOX_STD_DIAMETER
        assert len(parts) <= 3 and std >= 0
    except (ValueError, IndexError, AssertionError):
        raise InputError(f"packing {name!r}: expected box:SEED or box:SEED:STD_MM") from None
    return seed, std


def _fcc_args(name: str) -> tuple[tuple[int, int, int], int]:
    """``(cells, seed)`` of an ``fcc:NX,NY,NZ[:SEED]`` name."""
    try:
        spec_cells, *seed = name[4:].split(":")
        cells = tuple(int(c) for c in spec_cells.split(","))
        seed = int(seed[0]) if seed else 1
        assert len(cells) == 3 and min(cells) > 0 and len(name[4:].split(":")) <= 2
    except (ValueError, AssertionError):
        raise InputError(f"packing {name!r}: expected fcc:NX,NY,NZ or fcc:NX,NY,NZ:SEED") from None
    return cells, seed


def check_packing_name(name: str) -> None:
    """Raise :class:`~mcdem.InputError` naming ``name`` unless it is a packing name of the
    spec (checked before anything is loaded or downloaded)."""
    if name == "hydrogel514":
        return
    if name.startswith("box:"):
        _box_args(name)
    elif name.startswith("fcc:"):
        _fcc_args(name)
    else:
        raise InputError(f"unknown packing {name!r} (hydrogel514, box:SEED or fcc:NX,NY,NZ)")


def _generated(name: str, cache_dir: Path | None):
    seed, std = _box_args(name)

    def make():
        pk = box_packing(BOX_N, BOX_PHI0, hydrogel514.BOX_XY, BOX_MEAN_DIAMETER, std, seed=seed)
        return {"positions": pk.positions, "radii": pk.radii, "height": np.asarray(pk.upper[2])}

    path = None if cache_dir is None else Path(cache_dir) / f"box_{seed}_{std * 1e3:g}mm.npz"
    z = cached_arrays(path, make)
    return z["positions"], z["radii"], hydrogel514.BOX_XY, float(z["height"])


def load_packing(spec: CalibrationSpec, name: str, cache_dir: Path | None = None) -> dict:
    """``{"name", "positions", "radii", "lengths_xy", "h0", "heights", "phi", "sha"}`` of one
    packing of the spec (heights: the reference load steps, piston height above the bottom
    wall; generated packings are cached as ``.npz`` in ``cache_dir``)."""
    if name == "hydrogel514" or name.startswith("box:"):
        if name == "hydrogel514":
            x, r, _ = hydrogel514.load(spec.packing_path)
            lxy, h0 = hydrogel514.BOX_XY, hydrogel514.PISTON_START
        else:
            x, r, lxy, h0 = _generated(name, cache_dir)
        vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
        phi0 = vol / (lxy[0] * lxy[1] * h0)
        if not (spec.phi_end > phi0):
            raise InputError(
                f"phi_end = {spec.phi_end} must exceed the initial phi {phi0:.4f} of packing {name}"
            )
        phis = np.linspace(phi0, spec.phi_end, spec.n_phi)
        heights = vol / (lxy[0] * lxy[1] * phis)
        heights[0] = h0
    elif name.startswith("fcc:"):
        cells, seed = _fcc_args(name)
        x, r, box = jittered_fcc_packing(cells, 0.01, seed=seed)
        lxy, h0 = (float(box.lengths[0]), float(box.lengths[1])), float(box.upper[2])
        heights = np.linspace(h0, (1.0 - spec.fcc_strain) * h0, spec.n_phi)
    else:
        raise InputError(f"unknown packing {name!r} (hydrogel514, box:SEED or fcc:NX,NY,NZ)")
    x, r = np.ascontiguousarray(x, float), np.ascontiguousarray(r, float)
    sha = hashlib.sha256(x.tobytes() + r.tobytes() + np.asarray(lxy, float).tobytes()).hexdigest()[
        :16
    ]
    heights = np.asarray(heights, float)
    phi = float(np.sum(4.0 / 3.0 * np.pi * r**3)) / (lxy[0] * lxy[1] * heights)
    return {
        "name": name,
        "positions": x,
        "radii": r,
        "lengths_xy": tuple(map(float, lxy)),
        "h0": float(h0),
        "heights": heights,
        "phi": phi,
        "sha": sha,
    }


def dem_dt(spec: CalibrationSpec, radii, nu: float) -> float:
    """One dt per (spec, packing, nu), from the nominal E and the packing's smallest radius:
    every evaluation of a packing and nu uses the same dt (E-scaled runs too), so the fit
    compares like with like."""
    mat = Material(spec.youngs_modulus, nu, spec.density)
    return hertz_dt(float(np.min(radii)), spec.density, mat, steps_per_period=spec.steps_per_period)
