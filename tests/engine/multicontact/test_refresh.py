"""MultiContact(kernel_refresh=K): kernel matrices kept across steps (explicit mode).

K = 1 must be today's behaviour bit for bit (stored runs made with the code before the option,
commit 8516df5: ``python tests/engine/multicontact/test_refresh.py --write`` regenerates them, only
on purpose); K > 1 stays within a stated tolerance of K = 1; a contact that appears between
refresh steps is in the correction at once; restart and 1 vs 2 threads are bit-identical."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from test_aggregation import jittered_fcc

import mcdem
import mcdem.scenes.packing

HERE = Path(__file__).parent
REF = HERE / "data" / "mc_k1_reference.npz"
MAT = mcdem.Material(1.0, 0.5, 1.0)


def dense_sim(mc, nc=2, phi=0.74, friction=0.3, walls=False):
    pk = jittered_fcc(nc, phi, jitter=0.02)
    x, r, L = pk.positions, pk.radii, pk.upper[0]
    box = mcdem.Box((0, 0, 0), (L,) * 3, (not walls,) * 3 if walls else (True,) * 3)
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=0.5, friction=friction, multicontact=mc),
        dt=0.02,
        force_dt=True,
    )
    sim.add_particles(
        x, r, MAT, velocities=np.random.default_rng(0).normal(scale=1e-3, size=(len(r), 3))
    )
    return sim


REF_MODELS = {
    "std": dict(),
    "adv_cap": dict(mpr=0.05, action="cap"),
    "adv_term_combined": dict(mpr=0.05, side="combined", scope="term"),
    "surface": dict(contact_points="surface"),
}


def reference_runs():
    """(name -> positions, corrections) of 40 explicit steps of the dense box, K = 1 default."""
    out = {}
    for name, kw in REF_MODELS.items():
        sim = dense_sim(mcdem.MultiContact(**kw))
        sim.run(40)
        out[f"{name}_x"] = sim.state.positions.copy()
        out[f"{name}_corr"] = sim.contacts()["correction"].copy()
    return out


@pytest.fixture(scope="module")
def k1_runs():
    return reference_runs()


@pytest.mark.parametrize("name", sorted(REF_MODELS))
def test_k1_bit_identical_to_the_code_before_the_option(k1_runs, name):
    # Bitwise equal on the development toolchain; the tolerance (far below any physics
    # change, far above last-bit libm/compiler differences over 40 steps) keeps the test
    # meaningful on another machine.
    ref, now = np.load(REF), k1_runs
    np.testing.assert_allclose(now[f"{name}_x"], ref[f"{name}_x"], rtol=1e-10, atol=0)
    corr = ref[f"{name}_corr"]
    np.testing.assert_allclose(now[f"{name}_corr"], corr, rtol=0, atol=1e-9 * np.abs(corr).max())


def test_validation_and_serialisation():
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(mcdem.InputError):
            mcdem.MultiContact(kernel_refresh=bad)
    with pytest.raises(mcdem.InputError):
        mcdem.MultiContact(mode="implicit", kernel_refresh=2)
    assert mcdem.MultiContact().kernel_refresh == 1
    assert mcdem.MultiContact(kernel_refresh=np.int64(4)).kernel_refresh == 4
    m = mcdem.ContactModel(multicontact=mcdem.MultiContact(kernel_refresh=7))
    d = m.to_dict()
    assert d["multicontact"]["kernel_refresh"] == 7
    assert mcdem.ContactModel.from_dict(d) == m
    # the engine validates too

    p = mcdem.MultiContact()._to_core()
    p.kernel_refresh = 0
    sim = dense_sim(None)
    with pytest.raises(mcdem.InputError, match="kernel_refresh"):
        sim._core.set_model(mcdem.ContactModel()._to_core()[0], p)


# |w_K - w_1| / max |w_1| after 40 steps of the dense box (measured: 2.5e-4, 1.0e-3, 2.1e-3
# for K = 2, 5, 10): tolerance 1e-3 K
@pytest.mark.parametrize("K", [2, 5, 10])
def test_k_close_to_k1(K):
    a, b = dense_sim(mcdem.MultiContact()), dense_sim(mcdem.MultiContact(kernel_refresh=K))
    a.run(40)
    b.run(40)
    ca, cb = a.contacts()["correction"], b.contacts()["correction"]
    assert ca.shape == cb.shape and np.any(ca != 0)
    err = np.abs(cb - ca).max() / np.abs(ca).max()
    assert 0 < err <= 1e-3 * K


def approaching_contact(K):
    """Sphere A pressed by four platens (x, y) has a 4-contact row; sphere C comes down along
    z and touches A at step 25 (not a refresh step of K = 20). Returns the sim stepped to
    the first step at which A-C overlaps, and that step."""
    sim = mcdem.Simulation(
        mcdem.Box((-3,) * 3, (3,) * 3),
        mcdem.ContactModel(restitution=0.5, multicontact=mcdem.MultiContact(kernel_refresh=K)),
        dt=0.05,
        force_dt=True,
    )
    sim.add_particles(
        [[0, 0, 0], [0, 0, 1.0123]], [0.5, 0.5], MAT, velocities=[[0, 0, 0], [0, 0, -0.01]]
    )
    for a in (0, 1):
        for s in (-1.0, 1.0):
            p = np.zeros(3)
            p[a] = s * 0.45
            sim.add_wall(p, -s * np.eye(3)[a])
    sim.run(1)
    builds = sim.diagnostics()["n_builds"]
    while True:
        sim.run(1)
        c = sim.contacts()
        if np.any((c["i"] >= 0) & (c["j"] >= 0)):
            break
        assert sim.step < 100
    assert sim.diagnostics()["n_builds"] == builds  # no neighbour rebuild: a pure set change
    return sim, sim.step


def test_new_contact_enters_the_correction_at_once():
    a, sa = approaching_contact(1)
    b, sb = approaching_contact(20)
    assert sa == sb and sb % 20 != 0
    ca, cb = a.contacts(), b.contacts()
    pp = (cb["i"] >= 0) & (cb["j"] >= 0)
    w_new = cb["correction"][pp]
    assert w_new[0] != 0.0  # the platens' forces load the new contact through A's kernel
    assert w_new[0] == pytest.approx(ca["correction"][pp][0], rel=1e-9)
    assert np.allclose(cb["correction"], ca["correction"], rtol=1e-9, atol=0)


def test_restart_bit_identical(tmp_path):
    a = dense_sim(mcdem.MultiContact(kernel_refresh=5))
    a.run(13)  # between refresh steps: the checkpoint carries the cached matrices
    a.save(tmp_path / "c.h5")
    a.run(24)
    b = mcdem.Simulation.load(tmp_path / "c.h5")
    assert b.model.multicontact.kernel_refresh == 5
    b.run(24)
    assert np.array_equal(a.state.positions, b.state.positions)
    assert np.array_equal(a.contacts()["correction"], b.contacts()["correction"])


def test_checkpoint_with_the_packed_cache_signature_loads(tmp_path):
    """Files written before the kernel cache's fields had names store its signature packed
    (mc_kcache_sig = n_builds, n, n_pairs, n_walls, contact_points; mc_kcache_gamma as a
    1-element array): they load and continue bit for bit, and a wrong-length signature is
    an InputError naming the field."""
    import h5py

    from mcdem.engine.checkpoint import _digest

    a = dense_sim(mcdem.MultiContact(kernel_refresh=5))
    a.run(13)
    new, old = tmp_path / "new.h5", tmp_path / "old.h5"
    a.save(new)
    a.run(24)
    names = ("n_builds", "n", "n_pairs", "n_walls", "contact_points")

    def rewrite(sig):
        with h5py.File(new, "r") as src, h5py.File(old, "w") as f:  # unframed, like old files
            for name in src:
                src.copy(src[name], f, name=name)
            for k, v in src.attrs.items():
                f.attrs[k] = v
            r = f["restart"]
            assert all(f"mc_kcache_{k}" in r.attrs for k in names)
            r["mc_kcache_sig"] = sig(r)
            r["mc_kcache_gamma_array"] = [r.attrs["mc_kcache_gamma"]]
            for k in names + ("gamma",):
                del r.attrs[f"mc_kcache_{k}"]
            r.move("mc_kcache_gamma_array", "mc_kcache_gamma")
            r.attrs["mc_kcache_sig"] = r.attrs["mc_kcache_gamma"] = 0  # the old placeholders
            f.attrs["digest"] = _digest(f)

    rewrite(lambda r: np.array([r.attrs[f"mc_kcache_{k}"] for k in names], dtype=np.int64))
    b = mcdem.Simulation.load(old)
    b.run(24)
    assert np.array_equal(a.state.positions, b.state.positions)
    assert np.array_equal(a.contacts()["correction"], b.contacts()["correction"])
    rewrite(lambda r: np.zeros(4, dtype=np.int64))
    with pytest.raises(mcdem.InputError, match="mc_kcache_sig"):
        mcdem.Simulation.load(old)


@pytest.mark.parametrize(
    "mc",
    [
        mcdem.MultiContact(kernel_refresh=5),
        mcdem.MultiContact(mpr=0.05, scope="term", kernel_refresh=3),
    ],
    ids=["std-K5", "adv-term-K3"],
)
def test_bit_identical_1_vs_2_threads(mc):
    # nc = 8: 2048 particles, at the parallel threshold (parallel::kParallelMin)
    out = []
    for threads in (1, 2):
        sim = dense_sim(mc, nc=8)
        with mcdem.parallel.num_threads(threads):
            sim.run(12)
        out.append((sim.state.positions.copy(), sim.contacts()["correction"].copy()))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert np.any(out[0][1] != 0)


if __name__ == "__main__" and "--write" in sys.argv:
    REF.parent.mkdir(exist_ok=True)
    np.savez(REF, **reference_runs())
    print("wrote", REF, "with", mcdem._core.__file__)
