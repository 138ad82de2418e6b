"""Contact models: a normal law, restitution damping, Coulomb friction and the optional
multi-contact correction.

The physics of each piece lives in the C++ headers (``cpp/include/mcdem/contact/*.hpp`` and
``multicontact.hpp``) next to its equations and references; these frozen dataclasses are the
typed, validated user interface, converted once into the engine's parameter structs.

Example:
    >>> import mcdem
    >>> model = mcdem.ContactModel(normal=mcdem.Hertz(), restitution=0.8, friction=0.3)
    >>> model.has_friction
    True
"""

from __future__ import annotations

import enum
import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import InputError
from .calibration import calibrated_parameters
from .materials import Material
from .timestep import contact_half_period, hertz_dt, rayleigh_time

__all__ = [
    "Hertz",
    "Hooke",
    "MCMode",
    "MprScope",
    "MprSide",
    "MprSign",
    "MprAction",
    "MCContactPoints",
    "MCKernel",
    "MCOnset",
    "MultiContact",
    "ContactModel",
    "NORMAL_LAWS",
    "calibrated_multicontact",
]


@dataclass(frozen=True)
class Hertz:
    """Hertz normal law F = (4/3) E* sqrt(R*) delta^(3/2) with Mindlin tangential stiffness
    k_t = 8 G* sqrt(R* delta). E*, G*, R* are mixed from the two bodies' materials."""

    name = "hertz"

    def _fill_core(self, p: _core.ContactModelParams) -> None:
        p.normal = _core.NormalLaw.hertz

    def to_dict(self) -> dict:
        return {"law": self.name}

    def stable_dt(self, radii, densities, material: Material) -> float:
        """Half the Rayleigh time of the smallest (lightest) particle [s]: the usual DEM
        criterion is 0.1–0.3 t_R; dt above t_R/2 cannot resolve the contact at all."""
        eff = Material(material.youngs_modulus, material.poisson_ratio, float(np.min(densities)))
        return 0.5 * rayleigh_time(radii, eff)

    def recommended_dt(self, radii, densities, material: Material) -> float:
        """50 steps per oscillation period of a contact of the smallest, lightest spheres at
        15 % overlap (:func:`mcdem.engine.timestep.hertz_dt`) [s]."""
        return hertz_dt(float(np.min(radii)), float(np.min(densities)), material)


@dataclass(frozen=True)
class Hooke:
    """Linear spring F = k delta.

    Attributes:
        stiffness: k [N/m], > 0.
        tangential_ratio: k_t / k [-] (2/7: equal normal and tangential periods).
    """

    stiffness: float
    tangential_ratio: float = 2.0 / 7.0
    name = "hooke"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stiffness) and self.stiffness > 0):
            raise InputError(f"Hooke.stiffness must be finite and > 0, got {self.stiffness}")
        if not (math.isfinite(self.tangential_ratio) and self.tangential_ratio >= 0):
            raise InputError(f"Hooke.tangential_ratio must be >= 0, got {self.tangential_ratio}")

    def _fill_core(self, p: _core.ContactModelParams) -> None:
        p.normal = _core.NormalLaw.hooke
        p.hooke_stiffness = self.stiffness
        p.tangential_ratio = self.tangential_ratio

    def to_dict(self) -> dict:
        return {
            "law": self.name,
            "stiffness": self.stiffness,
            "tangential_ratio": self.tangential_ratio,
        }

    def stable_dt(self, radii, densities, material: Material) -> float:
        """t_c / 5 with t_c = pi sqrt(m*/k) of the lightest particle pair [s] (Verlet is
        unstable at 0.64 t_c)."""
        return contact_half_period(self._lightest_pair_mass(radii, densities), self.stiffness) / 5.0

    def recommended_dt(self, radii, densities, material: Material) -> float:
        """50 steps per oscillation period (t_c / 25) of the lightest pair [s]."""
        return (
            contact_half_period(self._lightest_pair_mass(radii, densities), self.stiffness) / 25.0
        )

    @staticmethod
    def _lightest_pair_mass(radii, densities) -> float:
        return 0.5 * float(
            np.min(np.asarray(densities) * 4.0 / 3.0 * np.pi * np.asarray(radii) ** 3)
        )


#: The normal laws by name: the Python half of the law registry (the C++ half is
#: ``cpp/include/mcdem/contact/registry.hpp``). A law is a frozen dataclass with ``name``,
#: ``_fill_core`` (its engine parameters), ``to_dict`` (checkpoints), ``stable_dt`` (the set-up
#: check) and ``recommended_dt`` (the default time step of scene files).
NORMAL_LAWS = {"hertz": Hertz, "hooke": Hooke}


def normal_law_from_dict(d: dict):
    """The law written by ``law.to_dict()``."""
    cls = NORMAL_LAWS.get(d.get("law"))
    if cls is None:
        raise InputError(f"unknown normal law {d.get('law')!r} (known: {', '.join(NORMAL_LAWS)})")
    return cls(**{k: v for k, v in d.items() if k != "law"})


class MCMode(enum.Enum):
    """How the forces F_k of the other contacts enter the multi-contact correction."""

    EXPLICIT = "explicit"  #: from the previous step (LIGGGHTS fix multicontact/halfspace)
    IMPLICIT = "implicit"  #: per-step fixed point F <- f(delta + K F) to a tolerance


class MprScope(enum.Enum):
    """What the MPR switch compares with delta_max."""

    SUM = "sum"  #: the summed correction of one contact side (default)
    TERM = "term"  #: each term delta_{k->c} separately


class MprSide(enum.Enum):
    """Which correction the MPR switch tests."""

    PER_SIDE = "per_side"  #: each particle's side of a contact (default)
    COMBINED = "combined"  #: the sum of both sides, against MPR * min(r_i, r_j)


class MprSign(enum.Enum):
    """Signed (only stiffening corrections trigger, default) or absolute comparison."""

    SIGNED = "signed"
    ABSOLUTE = "absolute"


class MprAction(enum.Enum):
    """What happens to a correction past delta_max."""

    FALLBACK = "fallback"  #: the contact side falls back to the pairwise law (Ghods 2022)
    CAP = "cap"  #: the correction is clipped at +-delta_max


class MCContactPoints(enum.Enum):
    """Where the contact points of the multi-contact kernel sit (see ``multicontact.hpp``)."""

    LENS = "lens"  #: middle of the overlap lens / on the wall plane (default)
    SURFACE = "surface"  #: on the undeformed sphere surface (closed-form / reference targets)


class MCKernel(enum.Enum):
    """The influence kernel of the multi-contact correction (see ``multicontact.hpp``)."""

    HALFSPACE = "halfspace"  #: Boussinesq point load on a half-space (Brodu et al.; default)
    SPHERE_PATCH = "sphere_patch"  #: finite-sphere kernel averaged over the Hertz patches


class MCOnset(enum.Enum):
    """Where a contact starts (see ``multicontact.hpp``)."""

    GEOMETRIC = "geometric"  #: where the undeformed spheres meet (default; the force jumps)
    DEFORMED = "deformed"  #: where the deformed surfaces meet (every near pair a target)


def _enum(cls, value, name):
    if isinstance(value, cls):
        return value
    try:
        return cls(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in cls)
        raise InputError(f"MultiContact.{name} must be one of {allowed}, got {value!r}") from None


@dataclass(frozen=True)
class MultiContact:
    """Multi-contact correction (Brodu et al. 2015), optionally with the MPR switch of the
    advanced model (Ghods et al. 2022).

    Each contact's effective overlap gains the Boussinesq surface displacement caused by the
    particle's other contacts (see ``cpp/include/mcdem/multicontact.hpp``).

    Attributes:
        gamma: empirical prefactor gamma [-] (LIGGGHTS default 1.125).
        mode: ``"explicit"`` (lagged forces) or ``"implicit"`` (fixed point each step), or
            :class:`MCMode`.
        mpr: MPR = delta_max / r_i [-]; ``None`` = standard MC (no switch).
        scope, side, sign, action: how the switch is applied (see the enums); defaults:
            on the signed sum, per particle side, falling back to the pairwise law.
        kernel: ``"halfspace"`` (Boussinesq's point load on a half-space, the model of Brodu et
            al. and LIGGGHTS; default) or ``"sphere_patch"``: the finite-sphere kernel of the
            reference FEM averaged over the contacts' Hertz pressure patches, plus each
            contact's own finite-size term. The point-load kernels lose their fixed point in
            the dense regime (a simple-cubic lattice: phi ~ 0.88 at nu 0.49); the patch kernel
            follows the lattice FEM within 1-4 % to phi 0.95 (docs/dense.rst). Its cost is one
            acos and one table lookup per kernel pair; ``contact_points`` does not apply (it
            uses the angle between the contact normals); ``kernel_refresh`` must be 1.
        contact_points: ``"lens"`` (deformed surface: lens middle, wall plane; default) or
            ``"surface"`` (undeformed sphere surface), or :class:`MCContactPoints`.
        tolerance: implicit mode: ``max |dF| / max F`` at convergence [-].
        max_iterations: implicit mode: Jacobi iterations per step before a
            :class:`~mcdem.SimulationError` is raised.
        relaxation: implicit mode: under-relaxation factor in (0, 1] each step starts
            with; halved (down to 1/64) whenever the residual has not improved for 10
            iterations (a capped law can make the plain iteration cycle), the value a step
            ended with in ``diagnostics()["implicit_relaxation"]``.
        runaway_ratio: any correction above this fraction of the radius stops the run with
            a diagnosis (the explicit fixed point has no solution) [-].
        kernel_refresh: explicit mode: recompute each particle's kernel matrix every this
            many steps (and at once when its contact set changes or the neighbour list is
            rebuilt); in between the cached matrix is applied to the current forces. 1 (the
            default) = every step, exact; larger is faster and approximate (measured cost per
            value: ``benchmarks/README_mc.md``; error per value: docs/tradeoff.rst).
        conservative: the patch closure derived from an energy (``kernel="sphere_patch"``,
            no MPR switch): each sphere's complementary energy W* = sum_c S-term + sum over
            pairs of its contacts F_s F_c G(theta_sc, alpha_eff) has the correction as its
            gradient in the forces (adding the term of G's dependence on the patch sizes),
            and the forces conjugate to its dependence on the angles between the contacts
            act on the sphere and the two neighbours (three-body, summing to zero, no
            torque). The force field is then a gradient: no work of its own over a closed
            path and an energy ledger that closes (``Simulation.energy_balance()``; the
            stored normal energy includes the closure's). Exact in the implicit mode (its
            fixed point on the elastic forces); the explicit mode's sources are a step old.
            Costs one more pass over each sphere's contact pairs (docs/dense.rst, "An energy
            for the patch closure").
        onset: ``"geometric"`` (default): a contact starts where the undeformed spheres
            meet, with its correction from the other contacts already on (its force jumps
            from 0 to F(w): energy that no force did work for, at every contact that
            closes); ``"deformed"``: every neighbour-list pair and wall is a target, so a
            contact starts where the deformed surfaces meet (delta + w = 0) at zero force.
            With ``conservative`` the dynamics then conserve energy (an elastic box's energy
            error O(dt^2), as Hertz's); costs the targets that are not yet in contact. The
            neighbour-list skin must exceed the largest w_i + w_j for the onset to be seen.

    Example:
        >>> MultiContact(gamma=1.0, mpr=0.1).advanced
        True
    """

    gamma: float = 1.0
    mode: MCMode | str = MCMode.EXPLICIT
    mpr: float | None = None
    scope: MprScope | str = MprScope.SUM
    side: MprSide | str = MprSide.PER_SIDE
    sign: MprSign | str = MprSign.SIGNED
    action: MprAction | str = MprAction.FALLBACK
    contact_points: MCContactPoints | str = MCContactPoints.LENS
    kernel: MCKernel | str = MCKernel.HALFSPACE
    tolerance: float = 1e-10
    max_iterations: int = 200
    relaxation: float = 1.0
    runaway_ratio: float = 0.25
    kernel_refresh: int = 1
    conservative: bool = False
    onset: MCOnset | str = MCOnset.GEOMETRIC

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _enum(MCMode, self.mode, "mode"))
        object.__setattr__(self, "scope", _enum(MprScope, self.scope, "scope"))
        object.__setattr__(self, "side", _enum(MprSide, self.side, "side"))
        object.__setattr__(self, "sign", _enum(MprSign, self.sign, "sign"))
        object.__setattr__(self, "action", _enum(MprAction, self.action, "action"))
        object.__setattr__(
            self, "contact_points", _enum(MCContactPoints, self.contact_points, "contact_points")
        )
        object.__setattr__(self, "kernel", _enum(MCKernel, self.kernel, "kernel"))
        object.__setattr__(self, "onset", _enum(MCOnset, self.onset, "onset"))
        if not (math.isfinite(self.gamma) and self.gamma >= 0):
            raise InputError(f"MultiContact.gamma must be finite and >= 0, got {self.gamma}")
        if self.mpr is not None and not (math.isfinite(self.mpr) and self.mpr > 0):
            raise InputError(f"MultiContact.mpr must be finite and > 0 (or None), got {self.mpr}")
        if not (self.tolerance > 0):
            raise InputError(f"MultiContact.tolerance must be > 0, got {self.tolerance}")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise InputError(
                f"MultiContact.max_iterations must be an integer >= 1, got {self.max_iterations}"
            )
        if not (0 < self.relaxation <= 1):
            raise InputError(f"MultiContact.relaxation must be in (0, 1], got {self.relaxation}")
        if not (self.runaway_ratio > 0):
            raise InputError(f"MultiContact.runaway_ratio must be > 0, got {self.runaway_ratio}")
        kr = self.kernel_refresh
        if isinstance(kr, bool) or not isinstance(kr, numbers.Integral) or kr < 1:
            raise InputError(f"MultiContact.kernel_refresh must be an integer >= 1, got {kr!r}")
        object.__setattr__(self, "kernel_refresh", int(kr))
        if self.kernel_refresh > 1 and self.kernel is MCKernel.SPHERE_PATCH:
            raise InputError(
                "MultiContact.kernel_refresh > 1 is not available with kernel='sphere_patch' "
                "(its kernels depend on the contact forces through the patch radii)"
            )
        if not isinstance(self.conservative, bool):
            raise InputError(
                f"MultiContact.conservative must be True or False, got {self.conservative!r}"
            )
        if self.conservative and self.kernel is not MCKernel.SPHERE_PATCH:
            raise InputError(
                "MultiContact.conservative needs kernel='sphere_patch' (the half-space kernel "
                "is not symmetric in its two contacts: no energy has it as its gradient)"
            )
        if self.conservative and self.mpr is not None:
            raise InputError(
                "MultiContact.conservative takes no MPR switch (mpr=None): a switched closure "
                "is not a gradient"
            )
        if self.kernel_refresh > 1 and self.mode is not MCMode.EXPLICIT:
            raise InputError(
                "MultiContact.kernel_refresh > 1 needs mode='explicit' (the implicit "
                "mode builds its kernel matrices once per step)"
            )

    @property
    def advanced(self) -> bool:
        """True for the advanced model (an MPR switch is set)."""
        return self.mpr is not None

    @classmethod
    def calibrated(
        cls,
        poisson_ratio: float,
        mode: MCMode | str = MCMode.EXPLICIT,
        path=None,
        closure: str = "sphere_patch",
    ) -> MultiContact:
        """The multi-contact model of the stored calibration of ``closure`` at
        ``poisson_ratio`` (:func:`mcdem.calibrated_parameters`): by default the patch closure
        fitted to the lattice FEM (``kernel="sphere_patch"``, gamma(nu), no switch;
        ``mcdem/data/calibration_patch.json``), with ``closure="advanced"`` the half-space
        advanced model with gamma(nu) and MPR(nu) of ``mcdem/data/calibration.json`` (the
        shear study's ``amc_cal``); ``path``: another file of that closure.

        Warns: the calibration also scales the particles' Young's modulus (E_fit/E), which
        this model alone does not carry; :func:`mcdem.calibrated
        <mcdem.engine.presets.calibrated>` returns the scaled material with the contact
        model, :func:`calibrated_multicontact` the factor."""
        mc, e_scale = calibrated_multicontact(poisson_ratio, mode=mode, path=path, closure=closure)
        if e_scale != 1.0:
            warnings.warn(
                f"MultiContact.calibrated: the calibration at nu = {poisson_ratio} also scales "
                f"the particles' Young's modulus by {e_scale:.4g}, which this model does not "
                "carry; use mcdem.calibrated(material, ...) for the material and the model",
                stacklevel=2,
            )
        return mc

    def _to_core(self) -> _core.MultiContactParams:
        p = _core.MultiContactParams()
        p.enabled = True
        p.gamma = self.gamma
        p.mode = getattr(_core.MCMode, self.mode.value)
        p.mpr = math.inf if self.mpr is None else self.mpr
        p.scope = getattr(_core.MprScope, self.scope.value)
        p.side = getattr(_core.MprSide, self.side.value)
        p.sign = getattr(_core.MprSign, self.sign.value)
        p.action = getattr(_core.MprAction, self.action.value)
        p.contact_points = getattr(_core.MCContactPoints, self.contact_points.value)
        p.kernel = getattr(_core.MCKernel, self.kernel.value)
        p.tolerance = self.tolerance
        p.max_iterations = int(self.max_iterations)
        p.relaxation = self.relaxation
        p.runaway_ratio = self.runaway_ratio
        p.kernel_refresh = int(self.kernel_refresh)
        if self.conservative:
            p.conservative = True
        if self.onset is not MCOnset.GEOMETRIC:
            p.onset = getattr(_core.MCOnset, self.onset.value)
        return p


@dataclass(frozen=True)
class ContactModel:
    """A contact model: normal law + restitution damping + optional friction and
    multi-contact correction. A scene pays only for what it turns on: ``friction=0`` keeps
    no tangential history and computes no torques; ``multicontact=None`` skips the
    aggregation stage.

    Attributes:
        normal: :class:`Hertz` or :class:`Hooke`.
        restitution: head-on coefficient of restitution e in (0, 1] [-]; the damping
            coefficient is solved so that an isolated head-on collision returns e exactly.
        friction: Coulomb coefficient mu >= 0 [-].
        multicontact: :class:`MultiContact` or ``None``.
        tangential_damping: multiplier of the tangential damping coefficient [-].
    """

    normal: Hertz | Hooke = field(default_factory=Hertz)
    restitution: float = 1.0
    friction: float = 0.0
    multicontact: MultiContact | None = None
    tangential_damping: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.normal, tuple(NORMAL_LAWS.values())):
            raise InputError(
                f"ContactModel.normal must be one of "
                f"{', '.join(c.__name__ + '()' for c in NORMAL_LAWS.values())}, "
                f"got {self.normal!r}"
            )
        if not (0 < self.restitution <= 1):
            raise InputError(f"ContactModel.restitution must be in (0, 1], got {self.restitution}")
        if not (math.isfinite(self.friction) and self.friction >= 0):
            raise InputError(f"ContactModel.friction must be finite and >= 0, got {self.friction}")
        if self.multicontact is not None and not isinstance(self.multicontact, MultiContact):
            raise InputError("ContactModel.multicontact must be a MultiContact or None")
        if not (math.isfinite(self.tangential_damping) and self.tangential_damping >= 0):
            raise InputError("ContactModel.tangential_damping must be finite and >= 0")

    @property
    def has_friction(self) -> bool:
        return self.friction > 0

    def _to_core(self) -> tuple[_core.ContactModelParams, _core.MultiContactParams]:
        p = _core.ContactModelParams()
        self.normal._fill_core(p)
        p.restitution = self.restitution
        p.friction = self.friction
        p.tangential_damping = self.tangential_damping
        mc = self.multicontact._to_core() if self.multicontact else _core.MultiContactParams()
        return p, mc

    def damping_ratio(self) -> float:
        """The dimensionless damping zeta of c_n = zeta sqrt(m* S_n) for this restitution."""
        p = _core.ContactModelParams()
        self.normal._fill_core(p)
        return _core.damping_ratio_from_restitution(p.normal, self.restitution)

    def to_dict(self) -> dict:
        """JSON-able description (used by checkpoints)."""
        d: dict = {
            "restitution": self.restitution,
            "friction": self.friction,
            "tangential_damping": self.tangential_damping,
        }
        d["normal"] = self.normal.to_dict()
        if self.multicontact is not None:
            mc = self.multicontact
            d["multicontact"] = {
                "gamma": mc.gamma,
                "mode": mc.mode.value,
                "mpr": mc.mpr,
                "scope": mc.scope.value,
                "side": mc.side.value,
                "sign": mc.sign.value,
                "action": mc.action.value,
                "contact_points": mc.contact_points.value,
                "kernel": mc.kernel.value,
                "tolerance": mc.tolerance,
                "max_iterations": int(mc.max_iterations),
                "relaxation": mc.relaxation,
                "runaway_ratio": mc.runaway_ratio,
                "kernel_refresh": int(mc.kernel_refresh),
            }
            if mc.conservative:  # absent when off: the records made before it read the same
                d["multicontact"]["conservative"] = True
            if mc.onset is not MCOnset.GEOMETRIC:
                d["multicontact"]["onset"] = mc.onset.value
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ContactModel:
        normal = normal_law_from_dict(d["normal"])
        mc = MultiContact(**d["multicontact"]) if d.get("multicontact") else None
        return cls(
            normal=normal,
            restitution=d["restitution"],
            friction=d["friction"],
            multicontact=mc,
            tangential_damping=d.get("tangential_damping", 1.0),
        )


def calibrated_multicontact(
    poisson_ratio: float, mode: MCMode | str = "explicit", path=None, closure: str = "sphere_patch"
) -> tuple[MultiContact, float]:
    """``(MultiContact, e_scale)``: the multi-contact model of the stored calibration of
    ``closure`` (:func:`mcdem.calibrated_parameters`: ``"sphere_patch"``, the patch closure
    with gamma(nu) and no switch, or ``"advanced"``, the half-space model with gamma(nu) and
    MPR(nu)), and the factor by which the particle E must be multiplied (E_fit(nu)/E)."""
    p = calibrated_parameters(poisson_ratio, path, closure=closure)
    # the patch closure's fit is of its equilibrium on the lattices, where the explicit and
    # the implicit mode give the same force (to 1e-4): only the advanced fit depends on it
    if p["mpr"] is not None and MCMode(getattr(mode, "value", mode)).value != p["mode"]:
        warnings.warn(
            f"calibrated: the stored fit was made in {p['mode']} mode, used in {mode} mode",
            stacklevel=2,
        )
    if p["mpr"] is None:
        return MultiContact(gamma=p["gamma"], mode=mode, kernel=p["kernel"]), p["e_scale"]
    return MultiContact(gamma=p["gamma"], mode=mode, mpr=p["mpr"]), p["e_scale"]
