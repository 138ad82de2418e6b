"""The HDF5 checkpoint format of a :class:`~mcdem.Simulation` (``Simulation.save`` /
``Simulation.load``).

Layout (format ``mcdem-checkpoint``, version 2)::

    attrs      format, version, box (JSON), model (JSON), dt [s], time [s], step, gravity
               [m/s^2], skin [m], skin_user, max_overlap_ratio, background_damping [1/s],
               force_dt, spatial_sort, lost ("error" or "remove"; absent: "error")
    materials  (M, 3) youngs_modulus [Pa], poisson_ratio, density [kg/m^3]
    particles/ positions (N, 3) [m], velocities [m/s], angular_velocities [rad/s],
               radii (N,) [m], masses [kg], ids, material_index
    walls/     point (W, 3) [m], normal, velocity [m/s], material (-1 = rigid)
    restart/   the engine's restart state (its particle order, neighbour list, contact
               history, lagged forces, kernel cache; captured and restored by the core,
               ``cpp/include/mcdem/checkpoint.hpp``); its per-particle and per-pair arrays
               are in the engine's internal order, ``restart/order`` maps it to the user's

Version 2 added ``restart/order`` and ``spatial_sort``. Version 1 files (no order: the
engine then worked in the user's order) load with the identity order and
``spatial_sort=False``, so a resumed old run continues exactly as the old engine would.

A restart continues bit-identically. The file is written atomically
(:func:`mcdem.io.atomic_path`). Its first 512 bytes (an HDF5 user block) hold the SHA-256 of
the bytes after them, checked on load before HDF5 reads anything (a crafted corruption can
crash the HDF5 library instead of raising); the file also carries a SHA-256 ``digest``
attribute over all its data and attributes, checked on load: a truncated or byte-corrupted
file is an :class:`~mcdem.InputError` naming it, never a garbage state.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .. import _core
from .._arrays import as_float_array
from ..errors import InputError
from ..io.files import atomic_path
from .box import Box
from .contact import ContactModel
from .materials import Material

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "write_checkpoint", "read_checkpoint"]

CHECKPOINT_FORMAT = "mcdem-checkpoint"
CHECKPOINT_VERSION = 2


def write_checkpoint(sim, path) -> None:
    """Write ``sim`` to ``path`` (see the module docstring). The folder must exist
    (:class:`~mcdem.InputError` otherwise: a mistyped path never creates directories)."""
    import h5py

    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write checkpoint {path}: folder {path.parent} does not exist")
    with atomic_path(path, make_parents=False) as tmp:
        with h5py.File(tmp, "w", userblock_size=_FRAME) as f:
            f.attrs["format"] = CHECKPOINT_FORMAT
            f.attrs["version"] = CHECKPOINT_VERSION
            f.attrs["box"] = json.dumps(sim.box.to_dict())
            f.attrs["model"] = json.dumps(sim.model.to_dict())
            f.attrs["dt"] = sim.dt
            f.attrs["time"] = sim.time
            f.attrs["step"] = sim.step
            f.attrs["gravity"] = sim.gravity
            f.attrs["skin"] = sim.skin
            f.attrs["skin_user"] = -1.0 if sim._skin is None else float(sim._skin)
            f.attrs["max_overlap_ratio"] = sim._core.max_overlap_ratio
            f.attrs["background_damping"] = sim.background_damping
            f.attrs["force_dt"] = sim._force_dt
            f.attrs["spatial_sort"] = sim.spatial_sort
            f.attrs["lost"] = sim.lost
            mats = np.array(
                [[m.youngs_modulus, m.poisson_ratio, m.density] for m in sim._materials]
            ).reshape(-1, 3)
            f["materials"] = mats
            g = f.create_group("particles")
            for name in ("positions", "velocities", "angular_velocities", "radii", "masses", "ids"):
                g[name] = np.array(getattr(sim.state, name))
            g["material_index"] = np.array(sim._core.material_index)
            w = f.create_group("walls")
            nw = sim.n_walls
            w["point"] = np.array([sim._core.wall_point(k) for k in range(nw)]).reshape(-1, 3)
            w["normal"] = np.array([sim._core.wall_normal(k) for k in range(nw)]).reshape(-1, 3)
            w["velocity"] = np.array([sim._core.wall_velocity(k) for k in range(nw)]).reshape(-1, 3)
            w["material"] = np.array(
                [sim._core.wall_material(k) for k in range(nw)], dtype=np.int64
            )
            r = f.create_group("restart")
            for k, v in sim._core.restart_state().items():
                r.attrs[k] = v if np.isscalar(v) else 0
                if not np.isscalar(v):
                    r[k] = np.asarray(v)
            f.attrs["digest"] = _digest(f)
        _seal(tmp)


#: bytes before the HDF5 superblock (an HDF5 user block, which the library skips): a magic
#: line and the SHA-256 of every byte after the block, written after the file is closed
_FRAME = 512
_MAGIC = b"mcdem-checkpoint sha256 "
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _upgrade_kernel_cache(d: dict) -> None:
    """Files written before the kernel cache's fields had names packed its signature as
    ``mc_kcache_sig`` = (n_builds, n, n_pairs, n_walls, contact_points) and ``mc_kcache_gamma``
    as a one-element array: unpack them into the named fields."""
    if "mc_kcache_sig" not in d:
        return
    sig = np.asarray(d.pop("mc_kcache_sig")).ravel()
    if sig.size != 5:
        raise InputError(f"restart/mc_kcache_sig: needs 5 values, got {sig.size}")
    for name, value in zip(("n_builds", "n", "n_pairs", "n_walls", "contact_points"), sig):
        d[f"mc_kcache_{name}"] = int(value)
    d["mc_kcache_gamma"] = float(np.asarray(d["mc_kcache_gamma"]).ravel()[0])


def _seal(path: Path) -> None:
    """Write the frame: the magic and the SHA-256 of the HDF5 bytes after it."""
    with open(path, "r+b") as fh:
        fh.seek(_FRAME)
        h = hashlib.sha256()
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
        head = _MAGIC + h.hexdigest().encode() + b"\n"
        fh.seek(0)
        fh.write(head.ljust(_FRAME, b"\0"))


def _check_frame(path: Path) -> None:
    """The file's bytes are exactly those written, checked before HDF5 parses any of them
    (the HDF5 library can crash, not raise, on some corrupted metadata). Files written
    before the frame (the HDF5 signature at offset 0) are checked by their ``digest``
    attribute alone."""
    with open(path, "rb") as fh:
        head = fh.read(_FRAME)
        if head.startswith(_HDF5_SIGNATURE):
            return
        if not head.startswith(_MAGIC) or len(head) < _FRAME:
            raise InputError(f"{path}: not a mcdem checkpoint (or its header is corrupted)")
        h = hashlib.sha256()
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    if head != (_MAGIC + h.hexdigest().encode() + b"\n").ljust(_FRAME, b"\0"):
        raise InputError(f"{path}: checksum mismatch: the file is corrupted (or truncated)")


def _digest(f) -> str:
    """SHA-256 over every dataset (name, dtype, shape, bytes) and attribute (name, value) of
    the file but this one: a byte changed anywhere in the data is caught on load."""
    import h5py

    h = hashlib.sha256()

    def attrs(name, obj):
        for k in sorted(obj.attrs):
            if name == "/" and k == "digest":
                continue
            v = obj.attrs[k]
            h.update(f"{name}@{k}".encode())
            h.update(v.encode() if isinstance(v, str) else np.asarray(v).tobytes())

    attrs("/", f)
    names: list[str] = []
    f.visit(names.append)
    for name in sorted(names):
        obj = f[name]
        attrs(name, obj)
        if isinstance(obj, h5py.Dataset):
            a = obj[...]
            h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def read_checkpoint(sim_class, path):
    """Build a ``sim_class`` (:class:`~mcdem.Simulation`) from the checkpoint at ``path``.

    Raises :class:`~mcdem.InputError` naming the file when it is missing, unreadable,
    truncated, corrupted (a missing or malformed field, arrays that do not fit together) or
    not a mcdem checkpoint; the message says what was wrong."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such checkpoint file")
    _check_frame(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:  # truncated or not HDF5
        raise InputError(
            f"{path}: not a readable HDF5 checkpoint (truncated or corrupted?): {exc}"
        ) from None
    try:
        with f:
            return _read(sim_class, f, path)
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    except (
        KeyError,
        ValueError,
        TypeError,
        OSError,
        IndexError,
        RuntimeError,
        json.JSONDecodeError,
    ) as exc:  # h5py: RuntimeError for a damaged group
        raise InputError(f"{path}: corrupted checkpoint ({type(exc).__name__}: {exc})") from None


def _read(sim_class, f, path):
    if f.attrs.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path}: not a mcdem checkpoint")
    if "digest" in f.attrs and f.attrs["digest"] != _digest(
        f
    ):  # files before the digest: unchecked
        raise InputError(f"{path}: checksum mismatch: the file is corrupted")
    if int(f.attrs["version"]) > CHECKPOINT_VERSION:
        raise InputError(
            f"{path}: checkpoint version {f.attrs['version']} is newer than this mcdem"
        )
    box = Box(**json.loads(f.attrs["box"]))
    model = ContactModel.from_dict(json.loads(f.attrs["model"]))
    skin_user = float(f.attrs["skin_user"])
    sim = sim_class(
        box,
        model,
        float(f.attrs["dt"]),
        gravity=tuple(f.attrs["gravity"]),
        skin=None if skin_user < 0 else skin_user,
        max_overlap_ratio=float(f.attrs["max_overlap_ratio"]),
        background_damping=float(f.attrs["background_damping"]),
        force_dt=bool(f.attrs["force_dt"]),
        spatial_sort=bool(f.attrs.get("spatial_sort", False)),
        lost=str(f.attrs.get("lost", "error")),
    )
    sim._core.skin = float(f.attrs["skin"])
    sim._skin = float(f.attrs["skin"])
    for e, nu, rho in np.asarray(f["materials"]):
        sim._material_index(Material(float(e), float(nu), float(rho)))
    w = f["walls"]
    for name in ("point", "normal", "velocity"):
        as_float_array(f"walls/{name}", w[name][...], (None, 3))
    for k in range(w["point"].shape[0]):
        mi = int(w["material"][k])
        sim._core.add_wall(list(w["point"][k]), list(w["normal"][k]), list(w["velocity"][k]), mi)
        sim._wall_materials.append(None if mi < 0 else sim._materials[mi])
    g = f["particles"]
    r = as_float_array("particles/radii", g["radii"][...], (None,))
    n = r.shape[0]
    x = as_float_array("particles/positions", g["positions"][...], (n, 3))
    mass = as_float_array("particles/masses", g["masses"][...], (n,))
    v = as_float_array("particles/velocities", g["velocities"][...], (n, 3))
    om = as_float_array("particles/angular_velocities", g["angular_velocities"][...], (n, 3))
    mi = np.asarray(g["material_index"][...])
    ids = np.ascontiguousarray(g["ids"][...], dtype=np.int64)
    if mi.shape != (n,) or ids.shape != (n,):
        raise InputError("particles/material_index or ids: wrong shape")
    if n and (mi.min() < 0 or mi.max() >= len(sim._materials)):
        raise InputError("particles/material_index: refers to a material not in the file")
    for name, a in (("radii", r), ("masses", mass)):
        bad = np.flatnonzero(~(a > 0))
        if bad.size:
            raise InputError(f"particles/{name}: particle {bad[0]} has {a[bad[0]]!r} (must be > 0)")
    for m in np.unique(mi):
        sel = np.flatnonzero(mi == m)
        if not np.array_equal(sel, np.arange(sel[0], sel[0] + sel.size)):
            raise InputError(f"{path}: particles of one material must be contiguous")
    start = 0
    while start < x.shape[0]:
        m = mi[start]
        end = start
        while end < x.shape[0] and mi[end] == m:
            end += 1
        rho = mass[start:end] / (4.0 / 3.0 * np.pi * r[start:end] ** 3)
        sim._core.add_particles(
            x[start:end].copy(),
            r[start:end].copy(),
            v[start:end].copy(),
            om[start:end].copy(),
            rho,
            int(m),
            ids[start:end].copy(),
        )
        start = end
    sim._core.set_masses(mass)
    sim._core.set_time(float(f.attrs["time"]), int(f.attrs["step"]))
    rs = f["restart"]
    d = {k: rs[k][...] for k in rs.keys()}
    for k, a in d.items():
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise InputError(f"restart/{k}: non-finite values")
    # the engine's field table: arrays are datasets, scalars attributes (a file also holds a
    # placeholder attribute per array, which is not read)
    _upgrade_kernel_cache(d)
    for k, is_array in _core.Simulation.restart_fields():
        if not is_array and k not in d and k in rs.attrs:
            d[k] = rs.attrs[k]
    sim._core.set_restart_state(d)
    return sim
