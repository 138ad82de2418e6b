"""Materials: elastic constants and density of particles and (non-rigid) walls."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["Material", "effective_modulus", "effective_shear_modulus"]


@dataclass(frozen=True)
class Material:
    """An isotropic linear-elastic material.

    Attributes:
        youngs_modulus: E [Pa], finite and > 0.
        poisson_ratio: nu [-], in [0, 0.5] (0.5 = incompressible, allowed).
        density: rho [kg/m^3], finite and > 0 for particles (walls ignore it; 0 allowed).

    Example:
        >>> Material(youngs_modulus=23.3e3, poisson_ratio=0.5, density=1000.0).shear_modulus
        7766.666666666667
    """

    youngs_modulus: float
    poisson_ratio: float
    density: float = 1000.0

    def __post_init__(self) -> None:
        for name in ("youngs_modulus", "poisson_ratio", "density"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise InputError(f"Material.{name} must be a real number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not (math.isfinite(self.youngs_modulus) and self.youngs_modulus > 0):
            raise InputError(
                f"Material.youngs_modulus must be finite and > 0, got {self.youngs_modulus}"
            )
        if not (0.0 <= self.poisson_ratio <= 0.5):
            raise InputError(
                f"Material.poisson_ratio must be in [0, 0.5], got {self.poisson_ratio}"
            )
        if not (math.isfinite(self.density) and self.density >= 0):
            raise InputError(f"Material.density must be finite and >= 0, got {self.density}")

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


def effective_modulus(a: Material, b: Material | None = None) -> float:
    """E* = [(1-nu_a^2)/E_a + (1-nu_b^2)/E_b]^-1 [Pa]; ``b=None`` is a rigid body."""
    inv = (1 - a.poisson_ratio**2) / a.youngs_modulus
    if b is not None:
        inv += (1 - b.poisson_ratio**2) / b.youngs_modulus
    return 1.0 / inv


def effective_shear_modulus(a: Material, b: Material | None = None) -> float:
    """G* = [(2-nu_a)/G_a + (2-nu_b)/G_b]^-1 [Pa]; ``b=None`` is a rigid body."""
    inv = (2 - a.poisson_ratio) / a.shear_modulus
    if b is not None:
        inv += (2 - b.poisson_ratio) / b.shear_modulus
    return 1.0 / inv
