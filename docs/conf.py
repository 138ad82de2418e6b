"""Sphinx configuration of the mcdem documentation (``python -m sphinx -W -b html docs OUT``;
tests/test_docs.py builds it with warnings as errors)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

project = "mcdem"
author = "the mcdem developers"
copyright = "2026, " + author
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = True
napoleon_use_rtype = False
# Attributes sections render as :ivar: fields: autodoc already documents dataclass fields,
# and two attribute directives for one name would be a duplicate-object warning.
napoleon_use_ivar = True
html_theme = "alabaster"
exclude_patterns = ["_build"]
nitpicky = False
suppress_warnings = ["autodoc.import_object"]


def _cli_reference(app):
    """docs/_generated/cli.rst: the help of every sub-command, from the parser itself."""
    import argparse

    from mcdem.cli import build_parser

    parser = build_parser()
    out = [
        "Command line",
        "============",
        "",
        "Every option of every ``mcdem`` sub-command, generated from the parser "
        "(``mcdem COMMAND --help`` prints the same).",
        "",
    ]

    def walk(p, prefix):
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            title = prefix
            out.extend([title, "-" * len(title), "", ".. code-block:: text", ""])
            out.extend("   " + line for line in p.format_help().splitlines())
            out.append("")
            return
        for a in subs:
            for name, sp in a.choices.items():
                walk(sp, f"{prefix} {name}")

    walk(parser, "mcdem")
    gen = HERE / "_generated"
    gen.mkdir(exist_ok=True)
    (gen / "cli.rst").write_text("\n".join(out) + "\n")


def setup(app):
    app.connect("builder-inited", _cli_reference)
