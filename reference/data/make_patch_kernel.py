"""Regenerate python/mcdem/data/patch_kernel.npz: the patch-averaged finite-sphere kernel of
the engine's ``MultiContact(kernel="sphere_patch")``.

    python reference/data/make_patch_kernel.py          (~1-2 min on 2 cores)

For each nu of the finite-sphere table (reference/data/sphere_kernel.npz) and each (theta,
alpha) of the grids below: the double Hertz-weighted mean <g(theta_xy)> over two patches of
chord radius alpha (R = 1) whose axes make the angle theta (``mcdem.reference.lattice.
patch_coupling``: g = Boussinesq on the sphere + the FEM's finite-size remainder), and the
own-patch mean of the remainder (``patch_self_term``). E = R = gamma = 1.

Stored: ``theta`` [rad] (0-180 deg every 1 deg), ``alpha`` (0-0.7 every 0.025), ``nu``,
``coupling[nu, theta, alpha]`` (the theta = 0 row holds the 1 deg values: the engine
never reads below 2 deg), ``self_reg[nu, alpha]`` = own-patch term - c_log ln alpha (alpha = 0:
the linear extrapolation of the first two nodes), ``c_log[nu]``, quadrature orders, versions.
"""

import datetime
import math
import os
import sys

import numpy as np

THETA = np.radians(np.arange(0.0, 181.0, 1.0))
ALPHA = np.arange(0.0, 0.7 + 1e-9, 0.025)
N_R, N_PHI = 6, 16


def main(path=None):
    import scipy

    from mcdem.reference.lattice import _angles, _patch_nodes, _rotate_to, patch_self_term
    from mcdem.reference.sphere_kernel import SphereKernel

    here = os.path.dirname(os.path.abspath(__file__))
    path = path or os.path.join(here, "..", "..", "python", "mcdem", "data", "patch_kernel.npz")
    k = SphereKernel()
    nus = np.asarray(k.nu_grid, dtype=float)
    coupling = np.empty((nus.size, THETA.size, ALPHA.size))
    self_reg = np.empty((nus.size, ALPHA.size))
    clog = np.array([float(k._clog_nu(v)) for v in nus])
    for ia, a in enumerate(ALPHA):
        if a == 0.0:
            th = np.maximum(THETA, THETA[1])
            for iv, v in enumerate(nus):
                coupling[iv, :, 0] = k.dimensionless(th, v)
            continue
        p1, w1 = _patch_nodes(a, N_R, N_PHI)
        angles = [_angles(p1, _rotate_to(p1, max(t, THETA[1]))) for t in THETA]
        for iv, v in enumerate(nus):
            for it, ang in enumerate(angles):
                g = k.dimensionless(ang.ravel(), v).reshape(ang.shape)
                coupling[iv, it, ia] = w1 @ g @ w1
            self_reg[iv, ia] = patch_self_term(a, v, k, n_r=N_R, n_phi=N_PHI) - clog[iv] * math.log(
                a
            )
        print(f"alpha={a:.3f} done", flush=True)
    self_reg[:, 0] = 2.0 * self_reg[:, 1] - self_reg[:, 2]
    np.savez_compressed(
        path,
        theta=THETA,
        alpha=ALPHA,
        nu=nus,
        coupling=coupling,
        self_reg=self_reg,
        c_log=clog,
        quadrature=np.array([N_R, N_PHI]),
        created=datetime.date.today().isoformat(),
        scipy_version=scipy.__version__,
        numpy_version=np.__version__,
        python=sys.version.split()[0],
    )
    return path


if __name__ == "__main__":
    print(main())
