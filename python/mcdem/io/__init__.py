"""Input and output (a leaf layer, usable from every layer).

* :mod:`.lammps` — LAMMPS/LIGGGHTS ``atom_style sphere`` data files and text dumps.
* :mod:`.trajectory` — :class:`TrajectoryWriter`: LAMMPS dumps and ParaView collections.
* :mod:`.files` — atomic writes and the package's JSON convention.
* :mod:`.datasets` — input data fetched by URL and SHA-256 into the user's cache (``mcdem data``).
"""

from .files import atomic_path, atomic_write_text, stable_hash, to_jsonable, write_csv, write_json
from .lammps import (
    DumpFrame,
    LammpsData,
    read_lammps_data,
    read_lammps_dump,
    write_lammps_data,
    write_lammps_dump,
)
from .trajectory import TrajectoryWriter

__all__ = [
    "DumpFrame",
    "LammpsData",
    "read_lammps_data",
    "read_lammps_dump",
    "write_lammps_data",
    "write_lammps_dump",
    "atomic_path",
    "atomic_write_text",
    "stable_hash",
    "to_jsonable",
    "write_json",
    "write_csv",
    "TrajectoryWriter",
]
