"""The modules of casvoice.tract import each other one way: no cycle, counting every import
(also those inside functions, which would only hide a cycle)."""

from __future__ import annotations

import ast
from pathlib import Path

import casvoice.tract

ROOT = Path(casvoice.tract.__file__).parent


def _graph() -> dict[str, set[str]]:
    mods = {p.stem for p in ROOT.glob("*.py")}
    graph = {}
    for name in mods:
        deps = set()
        for node in ast.walk(ast.parse((ROOT / f"{name}.py").read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1:
                    targets = [node.module] if node.module else [a.name for a in node.names]
                elif node.level == 0 and (node.module or "").startswith("casvoice.tract."):
                    targets = [node.module.removeprefix("casvoice.tract.")]
                else:
                    continue
            elif isinstance(node, ast.Import):
                targets = [
                    a.name.removeprefix("casvoice.tract.")
                    for a in node.names
                    if a.name.startswith("casvoice.tract.")
                ]
            else:
                continue
            deps.update(t.split(".")[0] for t in targets)
        graph[name] = {d for d in deps if d in mods and d != name}
    return graph


def test_no_module_imports_the_tract_package_back():
    """Only the package's __init__ gathers the modules; none imports it back (the cycles of
    the whole package, these modules' included, are tests/test_architecture.py's)."""
    graph = _graph()
    assert "tables" in graph and "geometry" in graph
    assert not any("__init__" in deps for deps in graph.values())


def test_tables_only_handles_arrays():
    """tables.py (CSV text <-> SI columns) is the bottom layer: it imports no other module of
    the package, so tube.py and geometry.py can import it at module level."""
    assert _graph()["tables"] == set()
    assert "tables" in _graph()["tube"]
