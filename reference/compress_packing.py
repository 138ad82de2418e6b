"""Uniaxial compression of a packing between rigid frictionless walls with the nonlocal
quasi-static solver: the reference of the calibration (docs/calibration.rst).

The top wall (the piston, upper z) is moved through a list of heights; at each height the
nonlocal equilibrium is solved (:class:`~mcdem.reference.nonlocal_solver.NonlocalSolver`).
Measures, identical to those of the DEM ``mcdem compress`` so the two can be compared
point by point:

* ``phi = sum(4/3 pi r^3) / (L_x L_y h)``, ``h`` the piston height above the bottom wall;
* ``stress = sigma_zz = F_piston / (L_x L_y)`` [Pa], ``F_piston`` the total normal force on
  the piston.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import ReferenceBox, volume_fraction
from .kernels import HalfSpaceKernel
from .nonlocal_solver import EquilibriumState, NonlocalSolver, SolverOptions

__all__ = ["ReferenceCompressionResult", "compress_packing", "heights_for_phi"]

_DEFAULT = object()


@dataclass(frozen=True)
class ReferenceCompressionResult:
    """Stress-phi curve of a quasi-static compression (one entry per requested height).

    Steps not reached (equilibrium lost) hold NaN and ``converged = False``.

    Attributes:
        heights: (S,) piston heights [m]; phi: (S,) volume fractions.
        stress: (S,) sigma_zz = piston force / (L_x L_y) [Pa]; platen_force: (S,) [N];
        bottom_force: (S,) force on the bottom wall [N] (equals platen_force in equilibrium).
        n_contacts: (S,) force-bearing particle-particle contacts; n_wall_contacts: (S,).
        coordination: (S,) mean force-bearing contacts per particle (walls included).
        n_rattlers: (S,) particles with < 4 force-bearing contacts.
        converged: (S,) bool; iterations: (S,) Newton iterations (summed over bisected
            sub-steps); gmres_iterations: (S,); residuals: (S,) final scaled residual max-norm;
        seconds: (S,) wall time per step.
        kernel: kernel name (``"none"`` for plain Hertz); youngs_modulus, poisson_ratio, gamma.
        lost: message of the :class:`EquilibriumLost` that ended the run, or ``None``.
        lost_step: index of that step, or ``None``.
        final_state: the last converged :class:`EquilibriumState`.
    """

    heights: np.ndarray
    phi: np.ndarray
    stress: np.ndarray
    platen_force: np.ndarray
    bottom_force: np.ndarray
    n_contacts: np.ndarray
    n_wall_contacts: np.ndarray
    coordination: np.ndarray
    n_rattlers: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    gmres_iterations: np.ndarray
    residuals: np.ndarray
    seconds: np.ndarray
    kernel: str
    youngs_modulus: float
    poisson_ratio: float
    gamma: float | None
    lost: str | None
    lost_step: int | None
    final_state: EquilibriumState | None

    def table(self) -> dict:
        """Columns as a dict of lists (CSV/JSON friendly)."""
        keys = [
            "heights",
            "phi",
            "stress",
            "platen_force",
            "bottom_force",
            "n_contacts",
            "n_wall_contacts",
            "coordination",
            "n_rattlers",
            "converged",
            "iterations",
            "gmres_iterations",
            "residuals",
            "seconds",
        ]
        return {k: np.asarray(getattr(self, k)).tolist() for k in keys}


def heights_for_phi(radii, box: ReferenceBox, phi) -> np.ndarray:
    """Piston heights (above the bottom wall) giving the volume fractions ``phi``."""
    vol = (4.0 / 3.0) * np.pi * np.sum(np.asarray(radii) ** 3)
    area = box.lengths[0] * box.lengths[1]
    return box.lower[2] + vol / (area * np.asarray(phi, dtype=float))


def compress_packing(
    positions,
    radii,
    box: ReferenceBox,
    youngs_modulus,
    poisson_ratio,
    kernel=_DEFAULT,
    platen_heights=None,
    *,
    wall_youngs_modulus=None,
    wall_poisson_ratio=0.5,
    contact_points="lens",
    options: SolverOptions | None = None,
    on_lost="stop",
    progress=None,
):
    """Quasi-static uniaxial compression with the nonlocal reference solver.

    Args:
        positions, radii: the packing (N,3), (N,) [m].
        box: walled :class:`ReferenceBox` (its upper z is replaced by each platen height).
        youngs_modulus, poisson_ratio: particle material [Pa], [-].
        kernel: influence kernel (default ``HalfSpaceKernel(gamma=1.0)``); ``None`` for
            plain Hertz (identical physics to a Hertz DEM run).
        platen_heights: sequence of piston heights [m]; step 0 is the equilibrium at the
            first height from the given positions (required).
        on_lost: ``"stop"`` (default) returns the curve up to the lost step (NaN after it,
            ``lost`` set); ``"raise"`` re-raises :class:`EquilibriumLost`.
        progress: optional callable ``progress(step_index)``.

    Returns:
        :class:`ReferenceCompressionResult`.
    """
    if kernel is _DEFAULT:
        kernel = HalfSpaceKernel(1.0)
    if box.periodic[2]:
        raise ValueError("compress_packing needs walls along z (the piston)")
    radii = np.asarray(radii, dtype=float)
    if platen_heights is None:
        raise ValueError("compress_packing: platen_heights is required")
    heights = np.asarray(platen_heights, dtype=float)
    if heights.ndim != 1 or heights.size == 0:
        raise ValueError("platen_heights must be a non-empty 1-D sequence")
    if np.any(heights <= box.lower[2]):
        raise ValueError("platen heights must lie above the bottom wall")
    solver = NonlocalSolver(
        radii,
        youngs_modulus,
        poisson_ratio,
        kernel,
        wall_youngs_modulus=wall_youngs_modulus,
        wall_poisson_ratio=wall_poisson_ratio,
        contact_points=contact_points,
        options=options,
    )
    boxes = [box.with_top(h) for h in heights]
    states, lost = solver.solve_path(positions, boxes, on_lost=on_lost, progress=progress)
    S = heights.size
    area = box.lengths[0] * box.lengths[1]

    def col(fn, dtype=float, fill=np.nan):
        out = np.full(S, fill, dtype=dtype)
        for k, st in enumerate(states):
            out[k] = fn(st)
        return out

    top = col(lambda s: s.wall_forces[5])
    res = ReferenceCompressionResult(
        heights=heights,
        phi=np.array([volume_fraction(radii, b) for b in boxes]),
        stress=top / area,
        platen_force=top,
        bottom_force=col(lambda s: s.wall_forces[4]),
        n_contacts=col(lambda s: s.n_contacts, int, -1),
        n_wall_contacts=col(lambda s: s.n_wall_contacts, int, -1),
        coordination=col(lambda s: s.coordination),
        n_rattlers=col(lambda s: s.n_rattlers, int, -1),
        converged=np.arange(S) < len(states),
        iterations=col(lambda s: s.iterations, int, -1),
        gmres_iterations=col(lambda s: s.gmres_iterations, int, -1),
        residuals=col(lambda s: s.residual),
        seconds=col(lambda s: s.seconds),
        kernel="none" if kernel is None else str(getattr(kernel, "name", type(kernel).__name__)),
        youngs_modulus=float(np.mean(youngs_modulus)),
        poisson_ratio=float(np.mean(poisson_ratio)),
        gamma=None if kernel is None else getattr(kernel, "gamma", None),
        lost=None if lost is None else str(lost),
        lost_step=None if lost is None else int(lost.step),
        final_state=states[-1] if states else None,
    )
    return res
