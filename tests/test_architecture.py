"""The shape of the code: the layers (no import from a higher one), no import cycles, no reads
of another module's private names, and every module importable on its own (each in a fresh
interpreter)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (("src", "clic"), ("viz", "clic_viz"))
#: private names of other libraries that are their documented API
ALLOWED_PRIVATE = {("sys", "_getframe"), ("etree", "_Element")}


def _modules() -> dict[str, Path]:
    mods = {}
    for root, package in PACKAGES:
        for path in sorted((ROOT / root / package).rglob("*.py")):
            parts = path.relative_to(ROOT / root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = path
    return mods


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports anywhere in its file (lazy imports included)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()

    def resolve(target: str) -> str | None:
        while target and target not in MODULES:
            target = target.rsplit(".", 1)[0] if "." in target else ""
        return target or None

    tree = ast.parse(path.read_text())
    typing_only = set()  # `if TYPE_CHECKING:` blocks: annotations, not imports at run time
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING",
                                                                  "typing.TYPE_CHECKING"):
            typing_only |= {id(n) for n in ast.walk(node)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, *([node.module] if node.module else [])])
            # `from pkg import submodule` depends on the submodule, not on pkg's __init__
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES]
            targets = subs if len(subs) == len(node.names) else [base, *subs]
        for target in targets:
            hit = resolve(target)
            if hit is not None and hit != name:
                found.add(hit)
    return found


def test_no_import_cycles():
    graph = {name: _imports(name, path) for name, path in MODULES.items()}
    cycles = []
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join([*stack[stack.index(nxt):], nxt]))
            elif not state.get(nxt):
                visit(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if not state.get(node):
            visit(node, [])
    assert cycles == []


#: the layers, lowest first: a module imports only from its own layer or lower ones
#: (clic_viz, beside the programs, is an optional import behind the viz extra)
LAYERS = (
    ("clic", "clic.errors", "clic.util", "clic.native"),
    ("clic.model",),
    ("clic.control", "clic.world", "clic.identify", "clic.mujoco"),
    ("clic.sim",),
    ("clic.scenarios",),
    ("clic.studies",),
    ("clic.cli", "clic_viz"),
)


def _layer(module: str) -> int:
    """The layer of a module: its longest package prefix in LAYERS (the package clic's own
    ``__init__`` is the front door, above everything)."""
    if module == "clic":
        return len(LAYERS)
    best, level = -1, -1
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best and \
                    name != "clic":
                best, level = len(name), i
    assert level >= 0, f"{module} is in no layer: add it to LAYERS"
    return level


def test_no_module_imports_from_a_higher_layer():
    wrong = []
    for name, path in MODULES.items():
        for target in _imports(name, path):
            if _layer(target) > _layer(name):
                wrong.append(f"{name} (layer {_layer(name)}) imports {target} "
                             f"(layer {_layer(target)})")
    assert wrong == []


def test_no_module_reads_another_modules_private_names():
    reads = []
    scripts = sorted((ROOT / "scripts").glob("*.py"))
    for path in [*MODULES.values(), *scripts]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                    and not node.attr.startswith("__"):
                owner = node.value.id if isinstance(node.value, ast.Name) else ""
                if owner not in ("self", "cls") and (owner, node.attr) not in ALLOWED_PRIVATE:
                    reads.append(f"{path.relative_to(ROOT)}:{node.lineno}: {owner or '...'}.{node.attr}")
            elif isinstance(node, ast.ImportFrom):
                reads += [f"{path.relative_to(ROOT)}:{node.lineno}: from {node.module} import {a.name}"
                          for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    assert reads == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_each_module_imports_on_its_own(module):
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
