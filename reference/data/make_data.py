"""Regenerate reference/data/sphere_kernel.npz (finite-sphere influence kernel table).

    python -m mcdem.reference.data.make_data        (or run this file directly)

For each nu of NU_GRID one axisymmetric FEM solve (reference/influence.py) gives the
normal surface displacement g(theta) of a unit pole load balanced by a uniform body
force (E = R = 1).  With the Boussinesq closed form g_B subtracted, the remainder
g - g_B = c_log(nu) ln(s) + smooth(theta), s = sin(theta/2): the log term (absent at
nu = 1/2) is fitted on theta in [2e-3, 3e-2] and the smooth rest is tabulated on
THETA_GRID (it is extrapolated to theta = 0 by the same fit).
"""

import datetime
import os
import sys

import numpy as np

KAPPA = 0.1
THETA_GRID = np.radians(
    np.concatenate([np.linspace(0.0, 10.0, 41)[:-1], np.linspace(10.0, 180.0, 171)])
)
NU_GRID = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.45, 0.49, 0.5])
FIT_RANGE = (2e-3, 3e-2)


def tabulate(nu, kappa=KAPPA):
    from mcdem.reference.influence import boussinesq_sphere, influence_function

    th, g, n = influence_function(nu, kappa=kappa)
    rem = g - boussinesq_sphere(th, nu)
    s = np.sin(0.5 * th)
    fit = (th > FIT_RANGE[0]) & (th < FIT_RANGE[1])
    A = np.stack([np.ones(fit.sum()), np.log(s[fit]), s[fit]], axis=1)
    c0, clog, c2 = np.linalg.lstsq(A, rem[fit], rcond=None)[0]
    smooth = rem - clog * np.log(s)
    table = np.interp(THETA_GRID, th, smooth)
    near = THETA_GRID < FIT_RANGE[1]
    sg = np.sin(0.5 * THETA_GRID[near])
    table[near] = c0 + c2 * sg
    return table, clog, n


def main(path=None):
    import scipy
    import skfem

    path = path or os.path.join(os.path.dirname(os.path.abspath(__file__)), "sphere_kernel.npz")
    rows, clogs, ndofs = [], [], []
    for nu in NU_GRID:
        t, c, n = tabulate(nu)
        rows.append(t)
        clogs.append(c)
        ndofs.append(n)
        print(f"nu={nu:.2f} c_log={c:+.5f} self={t[0]:+.5f} g(180)-gB={t[-1]:+.5f} dofs={n}")
    np.savez_compressed(
        path,
        theta=THETA_GRID,
        nu=NU_GRID,
        smooth=np.array(rows),
        c_log=np.array(clogs),
        n_dofs=np.array(ndofs),
        kappa=KAPPA,
        fit_range=np.array(FIT_RANGE),
        created=datetime.date.today().isoformat(),
        skfem_version=skfem.__version__,
        scipy_version=scipy.__version__,
        numpy_version=np.__version__,
        python=sys.version.split()[0],
    )
    return path


if __name__ == "__main__":
    print(main())
