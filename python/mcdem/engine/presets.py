"""The contact-model presets: one table, one spelling per model.

Every workflow that names a model (the command line, the scenes, the shear campaign, the
calibration and the accuracy atlas) resolves the name here, so a model is written the same
way in files, JSON and figures:

================  ===================================================================
``hertz``         Hertz, no multi-contact correction
``hooke``         linear spring (the shear study's reduced units), no multi-contact
``mc``            standard multi-contact (Brodu et al. 2015), gamma = :data:`DEFAULT_GAMMA`
``amc``           advanced multi-contact with the MPR switch (Ghods et al. 2022), gamma =
                  :data:`DEFAULT_GAMMA`, MPR = :data:`DEFAULT_MPR`, action
                  :data:`DEFAULT_ACTION`
``amc_cal``       the advanced model with the stored calibration
                  (``mcdem/data/calibration.json``): gamma(nu), MPR(nu), and the particles'
                  Young's modulus scaled by E_fit(nu)/E
``mc_patch``      multi-contact with the finite-sphere kernel averaged over the contact
                  patches (``MultiContact(kernel="sphere_patch")``), gamma =
                  :data:`DEFAULT_GAMMA`, no switch: the closure that holds in the dense regime
                  (docs/dense.rst), uncalibrated
``mc_patch_cal``  the patch closure with its stored calibration
                  (``mcdem/data/calibration_patch.json``, fitted to the lattice FEM):
                  gamma(nu) and the Young's modulus scaled by E_fit(nu)/E; what
                  :func:`calibrated` returns
================  ===================================================================

Names written by older versions (:data:`ALIASES`: ``amc_calibrated``) are read as their
current name.

Example:
    >>> import mcdem
    >>> mat, model = mcdem.calibrated(mcdem.Material(23.3e3, 0.5, 1000.0))
    >>> model.multicontact.kernel.value, model.multicontact.advanced
    ('sphere_patch', False)
    >>> round(mat.youngs_modulus / 23.3e3, 2)
    0.99
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import InputError
from .calibration import CLOSURES
from .contact import ContactModel, Hertz, Hooke, MCMode, MultiContact, calibrated_multicontact
from .materials import Material

__all__ = [
    "ALIASES",
    "DEFAULT_ACTION",
    "DEFAULT_GAMMA",
    "DEFAULT_MPR",
    "PRESETS",
    "Preset",
    "calibrated",
    "preset_model",
    "preset_multicontact",
    "preset_name",
]

#: gamma of the uncalibrated multi-contact presets (``mc``, ``amc``) [-]
DEFAULT_GAMMA = 1.0
#: MPR = delta_max / r of the uncalibrated advanced preset (``amc``) [-]
DEFAULT_MPR = 0.1
#: what the switch does past MPR in the presets (``fallback``: the pairwise law)
DEFAULT_ACTION = "fallback"


@dataclass(frozen=True)
class Preset:
    """One named contact model.

    Attributes:
        name: the one spelling (files, JSON, figures, command line).
        label: how figures and tables name it.
        multicontact: ``None``, ``"standard"``, ``"advanced"`` or ``"patch"`` (the
            ``sphere_patch`` kernel, no switch).
        calibrated: gamma (and MPR) and the E scale come from the stored calibration of
            the closure (``advanced``: ``calibration.json``; ``patch``:
            ``calibration_patch.json``).
        normal: ``"hertz"`` or ``"hooke"``.
    """

    name: str
    label: str
    multicontact: str | None = None
    calibrated: bool = False
    normal: str = "hertz"


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("hertz", "Hertz"),
        Preset("hooke", "Hooke", normal="hooke"),
        Preset("mc", "standard MC", "standard"),
        Preset("amc", "advanced MC", "advanced"),
        Preset("amc_cal", "advanced MC, calibrated", "advanced", calibrated=True),
        Preset("mc_patch", "patch MC", "patch"),
        Preset("mc_patch_cal", "patch MC, calibrated", "patch", calibrated=True),
    )
}

#: the calibrated presets: name -> their closure (:data:`mcdem.engine.calibration.CLOSURES`)
CALIBRATED_PRESETS = {c.preset: name for name, c in CLOSURES.items()}

#: spellings of older versions -> the current name
ALIASES = {"amc_calibrated": "amc_cal"}


def preset_name(name: str) -> str:
    """The current name of a preset (an alias is translated); InputError for an unknown one."""
    name = ALIASES.get(name, name)
    if name not in PRESETS:
        raise InputError(f"unknown model {name!r} (known: {', '.join(PRESETS)})")
    return name


def preset_multicontact(
    name: str,
    *,
    poisson_ratio: float | None = None,
    mode: MCMode | str = "explicit",
    gamma: float | None = None,
    mpr: float | None = None,
    action: str | None = None,
    calibration_path=None,
    **options,
) -> tuple[MultiContact | None, float]:
    """``(MultiContact or None, e_scale)`` of preset ``name``.

    ``gamma``, ``mpr`` and ``action`` override the preset's defaults (``None``: the preset's;
    they are ignored where the preset has no such parameter: ``mpr`` and ``action`` for
    ``mc``). ``amc_cal`` takes gamma, MPR and e_scale = E_fit/E from the stored calibration at
    ``poisson_ratio`` (required; ``calibration_path``: another calibration file),
    ``mc_patch_cal`` gamma and e_scale from the stored patch-closure calibration; for every
    other preset e_scale is 1. ``options`` go to
    :class:`~mcdem.engine.contact.MultiContact` (``contact_points``, ``kernel_refresh``,
    ``tolerance``, ...)."""
    p = PRESETS[preset_name(name)]
    if p.multicontact is None:
        return None, 1.0
    if p.calibrated:
        if poisson_ratio is None:
            raise InputError(f"model {p.name!r}: the calibration needs the Poisson ratio")
        closure = CALIBRATED_PRESETS[p.name]
        mc, e_scale = calibrated_multicontact(
            poisson_ratio, mode=mode, path=calibration_path, closure=closure
        )
        if closure == "sphere_patch":  # no switch: mpr and action do not apply
            mpr = action = None
        changes = {"gamma": gamma, "mpr": mpr, "action": action}
        mc = replace(mc, **{k: v for k, v in changes.items() if v is not None}, **options)
        return mc, e_scale
    kw = dict(gamma=DEFAULT_GAMMA if gamma is None else gamma, mode=mode, **options)
    if p.multicontact == "patch":
        kw.setdefault("kernel", "sphere_patch")
    if p.multicontact == "advanced":
        kw.update(
            mpr=DEFAULT_MPR if mpr is None else mpr,
            action=DEFAULT_ACTION if action is None else action,
        )
    return MultiContact(**kw), 1.0


def preset_model(
    name: str,
    *,
    restitution: float,
    friction: float = 0.0,
    hooke_stiffness: float = 1.0,
    **multicontact,
) -> tuple[ContactModel, float]:
    """``(ContactModel, e_scale)`` of preset ``name`` with the given damping and friction;
    ``multicontact`` as for :func:`preset_multicontact`; ``hooke_stiffness`` [N/m] for
    ``hooke``. The particles' Young's modulus must be multiplied by ``e_scale`` (1 except
    for the calibrated presets ``amc_cal`` and ``mc_patch_cal``)."""
    p = PRESETS[preset_name(name)]
    mc, e_scale = preset_multicontact(p.name, **multicontact)
    normal = Hooke(stiffness=hooke_stiffness) if p.normal == "hooke" else Hertz()
    model = ContactModel(normal=normal, restitution=restitution, friction=friction, multicontact=mc)
    return model, e_scale


def calibrated(
    material: Material,
    restitution: float = 0.5,
    friction: float = 0.0,
    mode: MCMode | str = "explicit",
    *,
    closure: str = "sphere_patch",
) -> tuple[Material, ContactModel]:
    """The calibrated set-up for particles of ``material``: ``(Material, ContactModel)``,
    the material with its Young's modulus scaled by the stored E_fit(nu)/E and the Hertz
    contact model with the calibrated multi-contact closure, restitution ``restitution`` and
    Coulomb friction ``friction``; use both halves together.

    ``closure``: ``"sphere_patch"`` (default; preset ``mc_patch_cal``) the patch-averaged
    finite-sphere closure with gamma(nu) and E_fit(nu) fitted to the lattice FEM references
    (no switch; RMS 0.2-0.6 % and at most 1.7 % off the linear-elastic FEM to phi 0.935 at
    every nu, forces settled everywhere; in dense shear the uncalibrated closure's kinetic
    pressure falls with the rate as Hertz's does, x0.015-0.017 per decade at phi 0.85-0.90,
    though the closure itself does 2-13 % of the shear work: docs/dense.rst), or
    ``"advanced"`` (preset ``amc_cal``) the half-space advanced model with gamma(nu), MPR(nu)
    and E_fit(nu) fitted to the compression ensemble to phi 0.70, the model the shipped shear
    study ran."""
    if closure not in CLOSURES:
        raise InputError(f"calibrated: unknown closure {closure!r} (known: {', '.join(CLOSURES)})")
    model, e_scale = preset_model(
        CLOSURES[closure].preset,
        restitution=restitution,
        friction=friction,
        poisson_ratio=material.poisson_ratio,
        mode=mode,
    )
    scaled = Material(
        youngs_modulus=material.youngs_modulus * e_scale,
        poisson_ratio=material.poisson_ratio,
        density=material.density,
    )
    return scaled, model
