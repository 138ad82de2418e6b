"""``mcdem data``: the input data the package does not ship (:mod:`mcdem.io.datasets`).

* ``mcdem data fetch [NAME ...]`` downloads each dataset (default: all) into the user's cache
  with a progress bar and checks its SHA-256; a dataset already there, or in a ``shared/data``
  folder beside the checkout, is not downloaded again.
* ``mcdem data list`` shows every dataset: where its local copy is (or ``-``), where a
  download goes, its URL and digest (``--json`` for the same as JSON).

``MCDEM_DATA_DIR`` sets the cache folder; ``MCDEM_DATA_BASE_URL`` replaces the origin by a
mirror laid out like it (the file's path below the base is unchanged). Offline, or when the
downloaded bytes have another digest, the command exits with status 2 and one line saying
what to do; nothing partial is left in the cache.
"""

from __future__ import annotations

import json

from ..io import datasets
from ._help import HelpFormatter

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "data",
        help="fetch the input data the package does not ship; list what is cached where",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    dsub = p.add_subparsers(dest="data_command", metavar="COMMAND")
    f = dsub.add_parser(
        "fetch",
        help="download datasets into the cache (checked by SHA-256)",
        formatter_class=HelpFormatter,
    )
    f.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"datasets to fetch (default all: {', '.join(sorted(datasets.REGISTRY))})",
    )
    f.add_argument("--no-progress", action="store_true", help="no progress bar")
    f.set_defaults(func=fetch)
    ls = dsub.add_parser(
        "list",
        help="every dataset, its local copy, cache path and URL",
        formatter_class=HelpFormatter,
    )
    ls.add_argument("--json", action="store_true", help="print the listing as JSON")
    ls.set_defaults(func=listing)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def fetch(args) -> int:
    names = args.names or sorted(datasets.REGISTRY)
    for name in names:
        datasets.url(name)  # an unknown name fails before anything is downloaded
    for name in names:
        path = datasets.fetch(name, progress=not args.no_progress)
        print(f"{name}: {path}")
    return 0


def listing(args) -> int:
    rows = datasets.listing()
    if args.json:
        print(json.dumps({"cache": str(datasets.cache_dir()), "datasets": rows}, indent=2))
        return 0
    print(f"cache: {datasets.cache_dir()}")
    for r in rows:
        where = f"{r['path']} ({r['source']})" if r["path"] else "- (not on this machine)"
        print(f"{r['name']}: {where}")
        print(f"  download to {r['cache']}")
        print(f"  from {r['url']}")
        print(f"  sha256 {r['sha256']}")
    return 0
