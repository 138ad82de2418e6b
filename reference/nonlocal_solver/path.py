"""The continuation path: load steps solved from the previous equilibrium (affine predictor,
previous forces), with bisection of failing increments."""

from __future__ import annotations

import time
from dataclasses import replace

from ..geometry import ReferenceBox
from .types import EquilibriumLost, EquilibriumState

__all__ = ["solve_path", "advance"]


def solve_path(s, positions, boxes, *, progress=None, on_lost="raise", callback=None):
    """Follow a sequence of boxes (load steps) with continuation and bisection.

    Step 0 is solved from ``positions`` as given; each later step starts from the
    previous equilibrium mapped affinely onto the new box.  A failing increment is
    bisected up to ``options.max_bisections`` times.

    Args:
        on_lost: ``"raise"`` (default) re-raises :class:`EquilibriumLost`; ``"stop"``
            returns the states found so far and the exception.
        progress: optional callable ``progress(step_index)`` after each step.
        callback: optional callable ``callback(step_index, state, seconds)``.

    Returns:
        ``(states, lost)``: a list of :class:`EquilibriumState` (one per box reached)
        and the :class:`EquilibriumLost` that stopped the path (``None`` if none).
    """
    states = []
    prev_state = None
    for k, box in enumerate(boxes):
        t0 = time.perf_counter()
        try:
            if prev_state is None:
                st = s.solve(positions, box, step=k)
            else:
                st = advance(s, prev_state, box, k)
        except EquilibriumLost as e:
            if on_lost == "raise":
                raise
            return states, e
        dt = time.perf_counter() - t0
        st = replace(st, seconds=dt)
        states.append(st)
        prev_state = st
        if callback is not None:
            callback(k, st, dt)
        if progress is not None:
            progress(k)
    return states, None


def advance(s, prev: EquilibriumState, box: ReferenceBox, step: int) -> EquilibriumState:
    """One load step from the previous equilibrium: affine predictor, bisected increments."""
    o = s.options
    start = prev
    t_done = 0.0
    dt = 1.0
    its = gms = 0
    level = 0
    while t_done < 1.0:
        t = min(1.0, t_done + dt)
        target = prev.box.interpolate(box, t) if t < 1.0 else box
        x = start.box.affine_map(start.positions, target)
        try:
            st = s.solve(x, target, (start.pairs, start.forces), step=step)
        except EquilibriumLost:
            level += 1
            if level > o.max_bisections:
                raise
            dt *= 0.5
            continue
        its += st.iterations
        gms += st.gmres_iterations
        start = st
        t_done = t
    return replace(start, iterations=its, gmres_iterations=gms)
