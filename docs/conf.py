"""Sphinx configuration of the mcdem documentation.

``python -m sphinx -n -W -b html docs OUT`` builds it; tests/test_docs.py does so with every
cross-reference checked (``-n``) and warnings as errors, and checks that the build writes
nothing into ``docs/`` (the command-line page is generated in memory by the ``mcdem-cli``
directive below, not as a file).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import types
from pathlib import Path

from docutils.parsers.rst import Directive
from docutils.statemachine import StringList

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
# NumPy-style type specs: "int, optional", "{"a", "b"}" and "list of float" render as words
# and literals instead of cross-references to "optional" or "{".
napoleon_preprocess_types = True
# Attributes sections render as :ivar: fields: autodoc already documents dataclass fields,
# and two attribute directives for one name would be a duplicate-object warning.
napoleon_use_ivar = True
html_theme = "alabaster"
exclude_patterns = ["_build"]
suppress_warnings = ["autodoc.import_object"]

# Every cross-reference must resolve (tests/test_docs.py builds with -n -W). References to
# the package resolve as Python resolves the name where the docstring is (the public
# re-exports ``mcdem.Simulation``, ``mcdem.InputError`` and names imported into a module land
# on the documented definition: see _resolve_as_python). What is left here are names of
# NumPy and of the standard library: there is no network for intersphinx to fetch their
# inventories, so they stay plain text.
nitpicky = True
nitpick_ignore = [
    ("py:class", "numpy.ndarray"),  # "Returns: numpy.ndarray", "(N, 3) ndarray" in docstrings
    ("py:class", "ndarray"),
    ("py:class", "enum.Enum"),  # the base class of the parameter enums (MCMode, MprAction, ...)
    ("py:func", "json.dumps"),
    ("py:class", "csv.DictReader"),
    ("py:func", "time.process_time"),
    ("py:mod", "tomllib"),
    ("py:class", "distributed.LocalCluster"),  # dask.distributed, in mcdem.workflows.cluster
]


# --- the command-line page -------------------------------------------------------------------


def _cli_lines() -> list[str]:
    """reST of every ``mcdem`` sub-command's help, from the parser itself. Before each
    sub-command of a module not yet named, a ``py:module`` target for that module
    (``mcdem.cli.compress`` etc.), so docstrings can refer to the command by its module."""
    from mcdem.cli import build_parser

    out: list[str] = []
    seen: set[str] = set()

    def walk(p, prefix):
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.extend([prefix, "-" * len(prefix), ""])
            module = getattr(p.get_default("func"), "__module__", None)
            if module and module.startswith("mcdem.cli.") and module not in seen:
                seen.add(module)
                out.extend([f".. py:module:: {module}", f"   :synopsis: ``{prefix}``", ""])
            out.extend([".. code-block:: text", ""])
            out.extend("   " + line for line in p.format_help().splitlines())
            out.append("")
            return
        for a in subs:
            for name, sp in a.choices.items():
                walk(sp, f"{prefix} {name}")

    walk(build_parser(), "mcdem")
    return out


class CliReference(Directive):
    """``.. mcdem-cli::``: the help of every sub-command as sections of the current page."""

    has_content = False

    def run(self):
        source = self.state_machine.get_source_and_line(self.lineno)[0]
        self.state_machine.insert_input(StringList(_cli_lines(), source=source), source)
        return []


# --- cross-references resolved as Python resolves names --------------------------------------

_MISSING = object()
_PRIMITIVE = (int, float, complex, str, bytes, bool, type(None), tuple, frozenset)
_DOCUMENTED: dict[int, tuple] = {}  # id(env) -> (number of objects, table, the objects)


def _import_dotted(path: str, want_module: bool = False):
    """The object a dotted name denotes (the longest importable module, then attributes), or
    _MISSING."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except Exception:
            continue
        for attr in parts[i:]:
            try:
                obj = getattr(obj, attr)
            except AttributeError:
                return _MISSING
        if want_module and not isinstance(obj, types.ModuleType):
            return _MISSING
        return obj
    return _MISSING


def _documented_objects(env) -> dict[int, str]:
    """id(object) -> its documented full name, for every object of the Python domain that is
    not a plain value (small ints and strings are shared, so identity says nothing there)."""
    domain = env.get_domain("py")
    cache = _DOCUMENTED.get(id(env))
    if cache is None or cache[0] != len(domain.objects):
        table: dict[int, str] = {}
        keep: list[object] = []
        for name, entry in domain.objects.items():
            if entry.aliased:
                continue
            obj = _import_dotted(name, want_module=entry.objtype == "module")
            if obj is _MISSING or isinstance(obj, _PRIMITIVE):
                continue
            obj = getattr(obj, "__func__", obj)  # a classmethod is a new bound method per lookup
            table.setdefault(id(obj), name)
            keep.append(obj)
        cache = (len(domain.objects), table, keep)
        _DOCUMENTED[id(env)] = cache
    return cache[1]


def _resolve_as_python(app, env, node, contnode):
    """A ``py`` reference that Sphinx did not find: look the name up as Python would in the
    module (and class) whose docstring holds it — class scope, module scope, then as an
    absolute name — and, when that object is documented under another name (a re-export
    such as ``mcdem.Simulation``, a name imported into the module), link to it there."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip(".~")
    if not target:
        return None
    modname, clsname = node.get("py:module"), node.get("py:class")
    scopes = []
    if modname and clsname:
        scopes.append(f"{modname}.{clsname}")
    if modname:
        scopes.append(modname)
    scopes.append("")
    want_module = node.get("reftype") == "mod"
    documented = _documented_objects(env)
    domain = env.get_domain("py")
    for scope in scopes:
        obj = _import_dotted(f"{scope}.{target}" if scope else target, want_module)
        if obj is _MISSING or isinstance(obj, _PRIMITIVE):
            continue
        name = documented.get(id(getattr(obj, "__func__", obj)))
        if name is None:
            return None
        return _link(app, env, node, contnode, name)
    # A name the module does not hold at run time (imported for type checking only, or a
    # class's method written as ``Class.method``): the documented object whose full name ends
    # in it, when exactly one does.
    suffix = "." + target
    hits = [n for n in domain.objects if n.endswith(suffix) and not domain.objects[n].aliased]
    if want_module:
        hits = [n for n in hits if domain.objects[n].objtype == "module"]
    if len(hits) == 1:
        return _link(app, env, node, contnode, hits[0])
    return None


def _link(app, env, node, contnode, name):
    domain = env.get_domain("py")
    role = "mod" if domain.objects[name].objtype == "module" else "obj"
    return domain.resolve_xref(env, node["refdoc"], app.builder, role, name, node, contnode)


# --- napoleon: the project's #: comments are prose --------------------------------------------


def _napoleon_prose_attributes(app, what, name, obj, options, lines):
    """Napoleon reads ``words: more`` on the first line of a data or attribute docstring as
    the attribute's type ("hydrogel particles: E [Pa], nu, density" would render as the type
    "hydrogel particles"). This project writes types as annotations and its ``#:`` comments
    as prose, so those docstrings get napoleon's section parsing without that rule."""
    from sphinx.ext.napoleon import _process_docstring

    _process_docstring(
        app, "module" if what in ("data", "attribute") else what, name, obj, options, lines
    )


def setup(app):
    from sphinx.ext.napoleon import _process_docstring

    for listener in list(app.events.listeners.get("autodoc-process-docstring", [])):
        if listener.handler is _process_docstring:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", _napoleon_prose_attributes)
    app.connect("missing-reference", _resolve_as_python)
    app.add_directive("mcdem-cli", CliReference)
    return {"parallel_read_safe": True}
