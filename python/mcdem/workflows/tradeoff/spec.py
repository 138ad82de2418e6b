"""The atlas spec: the sizes (``full``, ``quick``, ``test``), the scenes' set-ups and the
default setting every knob is varied around."""

from __future__ import annotations

from dataclasses import dataclass, field

from ...engine import Material
from ...engine.calibration import calibrated_parameters
from ...engine.presets import DEFAULT_ACTION
from ...engine.timestep import contact_time, hertz_dt
from ...errors import InputError
from ...scenes import hydrogel514
from ..calibration import CalibrationSpec

__all__ = ["TradeoffSpec", "SIZES", "COMPRESS_DEFAULTS", "default_dt_over_tc"]

#: the sizes of an atlas run (:meth:`TradeoffSpec.of_size`)
SIZES = ("full", "quick", "test")

#: the settings ``mcdem compress`` uses (its option defaults;
#: tests/workflows/tradeoff/test_tradeoff.py checks they still agree with the command line): the
#: default setting of the atlas
COMPRESS_DEFAULTS = {
    "restitution": 0.5,
    "speed": 0.002,
    "steps_per_period": 50.0,
    "mode": "explicit",
    "contact_points": "lens",
    "kernel_refresh": 1,
    "action": DEFAULT_ACTION,
    "tolerance": 1e-10,
}


def default_dt_over_tc() -> float:
    """dt/t_c of the compression rule (:func:`~mcdem.engine.timestep.hertz_dt`, 50 steps per
    period at 15 % overlap) in the atlas's unit t_c (:func:`~mcdem.engine.timestep.contact_time`):
    0.0242 for any material and radius."""
    m = Material(1.0, 0.5, 1.0)
    return hertz_dt(1.0, 1.0, m) / contact_time(1.0, m)


@dataclass(frozen=True)
class TradeoffSpec:
    """Everything an atlas run depends on (units SI).

    Compression scene: ``packing`` (a name of :func:`mcdem.workflows.calibration.load_packing`:
    ``hydrogel514``, or ``fcc:NX,NY,NZ`` in the test size), compressed from its initial phi to
    ``phi_end`` in ``n_phi`` reference load steps (fcc blocks: by ``fcc_strain`` of the height),
    each DEM setting the mean of ``replicas`` runs (positions jittered by 1e-6 mean radii, as in
    the calibration); ``repeats``: runs of the default setting (identical, for the cost noise).
    Single sphere: one hydrogel sphere (mean radius of the packing statistics) between two
    platens, compressed to ``sphere_x`` = delta/R per platen; its CPU time is the median of
    ``timing_repeats`` identical runs (a run takes milliseconds). FEM: levels against
    ``fem_finest``. Stability map: ``stability_n`` spheres (diameter 1, E = 1, rho = 1) in a
    periodic box, for every ``stability_models`` x ``stability_poisson`` x ``stability_dt``.
    ``values``: the knob values per knob name (:mod:`.knobs`; ``None``: the size's own);
    ``knobs``: restrict the atlas to these knobs (``None``: all).
    """

    size: str = "full"
    packing: str = "hydrogel514"
    packing_path: str | None = None
    poisson: float = hydrogel514.POISSON_RATIO
    youngs_modulus: float = hydrogel514.YOUNGS_MODULUS
    density: float = hydrogel514.DENSITY
    phi_end: float = 0.70
    n_phi: int = 10
    fcc_strain: float = 0.07
    replicas: int = 8
    repeats: int = 3
    settle_steps: int = 2000
    samples_per_step: int = 4
    sphere_radius: float = 0.5 * hydrogel514.MEAN_DIAMETER
    sphere_x: float = 0.1
    timing_repeats: int = 5
    fem_finest: int = 5
    stability_n: int = 500
    stability_seed: int = 3
    stability_poisson: tuple = (0.0, 0.25, 0.4, 0.49, 0.5)
    stability_dt: tuple = (0.02, 0.05, 0.1, 0.2, 0.3)
    stability_models: tuple = ("hertz", "mc_explicit", "mc_implicit", "amc_fallback", "amc_cap")
    stability_phi0: float = 0.6
    stability_phi1: float = 0.9
    values: dict = field(default_factory=dict)
    knobs: tuple | None = None

    def __post_init__(self):
        if self.size not in SIZES:
            raise InputError(f"size must be one of {', '.join(SIZES)}, got {self.size!r}")
        if self.replicas < 1 or self.repeats < 1 or self.timing_repeats < 1:
            raise InputError(
                f"replicas, repeats and timing_repeats must be >= 1, got "
                f"{self.replicas}, {self.repeats}, {self.timing_repeats}"
            )
        if self.n_phi < 3:
            raise InputError(f"n_phi must be >= 3, got {self.n_phi}")
        if not (0.0 < self.sphere_x < 0.5):
            raise InputError(f"sphere_x must lie in (0, 0.5), got {self.sphere_x}")
        if self.stability_n < 2:
            raise InputError(f"stability_n must be >= 2, got {self.stability_n}")
        for nu in (self.poisson, *self.stability_poisson):
            if not (0.0 <= nu <= 0.5):
                raise InputError(f"Poisson ratios must lie in [0, 0.5], got {nu}")
        if any(not (r > 0) for r in self.stability_dt):
            raise InputError(f"stability dt/t_c values must be > 0, got {self.stability_dt}")
        if not (0.05 <= self.stability_phi0 < self.stability_phi1 <= 0.95):
            raise InputError(
                f"stability phi range must satisfy 0.05 <= phi0 < phi1 <= 0.95, got "
                f"{self.stability_phi0}, {self.stability_phi1}"
            )
        object.__setattr__(
            self, "stability_poisson", tuple(float(v) for v in self.stability_poisson)
        )
        object.__setattr__(self, "stability_dt", tuple(float(v) for v in self.stability_dt))
        object.__setattr__(self, "stability_models", tuple(self.stability_models))
        if self.knobs is not None:
            object.__setattr__(self, "knobs", tuple(self.knobs))

    @classmethod
    def of_size(cls, size: str, **kw) -> TradeoffSpec:
        """The spec of one size; keywords override.

        * ``full`` — hydrogel514 to phi = 0.70 (10 load steps), 8 replicas per DEM setting,
          5-6 values per knob, FEM levels 0-4 against 5, stability map of 500 spheres over
          5 nu x 5 dt/t_c x 5 models (12 min wall on 2 idle cores: 697 s, 375 evaluations,
          2026-12-15);
        * ``quick`` — hydrogel514 to phi = 0.66 (5 load steps), 1 replica, 3-4 values per
          knob, FEM levels 1-3 against 4, stability map of 200 spheres over nu = 0, 0.4, 0.5 and
          dt/t_c = 0.02, 0.1, 0.3 (370 s wall on 2 idle cores, 81 evaluations, 2026-12-21;
          378 s of its CPU time are the three nonlocal reference curves);
        * ``test`` — the quick values on small scenes (a 32-sphere fcc block, 3 load steps; a
          50-sphere stability box): the default test suite's size, seconds to a minute.
        """
        if size not in SIZES:
            raise InputError(f"size must be one of {', '.join(SIZES)}, got {size!r}")
        small = dict(
            replicas=1,
            repeats=3,
            fem_finest=4,
            stability_poisson=(0.0, 0.4, 0.5),
            stability_dt=(0.02, 0.1, 0.3),
        )
        base = {
            "full": {},
            "quick": dict(phi_end=0.66, n_phi=5, stability_n=200, **small),
            "test": dict(
                packing="fcc:2,2,2",
                n_phi=3,
                settle_steps=1000,
                stability_n=50,
                timing_repeats=3,
                **small,
            ),
        }[size]
        base.update(kw)
        return cls(size=size, **base)

    # ---- the default setting -------------------------------------------------------------
    def material(self) -> Material:
        """The nominal particle material (E, nu, rho) of the DEM scenes."""
        return Material(self.youngs_modulus, self.poisson, self.density)

    def calibrated(self) -> dict:
        """The stored calibration at the scene's nu: ``{"gamma", "mpr", "e_scale", ...}``
        (:func:`mcdem.calibrated_parameters`; what ``mcdem compress --model amc_cal`` runs)."""
        return calibrated_parameters(self.poisson, closure="advanced")

    def calibration_spec(self) -> CalibrationSpec:
        """The compression scene as a calibration spec (one packing, one nu): its packing,
        load steps, reference and DEM protocol are those of :mod:`mcdem.workflows.calibration`."""
        return CalibrationSpec(
            poisson=(self.poisson,),
            youngs_modulus=self.youngs_modulus,
            density=self.density,
            packings=(self.packing,),
            packing_path=self.packing_path,
            fcc_strain=self.fcc_strain,
            phi_end=self.phi_end,
            n_phi=self.n_phi,
            kernel="sphere",
            contact_points=COMPRESS_DEFAULTS["contact_points"],
            speed=COMPRESS_DEFAULTS["speed"],
            steps_per_period=COMPRESS_DEFAULTS["steps_per_period"],
            samples_per_step=self.samples_per_step,
            replicas=self.replicas,
            settle_steps=self.settle_steps,
            restitution=COMPRESS_DEFAULTS["restitution"],
            mode=COMPRESS_DEFAULTS["mode"],
        )
