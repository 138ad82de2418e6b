"""Access to the particle state of a :class:`~mcdem.Simulation`: zero-copy views, copies
and the edit context."""

from __future__ import annotations

import numpy as np

from .._arrays import as_float_array

__all__ = ["State"]


class State:
    """Access to the particle state of a :class:`Simulation`.

    Properties return zero-copy NumPy views of engine memory (valid until particles are
    added): ``positions``, ``forces``, ``torques``, ``radii``, ``masses`` and ``ids`` are
    read-only (changing them behind the engine's back would invalidate the neighbour list);
    ``velocities`` and ``angular_velocities`` are writeable. To move particles use
    :meth:`set_positions` or the :meth:`edit` context manager. :meth:`snapshot` returns
    copies.
    """

    _FIELDS = (
        "positions",
        "velocities",
        "angular_velocities",
        "forces",
        "torques",
        "radii",
        "masses",
        "ids",
    )

    def __init__(self, sim):
        self._sim = sim

    def _view(self, name: str) -> np.ndarray:
        return getattr(self._sim._core, name)

    @property
    def n(self) -> int:
        return self._sim._core.n_particles

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) positions [m], read-only view."""
        return self._view("positions")

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) velocities [m/s], writeable view."""
        return self._view("velocities")

    @property
    def angular_velocities(self) -> np.ndarray:
        """(N, 3) angular velocities [rad/s], writeable view."""
        return self._view("angular_velocities")

    @property
    def forces(self) -> np.ndarray:
        """(N, 3) total forces of the last evaluation [N], read-only view."""
        return self._view("forces")

    @property
    def torques(self) -> np.ndarray:
        """(N, 3) torques [N m], read-only view."""
        return self._view("torques")

    @property
    def radii(self) -> np.ndarray:
        """(N,) radii [m], read-only view."""
        return self._view("radii")

    @property
    def masses(self) -> np.ndarray:
        """(N,) masses [kg], read-only view."""
        return self._view("masses")

    @property
    def material_index(self) -> np.ndarray:
        """(N,) index of each particle's material (order of first use), read-only view."""
        return self._view("material_index")

    @property
    def ids(self) -> np.ndarray:
        """(N,) user ids, read-only view."""
        return self._view("ids")

    def snapshot(self) -> dict[str, np.ndarray]:
        """Copies of all state arrays."""
        return {k: np.array(getattr(self, k)) for k in self._FIELDS}

    def set_positions(self, positions) -> None:
        """Replace all positions (copied in; the neighbour list is rebuilt)."""
        x = as_float_array("positions", positions, (self.n, 3))
        self._view("positions_writeable")[...] = x
        self._sim._core.mark_moved()

    def set_radii(self, radii) -> None:
        """Replace all radii (masses follow at the particles' density)."""
        r = as_float_array("radii", radii, (self.n,))
        self._sim._core.set_radii(r)

    class _Edit:
        def __init__(self, state: State):
            self._state = state

        def __enter__(self):
            self.positions = self._state._view("positions_writeable")
            self.velocities = self._state._view("velocities")
            self.angular_velocities = self._state._view("angular_velocities")
            return self

        def __exit__(self, *exc):
            self._state._sim._core.mark_moved()
            return False

    def edit(self) -> State._Edit:
        """Context manager giving writeable ``positions`` (and velocities); on exit the
        engine checks them and rebuilds its neighbour list.

        >>> with sim.state.edit() as s:          # doctest: +SKIP
        ...     s.positions[:, 2] += 0.001
        """
        return State._Edit(self)
