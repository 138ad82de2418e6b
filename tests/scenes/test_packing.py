"""Packing generators: the solid fraction they promise, no hidden overlaps at insertion, and the
second shear-study protocol (compressed_packing) at the study's size."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mcdem.errors import InputError
from mcdem.scenes.packing import compressed_packing, random_insertion, sample_radii, solid_fraction


def test_compressed_packing_inserts_the_study_size():
    """2,000 equal spheres: the insertion stage must succeed (at phi = 0.3 it left one or two
    spheres unplaced for every seed tried, which failed the paper study's compress block)."""
    for seed in (0, 1):
        pk = compressed_packing(
            2000, 0.85, seed=seed, friction=0.3, stages=1, steps_per_stage=1, relax_steps=0
        )
        L = np.asarray(pk.upper) - np.asarray(pk.lower)
        assert solid_fraction(pk.radii, L) == pytest.approx(0.85, rel=1e-12)
        assert np.all(np.isfinite(pk.positions))


def test_compressed_packing_reaches_phi_with_moderate_overlaps():
    pk = compressed_packing(200, 0.8, friction=0.3, seed=3)
    L = float(pk.upper[0] - pk.lower[0])
    assert solid_fraction(pk.radii, (L,) * 3) == pytest.approx(0.8, rel=1e-12)
    x = np.mod(np.asarray(pk.positions) - np.asarray(pk.lower), L)
    pairs = cKDTree(x, boxsize=L).query_pairs(2 * pk.radii.max(), output_type="ndarray")
    dx = x[pairs[:, 0]] - x[pairs[:, 1]]
    dx -= L * np.round(dx / L)
    overlap = pk.radii[pairs[:, 0]] + pk.radii[pairs[:, 1]] - np.linalg.norm(dx, axis=1)
    # phi = 0.8 is well above jamming: contacts everywhere, none deeper than a fifth of a diameter
    assert (overlap > 0).sum() > 2 * 200
    assert overlap.max() < 0.2 * 2 * pk.radii.mean()


def test_random_insertion_places_without_overlap_or_says_why():
    r = sample_radii(300, 1.0, 0.1, seed=1)
    L = (np.sum(4 / 3 * np.pi * r**3) / 0.25) ** (1 / 3)
    x = random_insertion(r, (0, 0, 0), (L, L, L), (True,) * 3, seed=1)
    pairs = cKDTree(np.mod(x, L), boxsize=L).query_pairs(2 * r.max(), output_type="ndarray")
    d = np.mod(x[pairs[:, 0]] - x[pairs[:, 1]] + L / 2, L) - L / 2
    assert np.all(np.linalg.norm(d, axis=1) >= r[pairs[:, 0]] + r[pairs[:, 1]])
    with pytest.raises(InputError, match="could not place"):
        random_insertion(np.full(100, 1.0), (0, 0, 0), (6, 6, 6), (True,) * 3, max_rounds=50)
