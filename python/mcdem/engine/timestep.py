"""Time scales of soft-sphere contacts, and the time steps derived from them (the one home of
the package's time-step rules).

* :func:`rayleigh_time` — Rayleigh surface-wave time of a sphere (stability bound of Hertz).
* :func:`hertz_collision_time` — duration of a head-on elastic Hertz collision.
* :func:`contact_half_period` — t_c = pi sqrt(m*/S) of a linearised contact of stiffness S.
* :func:`hertz_dt` — dt resolving a Hertz contact at a given overlap with a number of
  steps per oscillation period (the compression scene and the calibration).
* :func:`contact_time` — the t_c of dt/t_c in the speed/accuracy atlas and its stability
  map (``mcdem tradeoff``): the half period of a Hertz contact of two equal spheres at
  1 % overlap.

The shear scene builds its rule (:func:`mcdem.scenes.shear.shear_timestep`) on
:func:`contact_half_period`; :meth:`mcdem.Simulation.stable_dt` is the set-up check.
"""

from __future__ import annotations

import math

import numpy as np

from .materials import Material, effective_modulus

__all__ = [
    "rayleigh_time",
    "hertz_collision_time",
    "contact_half_period",
    "hertz_dt",
    "contact_time",
]


def rayleigh_time(radius, material: Material) -> float:
    """Rayleigh surface-wave time t_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766) [s]
    (Li, Xu & Thornton, Powder Technol. 160 (2005) 219), minimum over ``radius``."""
    r = float(np.min(radius))
    return (
        math.pi
        * r
        * math.sqrt(material.density / material.shear_modulus)
        / (0.1631 * material.poisson_ratio + 0.8766)
    )


def hertz_collision_time(radius: float, material: Material, velocity: float) -> float:
    """Duration of a head-on elastic Hertz collision of two equal spheres at relative speed
    ``velocity``: t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) [s] (Johnson 1985 §11.4)."""
    m = material.density * 4.0 / 3.0 * math.pi * radius**3
    m_eff, r_eff = 0.5 * m, 0.5 * radius
    e_eff = effective_modulus(material, material)
    return 2.868265699 * (m_eff**2 / (r_eff * e_eff**2 * velocity)) ** 0.2


def contact_half_period(m_eff: float, stiffness: float) -> float:
    """t_c = pi sqrt(m* / S) [s]: half the oscillation period of a contact of stiffness S
    [N/m] between bodies of reduced mass m* [kg] (the duration of a linear-spring
    collision)."""
    return math.pi * math.sqrt(m_eff / stiffness)


def hertz_dt(
    radius: float,
    density: float,
    material: Material,
    overlap_ratio: float = 0.15,
    steps_per_period: float = 50.0,
) -> float:
    """Time step resolving the stiffest expected Hertz contact with ``steps_per_period``
    steps per oscillation period: S = 2 E* sqrt(R* delta), delta = overlap_ratio R*,
    omega = sqrt(S/m*), dt = 2 pi / (omega steps_per_period). Equal spheres of ``radius``."""
    m = density * 4.0 / 3.0 * math.pi * radius**3
    r_eff, m_eff = 0.5 * radius, 0.5 * m
    e_eff = effective_modulus(material, material)
    s = 2.0 * e_eff * math.sqrt(r_eff * overlap_ratio * r_eff)
    return 2.0 * math.pi / (math.sqrt(s / m_eff) * steps_per_period)


def contact_time(radius: float, material: Material, overlap_ratio: float = 0.01) -> float:
    """t_c = pi sqrt(m*/S_n) [s] of two equal spheres of ``radius`` in contact at
    delta = ``overlap_ratio`` r: S_n = 2 E* sqrt(R* delta), R* = r/2, m* = m/2 — the time unit
    of dt/t_c in ``mcdem tradeoff`` (the atlas and its stability map; the same t_c as the
    older ``benchmarks/mc_tradeoff.py --stability``). The compression rule :func:`hertz_dt`
    (50 steps per period at delta = 0.15 R*) is dt/t_c = (2/50) (0.02/0.15)^(1/4) = 0.0242 in
    this unit (delta = 0.01 r = 0.02 R*), for any material and radius.

    Example:
        >>> from mcdem.engine import Material
        >>> m = Material(23.3e3, 0.5, 1000.0)
        >>> round(hertz_dt(0.01, 1000.0, m) / contact_time(0.01, m), 4)
        0.0242
    """
    m = material.density * 4.0 / 3.0 * math.pi * radius**3
    r_eff, m_eff = 0.5 * radius, 0.5 * m
    s = 2.0 * effective_modulus(material, material) * math.sqrt(r_eff * overlap_ratio * radius)
    return contact_half_period(m_eff, s)
