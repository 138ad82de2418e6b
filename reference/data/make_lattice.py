"""Regenerate reference/data/lattice_sc.json: the FEM contact force of a sphere in a
simple-cubic lattice under isotropic compression (mcdem.reference.lattice.sc_fem_force),
at the default mesh and one refinement finer (the mesh-convergence evidence).

    python reference/data/make_lattice.py          (~12 min on 2 cores, level 1 dominates)

Forces F / (E R^2) at platen displacements D_GRID (pair overlap 2 d R), for each nu of
NU_GRID; small-strain linear elasticity (finite strain is not modelled).
"""

import datetime
import json
import os
import sys
import time

import numpy as np

NU_GRID = (0.3, 0.4, 0.45, 0.49, 0.4999)
D_GRID = (0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18)
LEVELS = (0, 1)


def main(path=None):
    import scipy
    import skfem

    from mcdem.reference.compression import default_refinement
    from mcdem.reference.lattice import sc_fem_force, sc_phi

    path = path or os.path.join(os.path.dirname(os.path.abspath(__file__)), "lattice_sc.json")
    out = {
        "schema": "mcdem.lattice_sc/1",
        "problem": "sphere in a simple-cubic lattice, isotropic compression: one sphere between "
        "six rigid frictionless platens x, y, z = +-(1 - d); E = R = 1; small-strain linear "
        "elasticity, Taylor-Hood P2-P1, exact unilateral contact (reference/compression.py, "
        "mode hydrostatic)",
        "d": list(D_GRID),
        "phi": [float(p) for p in sc_phi(np.array(D_GRID))],
        "default_level": int(default_refinement("hydrostatic")),
        "reference_level": max(LEVELS),
        "force": {},
        "seconds": {},
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "skfem_version": skfem.__version__,
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "python": sys.version.split()[0],
    }
    for level in LEVELS:
        for nu in NU_GRID:
            t = time.perf_counter()
            f = sc_fem_force(nu, np.array(D_GRID), refinement=level)
            key = f"level{level}/nu{nu:g}"
            out["force"][key] = [float(x) for x in f]
            out["seconds"][key] = round(time.perf_counter() - t, 1)
            print(key, out["seconds"][key], "s", np.round(f, 5), flush=True)
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
    return path


if __name__ == "__main__":
    print(main())
