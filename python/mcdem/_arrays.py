"""The one input gate for arrays: shape and dtype checks with messages naming the argument."""

from __future__ import annotations

import numpy as np

from .errors import InputError, InputTypeError


def as_float_array(name: str, value, shape: tuple) -> np.ndarray:
    """C-contiguous float64 copy-free view of ``value`` if possible, with ``shape``
    (``None`` entries are free). Real integer and float dtypes are accepted; bool, complex,
    object and string dtypes raise :class:`InputTypeError`."""
    a = np.asarray(value)
    if a.dtype.kind not in "fiu":
        raise InputTypeError(f"{name}: expected a real numeric array, got dtype {a.dtype}")
    if a.ndim != len(shape) or any(s is not None and a.shape[k] != s for k, s in enumerate(shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name}: expected shape {want}, got {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise InputError(f"{name}: non-finite value for particle {k}")
    return a


def as_vec3(name: str, value) -> tuple[float, float, float]:
    a = np.asarray(value, dtype=float) if np.asarray(value).dtype.kind in "fiu" else None
    if a is None:
        raise InputTypeError(f"{name}: expected 3 real numbers, got {value!r}")
    if a.shape != (3,):
        raise InputError(f"{name}: expected 3 components, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(f"{name}: non-finite component in {value!r}")
    return (float(a[0]), float(a[1]), float(a[2]))
