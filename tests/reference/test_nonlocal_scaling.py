"""Scaling of the nonlocal solver (issue: sparse assembly that scales to 10,000 particles).

A ~2,000-particle load step converges without the FIRE fallback, and the fill of the LU
factor of the 3N x 3N Schur complement (minimum degree on its pattern; a dense factor grows
as N^2) grows as N^1.69 between ~500 and ~2,000 particles: asserted below N^1.7 (and each
nnz to 1 %) on the factor of the converged equilibrium, which is deterministic, and the
Newton/GMRES iteration counts do not grow with N (robust on shared cores); the two wall times
are printed.

Why the converged equilibrium: SuperLU takes only diagonal pivots on this matrix (asserted:
perm_r == perm_c; the diagonal is >= 0.86 of its column's largest entry), so its fill is a
function of the pattern (the force-bearing contact graph) and the ordering alone, and the
final contact graph has no contact within 3e-5 radii of opening. The solver's own last
factor (``stats["nnz_LU"]``) is of whichever Newton iterate last refreshed the LU — a refresh
follows from GMRES counts, i.e. from last-bit differences between machines: its exponent was
1.695 on one machine and 1.72 on an AMD EPYC one (nnz 271,662 -> 3,061,896); it is printed,
not asserted."""

from __future__ import annotations

import numpy as np
import pytest

from mcdem.reference.geometry import jittered_fcc_packing
from mcdem.reference.nonlocal_solver import NonlocalSolver
from mcdem.reference.nonlocal_solver.contacts import Contacts, jacobian0, residual
from mcdem.reference.nonlocal_solver.newton import factor, schur

#: nnz(L) + nnz(U) of the converged equilibrium's factor at N = 500 and 2,048 (scipy 1.16/1.17)
FILL = {500: 270_024, 2048: 2_906_592}


def final_fill(s: NonlocalSolver, st) -> tuple[int, int]:
    """nnz(L) + nnz(U) of the solver's own factorisation (``newton.factor``: its ordering
    and pivot threshold, no shift) of the Schur complement at the converged equilibrium
    ``st``, and the number of off-diagonal pivots SuperLU took."""
    n = s.n
    C = Contacts(s, st.positions, st.box)
    F = s._guess_forces(C, st.positions, (st.pairs, st.forces))  # the state's forces on C
    R, g = residual(s, C, st.positions, np.concatenate([np.zeros(3 * n), F / s.fscale]), True)
    assert np.abs(R).max() <= 1e-8 * 10  # the equilibrium of this contact list
    lu = factor(s, schur(jacobian0(s, C, g)), 0.0)
    return lu.L.nnz + lu.U.nnz, int(np.count_nonzero(lu.perm_r != lu.perm_c))


def step(cells):
    # polydisperse fcc on its lattice sites in a tight walled box, then 0.2 % piston strain
    pos, rad, box = jittered_fcc_packing(
        cells, 0.01, polydispersity=0.02, jitter=0.0, overlap=0.01, seed=1
    )
    s = NonlocalSolver(rad, 23.3e3, 0.5, None)
    boxes = [box, box.with_top(box.upper[2] - 0.002 * (box.upper[2] - box.lower[2]))]
    states, lost = s.solve_path(boxes=boxes, positions=pos)
    assert lost is None
    stats = dict(s.stats)  # final_fill factors once more
    return rad.size, states, stats, final_fill(s, states[-1])


def test_step_scaling_500_to_2000():
    n1, st1, s1, (fill1, piv1) = step((5, 5, 5))
    n2, st2, s2, (fill2, piv2) = step((8, 8, 8))
    assert n2 >= 2000
    for st in (st1[-1], st2[-1]):
        assert st.residual <= 1e-8 * 10 and st.fire_steps == 0
        assert st.n_contacts > 4 * st.positions.shape[0]
    # diagonal pivots only: the fill depends on the contact graph and the ordering, not on
    # the values (module docstring)
    assert piv1 == 0 and piv2 == 0
    assert fill1 == pytest.approx(FILL[n1], rel=0.01) and fill2 == pytest.approx(FILL[n2], rel=0.01)
    ex = np.log(n2 / n1)
    assert np.log(fill2 / fill1) / ex < 1.7  # 1.685 measured; dense: 2
    # iteration counts do not grow with N (up to a few)
    assert st2[-1].iterations <= st1[-1].iterations + 4
    assert st2[-1].gmres_iterations <= 2 * st1[-1].gmres_iterations + 20
    # wall time of the continuation step is reported, not asserted: on the 2 shared cores
    # one refresh of the LU (a few seconds at N = 2000) in one run and not the other swings
    # the ratio by 10x (measured exponents 1.25 to 2.5)
    print(
        f"N {n1} -> {n2}: step {st1[-1].seconds:.2f} s -> {st2[-1].seconds:.2f} s, "
        f"nnz(LU) of the equilibrium {fill1} -> {fill2} "
        f"(exponent {np.log(fill2 / fill1) / ex:.3f}), of the solver's last factor "
        f"{s1['nnz_LU']} -> {s2['nnz_LU']} ({np.log(s2['nnz_LU'] / s1['nnz_LU']) / ex:.3f})"
    )
