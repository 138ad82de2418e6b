"""Trajectories of a simulation for OVITO and ParaView.

:class:`TrajectoryWriter` writes one frame each time it is called with a simulation, so it
plugs into the run hook::

    with mcdem.io.TrajectoryWriter("out/traj.lammpstrj") as dump:
        sim.run(20000, every=500, callback=dump)

The format follows the suffix:

* ``.lammpstrj`` / ``.dump`` — a LAMMPS text dump (one file, frames appended): ``id type
  radius x y z vx vy vz omegax omegay omegaz fx fy fz`` with ``pp``/``ff`` boundary flags
  (periodic / walled or open axes). OVITO and LAMMPS tools read it as is. ``id`` is the
  particle's mcdem id + 1 (LAMMPS ids start at 1; mcdem's default ids are the insertion
  index 0..N-1, and they stay with a particle when others are removed), ``type`` its
  material index + 1. The cell of each frame is the region the walls and periodic axes
  enclose then (:meth:`mcdem.Simulation.enclosed_bounds`: a moving piston moves the top of
  the cell, frame by frame). A Lees–Edwards box is written as the triclinic cell of LAMMPS'
  ``fix deform ... remap v``: ``ITEM: BOX BOUNDS xy xz yz pp pp pp`` with the tilt
  ``xy`` = the current image offset (mapped into [-L_x/2, L_x/2]), so that OVITO pairs the
  images across y as the engine does.
* ``.pvd`` — a ParaView collection: ``<stem>.pvd`` (the time series index, rewritten after
  every frame, so an interrupted run leaves a valid file) and ``<stem>/<stem>_NNNNNN.vtu``
  (one VTK unstructured grid per frame, written with meshio): the particles are points
  (vertex cells) with ``radius`` [m], ``velocity`` [m/s], ``angular_velocity`` [rad/s],
  ``force`` [N], ``id``, ``type``; with ``contacts=True`` the particle–particle contact network
  is added as line cells carrying ``normal_force`` [N] (contacts across a periodic or
  Lees–Edwards boundary end at the partner's image, an extra point of radius 0). The point
  field ``kind`` tells the points apart: 0 a particle, 1 a contact's image point, 2 a wall
  corner (their ``id`` is -1); each wall axis-aligned to an open axis is a quad cell over the
  enclosed region with cell data ``wall`` (its index; -1 on other cells) and ``normal_force``
  (the particles' force on it along its normal [N]).

The first frame is the state before the first step when the writer is the run's callback
(``sim.run(n, every=K, callback=writer)`` calls :meth:`TrajectoryWriter.start`); a frame of a
step already written is not written twice, so calling :meth:`TrajectoryWriter.write` after a
run always adds the final state exactly once.

Quantities are SI. Positions are those of the user's particles in their order (``id``).
The writer only reads the simulation (``state``, ``box``, ``step``, ``time``,
``enclosed_bounds()``, ``contacts()``, ``wall_forces()``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import InputError
from .files import atomic_path
from .lammps import write_lammps_dump

__all__ = ["TrajectoryWriter", "FORMATS"]

#: suffix -> format
FORMATS = {".lammpstrj": "lammps", ".dump": "lammps", ".pvd": "pvd"}


class TrajectoryWriter:
    """Write a frame of a simulation each time the writer is called (module docstring).

    Args:
        path: output file; the suffix picks the format (``.lammpstrj``, ``.dump``, ``.pvd``).
        contacts: ``.pvd`` only: also write the contact network with its normal forces.
        every: how often :meth:`mcdem.Simulation.run` should call it (steps), a convenience
            for ``sim.run(n, every=writer.every, callback=writer)``; ``None`` = not set.

    The file (and, for ``.pvd``, its frame folder) is started afresh by the first frame; the
    folder holding ``path`` must exist.
    """

    def __init__(self, path: str | Path, contacts: bool = False, every: int | None = None):
        self.path = Path(path)
        self.format = FORMATS.get(self.path.suffix.lower())
        if self.format is None:
            raise InputError(
                f"TrajectoryWriter: unknown format {self.path.suffix!r} of {self.path} "
                f"(use {', '.join(FORMATS)})"
            )
        if contacts and self.format != "pvd":
            raise InputError("TrajectoryWriter: contacts=True needs the .pvd format")
        if not self.path.parent.is_dir():
            raise InputError(f"TrajectoryWriter: folder {self.path.parent} does not exist")
        if every is not None and (int(every) != every or every < 1):
            raise InputError(f"TrajectoryWriter: every must be an integer >= 1, got {every!r}")
        self.contacts = bool(contacts)
        self.every = None if every is None else int(every)
        self.frames = 0
        self.last_step: int | None = None
        self._pvd: list[tuple[float, str]] = []

    # ---- context manager and hook -----------------------------------------------------
    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def __call__(self, sim) -> None:
        self.write(sim)

    def start(self, sim) -> None:
        """Run hook before the first step: the initial state, if the file has no frame yet."""
        if self.frames == 0:
            self.write(sim)

    def close(self) -> None:
        """Nothing stays open between frames; kept for the context-manager protocol."""

    # ---- resuming -------------------------------------------------------------------------
    def resume_state(self) -> dict:
        """What :meth:`resume` needs to continue this file after a restart from a checkpoint
        taken now (JSON-able): the frame count and the file length (LAMMPS) or the frame
        index (ParaView)."""
        st = {"format": self.format, "frames": self.frames, "last_step": self.last_step}
        if self.format == "lammps":
            st["bytes"] = self.path.stat().st_size if self.frames else 0
        else:
            st["pvd"] = [list(f) for f in self._pvd]
        return st

    def resume(self, state: dict) -> None:
        """Continue a trajectory from :meth:`resume_state`: frames written after that state
        (by a run that was then interrupted) are removed, so the resumed file holds every
        frame exactly once."""
        if state.get("format") != self.format:
            raise InputError(
                f"TrajectoryWriter.resume: {self.path} was a {state.get('format')!r} "
                f"trajectory, not {self.format!r}"
            )
        frames = int(state["frames"])
        if self.format == "lammps":
            size = int(state["bytes"])
            if frames and (not self.path.is_file() or self.path.stat().st_size < size):
                raise InputError(
                    f"TrajectoryWriter.resume: {self.path} is missing or shorter "
                    f"than its {frames} checkpointed frames"
                )
            if self.path.is_file():
                with open(self.path, "r+b") as f:
                    f.truncate(size)
        else:
            self._pvd = [(float(t), str(f)) for t, f in state["pvd"]]
            folder = self._frame_dir()
            keep = {Path(f).name for _, f in self._pvd}
            missing = [f for f in keep if not (folder / f).is_file()]
            if missing:
                raise InputError(f"TrajectoryWriter.resume: frame {folder / missing[0]} is missing")
            for old in folder.glob(f"{folder.name}_*.vtu"):
                if old.name not in keep:
                    old.unlink()
            if self._pvd:
                self._write_index()
        self.frames = frames
        self.last_step = state.get("last_step")

    # ---- frames ---------------------------------------------------------------------------
    def write(self, sim) -> None:
        """Append the current state of ``sim`` as one frame (nothing if this step is the last
        frame's)."""
        if self.last_step is not None and self.frames and sim.step == self.last_step:
            return
        st = sim.state
        types = np.asarray(st.material_index) + 1
        if self.format == "lammps":
            lo, hi = sim.enclosed_bounds()  # the frame's cell: walls and periodic axes
            write_lammps_dump(
                self.path,
                sim.step,
                st.positions,
                st.radii,
                st.velocities,
                lo,
                hi,
                append=self.frames > 0,
                periodic=sim.box.periodic,
                ids=np.asarray(st.ids) + 1,
                types=types,
                angular_velocities=st.angular_velocities,
                forces=st.forces,
                tilt_xy=_tilt_xy(sim),
            )
        else:
            self._write_vtu(sim, types)
        self.frames += 1
        self.last_step = int(sim.step)

    def _frame_dir(self) -> Path:
        return self.path.with_suffix("")

    def _write_vtu(self, sim, types) -> None:
        import meshio

        st = sim.state
        x = np.array(st.positions)
        n = x.shape[0]
        points = [x]
        cells = [("vertex", np.arange(n).reshape(-1, 1))]
        point_data = {
            "radius": np.array(st.radii),
            "velocity": np.array(st.velocities),
            "angular_velocity": np.array(st.angular_velocities),
            "force": np.array(st.forces),
            "id": np.array(st.ids),
            "type": types.astype(np.int64),
            "kind": np.zeros(n, np.int64),
        }
        cell_data = {"normal_force": [np.zeros(n)], "wall": [np.full(n, -1, np.int64)]}

        def add_points(p, kind):
            """Points that are not particles: id -1, their kind, zeros elsewhere."""
            m = p.shape[0]
            points.append(p)
            for k, v in point_data.items():
                fill = {"id": -1, "kind": kind}.get(k, 0)
                point_data[k] = np.concatenate([v, np.full((m,) + v.shape[1:], fill, v.dtype)])
            return sum(q.shape[0] for q in points) - m

        if self.contacts:
            c = sim.contacts()
            pp = np.asarray(c["j"]) >= 0
            i, j = np.asarray(c["i"])[pp], np.asarray(c["j"])[pp]
            branch = np.asarray(c["branch"])[pp]
            normal = np.asarray(c["normal"])[pp]
            fn = np.abs(np.einsum("ij,ij->i", np.asarray(c["force"])[pp], normal))
            end = j.copy()
            image = ~np.all(
                np.isclose(
                    x[i] - x[j], branch, rtol=0, atol=1e-12 * (1 + np.abs(branch).max(initial=0))
                ),
                axis=1,
            )
            if image.any():  # the partner across a periodic / LE boundary: its image point
                first = add_points(x[i[image]] - branch[image], 1)
                end[image] = first + np.arange(int(image.sum()))
            cells.append(("line", np.stack([i, end], axis=1)))
            cell_data["normal_force"].append(fn)
            cell_data["wall"].append(np.full(i.size, -1, np.int64))
        quads, walls = _wall_quads(sim)
        if walls:
            fw = np.asarray(sim.wall_forces())
            first = add_points(quads.reshape(-1, 3), 2)
            cells.append(("quad", first + np.arange(4 * len(walls)).reshape(-1, 4)))
            cell_data["wall"].append(np.array(walls, np.int64))
            cell_data["normal_force"].append(
                np.array([-fw[w] @ np.asarray(sim._core.wall_normal(w)) for w in walls])
            )
        mesh = meshio.Mesh(
            np.concatenate(points), cells, point_data=point_data, cell_data=cell_data
        )
        folder = self._frame_dir()
        if self.frames == 0:
            folder.mkdir(exist_ok=True)
            for old in folder.glob(f"{folder.name}_*.vtu"):
                old.unlink()
            self._pvd = []
        name = f"{folder.name}_{self.frames:06d}.vtu"
        meshio.write(folder / name, mesh, file_format="vtu")
        self._pvd.append((float(sim.time), f"{folder.name}/{name}"))
        self._write_index()

    def _write_index(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for t, f in self._pvd:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0", file=f)
        with atomic_path(self.path) as tmp:
            ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")


def _tilt_xy(sim) -> float | None:
    """The Lees–Edwards image offset as LAMMPS' xy tilt in [-L_x/2, L_x/2] (None: no shear)."""
    box = sim.box
    if not getattr(box, "shear_rate", 0.0):
        return None
    lx = box.upper[0] - box.lower[0]
    off = float(sim.shear_offset) % lx
    return off - lx if off > 0.5 * lx else off


def _wall_quads(sim) -> tuple[np.ndarray, list[int]]:
    """(W', 4, 3) corners of each wall normal to an open axis, spanning the enclosed region
    on the other two axes, and their wall indices."""
    lo, hi = sim.enclosed_bounds()
    quads, walls = [], []
    for w in range(sim.n_walls):
        nrm = np.asarray(sim._core.wall_normal(w))
        a = int(np.argmax(np.abs(nrm)))
        if sim.box.periodic[a] or abs(nrm[a]) < 1.0 - 1e-12:
            continue
        b, c = [k for k in range(3) if k != a]
        q = np.zeros((4, 3))
        q[:, a] = sim._core.wall_point(w)[a]
        q[:, b] = [lo[b], hi[b], hi[b], lo[b]]
        q[:, c] = [lo[c], lo[c], hi[c], hi[c]]
        quads.append(q)
        walls.append(w)
    return (np.array(quads) if quads else np.zeros((0, 4, 3))), walls
