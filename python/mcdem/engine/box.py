"""The simulation box: bounds, periodicity per axis and Lees–Edwards shear."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _core
from ..errors import InputError

__all__ = ["Box"]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box.

    Attributes:
        lower, upper: corners [m]; ``upper > lower`` on every axis.
        periodic: periodicity per axis. Open axes let particles go anywhere (confine them
            with walls); the box bounds then only define the volume used for the stress.
        shear_rate: Lees–Edwards shear rate g [1/s] of the flow u = g (y - y_lo) e_x
            (needs periodic x and y). 0 = no shear.

    Example:
        >>> Box(lower=(0, 0, 0), upper=(1, 1, 1), periodic=(True, True, True)).volume
        1.0
    """

    lower: tuple[float, float, float] = (0.0, 0.0, 0.0)
    upper: tuple[float, float, float] = (1.0, 1.0, 1.0)
    periodic: tuple[bool, bool, bool] = (False, False, False)
    shear_rate: float = 0.0

    def __post_init__(self) -> None:
        lo = tuple(float(v) for v in self.lower)
        hi = tuple(float(v) for v in self.upper)
        per = tuple(bool(v) for v in self.periodic)
        if len(lo) != 3 or len(hi) != 3 or len(per) != 3:
            raise InputError("Box.lower, Box.upper and Box.periodic must have 3 entries")
        for a in range(3):
            if not (math.isfinite(lo[a]) and math.isfinite(hi[a]) and hi[a] > lo[a]):
                raise InputError(
                    f"Box: axis {'xyz'[a]} needs finite lower < upper, got {lo[a]}, {hi[a]}"
                )
        if not math.isfinite(self.shear_rate):
            raise InputError(f"Box.shear_rate must be finite, got {self.shear_rate}")
        if self.shear_rate != 0 and not (per[0] and per[1]):
            raise InputError("Box.shear_rate (Lees–Edwards) needs periodic x and y")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "periodic", per)
        object.__setattr__(self, "shear_rate", float(self.shear_rate))

    @property
    def lengths(self) -> np.ndarray:
        return np.subtract(self.upper, self.lower)

    @property
    def volume(self) -> float:
        return float(np.prod(self.lengths))

    def _to_core(self, shear_offset: float = 0.0) -> _core.Box:
        b = _core.Box()
        b.lower = list(self.lower)
        b.upper = list(self.upper)
        b.periodic = list(self.periodic)
        b.shear_rate = self.shear_rate
        b.shear_offset = shear_offset
        return b

    def to_dict(self) -> dict:
        return {
            "lower": list(self.lower),
            "upper": list(self.upper),
            "periodic": list(self.periodic),
            "shear_rate": self.shear_rate,
        }
