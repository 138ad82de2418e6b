"""mcdem: multi-contact discrete element engine for strongly deformed soft spheres.

The top level is the engine API (:mod:`mcdem.engine`). Above it: :mod:`mcdem.scenes`
(packings, compression, shear, hydrogel514), :mod:`mcdem.workflows` (calibration, shear
campaign, verification) and :mod:`mcdem.cli`; beside it the reference solvers
:mod:`mcdem.reference`; below everything the leaves :mod:`mcdem.io` and
:mod:`mcdem.analysis`.

>>> import mcdem
>>> mcdem.Material(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0).youngs_modulus
1000000.0
"""

from .engine import (
    Box,
    ContactModel,
    Hertz,
    Hooke,
    Material,
    MCContactPoints,
    MCKernel,
    MCMode,
    MCOnset,
    MprAction,
    MprScope,
    MprSide,
    MprSign,
    MultiContact,
    Simulation,
    State,
    calibrated,
    calibrated_multicontact,
    calibrated_parameters,
    effective_modulus,
    effective_shear_modulus,
    hertz_collision_time,
    load_calibration,
    load_closure_calibration,
    parallel,
    rayleigh_time,
)
from .errors import InputError, InputTypeError, SimulationError, TimestepWarning

__version__ = "0.1.0"

__all__ = [
    "Box",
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
    "InputError",
    "InputTypeError",
    "SimulationError",
    "TimestepWarning",
    "Material",
    "effective_modulus",
    "effective_shear_modulus",
    "Simulation",
    "State",
    "hertz_collision_time",
    "rayleigh_time",
    "parallel",
    "calibrated_parameters",
    "calibrated",
    "calibrated_multicontact",
    "load_calibration",
    "load_closure_calibration",
]
