"""Type stubs of the compiled engine module (internal; use the mcdem package)."""

from typing import Any

import numpy as np

class InputError(ValueError): ...

class NormalLaw:
    hooke: NormalLaw
    hertz: NormalLaw

class MCMode:
    explicit: MCMode
    implicit: MCMode

class MprScope:
    sum: MprScope
    term: MprScope

class MprSide:
    per_side: MprSide
    combined: MprSide

class MprSign:
    signed: MprSign
    absolute: MprSign

class MprAction:
    fallback: MprAction
    cap: MprAction

class MCContactPoints:
    lens: MCContactPoints
    surface: MCContactPoints

class MCKernel:
    halfspace: MCKernel
    sphere_patch: MCKernel

class Material:
    youngs_modulus: float
    poisson_ratio: float
    density: float

class ContactModelParams:
    normal: NormalLaw
    hooke_stiffness: float
    tangential_ratio: float
    restitution: float
    friction: float
    tangential_damping: float

class MultiContactParams:
    enabled: bool
    gamma: float
    mode: MCMode
    mpr: float
    scope: MprScope
    side: MprSide
    sign: MprSign
    action: MprAction
    contact_points: MCContactPoints
    kernel: MCKernel
    tolerance: float
    max_iterations: int
    relaxation: float
    runaway_ratio: float
    kernel_refresh: int

class Box:
    lower: list[float]
    upper: list[float]
    periodic: list[bool]
    shear_rate: float
    shear_offset: float
    def minimum_image(self, d: Any, dv: Any) -> tuple[list[float], list[float]]: ...
    def wrap(self, x: Any, v: Any) -> tuple[list[float], list[float]]: ...

def damping_ratio_from_restitution(law: NormalLaw, restitution: float) -> float: ...
def restitution_from_damping_ratio(law: NormalLaw, zeta: float) -> float: ...
def boussinesq_influence(
    n_k: Any,
    n_c: Any,
    x_k: Any,
    x_c: Any,
    a_k: float,
    youngs_modulus: float,
    poisson_ratio: float,
    gamma: float,
) -> float: ...
def set_num_threads(n: int) -> None: ...
def get_max_threads() -> int: ...

class Simulation:
    gravity: list[float]
    dt: float
    skin: float
    max_overlap_ratio: float
    stage_timing: bool
    energy_tracking: bool
    spatial_sort: bool
    background_damping: float
    time: float
    step: int
    zeta: float
    n_walls: int
    n_particles: int
    box: Box
    model: ContactModelParams
    multicontact: MultiContactParams
    def __init__(
        self, box: Box, model: ContactModelParams, mc: MultiContactParams, dt: float
    ) -> None: ...
    def add_material(self, m: Material) -> int: ...
    def set_patch_kernel(
        self,
        material: int,
        coupling: np.ndarray,
        self_reg: np.ndarray,
        c_log: float,
        dtheta: float,
        dalpha: float,
    ) -> None: ...
    def add_particles(
        self,
        positions: np.ndarray,
        radii: np.ndarray,
        velocities: np.ndarray | None = ...,
        angular_velocities: np.ndarray | None = ...,
        densities: np.ndarray | None = ...,
        material: int = ...,
        ids: np.ndarray | None = ...,
    ) -> None: ...
    def add_wall(self, point: Any, normal: Any, velocity: Any, material: int) -> int: ...
    def set_wall_velocity(self, w: int, v: Any) -> None: ...
    def set_wall_point(self, w: int, p: Any) -> None: ...
    def wall_point(self, w: int) -> list[float]: ...
    def wall_normal(self, w: int) -> list[float]: ...
    def wall_velocity(self, w: int) -> list[float]: ...
    def wall_material(self, w: int) -> int: ...
    def set_box(self, box: Box) -> None: ...
    def set_model(self, model: ContactModelParams, mc: MultiContactParams) -> None: ...
    def set_time(self, t: float, step: int) -> None: ...
    def set_radii(self, radii: np.ndarray) -> None: ...
    def set_masses(self, masses: np.ndarray) -> None: ...
    def mark_moved(self) -> None: ...
    def run(self, n_steps: int) -> None: ...
    def evaluate_forces(self) -> None: ...
    def wall_forces(self) -> np.ndarray: ...
    # zero-copy views of the particle state (base: the Simulation)
    positions: np.ndarray
    positions_writeable: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    ids: np.ndarray
    material_index: np.ndarray
    def observables(self) -> dict[str, Any]: ...
    def energy_ledger(self) -> dict[str, Any] | None: ...
    def contacts(self) -> dict[str, np.ndarray]: ...
    def diagnostics(self) -> dict[str, Any]: ...
    def restart_state(self) -> dict[str, Any]: ...
    def set_restart_state(self, d: dict[str, Any]) -> None: ...
    @staticmethod
    def restart_fields() -> list[tuple[str, bool]]: ...
