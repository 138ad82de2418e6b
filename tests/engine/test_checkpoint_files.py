"""Checkpoint files that are missing, truncated, byte-corrupted or foreign raise InputError
naming the file; a save into a missing folder is an error; a process killed (SIGKILL) while
saving leaves the previous checkpoint loadable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)


def _sim(n=64):
    rng = np.random.default_rng(0)
    box = mcdem.Box((0, 0, 0), (0.2, 0.2, 0.2), (True, True, True))
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=0.5, friction=0.3), dt=1e-5)
    g = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    sim.add_particles(0.025 + 0.05 * g + rng.normal(0, 1e-3, (n, 3)), np.full(n, 0.026), MAT)
    sim.run(20)
    return sim


@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "state.h5"
    _sim().save(path)
    return path


def test_missing_file(tmp_path):
    with pytest.raises(mcdem.InputError, match="no such checkpoint"):
        mcdem.Simulation.load(tmp_path / "nope.h5")


@pytest.mark.parametrize("keep", [0.9, 0.5, 0.1, 0.0])
def test_truncated_file(saved, keep):
    data = saved.read_bytes()
    saved.write_bytes(data[: int(keep * len(data))])
    with pytest.raises(mcdem.InputError) as err:
        mcdem.Simulation.load(saved)
    assert str(saved) in str(err.value)


def test_byte_corruption_never_escapes_as_another_error(saved):
    """Bytes overwritten at random: the load fails with InputError naming the file. The
    frame (the SHA-256 of every byte, in the HDF5 user block) is checked before HDF5 parses
    anything: without it one of these 30 corruptions (trial 9, in an attribute's metadata)
    crashes the HDF5 library with a segmentation fault while the digest attribute is read."""
    good = mcdem.Simulation.load(saved).state.snapshot()
    data = bytearray(saved.read_bytes())
    rng = np.random.default_rng(1)
    survived = 0
    for trial in range(30):
        bad = bytearray(data)
        for k in rng.integers(0, len(bad), 8):
            bad[k] = rng.integers(0, 256)
        p = saved.with_name(f"bad{trial}.h5")
        p.write_bytes(bytes(bad))
        try:
            sim = mcdem.Simulation.load(p)
        except mcdem.InputError as exc:
            assert str(p) in str(exc)
        else:  # a corruption that changed nothing the state is made of
            survived += 1
            for k, a in good.items():
                assert np.array_equal(a, getattr(sim.state, k)), k
    assert survived == 0  # every byte is under the frame's checksum


def test_corrupted_field(saved):
    """A field removed or garbled: the digest catches it; with a recomputed digest (a file
    edited by another program) the reader names the field."""
    import h5py

    from mcdem.engine.checkpoint import _digest, _seal

    with h5py.File(saved, "a") as f:
        del f["restart"]["pair_fn"]
    with pytest.raises(mcdem.InputError, match="checksum mismatch"):
        mcdem.Simulation.load(saved)
    with h5py.File(saved, "a") as f:
        f.attrs["digest"] = _digest(f)
    with pytest.raises(mcdem.InputError, match="checksum mismatch"):  # the frame sees it
        mcdem.Simulation.load(saved)
    _seal(saved)  # digest and frame both recomputed: the reader names the field
    with pytest.raises(mcdem.InputError, match=f"{saved}.*pair_fn"):
        mcdem.Simulation.load(saved)
    with h5py.File(saved, "a") as f:
        f.attrs["model"] = "{not json"
        f.attrs["digest"] = _digest(f)
    _seal(saved)
    with pytest.raises(mcdem.InputError, match=f"{saved}.*JSONDecodeError"):
        mcdem.Simulation.load(saved)


def test_save_into_missing_folder_is_an_error(tmp_path):
    sim = _sim()
    with pytest.raises(mcdem.InputError, match="does not exist"):
        sim.save(tmp_path / "no" / "such" / "dir" / "state.h5")
    assert not (tmp_path / "no").exists()


def test_kill_during_save_leaves_the_previous_checkpoint(tmp_path):
    """A child process saves a large checkpoint over and over; it is SIGKILLed at several
    moments; the file on disk always loads and is one of the complete states."""
    path = tmp_path / "state.h5"
    script = textwrap.dedent(f"""
        import numpy as np, mcdem, sys
        rng = np.random.default_rng(0)
        n = 20000
        box = mcdem.Box((0, 0, 0), (1.0, 1.0, 1.0), (True, True, True))
        sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=0.5, friction=0.3), dt=1e-6,
                               force_dt=True)
        sim.add_particles(rng.uniform(0, 1, (n, 3)), np.full(n, 0.012),
                          mcdem.Material(1e6, 0.3, 1000.0))
        sim.save({str(path)!r})
        print("ready", flush=True)
        while True:
            sim.run(1)
            sim.save({str(path)!r})
    """)
    for delay in (0.05, 0.13, 0.21, 0.4):
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        sim = mcdem.Simulation.load(path)
        assert sim.state.n == 20000
        for leftover in tmp_path.glob("state.h5.*"):  # the killed save's temporary file
            leftover.unlink()
