"""The engine API: typed parameters (materials, box, contact and multi-contact models, the
stored calibration), the :class:`Simulation` over the compiled core, its state views,
checkpoints, time-step rules and thread control.

Layer rule: imports only the compiled core and the leaves (``mcdem.errors``,
``mcdem._arrays``, ``mcdem.io``, ``mcdem.analysis``); never a scene, workflow or the CLI.
"""

from . import parallel
from .box import Box
from .calibration import calibrated_parameters, load_calibration, load_closure_calibration
from .contact import (
    NORMAL_LAWS,
    ContactModel,
    Hertz,
    Hooke,
    MCContactPoints,
    MCKernel,
    MCMode,
    MCOnset,
    MprAction,
    MprScope,
    MprSide,
    MprSign,
    MultiContact,
    calibrated_multicontact,
)
from .materials import Material, effective_modulus, effective_shear_modulus
from .presets import (
    DEFAULT_MPR,
    PRESETS,
    calibrated,
    preset_model,
    preset_multicontact,
    preset_name,
)
from .simulation import Simulation, coordination_without_rattlers
from .state import State
from .timestep import contact_half_period, hertz_collision_time, hertz_dt, rayleigh_time

__all__ = [
    "parallel",
    "Box",
    "calibrated_parameters",
    "load_calibration",
    "load_closure_calibration",
    "NORMAL_LAWS",
    "ContactModel",
    "Hertz",
    "Hooke",
    "MCContactPoints",
    "MCKernel",
    "MCOnset",
    "MCMode",
    "MprAction",
    "MprScope",
    "MprSide",
    "MprSign",
    "MultiContact",
    "calibrated_multicontact",
    "calibrated",
    "DEFAULT_MPR",
    "PRESETS",
    "preset_model",
    "preset_multicontact",
    "preset_name",
    "Material",
    "effective_modulus",
    "effective_shear_modulus",
    "Simulation",
    "coordination_without_rattlers",
    "State",
    "contact_half_period",
    "hertz_collision_time",
    "hertz_dt",
    "rayleigh_time",
]
