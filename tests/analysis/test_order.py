"""Bond order (mcdem.analysis.order) on structures whose answer is known: a perfect fcc
lattice (q6-bar = 0.5745, every sphere solid-like), the same lattice across a Lees–Edwards
boundary whose offset is a lattice vector (unchanged) or is not (the boundary layers lose
order: the offset is honoured), a thermally shaken lattice (still crystalline), and a random
packing of the shear scene (amorphous, not flagged)."""

from __future__ import annotations

import numpy as np
import pytest

from mcdem.analysis.order import ORDERED_FRACTION, bond_order
from mcdem.errors import InputError


def fcc(m: int, a: float = 1.0):
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.indices((m, m, m)).reshape(3, -1).T
    return ((g[:, None, :] + basis[None]).reshape(-1, 3) + 0.25) * a, m * a


def test_fcc_is_crystalline():
    x, L = fcc(5)
    o = bond_order(x, (0, 0, 0), (L, L, L))
    assert o["q6"] == pytest.approx(0.57452, abs=1e-4)  # Steinhardt et al. (1983), fcc
    assert o["crystalline_fraction"] == 1.0 and o["ordered"] and o["n"] == 500


def test_lees_edwards_offset_is_honoured():
    x, L = fcc(6)
    box = ((0, 0, 0), (L, L, L))
    lattice = bond_order(x, *box, shear_offset=1.0)  # (1, 6, 0) a: a lattice vector
    assert lattice["q6"] == pytest.approx(0.57452, abs=1e-4)
    off = bond_order(x, *box, shear_offset=0.25)  # not one: a defect plane at y = 0
    assert off["q6"] < lattice["q6"] - 0.01


def test_shaken_lattice_stays_ordered_and_a_random_packing_does_not(tmp_path):
    x, L = fcc(6)
    rng = np.random.default_rng(0)
    shaken = bond_order(x + rng.normal(0, 0.05, x.shape), (0, 0, 0), (L, L, L))
    assert shaken["crystalline_fraction"] > 0.95 and shaken["ordered"]
    from mcdem.scenes.shear import ShearParams
    from mcdem.scenes.shear.preparation import load_packing

    pos, _, length = load_packing(ShearParams(phi=0.75, shear_rate_star=1e-2, n=400), tmp_path)
    rand = bond_order(pos, (0, 0, 0), (length,) * 3)
    assert rand["q6"] < 0.3 and rand["crystalline_fraction"] < 0.25 * ORDERED_FRACTION
    assert not rand["ordered"]


def test_bad_input():
    with pytest.raises(InputError, match="N > 12"):
        bond_order(np.zeros((5, 3)), (0, 0, 0), (1, 1, 1))
    with pytest.raises(InputError, match="box lengths"):
        bond_order(np.random.default_rng(1).random((20, 3)), (0, 0, 0), (1, 0, 1))
