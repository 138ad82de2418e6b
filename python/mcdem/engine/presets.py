"""The contact-model presets: one table, one spelling per model.

Every workflow that names a model (the command line, the scenes, the shear campaign, the
calibration and the accuracy atlas) resolves the name here, so a model is written the same
way in files, JSON and figures:

============  ===================================================================
``hertz``     Hertz, no multi-contact correction
``hooke``     linear spring (the shear study's reduced units), no multi-contact
``mc``        standard multi-contact (Brodu et al. 2015), gamma = :data:`DEFAULT_GAMMA`
``amc``       advanced multi-contact with the MPR switch (Ghods et al. 2022), gamma =
              :data:`DEFAULT_GAMMA`, MPR = :data:`DEFAULT_MPR`, action
              :data:`DEFAULT_ACTION`
``amc_cal``   the advanced model with the stored calibration
              (``mcdem/data/calibration.json``): gamma(nu), MPR(nu), and the particles'
              Young's modulus scaled by E_fit(nu)/E
``mc_patch``  multi-contact with the finite-sphere kernel averaged over the contact
              patches (``MultiContact(kernel="sphere_patch")``), gamma =
              :data:`DEFAULT_GAMMA`, no switch: the closure that holds in the dense regime
              (docs/dense.rst); not calibrated
============  ===================================================================

Names written by older versions (:data:`ALIASES`: ``amc_calibrated``) are read as their
current name.

Example:
    >>> import mcdem
    >>> mat, model = mcdem.calibrated(mcdem.Material(23.3e3, 0.5, 1000.0))
    >>> model.multicontact.advanced, round(mat.youngs_modulus / 23.3e3, 3) < 1
    (True, True)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import InputError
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
        calibrated: gamma, MPR and the E scale come from the stored calibration.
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
    )
}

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
    ``poisson_ratio`` (required; ``calibration_path``: another calibration file); for every
    other preset e_scale is 1. ``options`` go to
    :class:`~mcdem.engine.contact.MultiContact` (``contact_points``, ``kernel_refresh``,
    ``tolerance``, ...)."""
    p = PRESETS[preset_name(name)]
    if p.multicontact is None:
        return None, 1.0
    if p.calibrated:
        if poisson_ratio is None:
            raise InputError(f"model {p.name!r}: the calibration needs the Poisson ratio")
        mc, e_scale = calibrated_multicontact(poisson_ratio, mode=mode, path=calibration_path)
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
    for ``amc_cal``)."""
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
) -> tuple[Material, ContactModel]:
    """The calibrated set-up for particles of ``material``: ``(Material, ContactModel)``,
    the material with its Young's modulus scaled by the stored E_fit(nu)/E and the Hertz
    contact model with the calibrated advanced multi-contact correction (gamma(nu), MPR(nu)),
    restitution ``restitution`` and Coulomb friction ``friction``. This is the model the
    calibration fitted and the shear study ran (``amc_cal``); use both halves together."""
    model, e_scale = preset_model(
        "amc_cal",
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
