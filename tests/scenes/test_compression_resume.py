"""An interrupted compression resumes from its checkpoint bit-identically."""

import numpy as np
import pytest

import mcdem
from mcdem.engine.timestep import hertz_dt
from mcdem.errors import InputError
from mcdem.scenes.compression import compression_scene, uniaxial_compression

reference = pytest.importorskip("mcdem.reference")
MAT = mcdem.Material(23.3e3, 0.5, 1000.0)


def _scene():
    x, r, box = reference.jittered_fcc_packing((2, 2, 2), 0.01, seed=3)
    model = mcdem.ContactModel(restitution=0.5, friction=0.2)
    return compression_scene(
        x, r, tuple(box.lengths[:2]), float(box.upper[2]), MAT, model, hertz_dt(0.0097, 1000.0, MAT)
    ), float(box.upper[2])


def test_resume_is_bit_identical(tmp_path):
    kw = dict(speed=0.01, samples=8, settle_steps=200)
    sc, h0 = _scene()
    full = uniaxial_compression(sc, end_height=0.95 * h0, **kw)
    ck = tmp_path / "ck.h5"
    sc, _ = _scene()
    part = uniaxial_compression(sc, end_height=0.95 * h0, checkpoint=ck, max_increments=3, **kw)
    assert part.info["complete"] is False and len(part.phi) == 4
    sc, _ = _scene()
    rest = uniaxial_compression(sc, end_height=0.95 * h0, checkpoint=ck, resume=True, **kw)
    assert rest.info["complete"] is True
    for col in ("phi", "stress", "stress_bottom", "coordination", "time"):
        assert np.array_equal(getattr(rest, col), getattr(full, col)), col
    sc, _ = _scene()
    with pytest.raises(InputError, match="different compression"):
        uniaxial_compression(sc, end_height=0.9 * h0, checkpoint=ck, resume=True, **kw)


def test_sample_heights_are_hit_exactly_and_resume(tmp_path):
    """Explicit sample heights (the calibration's quasi-static protocol): the piston stands at
    each height when the sample is taken (after the hold); resume works on that plan too."""
    sc, h0 = _scene()
    hs = h0 * np.array([0.99, 0.975, 0.95])
    kw = dict(speed=0.01, sample_heights=hs, hold_steps=50, settle_steps=100)
    full = uniaxial_compression(sc, **kw)
    assert full.info["complete"] is True and full.phi.size == 4
    vol = sc.particle_volume
    assert np.allclose(vol / (sc.area * full.phi[1:]), hs, rtol=1e-12)
    ck = tmp_path / "ck.h5"
    sc, _ = _scene()
    uniaxial_compression(sc, checkpoint=ck, max_increments=1, **kw)
    sc, _ = _scene()
    rest = uniaxial_compression(sc, checkpoint=ck, resume=True, **kw)
    assert np.array_equal(rest.stress, full.stress)
    for bad in ([0.9 * h0, 0.95 * h0], [1.01 * h0], []):
        sc, _ = _scene()
        with pytest.raises(InputError, match="sample_heights"):
            uniaxial_compression(sc, speed=0.01, sample_heights=bad)
