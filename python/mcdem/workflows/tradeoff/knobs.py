"""The knob table of the atlas: each knob that trades speed for accuracy, the scene it is
varied on, its values per size, and how a value changes the default setting of that scene.

A *setting* is a small dict of one scene's physics and numerics (the default settings:
:func:`default_settings`); a knob value replaces one or two of its entries. The settings are
turned into task parameters by :mod:`.evaluation` (the compression through the calibration's
:func:`~mcdem.workflows.calibration.evaluator.dem_params`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ...engine.presets import DEFAULT_GAMMA, DEFAULT_MPR
from ...errors import InputError
from .spec import COMPRESS_DEFAULTS, TradeoffSpec, default_dt_over_tc

__all__ = [
    "Knob",
    "KNOBS",
    "SCENES",
    "DEFAULT",
    "knob_values",
    "default_settings",
    "apply",
    "knob_names",
    "MODE_VALUES",
]

#: placeholder in a value list for the knob's default value (filled in at run time: the
#: calibrated MPR and the compression rule's dt/t_c are numbers computed from the spec)
DEFAULT = "<default>"

#: the scenes (the groups of points with one reference, one error measure and one cost base)
SCENES = {
    "compression": {
        "title": "packing compression (DEM)",
        "error_measure": "NRMSE of the piston stress-phi curve against the reference",
        "cost_base": "the default DEM setting of this scene",
    },
    "single_sphere": {
        "title": "single sphere between two platens (DEM)",
        "error_measure": "relative platen force error at delta/R = x_end",
        "cost_base": "the default DEM setting of this scene",
    },
    "fem": {
        "title": "single-sphere FEM (reference side)",
        "error_measure": "largest relative platen force error over d/R = 0.01, 0.05, 0.1 "
        "against the finest mesh",
        "cost_base": "the default mesh level (reference.default_refinement('simple') = 3)",
    },
    "nonlocal": {
        "title": "nonlocal packing reference (reference side)",
        "error_measure": "NRMSE of the reference stress-phi curve against the "
        "finite-sphere kernel's",
        "cost_base": "the finite-sphere kernel (the default reference)",
    },
}

#: the ``mode`` knob's values: (mode, implicit tolerance)
MODE_VALUES = {
    "explicit": ("explicit", 1e-10),
    "implicit, tol 1e-4": ("implicit", 1e-4),
    "implicit, tol 1e-10": ("implicit", 1e-10),
}


@dataclass(frozen=True)
class Knob:
    """One knob: its ``name`` (the JSON ``knob``), the ``scene`` it is varied on, a legend
    ``label`` (with units), the setting entry it sets (``field``) and its values per size
    (``full``; ``quick`` is also the ``test`` size's). ``exhaustive``: the values are all the
    knob has (fewer than three exist). ``doc``: what it is and why it trades speed for
    accuracy."""

    name: str
    scene: str
    label: str
    field: str
    full: tuple
    quick: tuple
    doc: str
    exhaustive: bool = False
    log: bool = field(default=True)  # values spaced logarithmically (plots)


KNOBS = (
    Knob(
        "model",
        "compression",
        "contact model",
        "model",
        ("hertz", "mc", "amc", DEFAULT),
        ("hertz", "mc", "amc", DEFAULT),
        "pairwise Hertz (no multi-contact stage), standard MC (gamma = 1), advanced MC "
        "(gamma = 1, MPR = 0.1, fallback: the mcdem compress --model amc defaults) and the "
        "calibrated advanced MC (the default)",
        log=False,
    ),
    Knob(
        "mode",
        "compression",
        "multi-contact mode",
        "mode",
        tuple(MODE_VALUES),
        tuple(MODE_VALUES),
        "explicit (lagged forces, the default) or an implicit fixed point per step to a "
        "loose (1e-4) or the default (1e-10) tolerance",
        log=False,
    ),
    Knob(
        "kernel_refresh",
        "compression",
        "kernel_refresh K",
        "kernel_refresh",
        (DEFAULT, 2, 5, 10, 20),
        (DEFAULT, 5, 20),
        "explicit MC keeps each particle's kernel matrix for K steps (1 = exact, the default)",
    ),
    Knob(
        "mpr",
        "compression",
        "MPR = delta_max / r",
        "mpr",
        (0.03, 0.06, DEFAULT, 0.2, 0.3),
        (0.03, DEFAULT, 0.3),
        "the advanced model's switch threshold (default: the calibrated MPR(nu))",
    ),
    Knob(
        "mpr_action",
        "compression",
        "MPR action",
        "action",
        (DEFAULT, "cap", "off"),
        (DEFAULT, "cap", "off"),
        "past delta_max: fall back to the pairwise law (the paper's switch, the default), cap "
        "the correction at delta_max, or no switch (standard MC with the calibrated gamma)",
        log=False,
    ),
    Knob(
        "contact_points",
        "compression",
        "contact points",
        "contact_points",
        (DEFAULT, "surface"),
        (DEFAULT, "surface"),
        "where the multi-contact kernel places the contacts: the lens middle / wall plane "
        "(default) or the undeformed sphere surface",
        exhaustive=True,
        log=False,
    ),
    Knob(
        "piston_speed",
        "compression",
        "piston speed [m/s]",
        "speed",
        (0.0005, 0.001, DEFAULT, 0.004, 0.008, 0.016),
        (0.001, DEFAULT, 0.004),
        "the piston speed (default 0.002 m/s, mcdem compress); cost ~ 1/speed, the dynamic "
        "(inertial + viscous) error ~ speed",
    ),
    Knob(
        "dt_over_tc",
        "compression",
        "dt / t_c",
        "dt_over_tc",
        (0.012, DEFAULT, 0.05, 0.1, 0.2),
        (DEFAULT, 0.05, 0.1),
        "the time step in units of t_c (mcdem.engine.timestep.contact_time; default the "
        "compression rule, 50 steps per period at 15 % overlap = 0.0242)",
    ),
    Knob(
        "dt_over_tc",
        "single_sphere",
        "dt / t_c",
        "dt_over_tc",
        (DEFAULT, 0.05, 0.1, 0.2, 0.3),
        (DEFAULT, 0.1, 0.3),
        "the time step against the quasi-static fixed point, free of the packing's chaos",
    ),
    Knob(
        "implicit_tolerance",
        "single_sphere",
        "implicit tolerance",
        "tolerance",
        (1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
        (1e-2, 1e-6, 1e-10),
        "implicit mode: max |dF| / max F of the per-step fixed point (the default setting is "
        "explicit; every value of this knob runs implicit)",
    ),
    Knob(
        "piston_speed",
        "single_sphere",
        "piston speed [m/s]",
        "speed",
        (0.0005, 0.001, DEFAULT, 0.004, 0.008, 0.016),
        (0.001, DEFAULT, 0.004),
        "the platens move at the strain rate of a piston at this speed on the packing "
        "(platen speed = piston speed x R / H0, H0 = hydrogel514's initial height)",
    ),
    Knob(
        "fem_level",
        "fem",
        "FEM mesh level",
        "level",
        (0, 1, 2, DEFAULT, 4),
        (1, 2, DEFAULT),
        "mesh refinement of the axisymmetric single-sphere FEM (simple compression; the "
        "element size halves per level near the contact; default level 3)",
        log=False,
    ),
    Knob(
        "reference_kernel",
        "nonlocal",
        "reference kernel",
        "kernel",
        ("none", "halfspace", DEFAULT),
        ("none", "halfspace", DEFAULT),
        "the nonlocal reference's influence kernel: none (plain Hertz), the half-space "
        "(Boussinesq) kernel, the finite-sphere kernel (the default and the finest)",
        log=False,
    ),
)


def knob_names() -> list[str]:
    """The distinct knob names (a knob varied on two scenes is one name)."""
    return list(dict.fromkeys(k.name for k in KNOBS))


def default_settings(spec: TradeoffSpec) -> dict:
    """The default setting of every scene (``mcdem compress``'s settings; the calibrated
    advanced MC at the scene's nu)."""
    cal = spec.calibrated()
    dt0 = default_dt_over_tc()
    dem = {
        "model": "amc_cal",
        "gamma": cal["gamma"],
        "e_scale": cal["e_scale"],
        "mpr": cal["mpr"],
        "mode": COMPRESS_DEFAULTS["mode"],
        "tolerance": COMPRESS_DEFAULTS["tolerance"],
        "kernel_refresh": COMPRESS_DEFAULTS["kernel_refresh"],
        "action": COMPRESS_DEFAULTS["action"],
        "contact_points": COMPRESS_DEFAULTS["contact_points"],
        "speed": COMPRESS_DEFAULTS["speed"],
        "dt_over_tc": dt0,
    }
    return {
        "compression": dict(dem),
        "single_sphere": dict(dem),
        "fem": {"level": 3},
        "nonlocal": {"kernel": "sphere"},
    }


def _default_value(knob: Knob, defaults: dict):
    setting = defaults[knob.scene]
    if knob.name == "mode":
        return (
            "explicit"
            if setting["mode"] == "explicit"
            else next(
                k for k, v in MODE_VALUES.items() if v == (setting["mode"], setting["tolerance"])
            )
        )
    return setting[knob.field]


def knob_values(knob: Knob, spec: TradeoffSpec, defaults: dict) -> list:
    """The values of ``knob`` in this spec (``spec.values[name]`` if given, else the size's),
    the default value filled in."""
    given = spec.values.get(knob.name)
    vals = (
        list(given) if given is not None else list(knob.full if spec.size == "full" else knob.quick)
    )
    d = _default_value(knob, defaults)
    out = [d if v == DEFAULT else v for v in vals]
    if knob.name == "mode":
        bad = [v for v in out if v not in MODE_VALUES]
        if bad:
            raise InputError(f"knob mode: unknown value(s) {bad} (one of {', '.join(MODE_VALUES)})")
    return list(dict.fromkeys(out))


def apply(knob: Knob, setting: dict, value) -> dict:
    """The setting with ``knob`` set to ``value``."""
    s = dict(setting)
    if knob.name == "mode":
        s["mode"], s["tolerance"] = MODE_VALUES[value]
        if s["mode"] == "implicit":
            s["kernel_refresh"] = 1
    elif knob.name == "implicit_tolerance":
        s["mode"], s["tolerance"], s["kernel_refresh"] = "implicit", float(value), 1
    elif knob.name == "model" and value != "amc_cal":
        s["model"] = value
        s.update(
            gamma=DEFAULT_GAMMA,
            e_scale=1.0,
            mpr=DEFAULT_MPR if value == "amc" else None,
            action=COMPRESS_DEFAULTS["action"],
        )
    else:
        s[knob.field] = value
    return s
