"""mcdem.reference: the ground truth that verifies and calibrates the engine.

* :mod:`.kernels` — the half-space (Boussinesq) influence kernel of the multi-contact model
  (the same physics as the engine's ``boussinesq_influence``).
* :mod:`.nonlocal_solver` — the nonlocal quasi-static equilibrium of a whole packing
  (Newton–Krylov on the force-balance residual, unilateral contacts, lost-equilibrium
  detection).
* :mod:`.compress_packing` — the uniaxial compression protocol on the same footing as
  ``mcdem compress`` (same phi definition and piston stress).
* the single-sphere scikit-fem FEM and the finite-sphere kernel (``sphere_compression``,
  ``SphereKernel``), when present.

Pure Python on numpy, scipy and scikit-fem.
"""

from .compress_packing import CompressionResult, compress_hydrogel514, compress_packing, heights_for_phi
from .kernels import HalfSpaceKernel, KernelGeometryError, sphere_closed_form
from .nonlocal_solver import EquilibriumLost, EquilibriumState, NonlocalSolver, SolverOptions, wall_code
from .packing import Box as ReferenceBox
from .packing import (find_hydrogel514, hydrogel514_box, jittered_fcc_packing, load_hydrogel514,
                      volume_fraction)

__all__ = [
    "CompressionResult", "compress_hydrogel514", "compress_packing", "heights_for_phi",
    "HalfSpaceKernel", "KernelGeometryError", "sphere_closed_form", "EquilibriumLost",
    "EquilibriumState", "NonlocalSolver", "SolverOptions", "wall_code", "ReferenceBox",
    "find_hydrogel514", "hydrogel514_box", "jittered_fcc_packing", "load_hydrogel514",
    "volume_fraction",
]

try:  # single-sphere FEM + finite-sphere kernel (scikit-fem)
    from .compression import CompressionResult as SphereCompressionResult  # noqa: F401
    from .compression import Mode as CompressionMode  # noqa: F401
    from .compression import compression_mesh, default_refinement, sphere_compression  # noqa: F401

    __all__ += ["SphereCompressionResult", "CompressionMode", "compression_mesh",
                "default_refinement", "sphere_compression"]
except ImportError:  # pragma: no cover - module not written yet
    pass
try:
    from .influence import boussinesq_sphere, influence_function  # noqa: F401
    from .sphere_kernel import SphereKernel  # noqa: F401

    __all__ += ["SphereKernel", "boussinesq_sphere", "influence_function"]
except ImportError:  # pragma: no cover
    pass
