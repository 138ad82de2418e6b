"""Types of the nonlocal solver: options, the converged state, the lost-equilibrium error and
the wall codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import ReferenceBox

__all__ = ["wall_code", "EquilibriumLost", "SolverOptions", "EquilibriumState", "StepFailed"]

_AXES = "xyz"


def wall_code(axis: int, upper: bool) -> int:
    """Negative particle index used for walls in ``EquilibriumState.pairs``:
    ``-1 - (2 axis + upper)``: -1 x-lower, -2 x-upper, ..., -6 z-upper (the piston)."""
    return -1 - (2 * axis + int(upper))


def _wall_name(code: int) -> str:
    k = -1 - code
    return f"{_AXES[k // 2]}-{'upper' if k % 2 else 'lower'} wall"


class EquilibriumLost(RuntimeError):
    """No equilibrium could be found at a load step.

    Attributes:
        step: index of the load step (in the caller's list of boxes/heights).
        box: the target :class:`ReferenceBox` of that step.
        contacts: (k, 2) particle index pairs of the contacts with the largest contact-law
            residual (negative second index: a wall, see :func:`wall_code`).
        particles: indices of the particles with the largest force-balance residual.
        residual: scaled max-norm of the residual at the best iterate.
        reason: what failed (stagnation, divergence, non-finite values, ...).
    """

    def __init__(self, step, box, contacts, particles, residual, reason):
        self.step = step
        self.box = box
        self.contacts = np.asarray(contacts)
        self.particles = np.asarray(particles)
        self.residual = float(residual)
        self.reason = reason
        names = ", ".join(f"({i}, {j if j >= 0 else _wall_name(j)})" for i, j in self.contacts[:5])
        super().__init__(
            f"equilibrium lost at load step {step} (box upper {np.round(box.upper, 6).tolist()}): "
            f"{reason}; scaled residual {residual:.3e}; worst contacts [{names}]; worst "
            f"particles {self.particles[:5].tolist()}"
        )


@dataclass(frozen=True)
class SolverOptions:
    """Tolerances and limits of :class:`NonlocalSolver` (see the module docstring)."""

    rtol: float = 1e-8
    atol_force: float = 1e-12  # in units of E l^2
    max_newton: int = 60
    gmres_rtol_max: float = 0.1  # Eisenstat-Walker forcing term bounds
    gmres_rtol_min: float = 1e-10
    gmres_maxiter: int = 200
    mu_initial: float = 1e-10
    mu_max: float = 1e4
    skin: float = 0.15  # candidate-contact skin, in mean radii
    max_bisections: int = 6
    max_overlap: float = 1.0  # effective overlap / smaller radius beyond which a solve diverged
    max_list_rebuilds: int = 4
    fire_max_steps: int = 20000
    fire_sweeps: int = 2
    fire_kernel_refresh: int = 10  # FIRE reuses the kernel values for this many steps
    fire_rtol: float = 1e-3  # first FIRE pass stops at this relative residual, then Newton
    fire_first: str = "auto"  # "auto": FIRE before Newton after a far Newton stall (see the
    #                           module docstring); "always" / "never"
    newton_budget: int = 5  # Newton iterations allowed to cut the residual 10x (else FIRE)
    lm_rungs: int = 2  # Levenberg-Marquardt shift increases per Newton iteration (else FIRE)
    fire_first_rtol: float = 1e-2  # "auto": a Newton stall above this relative residual
    #                                makes the next solve relax first
    ordering: str = "MMD_AT_PLUS_A"  # SuperLU column ordering of the 3N x 3N Schur complement
    mu_jump: float = (
        1e-4  # first LM shift after a failed step, x median |diag| of the Schur complement
    )
    refactor_gmres: int = 12  # refresh the (reused) LU when GMRES needs more iterations
    d_sweeps: int = 2  # Jacobi sweeps on the nonlocal contact block inside the preconditioner


@dataclass(frozen=True)
class EquilibriumState:
    """A converged equilibrium.

    Attributes:
        positions: (N, 3) [m].
        box: the :class:`ReferenceBox`.
        pairs: (M, 2) candidate contacts (i, j); j < 0 is a wall (:func:`wall_code`).
        forces: (M,) normal forces [N] (0 for open candidates).
        overlaps: (M,) geometric overlaps [m]; effective_overlaps: (M,) with the nonlocal terms.
        normals: (M, 3) unit normals pointing into particle i.
        wall_forces: (6,) total force on each wall (x-lo, x-hi, ..., z-hi) [N], compressive
            positive.
        n_contacts: force-bearing particle-particle contacts; n_wall_contacts likewise.
        n_rattlers: particles with fewer than 4 force-bearing contacts (walls included).
        iterations: Newton iterations of the last solve; residual: its scaled max-norm.
    """

    positions: np.ndarray
    box: ReferenceBox
    pairs: np.ndarray
    forces: np.ndarray
    overlaps: np.ndarray
    effective_overlaps: np.ndarray
    normals: np.ndarray
    wall_forces: np.ndarray
    n_contacts: int
    n_wall_contacts: int
    n_rattlers: int
    iterations: int
    residual: float
    gmres_iterations: int = 0
    seconds: float = 0.0
    fire_steps: int = 0

    @property
    def coordination(self) -> float:
        """Mean number of force-bearing contacts per particle (walls included)."""
        n = self.positions.shape[0]
        return (2.0 * self.n_contacts + self.n_wall_contacts) / n


class StepFailed(Exception):
    """A Newton phase that did not converge (internal; the solver falls back or raises
    :class:`EquilibriumLost`)."""

    def __init__(self, reason, state, divergence=False):
        super().__init__(reason)
        self.reason = reason
        self.divergence = divergence
        self.state = state  # (contacts, z, R) of the best iterate
