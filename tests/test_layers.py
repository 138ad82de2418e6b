"""The package's layers have one import direction (ARCHITECTURE.md): every import of every
module, function-level imports included, goes to its own layer or one the table allows.

    cli -> workflows -> scenes -> engine | reference -> leaves (errors, _arrays, _plot, io,
    analysis) -> the compiled core
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"mcdem": ROOT / "python" / "mcdem", "mcdem.reference": ROOT / "reference"}
LEAVES = {
    "mcdem._core",
    "mcdem.errors",
    "mcdem._arrays",
    "mcdem._plot",
    "mcdem.io",
    "mcdem.analysis",
    "mcdem.rheology",
}
#: layer -> the layers it may import (besides itself)
ALLOWED = {
    "leaf": {"leaf"},
    "engine": {"leaf"},
    "reference": {"leaf"},
    "scenes": {"engine", "reference", "leaf"},
    "workflows": {"scenes", "engine", "reference", "leaf"},
    "cli": {"workflows", "scenes", "engine", "reference", "leaf", "package"},
    "package": {"engine", "leaf"},  # mcdem/__init__.py: the public engine API
}


def layer(module: str) -> str:
    if module == "mcdem":
        return "package"
    for leaf in LEAVES:
        if module == leaf or module.startswith(leaf + "."):
            return "leaf"
    top = module.split(".")[1]
    if top in ("engine", "reference", "scenes", "workflows", "cli"):
        return top
    raise AssertionError(
        f"{module}: module outside the layer table (add it to ARCHITECTURE.md and this test)"
    )


def modules():
    for pkg, root in PACKAGES.items():
        for f in sorted(root.rglob("*.py")):
            rel = f.relative_to(root).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            if pkg == "mcdem" and parts[:1] == ["reference"]:
                continue
            yield ".".join([pkg, *parts]), f


def imports(module: str, path: Path):
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                head = ".".join(base + ([node.module] if node.module else []))
            else:
                head = node.module or ""
            names = [f"{head}.{a.name}" for a in node.names]
            yield from (names if head == "mcdem" else [head])


MODULES = dict(modules())


def test_every_module_has_a_layer():
    for m in MODULES:
        layer(m)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down(module):
    own = layer(module)
    bad = []
    for target in imports(module, MODULES[module]):
        if not (target == "mcdem" or target.startswith("mcdem.")):
            continue
        if target != "mcdem._core" and target not in MODULES:
            target = target.rpartition(".")[0]  # `from pkg import name`
        other = layer(target)
        if other != own and other not in ALLOWED[own]:
            bad.append(f"{target} ({other})")
    assert not bad, f"{module} ({own}) imports a layer it may not: {bad}"
