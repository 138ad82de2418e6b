"""Parameters of one shear run, its contact model and material in reduced units, and its
time-step rule (units, conventions and the rule: :mod:`mcdem.scenes.shear`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

from ...engine import ContactModel, Material, calibrated_parameters, effective_modulus
from ...engine.calibration import CLOSURES
from ...engine.presets import preset_model
from ...engine.timestep import contact_half_period
from ...errors import InputError

__all__ = [
    "ShearParams",
    "MODELS",
    "PREPARATIONS",
    "PHI_J",
    "stiffness_scale",
    "material_for",
    "make_model",
    "expected_overlap",
    "shear_timestep",
    "reduced_groups",
]

#: the contact models of the campaign
MODELS = ("hertz", "mc", "amc", "amc_cal", "hooke", "mc_patch", "mc_patch_cal")  # presets
#: the calibrated models: name -> (the closure of their stored calibration, the preset that
#: runs them with the stored values held in the params)
CALIBRATED = {c.preset: (name, c.base) for name, c in CLOSURES.items()}
#: preparation protocols of the packing (:mod:`mcdem.scenes.shear.preparation`)
PREPARATIONS = ("grow", "compress")
#: jamming fraction used only by the time-step rule
PHI_J = 0.64


@dataclass(frozen=True)
class ShearParams:
    """Parameters of one shear run (reduced units: d = 1, rho = 1, k = 1).

    Attributes:
        phi: solid fraction [-].
        shear_rate_star: gamma_dot* = gamma_dot sqrt(rho d^3 / k) [-].
        model: ``"hertz"`` (pairwise Hertz–Mindlin), ``"mc"`` (Hertz + standard
            multi-contact, gamma = 1), ``"amc"`` (advanced MC, gamma = 1, MPR = 0.1),
            ``"amc_cal"`` (advanced MC with the stored calibration: gamma, MPR and the
            particle modulus scale E_fit/E of :func:`mcdem.calibrated_parameters` at
            ``poisson``, filled in by :meth:`calibrated` and part of the key), ``"hooke"``
            (linear spring, k = 1), ``"mc_patch"`` (multi-contact with the patch-averaged
            finite-sphere kernel, gamma = 1, no switch; docs/dense.rst) or
            ``"mc_patch_cal"`` (the patch closure with its stored calibration, what
            :func:`mcdem.calibrated` returns: gamma and e_scale filled in by
            :meth:`calibrated`).
        gamma, mpr: multi-contact prefactor and MPR switch overriding the model's defaults
            (``None``: gamma 1, MPR 0.1 for ``amc``).
        e_scale: particle Young's modulus over the nominal one (E_fit/E of a calibrated
            model) [-]; the stiffness scale k = E d of the reduced units stays the nominal.
        preparation: how the packing is made: ``"grow"`` (radius growth, frictionless; the
            default) or ``"compress"`` (affine compression with the run's friction; the
            second protocol that measures the preparation spread at dense phi).
        friction: Coulomb mu [-]. poisson: nu [-]. restitution: e [-].
        n: number of spheres. std_diameter: polydispersity (std of d / d) [-].
        seed: packing seed.
        pre_strain, window_strain, max_transient_strain, sample_strain: strains [-] of
            the protocol phases (module docstring).
        conservative: the patch models (``mc_patch``, ``mc_patch_cal``) with the closure
            derived from an energy (:class:`~mcdem.engine.contact.MultiContact`
            ``conservative``; the calibrated one keeps its stored gamma and E scale).
        mc_mode: ``"explicit"`` (default) or ``"implicit"``: the multi-contact models'
            mode (the conservative closure is exactly conservative in the implicit one).
        mc_onset: ``"geometric"`` (default) or ``"deformed"``: where a multi-contact
            contact starts (:class:`~mcdem.engine.contact.MultiContact` ``onset``).
        max_sample_strain: the longest sampling phase [-] (0, the default: exactly
            ``sample_strain``). When larger than ``sample_strain``, a sample whose two halves
            disagree (:func:`~mcdem.scenes.shear.run.steady_state_reached` on them, the
            transient's criterion) is not accepted: the run goes on, the sampled interval
            moves on by ``window_strain`` and keeps its length ``sample_strain`` (what was
            sampled before it becomes transient), until the halves agree or the strain
            sampled since sampling began reaches ``max_sample_strain``, where the run stops
            flagged ``steady = False`` (module docstring, step 5).
        samples_per_strain: recorded samples per unit strain.
        steady_rtol: relative agreement the two last windows also need [-].
        dt_fraction: dt = t_c / dt_fraction, t_c the contact's HALF period: the default 50
            is 100 steps per oscillation period, twice as fine as the compression rule
            (:func:`~mcdem.engine.timestep.hertz_dt`: 50 steps per full period).
        energy: keep the energy ledger over the sampling phase
            (:attr:`mcdem.Simulation.energy_tracking`; one extra pass per step) and put its
            balance in the summary (``energy``: shear work, dissipation, the multi-contact
            closure's own work, each per unit strain and volume in k/d, and their ratios).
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
    gamma: float | None = None
    mpr: float | None = None
    e_scale: float = 1.0
    preparation: str = "grow"
    energy: bool = False
    max_sample_strain: float = 0.0
    conservative: bool = False
    mc_mode: str = "explicit"
    mc_onset: str = "geometric"

    #: fields added after the first campaigns, left out of the key at their defaults so that
    #: runs made before keep their keys (and are not recomputed)
    _LATE = {
        "gamma": None,
        "mpr": None,
        "e_scale": 1.0,
        "preparation": "grow",
        "energy": False,
        "max_sample_strain": 0.0,
        "conservative": False,
        "mc_mode": "explicit",
        "mc_onset": "geometric",
    }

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
        if not (math.isfinite(self.max_sample_strain) and self.max_sample_strain >= 0):
            raise InputError(
                f"ShearParams.max_sample_strain must be finite and >= 0, got "
                f"{self.max_sample_strain}"
            )
        if 0 < self.max_sample_strain < self.sample_strain:
            raise InputError(
                f"ShearParams.max_sample_strain ({self.max_sample_strain}) must be 0 (no "
                f"extension) or >= sample_strain ({self.sample_strain})"
            )
        if self.max_sample_strain > self.sample_strain and self.window_strain <= 0:
            raise InputError(
                "ShearParams.max_sample_strain > sample_strain moves the sample on by "
                "window_strain, which must then be > 0"
            )
        if self.sample_strain <= 0 or self.samples_per_strain < 1:
            raise InputError("ShearParams: sample_strain and samples_per_strain must be > 0")
        if not (0 <= self.poisson <= 0.5):
            raise InputError(f"ShearParams.poisson must be in [0, 0.5], got {self.poisson}")
        if self.preparation not in PREPARATIONS:
            raise InputError(
                f"ShearParams.preparation must be one of {PREPARATIONS}, got {self.preparation!r}"
            )
        if not (math.isfinite(self.e_scale) and self.e_scale > 0):
            raise InputError(f"ShearParams.e_scale must be finite and > 0, got {self.e_scale}")
        for name in ("gamma", "mpr"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"ShearParams.{name} must be finite and > 0 (or None), got {v}")
        if self.conservative and self.model not in ("mc_patch", "mc_patch_cal"):
            raise InputError(
                f"ShearParams.conservative needs a patch model (mc_patch, mc_patch_cal), got "
                f"{self.model!r}"
            )
        if self.mc_mode not in ("explicit", "implicit"):
            raise InputError(
                f"ShearParams.mc_mode must be 'explicit' or 'implicit', got {self.mc_mode!r}"
            )
        if self.mc_onset not in ("geometric", "deformed"):
            raise InputError(
                f"ShearParams.mc_onset must be 'geometric' or 'deformed', got {self.mc_onset!r}"
            )
        if (self.mc_mode != "explicit" or self.mc_onset != "geometric") and self.model in (
            "hertz",
            "hooke",
        ):
            raise InputError(
                f"ShearParams.mc_mode and mc_onset apply to multi-contact models, not "
                f"{self.model!r}"
            )
        if self.model == "amc_cal" and (self.gamma is None or self.mpr is None):
            raise InputError(
                "ShearParams(model='amc_cal') needs gamma, mpr and e_scale: use "
                "ShearParams.calibrated(...) or give them"
            )
        if self.model == "mc_patch_cal" and self.gamma is None:
            raise InputError(
                "ShearParams(model='mc_patch_cal') needs gamma and e_scale: use "
                "ShearParams.calibrated(model='mc_patch_cal', ...) or give them"
            )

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
        d = {
            k: v for k, v in self.to_dict().items() if not (k in self._LATE and v == self._LATE[k])
        }
        s = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(s.encode()).hexdigest()[:16]

    @classmethod
    def calibrated(cls, **kw) -> ShearParams:
        """A calibrated model (``kw["model"]``: ``"amc_cal"``, the default, or
        ``"mc_patch_cal"``) with gamma, e_scale (and MPR for ``amc_cal``) from its stored
        calibration at ``poisson`` (explicit values in ``kw`` win)."""
        model = kw.pop("model", "amc_cal")
        if model not in CALIBRATED:
            raise InputError(
                f"ShearParams.calibrated: model must be one of {sorted(CALIBRATED)}, got {model!r}"
            )
        p = calibrated_parameters(kw.get("poisson", 0.3), closure=CALIBRATED[model][0])
        base = {"gamma": p["gamma"], "e_scale": p["e_scale"]}
        if p["mpr"] is not None:
            base["mpr"] = p["mpr"]
        base.update(kw)
        base["model"] = model
        return cls.from_dict(base)

    @classmethod
    def resolve(cls, **kw) -> ShearParams:
        """The parameters ``kw``, a calibrated model's (``CALIBRATED``) with its stored
        values filled in as :meth:`calibrated` does, any other model's as given;
        :class:`~mcdem.InputError` naming unknown parameters."""
        return cls.calibrated(**kw) if kw.get("model") in CALIBRATED else cls.from_dict(kw)


def stiffness_scale(model: str) -> float:
    """k of the reduced units (1 by construction; Hertz: k = E d, Hooke: the spring)."""
    return 1.0


def material_for(params: ShearParams) -> Material:
    """The particle material in reduced units: E = e_scale k / d (k / d = 1), rho = 1."""
    return Material(youngs_modulus=1.0 * params.e_scale, poisson_ratio=params.poisson, density=1.0)


def make_model(params: ShearParams) -> ContactModel:
    """hertz / mc / amc / amc_cal / hooke / mc_patch / mc_patch_cal as documented on
    :class:`ShearParams` (the presets of :mod:`mcdem.engine.presets`, Hooke with k = 1 in
    reduced units). For the calibrated models the params already hold the calibration's gamma
    (and MPR; e_scale, which :func:`material_for` applies): :meth:`ShearParams.calibrated`
    resolved them, so a stored run keeps its values whatever the calibration file says
    later."""
    name = CALIBRATED[params.model][1] if params.model in CALIBRATED else params.model
    options = {"conservative": True} if params.conservative else {}
    if params.mc_onset != "geometric":
        options["onset"] = params.mc_onset
    model, _ = preset_model(
        name,
        restitution=params.restitution,
        friction=params.friction,
        hooke_stiffness=1.0,
        gamma=params.gamma,
        mpr=params.mpr,
        mode=params.mc_mode,
        **options,
    )
    return model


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
    return contact_half_period(m_eff, s_n) / params.dt_fraction


def reduced_groups(p: float, shear_rate: float, d: float, rho: float, k: float) -> dict:
    """p*, gamma_dot* and the inertial number I from dimensional values."""
    return {
        "p_star": p * d / k,
        "shear_rate_star": shear_rate * math.sqrt(rho * d**3 / k),
        "inertial_number": shear_rate * d / math.sqrt(p / rho) if p > 0 else math.inf,
    }
