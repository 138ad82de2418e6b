"""Engine verification against the nonlocal quasi-static reference.

The quasi-static reference (``mcdem.reference.compress_packing``) has no time step, damping
or lag: it is what a DEM compression converges to as the piston speed and dt go to zero.
:func:`compare_with_reference` runs both on the same packing, the same box, the same phi
grid and the same stress measure (piston force / area) and returns the normalised RMS error

    NRMSE = RMS(sigma_DEM - sigma_ref) / (max sigma_ref - min sigma_ref)

for each piston speed (:func:`mcdem.analysis.nrmse`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.stats import nrmse
from ..engine import ContactModel, Material
from ..engine.timestep import hertz_dt
from ..reference import ReferenceBox, compress_packing
from ..scenes.compression import compression_scene, uniaxial_compression

__all__ = ["VerificationResult", "compare_with_reference"]


@dataclass
class VerificationResult:
    phi: np.ndarray  # the reference phi grid
    reference: np.ndarray  # reference stress [Pa]
    speeds: np.ndarray  # piston speeds [m/s]
    dem: list  # DEM stress on the phi grid, one array per speed
    nrmse: np.ndarray  # one per speed
    dt: float


def compare_with_reference(
    positions,
    radii,
    lengths_xy,
    heights,
    material: Material,
    model: ContactModel,
    speeds,
    kernel,
    contact_points: str = "lens",
    dt: float | None = None,
    hold_steps: int = 0,
    settle_steps: int = 2000,
    samples_per_step: int = 4,
) -> VerificationResult:
    """Compress the same packing with the reference (``kernel``) and with DEM (``model``)
    at each piston speed; return the stress curves on the reference phi grid and NRMSEs."""
    heights = np.asarray(heights, float)
    lx, ly = lengths_xy
    box = ReferenceBox([0.0, 0.0, 0.0], [lx, ly, heights[0]])
    ref = compress_packing(
        positions,
        radii,
        box,
        material.youngs_modulus,
        material.poisson_ratio,
        kernel,
        heights,
        contact_points=contact_points,
        on_lost="stop",
    )
    dt = dt or hertz_dt(float(np.min(radii)), material.density, material)
    curves, errs = [], []
    for v in speeds:
        scene = compression_scene(positions, radii, lengths_xy, heights[0], material, model, dt)
        res = uniaxial_compression(
            scene,
            end_height=heights[-1],
            speed=float(v),
            samples=samples_per_step * (len(heights) - 1),
            hold_steps=hold_steps,
            settle_steps=settle_steps,
        )
        s = res.at_phi(ref.phi)
        s[0] = res.stress[0]
        curves.append(s)
        errs.append(nrmse(s, ref.stress))
    return VerificationResult(
        ref.phi, ref.stress, np.asarray(speeds, float), curves, np.asarray(errs), dt
    )
