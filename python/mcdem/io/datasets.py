"""Input data the package does not ship, fetched by URL and checked by SHA-256 (pooch).

One dataset today, ``hydrogel514``: the measured initial packing of the 514-sphere hydrogel
compression experiment of Brodu, Dijksman & Behringer (Phys. Rev. E 91, 032201, 2015), as
its authors published it with the multi-contact example of LIGGGHTS-PUBLIC (CFDEMproject,
GPL; commit ``3d5c00f2``, ``examples/LIGGGHTS/Tutorials_public/hydrogel_multicontact/``).
The file is read, never redistributed: :func:`fetch` downloads it into the user's cache on
first use.

Where a file is looked for, in this order (the first that exists is used, after its digest is
checked):

1. the cache, ``$MCDEM_DATA_DIR/<name>/<file>`` (default: the user cache folder of
   ``mcdem``, e.g. ``~/.cache/mcdem`` on Linux);
2. a ``shared/data/<name>/<file>`` beside the checkout the package runs from, or beside or
   in the current directory (a development tree);
3. otherwise it is downloaded from ``$MCDEM_DATA_BASE_URL/<path>`` (default: the origin
   repository at the pinned commit; a mirror keeps the origin's paths below its base) into
   the cache, through a temporary file that is renamed only once its digest matches.

Errors are :class:`DataUnavailableError` (an :class:`~mcdem.InputError`: the command line
exits with status 2): offline or the server failing (the message names the URL, the cache
path and how to place the file by hand), or a digest that differs (both digests named;
nothing is left in the cache).

Example:
    >>> from mcdem.io import datasets
    >>> sorted(datasets.REGISTRY)
    ['hydrogel514']
    >>> datasets.url("hydrogel514").endswith("hydrogel_multicontact/data/input.data")
    True
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = [
    "Dataset",
    "DataUnavailableError",
    "REGISTRY",
    "ORIGIN",
    "cache_dir",
    "base_url",
    "url",
    "locate",
    "fetch",
    "listing",
    "digest",
]

#: the origin of the published files: LIGGGHTS-PUBLIC at a fixed commit (raw file server)
ORIGIN = (
    "https://raw.githubusercontent.com/CFDEMproject/LIGGGHTS-PUBLIC/"
    "3d5c00f20519e6bb6eb6756f51f1ad36564e649d"
)


class DataUnavailableError(InputError):
    """A dataset could not be found, downloaded or verified (see the message)."""


@dataclass(frozen=True)
class Dataset:
    """One downloadable file: ``name`` (its folder in the cache), ``filename``, ``path``
    below the base URL, ``sha256`` of its bytes, and the citation for the docs."""

    name: str
    filename: str
    path: str
    sha256: str
    citation: str


REGISTRY: dict[str, Dataset] = {
    "hydrogel514": Dataset(
        name="hydrogel514",
        filename="input.data",
        path="examples/LIGGGHTS/Tutorials_public/hydrogel_multicontact/data/input.data",
        sha256="9524f5825960f27012b9f517013e91bf9b8aa70e4aac7ee5d50c6d2d914814ff",
        citation=(
            "N. Brodu, J. A. Dijksman, R. P. Behringer, Phys. Rev. E 91, 032201 (2015); "
            "file from CFDEMproject/LIGGGHTS-PUBLIC, commit 3d5c00f2"
        ),
    ),
}


def _dataset(name: str) -> Dataset:
    try:
        return REGISTRY[name]
    except KeyError:
        raise InputError(
            f"unknown dataset {name!r} (known: {', '.join(sorted(REGISTRY))})"
        ) from None


def cache_dir() -> Path:
    """The cache folder: ``$MCDEM_DATA_DIR``, else the user cache folder of ``mcdem``."""
    env = os.environ.get("MCDEM_DATA_DIR")
    if env:
        return Path(env).expanduser()
    import pooch

    return Path(pooch.os_cache("mcdem"))


def base_url() -> str:
    """``$MCDEM_DATA_BASE_URL`` (a mirror laid out like the origin), else :data:`ORIGIN`."""
    return (os.environ.get("MCDEM_DATA_BASE_URL") or ORIGIN).rstrip("/")


def url(name: str) -> str:
    """The download URL of dataset ``name``."""
    return f"{base_url()}/{_dataset(name).path}"


def digest(path: str | os.PathLike) -> str:
    """SHA-256 hex digest of a file's bytes."""
    import pooch

    return pooch.file_hash(str(path), alg="sha256")


def _cached(ds: Dataset) -> Path:
    return cache_dir() / ds.name / ds.filename


def _beside_checkout(ds: Dataset) -> list[Path]:
    rel = Path("data") / ds.name / ds.filename
    cands = []
    for p in Path(__file__).resolve().parents:  # an editable install: <checkout>/python/mcdem/io
        if (p / "pyproject.toml").is_file():
            cands.append(p.parent / "shared" / rel)
            break
    cwd = Path.cwd()
    cands += [cwd.parent / "shared" / rel, cwd / "shared" / rel]
    return cands


def _checked(ds: Dataset, f: Path) -> Path:
    got = digest(f)
    if got != ds.sha256:
        raise DataUnavailableError(
            f"{f}: SHA-256 {got} differs from the expected {ds.sha256} for dataset {ds.name!r}; "
            "remove the file (or replace it with the published one)"
        )
    return f


def locate(name: str) -> Path | None:
    """The verified local copy of dataset ``name`` (the cache, then a ``shared/`` folder beside
    the checkout), or ``None`` when there is none; never downloads. A local copy whose digest
    differs raises :class:`DataUnavailableError`."""
    ds = _dataset(name)
    found = _first_local(ds)
    return None if found is None else _checked(ds, found[0])


def _first_local(ds: Dataset) -> tuple[Path, str] | None:
    """The first existing local copy in lookup order and where it is (``"cache"`` or
    ``"checkout"``), unverified; ``None`` when there is none."""
    for f, kind in [(_cached(ds), "cache")] + [(c, "checkout") for c in _beside_checkout(ds)]:
        if f.is_file():
            return f, kind
    return None


def _unavailable(ds: Dataset, src: str, why: str) -> DataUnavailableError:
    dest = _cached(ds)
    return DataUnavailableError(
        f"dataset {ds.name!r} could not be downloaded from {src} ({why}); place the file there "
        f"by hand as {dest} (SHA-256 {ds.sha256}), set MCDEM_DATA_BASE_URL to a mirror, or "
        "rerun `mcdem data fetch` when online"
    )


def fetch(name: str, *, progress: bool = True) -> Path:
    """The path of dataset ``name``: a verified local copy (:func:`locate`), else downloaded
    into the cache with a progress bar (``progress``) and verified. Raises
    :class:`DataUnavailableError` when offline, on a server error or an interrupted transfer
    (nothing is left in the cache), or when the downloaded bytes have another digest."""
    found = locate(name)
    if found is not None:
        return found
    import pooch
    import requests

    ds = _dataset(name)
    src = url(name)
    dest = _cached(ds)
    made = not dest.parent.exists()
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{ds.filename}.", suffix=".part", dir=dest.parent)
    os.close(fd)
    try:
        try:
            pooch.HTTPDownloader(progressbar=progress, timeout=60)(src, tmp, None)
        except requests.exceptions.RequestException as exc:
            raise _unavailable(ds, src, _reason(exc)) from None
        except OSError as exc:
            raise _unavailable(ds, src, f"{type(exc).__name__}: {exc}") from None
        got = digest(tmp)
        if got != ds.sha256:
            raise DataUnavailableError(
                f"dataset {ds.name!r} from {src}: SHA-256 {got} differs from the expected "
                f"{ds.sha256}; the file was not kept (a wrong mirror or a changed origin)"
            )
        os.replace(tmp, dest)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if made and not any(dest.parent.iterdir()):
            dest.parent.rmdir()
    return dest


def file_or_dataset(arg: str | os.PathLike, *, progress: bool = True) -> Path:
    """``arg`` as a path when a file of that name exists, else the dataset of that name
    (:func:`fetch`), else ``Path(arg)`` (for the caller to report as missing). Lets a
    ``--packing`` option take ``hydrogel514`` as well as a file."""
    f = Path(arg)
    if not f.exists() and str(arg) in REGISTRY:
        return fetch(str(arg), progress=progress)
    return f


def _reason(exc: Exception) -> str:
    import requests

    if isinstance(exc, requests.exceptions.HTTPError) and exc.response is not None:
        return f"HTTP {exc.response.status_code}"
    if isinstance(exc, requests.exceptions.ConnectionError):
        return "no connection"
    if isinstance(exc, requests.exceptions.Timeout):
        return "timed out"
    return f"interrupted transfer: {type(exc).__name__}"


def listing() -> list[dict]:
    """One row per dataset: ``name``, ``path`` (the local copy used, or ``None``), ``source``
    (``"cache"``, ``"checkout"`` or ``None``), ``cache`` (where a download goes), ``url`` and
    ``sha256``. A local copy with another digest shows ``source = "bad digest"``."""
    rows = []
    for name, ds in sorted(REGISTRY.items()):
        path, source = _first_local(ds) or (None, None)
        if path is not None and digest(path) != ds.sha256:
            source = "bad digest"
        rows.append(
            {
                "name": name,
                "path": None if path is None else str(path),
                "source": source,
                "cache": str(_cached(ds)),
                "url": url(name),
                "sha256": ds.sha256,
            }
        )
    return rows
