"""The one resume protocol (mcdem.scenes.resume.ResumableRun): a checkpoint and one state
file with the inputs' digest and the step; the compression, the shear run and scene files all
use it, and state files of the three older formats still resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_compression_resume import _scene

import mcdem
from mcdem.errors import InputError
from mcdem.scenes.compression import uniaxial_compression
from mcdem.scenes.resume import ResumableRun

MAT = mcdem.Material(1.0e6, 0.3, 1000.0)


def _sim(steps=0):
    box = mcdem.Box((0, 0, 0), (0.1, 0.1, 0.1), (True, True, True))
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=0.7), dt=1e-5)
    g = (np.indices((3, 3, 3)).reshape(3, -1).T + 0.5) * 0.033
    sim.add_particles(g, np.full(len(g), 0.016), MAT, velocities=np.full((len(g), 3), 0.01))
    sim.run(steps)
    return sim


def _run(tmp_path, inputs, **kw):
    kw.setdefault("mismatch", "{dir} holds another run ({saved} != {requested})")
    return ResumableRun(tmp_path / "c.h5", tmp_path / "state.json", inputs, **kw)


def test_save_load_and_every_refusal(tmp_path):
    run = _run(tmp_path, {"plan": 1}, fresh_hint="start afresh")
    assert run.load() is None  # nothing saved: a fresh start
    sim = _sim(20)
    run.save(sim, {"rows": [1, 2]})
    got, state = run.load()
    assert got.step == 20 and state["rows"] == [1, 2] and state["step"] == 20
    assert np.array_equal(got.state.positions, sim.state.positions)
    # other inputs
    with pytest.raises(InputError, match=r"holds another run .*; start afresh$"):
        _run(tmp_path, {"plan": 2}, fresh_hint="start afresh").load()
    # a save interrupted between the two files: checkpoint and state out of step
    sim.run(5)
    sim.save(tmp_path / "c.h5")
    with pytest.raises(InputError, match="step 25.*step 20.*out of step"):
        run.load()
    # a state without its checkpoint, and an unreadable state
    (tmp_path / "c.h5").unlink()
    with pytest.raises(InputError, match="checkpoint c.h5 is missing"):
        run.load()
    assert run.saved(need_checkpoint=False)["step"] == 20
    (tmp_path / "state.json").write_text("{not json")
    with pytest.raises(InputError, match="unreadable"):
        run.load()
    run.clear()
    assert run.load() is None


def test_an_old_compression_progress_file_resumes_bit_identically(tmp_path):
    """``<checkpoint>.progress.json`` of the format before the one protocol (the plan under
    ``plan``, the step under ``sim_step``, no digest): the compression continues from it
    exactly as an uninterrupted one; another plan is still refused."""
    kw = dict(speed=0.01, samples=6, settle_steps=100)
    sc, h0 = _scene()
    full = uniaxial_compression(sc, end_height=0.96 * h0, **kw)
    ck = tmp_path / "ck.h5"
    sc, _ = _scene()
    uniaxial_compression(sc, end_height=0.96 * h0, checkpoint=ck, max_increments=2, **kw)
    pf = tmp_path / "ck.h5.progress.json"
    new = json.loads(pf.read_text())
    old = {k: v for k, v in new.items() if k not in ("inputs_digest", "inputs", "step")}
    old.update(plan=new["inputs"], sim_step=new["step"])
    pf.write_text(json.dumps(old))
    sc, _ = _scene()
    rest = uniaxial_compression(sc, end_height=0.96 * h0, checkpoint=ck, resume=True, **kw)
    assert rest.info["complete"] is True
    for col in ("phi", "stress", "coordination", "time"):
        assert np.array_equal(getattr(rest, col), getattr(full, col)), col
    pf.write_text(json.dumps(old))
    sc, _ = _scene()
    with pytest.raises(InputError, match="different compression"):
        uniaxial_compression(sc, end_height=0.9 * h0, checkpoint=ck, resume=True, **kw)


def test_an_old_shear_progress_file_resumes_bit_identically(tmp_path):
    """A shear run directory of the format before the one protocol (the parameters only in
    ``params.json``, ``progress.json`` without digest or step): an interrupted run continues
    bit-identically; the same directory with other parameters is refused."""
    from mcdem.scenes.shear import ShearParams, run_shear

    tiny = dict(phi=0.7, shear_rate_star=0.02, n=200, pre_strain=0.2, window_strain=0.1)
    tiny.update(max_transient_strain=0.2, sample_strain=0.2, samples_per_strain=50)
    p = ShearParams(**tiny)
    ref = run_shear(p, tmp_path / "a", checkpoint_strain=0.1)

    class Stop(Exception):
        pass

    def stop(strain, phase, sample):
        if strain > 0.27:
            raise Stop

    with pytest.raises(Stop):
        run_shear(p, tmp_path / "b", checkpoint_strain=0.1, log=stop)
    pf = tmp_path / "b" / "progress.json"
    state = json.loads(pf.read_text())
    assert state["inputs"] == {"key": p.key()} and state["step"] > 0
    old = {k: v for k, v in state.items() if k not in ("inputs_digest", "inputs", "step")}
    pf.write_text(json.dumps(old))
    res = run_shear(p, tmp_path / "b", checkpoint_strain=0.1)
    assert res["resumed"]
    for k in ("p_star", "tau_star", "Z"):
        assert res[k] == ref[k], k
    pf.write_text(json.dumps(old))
    (tmp_path / "b" / "summary.json").unlink()
    with pytest.raises(InputError, match="other parameters"):
        run_shear(ShearParams(**{**tiny, "phi": 0.75}), tmp_path / "b")
