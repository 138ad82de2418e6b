"""OpenMP thread control.

The engine's results do not depend on the thread count: every parallel loop writes only to
its own indices and sums are taken in fixed blocks (bit-identical for 1, 2, ... threads).

Example:
    >>> import mcdem
    >>> with mcdem.parallel.num_threads(1):
    ...     pass
"""

from __future__ import annotations

import contextlib

from .. import _core

__all__ = ["num_threads", "set_num_threads", "get_num_threads"]


def get_num_threads() -> int:
    """Threads the engine's parallel loops use."""
    return _core.get_max_threads()


def set_num_threads(n: int) -> None:
    """Set the engine's thread count (>= 1)."""
    if int(n) < 1:
        from ..errors import InputError

        raise InputError(f"num_threads must be >= 1, got {n}")
    _core.set_num_threads(int(n))


@contextlib.contextmanager
def num_threads(n: int):
    """Context manager that runs the engine on ``n`` threads and restores the old count."""
    old = get_num_threads()
    set_num_threads(n)
    try:
        yield
    finally:
        set_num_threads(old)
