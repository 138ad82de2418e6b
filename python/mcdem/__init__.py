"""mcdem: multi-contact discrete element engine for strongly deformed soft spheres.

>>> import mcdem
>>> mcdem.Material(youngs_modulus=1e6, poisson_ratio=0.3, density=1000.0).youngs_modulus
1000000.0
"""

from . import parallel
from .box import Box
from .contact import (ContactModel, Hertz, Hooke, MCContactPoints, MCMode, MprAction, MprScope, MprSide,
                      MprSign, MultiContact)
from .errors import InputError, InputTypeError, SimulationError, TimestepWarning
from .materials import Material, effective_modulus, effective_shear_modulus
from .simulation import Simulation, State, hertz_collision_time, rayleigh_time

__version__ = "0.1.0"

__all__ = [
    "Box", "ContactModel", "Hertz", "Hooke", "MCContactPoints", "MCMode", "MprAction", "MprScope", "MprSide",
    "MprSign", "MultiContact", "InputError", "InputTypeError", "SimulationError",
    "TimestepWarning", "Material", "effective_modulus", "effective_shear_modulus", "Simulation",
    "State", "hertz_collision_time", "rayleigh_time", "parallel",
]
