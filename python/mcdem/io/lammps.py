"""Readers and writers for LAMMPS/LIGGGHTS data and dump files (``atom_style sphere``).

Only the subset that granular work needs: the ``Atoms`` section of a data file with the
``atom_style sphere`` column order ``id type diameter density x y z`` (optionally followed by
three image flags), and text dump files with columns ``id type radius x y z vx vy vz``
(optionally ``omegax omegay omegaz fx fy fz``).

All quantities are SI: lengths [m], densities [kg/m^3], velocities [m/s], forces [N].
Whole trajectories of a simulation: :class:`mcdem.io.TrajectoryWriter`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "LammpsData",
    "read_lammps_data",
    "write_lammps_data",
    "write_lammps_dump",
    "DumpFrame",
    "read_lammps_dump",
    "DUMP_COLUMNS",
]


@dataclass(frozen=True)
class LammpsData:
    """Content of a LAMMPS ``atom_style sphere`` data file, sorted by atom id.

    Attributes:
        ids: (N,) int64 atom ids as written in the file.
        types: (N,) int64 atom types.
        radii: (N,) float64 radii [m] (half the file's diameter column).
        densities: (N,) float64 densities [kg/m^3].
        positions: (N, 3) float64 positions [m].
        box_lower: (3,) float64 ``xlo ylo zlo`` [m].
        box_upper: (3,) float64 ``xhi yhi zhi`` [m].
    """

    ids: np.ndarray
    types: np.ndarray
    radii: np.ndarray
    densities: np.ndarray
    positions: np.ndarray
    box_lower: np.ndarray
    box_upper: np.ndarray

    @property
    def n(self) -> int:
        return int(self.ids.shape[0])

    @property
    def masses(self) -> np.ndarray:
        """(N,) masses [kg] from radius and density."""
        return self.densities * (4.0 / 3.0) * np.pi * self.radii**3


_BOUNDS = re.compile(r"^\s*(\S+)\s+(\S+)\s+([xyz])lo\s+([xyz])hi")


def read_lammps_data(path: str | Path) -> LammpsData:
    """Read a LAMMPS/LIGGGHTS data file with ``atom_style sphere`` atoms.

    Raises:
        ValueError: naming the line when the file is malformed (wrong column count,
            non-positive diameter or density, non-finite coordinates, atom count mismatch).
    """
    path = Path(path)
    lines = path.read_text().splitlines()
    n_atoms = None
    lower = np.zeros(3)
    upper = np.zeros(3)
    atoms_at = None
    for k, line in enumerate(lines):
        s = line.split("#")[0].strip()
        if not s:
            continue
        if s.endswith("atoms") and n_atoms is None and len(s.split()) == 2:
            n_atoms = int(s.split()[0])
            continue
        m = _BOUNDS.match(s)
        if m:
            axis = "xyz".index(m.group(3))
            lower[axis], upper[axis] = float(m.group(1)), float(m.group(2))
            continue
        if s.split()[0] == "Atoms":
            atoms_at = k
            break
    if n_atoms is None or atoms_at is None:
        raise ValueError(
            f"{path}: not a LAMMPS data file (no 'N atoms' header or no Atoms section)"
        )
    rows = []
    k = atoms_at + 1
    while k < len(lines) and len(rows) < n_atoms:
        s = lines[k].split("#")[0].strip()
        k += 1
        if not s:
            continue
        parts = s.split()
        if len(parts) not in (7, 10):
            raise ValueError(
                f"{path}:{k}: expected 7 columns 'id type diameter density x y z' "
                f"(atom_style sphere), got {len(parts)}"
            )
        rows.append([float(p) for p in parts[:7]])
    if len(rows) != n_atoms:
        raise ValueError(f"{path}: header says {n_atoms} atoms, Atoms section has {len(rows)}")
    a = np.asarray(rows)
    order = np.argsort(a[:, 0], kind="stable")
    a = a[order]
    ids = a[:, 0].astype(np.int64)
    if np.unique(ids).size != ids.size:
        raise ValueError(f"{path}: duplicate atom ids")
    diam, dens, pos = a[:, 2], a[:, 3], a[:, 4:7]
    bad = np.flatnonzero(~(diam > 0))
    if bad.size:
        raise ValueError(f"{path}: atom id {ids[bad[0]]} has non-positive diameter {diam[bad[0]]}")
    bad = np.flatnonzero(~(dens > 0))
    if bad.size:
        raise ValueError(f"{path}: atom id {ids[bad[0]]} has non-positive density {dens[bad[0]]}")
    bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
    if bad.size:
        raise ValueError(f"{path}: atom id {ids[bad[0]]} has non-finite position")
    return LammpsData(
        ids=ids,
        types=a[:, 1].astype(np.int64),
        radii=0.5 * diam,
        densities=dens.copy(),
        positions=np.ascontiguousarray(pos),
        box_lower=lower,
        box_upper=upper,
    )


def write_lammps_data(
    path: str | Path,
    positions: np.ndarray,
    radii: np.ndarray,
    densities: np.ndarray | float,
    box_lower,
    box_upper,
    types: np.ndarray | None = None,
) -> None:
    """Write an ``atom_style sphere`` data file (ids 1..N) readable by LAMMPS and by
    :func:`read_lammps_data`."""
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (n,))
    densities = np.broadcast_to(np.asarray(densities, dtype=float), (n,))
    types = np.ones(n, dtype=np.int64) if types is None else np.asarray(types, dtype=np.int64)
    n_types = int(types.max()) if n else 1
    out = ["LAMMPS data file written by mcdem", "", f"{n} atoms", f"{n_types} atom types", ""]
    for ax in range(3):
        c = "xyz"[ax]
        out.append(f"{box_lower[ax]:.17g} {box_upper[ax]:.17g} {c}lo {c}hi")
    out += ["", "Atoms # sphere", ""]
    for k in range(n):
        x, y, z = positions[k]
        out.append(
            f"{k + 1} {types[k]} {2 * radii[k]:.17g} {densities[k]:.17g} {x:.17g} {y:.17g} {z:.17g}"
        )
    Path(path).write_text("\n".join(out) + "\n")


#: columns of the dumps mcdem writes (OVITO maps them to its standard properties)
DUMP_COLUMNS = (
    "id",
    "type",
    "radius",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "omegax",
    "omegay",
    "omegaz",
    "fx",
    "fy",
    "fz",
)


def write_lammps_dump(
    path: str | Path,
    step: int,
    positions,
    radii,
    velocities,
    box_lower,
    box_upper,
    append: bool = False,
    *,
    periodic=(True, True, True),
    ids=None,
    types=None,
    angular_velocities=None,
    forces=None,
    tilt_xy: float | None = None,
) -> None:
    """Append (or write) one snapshot in LAMMPS text dump format, readable by OVITO, LAMMPS
    tools and :func:`read_lammps_dump`.

    Columns: ``id type radius x y z vx vy vz`` and, when given, ``omegax omegay omegaz``
    (angular velocities [rad/s]) and ``fx fy fz`` (forces [N]); SI units. ``periodic`` sets
    the boundary flags of ``ITEM: BOX BOUNDS`` (``pp`` periodic, ``ff`` fixed: walls or open).
    ``ids`` default 1..N (LAMMPS ids are >= 1), ``types`` default 1. ``tilt_xy`` [m] makes the
    cell triclinic (``ITEM: BOX BOUNDS xy xz yz``, LAMMPS' bounding-box convention: the
    x bounds widened by min(0, xy) and max(0, xy)), the Lees–Edwards cell."""
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    flags = " ".join("pp" if p else "ff" for p in periodic)
    if ids is not None and n and int(np.min(ids)) < 1:
        raise InputError(f"write_lammps_dump: LAMMPS ids must be >= 1, got {int(np.min(ids))}")
    head = [
        "ITEM: TIMESTEP",
        str(int(step)),
        "ITEM: NUMBER OF ATOMS",
        str(n),
    ]
    if tilt_xy is None:
        head.append(f"ITEM: BOX BOUNDS {flags}")
        head += [f"{box_lower[a]:.17g} {box_upper[a]:.17g}" for a in range(3)]
    else:
        xy = float(tilt_xy)
        head.append(f"ITEM: BOX BOUNDS xy xz yz {flags}")
        head.append(
            f"{box_lower[0] + min(0.0, xy):.17g} {box_upper[0] + max(0.0, xy):.17g} {xy:.17g}"
        )
        head.append(f"{box_lower[1]:.17g} {box_upper[1]:.17g} 0")
        head.append(f"{box_lower[2]:.17g} {box_upper[2]:.17g} 0")
    cols = [
        np.arange(1, n + 1) if ids is None else np.asarray(ids),
        np.ones(n) if types is None else np.asarray(types),
        np.asarray(radii),
        positions,
        np.asarray(velocities),
    ]
    names = list(DUMP_COLUMNS[:9])
    for extra, label in ((angular_velocities, DUMP_COLUMNS[9:12]), (forces, DUMP_COLUMNS[12:15])):
        if extra is not None:
            cols.append(np.asarray(extra, dtype=float).reshape(n, 3))
            names += list(label)
    head.append("ITEM: ATOMS " + " ".join(names))
    body = np.column_stack(cols)
    with open(path, "a" if append else "w") as fh:
        fh.write("\n".join(head) + "\n")
        np.savetxt(fh, body, fmt=["%d", "%d"] + ["%.17g"] * (len(names) - 2))


@dataclass(frozen=True)
class DumpFrame:
    """One snapshot of a LAMMPS text dump.

    Attributes:
        step: the TIMESTEP. box_lower, box_upper: (3,) [m] (of a triclinic cell: the cell's
            own lo/hi, the bounding box the file holds narrowed by its tilts). boundary: the
            three flags of ``ITEM: BOX BOUNDS`` (``("pp", "pp", "ff")``; empty if the file
            has none). tilt: (xy, xz, yz) [m], zeros for an orthogonal cell.
        columns: dict of per-atom arrays keyed by the dump's column names (``id``, ``type``,
            ``radius``, ``x``, ``y``, ``z``, ``vx``, ...), sorted by ``id`` when present.
    """

    step: int
    box_lower: np.ndarray
    box_upper: np.ndarray
    columns: dict
    boundary: tuple = ()
    tilt: tuple = (0.0, 0.0, 0.0)  # (xy, xz, yz) [m] of a triclinic cell

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) from the ``x y z`` columns (or ``xu yu zu``)."""
        for names in (("x", "y", "z"), ("xu", "yu", "zu")):
            if all(c in self.columns for c in names):
                return np.column_stack([self.columns[c] for c in names])
        raise KeyError("dump has no x y z columns")


def read_lammps_dump(path: str | Path) -> list[DumpFrame]:
    """Read every snapshot of a LAMMPS text dump (``dump custom`` / ``atom`` layouts, as
    written by :func:`write_lammps_dump` or LAMMPS/LIGGGHTS).

    Raises:
        ValueError: naming the line when a section is truncated or malformed.
    """
    path = Path(path)
    lines = path.read_text().splitlines()
    frames: list[DumpFrame] = []
    k = 0
    while k < len(lines):
        if not lines[k].startswith("ITEM: TIMESTEP"):
            k += 1
            continue
        try:
            step = int(lines[k + 1].split()[0])
            if not lines[k + 2].startswith("ITEM: NUMBER OF ATOMS"):
                raise ValueError("expected 'ITEM: NUMBER OF ATOMS'")
            n = int(lines[k + 3].split()[0])
            if not lines[k + 4].startswith("ITEM: BOX BOUNDS"):
                raise ValueError("expected 'ITEM: BOX BOUNDS'")
            words = lines[k + 4].split()[3:]
            boundary = tuple(words[-3:])
            rows3 = [[float(v) for v in lines[k + 5 + a].split()] for a in range(3)]
            bounds = np.array([r[:2] for r in rows3])
            tilt = (0.0, 0.0, 0.0)
            if words[:3] == ["xy", "xz", "yz"]:
                xy, xz, yz = rows3[0][2], rows3[1][2], rows3[2][2]
                tilt = (xy, xz, yz)
                bounds[0] -= [min(0.0, xy, xz, xy + xz), max(0.0, xy, xz, xy + xz)]
                bounds[1] -= [min(0.0, yz), max(0.0, yz)]
            head = lines[k + 8]
            if not head.startswith("ITEM: ATOMS"):
                raise ValueError("expected 'ITEM: ATOMS'")
            names = head.split()[2:]
            rows = lines[k + 9 : k + 9 + n]
            if len(rows) != n:
                raise ValueError(f"snapshot has {len(rows)} of {n} atom lines")
            data = np.array([[float(v) for v in r.split()] for r in rows]).reshape(n, len(names))
        except (IndexError, ValueError) as exc:
            raise ValueError(f"{path}:{k + 1}: malformed dump snapshot: {exc}") from None
        cols = {c: data[:, q] for q, c in enumerate(names)}
        if "id" in cols:
            order = np.argsort(cols["id"], kind="stable")
            cols = {c: v[order] for c, v in cols.items()}
            cols["id"] = cols["id"].astype(np.int64)
        if "type" in cols:
            cols["type"] = cols["type"].astype(np.int64)
        frames.append(
            DumpFrame(step, bounds[:, 0].copy(), bounds[:, 1].copy(), cols, boundary, tilt)
        )
        k += 9 + n
    return frames
