"""Local bond order of a packing: is it still amorphous, or has it crystallised?

Monodisperse spheres sheared slowly order (issue #25: at mu = 0 and the lowest rates Z jumps
to 10.7-11.5 and p drops 30-60 %), and an ordered run describes another material than the
amorphous flow a rheology law is fitted to. Two measures, both computed by freud (Ramasubramani
et al., Comput. Phys. Commun. 254 (2020) 107275), on the 12 nearest neighbours of each sphere:

* ``q6``: the mean over particles of the neighbour-averaged Steinhardt order parameter
  q6-bar (Steinhardt, Nelson & Ronchetti, Phys. Rev. B 28 (1983) 784; the average of
  Lechner & Dellago, J. Chem. Phys. 129 (2008) 114707): 0.575 for a perfect fcc lattice,
  ~0.2 for the random packings of the shear study (measured 0.18-0.21 at phi 0.85-0.90);
* ``crystalline_fraction``: the share of solid-like particles after ten Wolde, Ruiz-Montero &
  Frenkel (J. Chem. Phys. 104 (1996) 9932): a bond is solid-like when the normalised q6
  vectors of its two spheres have a dot product >= 0.7, a sphere is solid-like with >= 6 such
  bonds. 1 for fcc, 0.007-0.043 for the study's packings; a run is flagged ``ordered`` from
  :data:`ORDERED_FRACTION` on.

Lees–Edwards boxes are the triclinic box whose second lattice vector is (offset, L_y, 0), so
neighbours across the sheared boundary are the images the engine uses.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["bond_order", "simulation_bond_order", "ORDERED_FRACTION", "NEIGHBOURS"]

#: crystalline fraction from which a run counts as ordered (5x the densest random packing's)
ORDERED_FRACTION = 0.2
#: neighbours of each sphere for both measures (the fcc shell)
NEIGHBOURS = 12


def bond_order(positions, lower, upper, shear_offset: float = 0.0) -> dict:
    """``q6`` and ``crystalline_fraction`` (module docstring) of particles at ``positions``
    (N, 3) [m] in the periodic box ``lower``..``upper`` [m] (all axes periodic), with the
    Lees–Edwards image offset ``shear_offset`` [m] (images across y shifted in x); plus
    ``ordered`` (crystalline_fraction >= :data:`ORDERED_FRACTION`) and ``n``.

    Raises:
        InputError: fewer than NEIGHBOURS + 1 particles, or a box that is not positive.
    """
    import freud

    x = np.asarray(positions, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) <= NEIGHBOURS:
        raise InputError(
            f"bond_order: positions must be (N, 3) with N > {NEIGHBOURS}, got {x.shape}"
        )
    length = hi - lo
    if not np.all(length > 0):
        raise InputError(f"bond_order: box lengths must be > 0, got {length.tolist()}")
    box = freud.box.Box(*length, xy=float(shear_offset) / length[1])
    points = box.wrap(x - (lo + 0.5 * length))
    query = {"num_neighbors": NEIGHBOURS}
    st = freud.order.Steinhardt(l=6, average=True)
    st.compute((box, points), neighbors=query)
    sl = freud.order.SolidLiquid(l=6, q_threshold=0.7, solid_threshold=6, normalize_q=True)
    sl.compute((box, points), neighbors=query)
    frac = float(np.mean(np.asarray(sl.num_connections) >= 6))
    return {
        "q6": float(np.mean(st.particle_order)),
        "crystalline_fraction": frac,
        "ordered": frac >= ORDERED_FRACTION,
        "n": int(len(x)),
    }


def simulation_bond_order(sim) -> dict:
    """:func:`bond_order` of a fully periodic :class:`mcdem.Simulation` (its box, its
    Lees–Edwards offset)."""
    b = sim.box
    if not all(b.periodic):
        raise InputError("simulation_bond_order: needs a box periodic on all three axes")
    return bond_order(np.asarray(sim.state.positions), b.lower, b.upper, sim.shear_offset)
