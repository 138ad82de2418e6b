"""mcdem.reference: the ground truth that verifies and calibrates the engine.

* :mod:`.kernels` — the half-space (Boussinesq) influence kernel of the multi-contact model
  (the same physics as the engine's ``boussinesq_influence``).
* :mod:`.nonlocal_solver` — the nonlocal quasi-static equilibrium of a whole packing
  (contacts, Newton–Krylov with a Schur-complement preconditioner, FIRE, the continuation
  path; unilateral contacts, lost-equilibrium detection).
* :mod:`.compress_packing` — the uniaxial compression protocol on the same footing as
  ``mcdem compress`` (same phi definition and piston stress).
* :mod:`.geometry` — :class:`ReferenceBox` and test packings.
* the single-sphere scikit-fem FEM (:mod:`.compression`, :mod:`.mesh`, :mod:`.forms`) and the
  finite-sphere kernel (:mod:`.influence`, :mod:`.sphere_kernel`), the same kernel averaged
  over the contact patches (:mod:`.patch_kernel`) and the simple-cubic lattice FEM and
  closures (:mod:`.lattice`).

Layer rule: pure Python on numpy, scipy and scikit-fem; imports nothing of mcdem above the
leaves (``mcdem.io``, ``mcdem.analysis``, ``mcdem.errors``). Named set-ups (the measured
hydrogel514 packing) live in :mod:`mcdem.scenes`, the command line in :mod:`mcdem.cli`.
"""

from .compress_packing import ReferenceCompressionResult, compress_packing, heights_for_phi
from .compression import Mode as CompressionMode
from .compression import (
    SphereCompressionResult,
    compression_mesh,
    default_refinement,
    sphere_compression,
)
from .geometry import ReferenceBox, jittered_fcc_packing, volume_fraction
from .influence import boussinesq_sphere, influence_function
from .kernels import HalfSpaceKernel, KernelGeometryError, sphere_closed_form
from .nonlocal_solver import (
    EquilibriumLost,
    EquilibriumState,
    NonlocalSolver,
    SolverOptions,
    wall_code,
)
from .patch_kernel import PatchSphereKernel
from .sphere_kernel import SphereKernel

__all__ = [
    "ReferenceCompressionResult",
    "compress_packing",
    "heights_for_phi",
    "CompressionMode",
    "SphereCompressionResult",
    "compression_mesh",
    "default_refinement",
    "sphere_compression",
    "ReferenceBox",
    "jittered_fcc_packing",
    "volume_fraction",
    "boussinesq_sphere",
    "influence_function",
    "HalfSpaceKernel",
    "KernelGeometryError",
    "sphere_closed_form",
    "EquilibriumLost",
    "EquilibriumState",
    "NonlocalSolver",
    "SolverOptions",
    "wall_code",
    "SphereKernel",
    "PatchSphereKernel",
]
