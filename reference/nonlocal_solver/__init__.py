"""Nonlocal quasi-static equilibrium of a packing of soft, frictionless spheres.

Modules: :mod:`.types` (options, state, errors), :mod:`.contacts` (candidate list,
geometry, kernel values, residual and Jacobian blocks), :mod:`.newton` (Schur-complement
preconditioner, Newton–Krylov), :mod:`.fire` (relaxation), :mod:`.path` (continuation),
:mod:`.solver` (the :class:`NonlocalSolver` and its Newton/FIRE policy).

Physics.  For positions ``x`` (3N unknowns) every contact ``c``
between particles ``i`` and ``j`` (or between particle ``i`` and a rigid wall) carries a
normal force

    F_c = f(delta_c(x) + w_{i,c} + w_{j,c}),   w_{i,c} = sum_{k in C(i), k != c} K_i(k->c) F_k
                                                        (+ K_i.self_term(a_c) * F_c),

with ``f`` the Hertz law ``(4/3) E* sqrt(R*) max(delta, 0)^{3/2}`` (``E*`` from both
materials; a wall is rigid unless ``wall_youngs_modulus`` is given, with ``R* = r_i``) and
``K_i`` an influence kernel (:class:`~mcdem.reference.kernels.HalfSpaceKernel`,
``SphereKernel``, any object with that interface, or ``None`` for plain Hertz).  The
contact point is the middle of the overlap segment on the line of centres (particle
pair; the middle of the gap for a not-yet-touching candidate) or the wall point closest
to the centre (wall).  Walls get the correction on the particle side only.  Equilibrium:
``sum_c F_c n_c = 0`` for every particle (``n_c`` pointing into the particle).

Method.  The forces are carried as unknowns next to the positions, so each load step is
one smooth nonlinear system ``R(x, F) = 0`` with

    R_x = sum_c F_c n_c                         (3N rows, force balance)
    R_F = F - f(delta(x) + K(x) F)              (M rows, the nonlocal contact law)

(``f`` is C^1 at zero overlap, so the unilateral active set is handled by the ``max``
inside ``f`` and may change freely between iterations).  It is solved by a
**Newton-Krylov** method: GMRES on the Jacobian-vector product (analytic for plain Hertz,
where the analytic Jacobian below is exact; a forward difference of ``R`` with a kernel,
which adds the geometric dependence of the kernel) preconditioned by a block LU of the
analytic Jacobian without that dependence,

    [ A = sum F dn/dx        B = N        ]
    [ Cb = -diag(f') d delta/dx   D = I - diag(f') K ],

in which the force unknowns are eliminated: ``S = A - mu I - B diag(D)^-1 Cb`` is the
3N x 3N stiffness-like Schur complement (sparsity of the contact graph; exact for plain
Hertz, ``D = I``), factorised by SuperLU with a minimum-degree ordering on ``S^T + S``;
the nonlocal off-diagonal of ``D`` is applied by Jacobi sweeps in the back-substitution.
The factor is reused across Newton iterations and load steps (its size does not depend on
the contact list) and refreshed when GMRES needs more than ``refactor_gmres`` iterations
or a step fails.  Globalisation: a **Levenberg-Marquardt shift** ``-mu I`` on the position
block (the force balance Jacobian is negative semi-definite, so the shift moves its
eigenvalues away from zero and tends to the force direction, a descent direction of the
elastic energy) and an Armijo backtracking line search on ``|R|^2``.  Positions and forces
are scaled by the mean radius ``l`` and by ``E l^2``.

Rattlers (particles with fewer than four force-bearing contacts, or none) make the
position block singular.  They are **regularised, not pinned**: the LM shift makes the
linear system non-singular and picks the minimum-motion step in the null directions;
the converged state is a root of the *unshifted* residual (the shift never enters
``R``), so rattlers simply stay where they are (or move until their last contacts
open).  Their number is reported per step.

Convergence (per load step): ``max|R_x| <= rtol * F_ref`` and ``max|R_F| <= rtol * F_ref``,
``F_ref = max(max_c F_c, atol_force)``; ``rtol = 1e-8`` by default, ``atol_force =
1e-12 E l^2``.

Globalisation policy (measured on hydrogel514, plain Hertz: the near-jamming packing makes
Newton steps dominated by soft modes -- particles with four contacts, one of them nearly
open -- up to 100 radii long, so continuation steps stall under the line search and need
FIRE): a Newton phase that does not cut the residual 10x within ``newton_budget``
iterations, or needs more than ``lm_rungs`` shift increases in one iteration, hands over
to FIRE at once; when Newton alone stalled far from the root (relative residual above
``fire_first_rtol`` = 1e-2) the next solve relaxes first, and so on while solves need FIRE
(``fire_first = "auto"``; every fourth solve tries Newton alone again). FIRE starts from
the same predictor either way, so the equilibrium reached is the same; the saving is the
failed Newton phase (hydrogel514, 3 steps: 70 -> 21 LU factorisations).

Load steps are solved from the previous equilibrium (continuation: affine predictor of
the positions, previous forces).  A step that fails is bisected (``max_bisections``).
When even the smallest increment fails -- no solution of the fixed point, divergence,
stagnation -- :class:`EquilibriumLost` is raised, naming the step, the worst contacts
and particles and the residual.  The candidate contact list (pairs closer than
``skin`` and walls) is built with a KD-tree at the start of each step and checked at the
end: a candidate that was missed but would carry force restarts the step.
"""

from .solver import NonlocalSolver
from .types import EquilibriumLost, EquilibriumState, SolverOptions, wall_code

__all__ = ["EquilibriumLost", "EquilibriumState", "NonlocalSolver", "SolverOptions", "wall_code"]
