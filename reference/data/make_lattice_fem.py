"""Regenerate the lattice FEM tables of mcdem.reference.lattice_fem:

* ``lattice_bcc.json``: a sphere in a body-centred-cubic lattice under isotropic compression,
  mesh levels 0 and 1 (the mesh-convergence evidence; ~25 min on 2 cores, level 1 dominates);
* ``lattice_sc_uniaxial.json``: a sphere in a simple-cubic lattice compressed along x with the
  lateral planes held, on the octant cell at level 0 (~10 min; level 1 of the octant exceeds
  SuperLU's memory, and the same local mesh on the isotropic problem is within 0.7 % of the
  wedge's level 1, tests/reference/test_lattice_fem.py);
* ``lattice_sc_finite.json``, ``lattice_bcc_finite.json``: the isotropic simple- and
  body-centred-cubic lattices with a finite-strain neo-Hookean sphere (same E and nu at small
  strain), level 0, with the small-strain forces on the same mesh beside them.

    python reference/data/make_lattice_fem.py bcc|uniaxial|sc_finite|bcc_finite [--mesh-check]

Per nu of NU_GRID and displacement d of the grid (per sphere, R = 1; the DEM pair overlap is
2 d R): the force F / (E R^2) and contact radius a / R of one contact of each kind (zero while
open) and the principal stresses.
"""

import datetime
import functools
import json
import os
import sys
import time

import numpy as np

NU_GRID = (0.3, 0.4, 0.45, 0.49, 0.4999)

#: name -> (lattice, loading, displacements, mesh levels, output file[, strain])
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
    # finite strain (neo-Hookean): each level's small-strain forces on the same mesh are stored
    # beside (``force_small``), so that their ratio carries no discretisation difference
    "sc_finite": (
        "sc",
        "isotropic",
        (0.01, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16),  # phi 0.540 ... 0.883
        (0,),
        "lattice_sc_finite.json",
        "finite",
    ),
    "bcc_finite": (
        "bcc",
        "isotropic",
        tuple(round(0.01 * k, 2) for k in range(1, 11)),  # phi 0.701 ... 0.933
        (0,),
        "lattice_bcc_finite.json",
        "finite",
    ),
}


def main(name, mesh_check=False):
    import scipy
    import skfem

    from mcdem.reference.lattice_fem import lattice_fem, lattice_phi, lattice_platens

    lattice, loading, ds, levels, fname, *rest = TABLES[name]
    strain = rest[0] if rest else "small"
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
        + "; E = R = 1; "
        + (
            "small-strain linear elasticity"
            if strain == "small"
            else "finite-strain neo-Hookean solid (mixed u-p, reference/hyperelastic.py; "
            "force_small: the small-strain solve on the same mesh)"
        )
        + ", Taylor-Hood P2-P1, exact unilateral contact on every kind (reference/lattice_fem.py)",
        "strain": strain,
        "d": list(ds),
        "phi": [float(p) for p in lattice_phi(lattice, np.array(ds), loading)],
        "reference_level": max(levels),
        "force": {},
        "contact_radius": {},
        "stress": {},
        "iterations": {},
        "seconds": {},
        "n_dofs": {},
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "skfem_version": skfem.__version__,
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "python": sys.version.split()[0],
    }
    done = _resumable(path, out)
    for level in levels:
        for nu in NU_GRID:
            key = f"level{level}/nu{nu:g}"
            if key in done:
                print(key, "kept from", path, flush=True)
                continue
            t = time.perf_counter()
            r, reached, stop = _solve_to_the_end(lattice, nu, ds, level, loading, strain)
            pad = len(ds) - reached
            lists = functools.partial(_padded, pad=pad)
            out["force"][key] = lists(r.force)
            out["iterations"][key] = [int(i) for i in r.iterations] + [None] * pad
            if strain != "small":
                small = lattice_fem(lattice, nu, ds[:reached], refinement=level, loading=loading)
                out.setdefault("force_small", {})[key] = lists(small.force)
            if stop:
                out.setdefault("stopped", {})[key] = stop
            out["contact_radius"][key] = lists(r.contact_radius)
            out["stress"][key] = [[float(x) for x in row] for row in r.stress] + [None] * pad
            out["seconds"][key] = round(time.perf_counter() - t, 1)
            out["n_dofs"][key] = int(r.n_dofs)
            first = plat[0].name
            print(
                key,
                out["seconds"][key],
                "s",
                r.n_dofs,
                np.round(r.force[first], 5),
                stop,
                flush=True,
            )
            with open(path, "w") as fh:  # partial results survive an interruption
                json.dump(out, fh, indent=1)
    if mesh_check and name in MESH_CHECK:
        out["mesh_check"] = out.get("mesh_check") or _mesh_check(name, lattice, loading, ds)
        with open(path, "w") as fh:
            json.dump(out, fh, indent=1)
    return path


def _padded(dct, pad):
    """{kind: list of float} with ``pad`` Nones for the grid points beyond where it stopped."""
    return {k: [float(x) for x in v] + [None] * pad for k, v in dct.items()}


def _resumable(path, out):
    """The entries of an earlier run of the same table at ``path`` (same grid, strain and
    problem), copied into ``out``: a rerun computes only what is missing."""
    if not os.path.exists(path):
        return set()
    with open(path) as fh:
        old = json.load(fh)
    if any(old.get(k) != out[k] for k in ("d", "strain", "problem")):
        return set()
    for k in ("force", "force_small", "contact_radius", "stress", "iterations", "seconds"):
        out.setdefault(k, {}).update(old.get(k, {}))
    for k in ("n_dofs", "stopped"):
        if k in old:
            out.setdefault(k, {}).update(old[k])
    if "mesh_check" in old:
        out["mesh_check"] = old["mesh_check"]
    out["created"] = old.get("created", out["created"])
    return set(old.get("force", {}))


def _solve_to_the_end(lattice, nu, ds, level, loading, strain):
    """(result, number of grid points reached, reason it stopped or None): where a contact
    reaches its candidate cap or the finite-strain solve finds no equilibrium, the grid is
    cut before that d (the mesh depends on the first d only, so the rest is unchanged)."""
    import re

    from mcdem.reference.lattice_fem import lattice_fem

    n, stop = len(ds), None
    while n > 0:
        try:
            r = lattice_fem(
                lattice, nu, np.array(ds[:n]), refinement=level, loading=loading, strain=strain
            )
            return r, n, stop
        except RuntimeError as e:
            stop = str(e)
            m = re.search(r"d/R = ([0-9.eE+-]+)", stop)
            at = float(m.group(1)) if m else ds[n - 1]
            n = min(n - 1, int(np.searchsorted(np.asarray(ds), at, side="left")))
    raise RuntimeError(f"no grid point solved: {stop}")


#: the finite-strain tables' mesh check (``--mesh-check``): level 1 at these nu on the grid's
#: ends and middle (simple cubic only: the body-centred wedge at level 1 has 70k dofs). Not in
#: the stored table: on the shared 2-core machine it ran 63 min without finishing and was
#: stopped (the level-1 factorisation and the ~500 condensation solves per Newton iterate).
MESH_CHECK = {"sc_finite": {"level": 1, "nu": (0.49,)}}


def _mesh_check(name, lattice, loading, ds):
    """Level-1 forces, finite and small strain, at MESH_CHECK's nu on (d_min, d_mid, d_max)
    (the same ends as the table, so the same grading): the finite/small ratio on the finer
    mesh against the stored level's."""
    from mcdem.reference.lattice_fem import lattice_fem

    spec = MESH_CHECK[name]
    sub = np.array([ds[0], ds[len(ds) // 2], ds[-1]])
    check = {"level": spec["level"], "d": [float(x) for x in sub], "force": {}}
    check["force_small"], check["seconds"] = {}, {}
    for nu in spec["nu"]:
        t = time.perf_counter()
        kw = dict(refinement=spec["level"], loading=loading)
        fin = lattice_fem(lattice, nu, sub, strain="finite", **kw)
        small = lattice_fem(lattice, nu, sub, **kw)
        key = f"nu{nu:g}"
        check["force"][key] = _padded(fin.force, 0)
        check["force_small"][key] = _padded(small.force, 0)
        check["seconds"][key] = round(time.perf_counter() - t, 1)
        print("mesh check", key, check["seconds"][key], "s", flush=True)
    return check


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--mesh-check"]
    print(main(args[0] if args else "bcc", mesh_check="--mesh-check" in sys.argv))
