"""Files written safely, and the one JSON convention of the package.

* :func:`atomic_path`: write a file under a temporary name in the target's folder and rename
  it over the target when the block succeeds (``os.replace`` is atomic on POSIX): a run
  killed during a save leaves the previous file intact, never a torn one. Every checkpoint,
  series, packing cache, cache entry and table of the package is written through it.
* :func:`to_jsonable`: numpy scalars and arrays to Python, ``Path`` to ``str``, dict keys to
  ``str`` and non-finite floats to ``None`` — the JSON the package writes is always valid
  JSON (``null``, never a bare ``NaN``).
* :func:`write_csv`: the one CSV layout of the package — the column names on the first line,
  then ``#`` comment lines (units per column, provenance), then the rows. It reads as is with
  ``numpy.genfromtxt(path, delimiter=",", names=True)``, ``pandas.read_csv(path, comment="#")``
  and :class:`csv.DictReader` after dropping ``#`` lines.
* :func:`write_json`, :func:`stable_hash`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "source_commit",
    "package_version",
    "check_output_dir",
    "atomic_path",
    "atomic_write_text",
    "write_json",
    "to_jsonable",
    "stable_hash",
    "jsonable_default",
    "write_csv",
]


def _read_umask() -> int:
    """The process umask (read once, at import: os.umask can only be read by setting it,
    which is not thread-safe later)."""
    m = os.umask(0o022)
    os.umask(m)
    return m


_UMASK = _read_umask()


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp", make_parents: bool = True):
    """Yield a temporary path next to ``path``; on success it replaces ``path``, on any
    exception (``KeyboardInterrupt`` included) it is removed and ``path`` is untouched.

    ``make_parents=False`` requires the folder to exist (:class:`FileNotFoundError`
    otherwise)."""
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    elif not path.parent.is_dir():
        raise FileNotFoundError(f"{path.parent}: no such directory")
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes the file 0600; the result gets the mode a plain open() would give
        # (0666 less the umask), so results and package data stay readable by others
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def to_jsonable(x):
    """A copy of ``x`` that :func:`json.dumps` writes as valid JSON: numpy scalars/arrays and
    tuples to Python lists and numbers, ``Path`` to ``str``, keys to ``str``, NaN/inf to
    ``None``."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def jsonable_default(x):
    """``default=`` hook of :func:`json.dumps` for numpy values and paths."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON-able: {type(x)}")


def write_json(path: str | Path, obj, indent: int | None = 1) -> None:
    """``to_jsonable(obj)`` written atomically to ``path``."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent, allow_nan=False))


def read_document(path: str | Path, schema: str, what: str, how: str, kind: str) -> dict:
    """The JSON document at ``path`` if its ``schema`` tag is ``schema``.
    :class:`~mcdem.InputError` ``"no WHAT at PATH (run: HOW)"`` for a missing file and
    ``"PATH: unknown KIND 'found' (expected SCHEMA)"`` for another schema."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"no {what} at {p} (run: {how})")
    d = json.loads(p.read_text())
    if d.get("schema") != schema:
        raise InputError(f"{p}: unknown {kind} {d.get('schema')!r} (expected {schema})")
    return d


def stable_hash(obj) -> str:
    """A hash of a JSON-able object that does not depend on dict order or the session
    (floats by their repr, so 0.1 and 0.1000000001 differ)."""
    s = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=jsonable_default)
    return hashlib.sha256(s.encode()).hexdigest()[:16]


def write_csv(path: str | Path, columns, rows, meta=()) -> None:
    """Write a table atomically (layout: module docstring).

    ``columns``: ``(name, unit)`` pairs (unit ``"-"`` for dimensionless; ``""`` for text);
    ``rows``: sequences (or dicts keyed by name) of values — floats are written with 10
    significant digits, non-finite ones as ``nan``/``inf``; ``meta``: extra comment lines."""
    import csv
    import io

    names = [c for c, _ in columns]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    buf.write("# units: " + ", ".join(f"{c} [{u}]" for c, u in columns if u) + "\n")
    for line in meta:
        buf.write("# " + str(line).replace("\n", " ") + "\n")
    for r in rows:
        vals = [r[c] for c in names] if isinstance(r, dict) else list(r)
        w.writerow([f"{v:.10g}" if isinstance(v, (float, np.floating)) else v for v in vals])
    atomic_write_text(path, buf.getvalue())


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Make sure ``path`` is a folder results can be written into — before a run starts, not
    after it: created (with its parents) if missing; :class:`~mcdem.InputError` naming
    ``option`` and the reason when it is an existing file, cannot be created or is not
    writable (a read-only file system, no permission). Returns the path."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {p}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {p}: cannot create the folder ({exc.strerror})") from None
    try:
        with tempfile.NamedTemporaryFile(dir=p, prefix=".mcdem-write-test-"):
            pass
    except OSError as exc:
        raise InputError(f"{option} {p}: the folder is not writable ({exc.strerror})") from None
    return p


def package_version() -> str:
    """The installed mcdem distribution's version (``"unknown"`` when it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version("mcdem")
    except metadata.PackageNotFoundError:
        return "unknown"


def source_commit() -> str | None:
    """The git commit of the source tree this package runs from (an editable install in a
    checkout), or ``None`` (an installed wheel, no git): for the provenance of results."""
    import subprocess

    try:
        return (
            subprocess.run(
                ["git", "rev-parse", "HEAD"],
                cwd=Path(__file__).parent,
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            or None
        )
    except Exception:  # noqa: BLE001 - provenance is best effort
        return None
