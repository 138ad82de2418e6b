"""Regenerate the lattice FEM tables of mcdem.reference.lattice_fem:

* ``lattice_bcc.json``: a sphere in a body-centred-cubic lattice under isotropic compression,
  mesh levels 0 and 1 (the mesh-convergence evidence; ~25 min on 2 cores, level 1 dominates);
* ``lattice_sc_uniaxial.json``: a sphere in a simple-cubic lattice compressed along x with the
  lateral planes held, on the octant cell at level 0 (~10 min; level 1 of the octant exceeds
  SuperLU's memory, and the same local mesh on the isotropic problem is within 0.7 % of the
  wedge's level 1, tests/reference/test_lattice_fem.py).

    python reference/data/make_lattice_fem.py bcc|uniaxial

Per nu of NU_GRID and displacement d of the grid (per sphere, R = 1; the DEM pair overlap is
2 d R): the force F / (E R^2) and contact radius a / R of one contact of each kind (zero while
open) and the principal stresses. Small-strain linear elasticity (finite
strain is not modelled).
"""

import datetime
import json
import os
import sys
import time

import numpy as np

NU_GRID = (0.3, 0.4, 0.45, 0.49, 0.4999)

#: name -> (lattice, loading, displacements, mesh levels, output file)
TABLES = {
    "bcc": (
        "bcc",
        "isotropic",
        tuple(round(0.01 * k, 2) for k in range(1, 13)),  # phi 0.701 ... 0.998
        (0, 1),
        "lattice_bcc.json",
    ),
    "uniaxial": (
        "sc",
        "uniaxial",
        (0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20),  # phi 0.534 ... 0.654
        (0,),
        "lattice_sc_uniaxial.json",
    ),
}


def main(name):
    import scipy
    import skfem

    from mcdem.reference.lattice_fem import lattice_fem, lattice_phi, lattice_platens

    lattice, loading, ds, levels, fname = TABLES[name]
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), fname)
    plat = lattice_platens(lattice, loading)
    out = {
        "schema": "mcdem.lattice_fem/1",
        "lattice": lattice,
        "loading": loading,
        "problem": f"sphere in a {lattice} lattice, {loading} compression; contact kinds "
        + ", ".join(
            f"{p.name}: {p.count} planes at {p.ratio:.6g}{' (1 - d)' if p.moves else ' (held)'}"
            for p in plat
        )
        + "; E = R = 1; small-strain linear elasticity, Taylor-Hood P2-P1, exact unilateral "
        "contact on every kind (reference/lattice_fem.py)",
        "d": list(ds),
        "phi": [float(p) for p in lattice_phi(lattice, np.array(ds), loading)],
        "reference_level": max(levels),
        "force": {},
        "contact_radius": {},
        "stress": {},
        "seconds": {},
        "n_dofs": {},
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "skfem_version": skfem.__version__,
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "python": sys.version.split()[0],
    }
    for level in levels:
        for nu in NU_GRID:
            t = time.perf_counter()
            r = lattice_fem(lattice, nu, np.array(ds), refinement=level, loading=loading)
            key = f"level{level}/nu{nu:g}"
            lists = lambda dct: {k: [float(x) for x in v] for k, v in dct.items()}  # noqa: E731
            out["force"][key] = lists(r.force)
            out["contact_radius"][key] = lists(r.contact_radius)
            out["stress"][key] = [[float(x) for x in row] for row in r.stress]
            out["seconds"][key] = round(time.perf_counter() - t, 1)
            out["n_dofs"][key] = int(r.n_dofs)
            first = plat[0].name
            print(key, out["seconds"][key], "s", r.n_dofs, np.round(r.force[first], 5), flush=True)
            with open(path, "w") as fh:  # partial results survive an interruption
                json.dump(out, fh, indent=1)
    return path


if __name__ == "__main__":
    print(main(sys.argv[1] if len(sys.argv) > 1 else "bcc"))
