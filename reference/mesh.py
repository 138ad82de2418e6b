"""Graded simplex meshes of the unit sphere's symmetry cells (no gmsh).

A tensor grid of the box ``[0, 1]^dim`` (or ``[0, 1] x [-1, 1]``) is mapped onto the
ball by the radial map

    x  ->  x * |x|_inf / |x|_2,                                            (1)

which sends the faces ``|x|_inf = 1`` onto the unit sphere and keeps the planes
``x_i = 0`` fixed (they are the symmetry planes).  The mesh is then refined locally
(red-green-blue in 2D, bisection in 3D, both from scikit-fem) until every element
diameter is below a target size ``h(x)``; after each pass the new nodes on curved
boundary facets are projected radially back onto the sphere.

Dimensionless: radius R = 1.  In 2D the coordinates are (r, z) of the meridian half
plane (axisymmetric models).
"""

import numpy as np
from skfem import MeshTet, MeshTri

__all__ = ["graded_ball_cell", "element_diameters", "sphere_facets"]

_EDGES = {3: ((0, 1), (1, 2), (0, 2)), 4: ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))}


def element_diameters(mesh):
    """Longest edge of each element, shape (nelems,)."""
    p, t = mesh.p, mesh.t
    return np.max([np.linalg.norm(p[:, t[i]] - p[:, t[j]], axis=0)
                   for i, j in _EDGES[t.shape[0]]], axis=0)


def sphere_facets(mesh, planes, tol=1e-10):
    """Boundary facets on the sphere: not lying in any symmetry plane ``x_i = 0``."""
    bf = mesh.boundary_facets()
    xf = mesh.p[:, mesh.facets[:, bf]]            # (dim, nverts_per_facet, nbf)
    on_plane = np.zeros(bf.size, dtype=bool)
    for i in planes:
        on_plane |= np.all(np.abs(xf[i]) < tol, axis=0)
    return bf[~on_plane]


def _project(mesh, planes):
    p = mesh.p.copy()
    nodes = np.unique(mesh.facets[:, sphere_facets(mesh, planes)])
    p[:, nodes] /= np.linalg.norm(p[:, nodes], axis=0)
    return type(mesh)(np.ascontiguousarray(p), np.ascontiguousarray(mesh.t))


def graded_ball_cell(dim, h, full_z=False, n0=5, max_passes=60):
    """Mesh of a symmetry cell of the unit ball, graded to the target size ``h(x)``.

    Parameters
    ----------
    dim : 2 or 3
        2: the quarter disc r >= 0, z >= 0 (or the half disc r >= 0 if ``full_z``);
        3: the octant x, y, z >= 0.
    h : callable
        Target element diameter, ``h(x) -> (n,)`` for points ``x`` of shape (dim, n).
    full_z : bool
        2D only: keep z in [-1, 1] (only r = 0 is a symmetry line).
    n0 : int
        Points per unit length of the initial tensor grid.
    """
    lo = np.linspace(0.0, 1.0, n0)
    if dim == 2:
        z = np.linspace(-1.0, 1.0, 2 * n0 - 1) if full_z else lo
        mesh = MeshTri.init_tensor(lo, z)
        planes = (0,) if full_z else (0, 1)
    elif dim == 3:
        mesh = MeshTet.init_tensor(lo, lo, lo)
        planes = (0, 1, 2)
    else:
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    p = mesh.p
    n2 = np.linalg.norm(p, axis=0)
    scale = np.divide(np.abs(p).max(axis=0), n2, out=np.ones_like(n2), where=n2 > 0)
    mesh = _project(type(mesh)(p * scale, np.ascontiguousarray(mesh.t)), planes)
    for _ in range(max_passes):
        centroid = mesh.p[:, mesh.t].mean(axis=1)
        marked = np.nonzero(element_diameters(mesh) > h(centroid))[0]
        if marked.size == 0:
            break
        mesh = _project(mesh.refined(marked), planes)
    else:
        raise RuntimeError("graded_ball_cell: target size not reached")
    return mesh, planes
