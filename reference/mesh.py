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

:func:`graded_ball_wedge` meshes the 1/48 cubic-symmetry wedge x >= y >= z >= 0 of the
ball instead: the straight tetrahedron (0, e_x, (e_x + e_y)/sqrt 2,
(e_x + e_y + e_z)/sqrt 3) is refined uniformly, mapped onto the curved wedge by the
radial map x -> x (n.x) / (c |x|) (n.x = c: its flat outer face; rays through the
origin, hence the three symmetry planes, are kept) and then graded as above.
"""

import numpy as np
from skfem import MeshTet, MeshTri

__all__ = [
    "graded_ball_cell",
    "graded_ball_wedge",
    "element_diameters",
    "sphere_facets",
    "WEDGE_NORMALS",
    "plane_normals",
    "min_dihedral_angles",
]

#: unit normals of the three mirror planes of the wedge x >= y >= z >= 0
WEDGE_NORMALS = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, -1.0], [1.0, -1.0, 0.0]]) / np.sqrt(
    [[1.0], [2.0], [2.0]]
)

_EDGES = {3: ((0, 1), (1, 2), (0, 2)), 4: ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))}


def element_diameters(mesh):
    """Longest edge of each element, shape (nelems,)."""
    p, t = mesh.p, mesh.t
    return np.max(
        [np.linalg.norm(p[:, t[i]] - p[:, t[j]], axis=0) for i, j in _EDGES[t.shape[0]]], axis=0
    )


def plane_normals(planes, dim):
    """Unit normals (k, dim) of symmetry planes through the origin given either as axis
    indices i (the plane x_i = 0) or as normal vectors."""
    rows = []
    for m in planes:
        if np.ndim(m) == 0:
            e = np.zeros(dim)
            e[int(m)] = 1.0
            rows.append(e)
        else:
            m = np.asarray(m, dtype=float)
            rows.append(m / np.linalg.norm(m))
    return np.array(rows).reshape(-1, dim)


def sphere_facets(mesh, planes, tol=1e-10):
    """Boundary facets on the sphere: not lying in any symmetry plane (``planes``: axis
    indices i of the planes x_i = 0, or plane normals, see :func:`plane_normals`)."""
    bf = mesh.boundary_facets()
    xf = mesh.p[:, mesh.facets[:, bf]]  # (dim, nverts_per_facet, nbf)
    on_plane = np.zeros(bf.size, dtype=bool)
    for m in plane_normals(planes, mesh.dim()):
        on_plane |= np.all(np.abs(np.einsum("i,ijk->jk", m, xf)) < tol, axis=0)
    return bf[~on_plane]


def min_dihedral_angles(mesh):
    """Smallest dihedral angle (degrees) of each tetrahedron, and its signed volume."""
    p = mesh.p[:, mesh.t]  # (3, 4, nelems)
    vol = (
        np.einsum(
            "ik,ik->k", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], axis=0), p[:, 3] - p[:, 0]
        )
        / 6.0
    )
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    normals = []
    for a, b, c in faces:
        n = np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a], axis=0)
        normals.append(n / np.linalg.norm(n, axis=0))
    ang = []
    for i in range(4):
        for j in range(i + 1, 4):
            cos = np.abs(np.einsum("ik,ik->k", normals[i], normals[j]))
            ang.append(180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    ang = np.min(np.array(ang), axis=0)
    return np.minimum(ang, 180.0 - ang), vol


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
    return _grade(mesh, planes, h, max_passes, "graded_ball_cell"), planes


def _grade(mesh, planes, h, max_passes, who):
    """Local refinement until every element diameter is below ``h(centroid)``; new nodes on
    the curved boundary are projected back onto the sphere after each pass."""
    for _ in range(max_passes):
        centroid = mesh.p[:, mesh.t].mean(axis=1)
        marked = np.nonzero(element_diameters(mesh) > h(centroid))[0]
        if marked.size == 0:
            return mesh
        mesh = _project(mesh.refined(marked), planes)
    raise RuntimeError(f"{who}: target size not reached")


def graded_ball_wedge(h, n_uniform=2, max_passes=60):
    """Mesh of the 1/48 wedge x >= y >= z >= 0 of the unit ball, graded to ``h(x)``.

    Returns ``(mesh, normals)``, ``normals`` (3, 3): the unit normals of the mirror
    planes z = 0, y = z and x = y (:data:`WEDGE_NORMALS`).  ``n_uniform`` uniform
    refinements of the straight tetrahedron precede the radial map onto the ball.
    """
    verts = np.array(
        [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0] / np.sqrt(2.0),
            [1.0, 1.0, 1.0] / np.sqrt(3.0),
        ]
    ).T
    mesh = MeshTet(np.ascontiguousarray(verts), np.array([[0], [1], [2], [3]]))
    mesh = mesh.refined(int(n_uniform))
    a, b, c = verts[:, 1], verts[:, 2], verts[:, 3]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    c0 = float(n @ a)  # outer flat face: n.x = c0
    p = mesh.p
    r = np.linalg.norm(p, axis=0)
    scale = np.divide(p.T @ n, c0 * r, out=np.ones_like(r), where=r > 0)
    planes = WEDGE_NORMALS
    mesh = _project(MeshTet(np.ascontiguousarray(p * scale), np.ascontiguousarray(mesh.t)), planes)
    return _grade(mesh, planes, h, max_passes, "graded_ball_wedge"), planes
