"""Error and warning types of mcdem.

* :class:`InputError` (a ``ValueError``): bad input, naming the offending particle, wall or
  parameter. Raised before anything runs; nothing is silently clipped.
* :class:`InputTypeError` (an ``InputError`` and a ``TypeError``): wrong array dtype.
* :class:`SimulationError` (a ``RuntimeError``): a numerical failure during a run — a
  non-finite state, an overlap past the guard, a multi-contact runaway. It carries ``step``,
  ``particles`` (user indices), ``wall`` (a wall index, or ``None``) and ``kind``.
* :class:`TimestepWarning`: the time step resolves a contact with fewer than ~20 steps per
  oscillation period.
"""

from __future__ import annotations

from ._core import InputError

__all__ = ["InputError", "InputTypeError", "SimulationError", "TimestepWarning"]


class SimulationError(RuntimeError):
    """A numerical failure during a run (NaN, overlap past the guard, multi-contact runaway,
    a lost particle). Raised by the engine (its C++ ``SimulationError`` is translated into
    this class).

    Attributes:
        step: the step at which it happened (-1 when not known).
        particles: the particles involved (user indices, each >= 0): one for a failure at a
            particle or a particle–wall contact, two for a pair, none when not known.
        kind: ``"nan"``, ``"overlap"``, ``"multicontact"`` or ``"lost"``.
        wall: the wall of a particle–wall failure (its index), else ``None``.
    """

    def __init__(
        self, message: str, step: int = -1, particles=(), kind: str = "", wall: int | None = None
    ):
        super().__init__(message)
        self.step = step
        self.particles = tuple(particles)
        self.kind = kind
        self.wall = wall


class InputTypeError(InputError, TypeError):
    """An input array has the wrong dtype (e.g. complex, object or string)."""


class TimestepWarning(UserWarning):
    """dt resolves a contact oscillation with too few steps (see ``Simulation.run``)."""
