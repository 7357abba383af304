"""The layers import downward only, and the installed package is the whole project.

Layers, lowest first: hal <- robot_model <- drivers, sim_driver <- runtime <- control
<- services <- evaluation <- the CLI (the modules of grasp_hal/ itself). A module may
import its own layer and the ones below, never one above; and no import circle joins
two layers or two modules of one package at import time.
"""

from __future__ import annotations

import ast

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = None
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERS = {"hal": 0, "robot_model": 1, "drivers": 2, "sim_driver": 2, "runtime": 3, "control": 4,
          "services": 5, "evaluation": 6, "grasp_hal": 7}


def _modules() -> dict[str, Path]:
    """grasp_hal.<layer>.<module> -> its file, for every module of every layer."""
    out: dict[str, Path] = {}
    for top in LAYERS:
        for f in sorted((ROOT / top).rglob("*.py")):
            rel = f.relative_to(ROOT / top).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join(["grasp_hal", *([] if top == "grasp_hal" else [top]), *parts])
            out[name] = f
    return out


def _imports(f: Path) -> list[tuple[int, str]]:
    """(line, module) of the absolute grasp_hal imports of a file, at its top or in a
    function alike (a deferred import is still a dependency)."""
    tree = ast.parse(f.read_text(encoding="utf-8"))
    nodes = list(ast.walk(tree))
    # imports for the type checker only (`if TYPE_CHECKING:`) are never run
    typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING"
                   for n in ast.walk(node)}
    nodes = [n for n in nodes if id(n) not in typing_only]
    found = []
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            found += [(node.lineno, n) for n in names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
    return [(ln, m) for ln, m in found if m.split(".")[0] == "grasp_hal"]


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "grasp_hal"


def test_imports_go_downward_only() -> None:
    modules = _modules()
    upward = []
    for name, f in modules.items():
        mine = LAYERS[_layer(name)]
        for line, m in _imports(f):
            if m not in modules and m.rsplit(".", 1)[0] not in modules:
                continue  # a name imported from a module (counted with its module)
            if LAYERS[_layer(m)] > mine:
                upward.append(f"{f.relative_to(ROOT)}:{line} imports {m}")
    assert not upward, "imports from a higher layer:\n" + "\n".join(sorted(set(upward)))


def test_no_import_circles() -> None:
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, f in modules.items():
        deps = set()
        for _, m in _imports(f):
            target = m if m in modules else m.rsplit(".", 1)[0]
            if target in modules and target != name:
                deps.add(target)
        graph[name] = deps
    # a package's __init__ importing its own submodules is not a circle of layers
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(n: str, path: list[str]) -> None:
        state[n] = 1
        for d in sorted(graph.get(n, ())):
            if n.startswith(d + "."):  # a module importing its own package
                continue
            if state.get(d) == 1:
                cycles.append(path[path.index(d):] + [d] if d in path else [n, d])
            elif d not in state:
                visit(d, [*path, d])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_every_package_is_installed() -> None:
    """pyproject's package list and its folder map hold every package of every layer."""
    if tomllib is None:
        pytest.skip("tomllib is Python 3.11+")
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {"grasp_hal"}
    for top in LAYERS:
        if top == "grasp_hal":
            continue
        assert cfg["package-dir"][f"grasp_hal.{top}"] == top
        for init in (ROOT / top).rglob("__init__.py"):
            found.add(".".join(["grasp_hal", top, *init.parent.relative_to(ROOT / top).parts]))
    assert listed == found
