"""The folders point downstream: derive → model → analysis (arrays in, numbers out) → engines →
continuation and inverse → experiments → figures → CLI.

Every import between casvoice's modules is counted, those inside functions too (a lazy
import may save start-up time, but must not hide a cycle or an upward edge).
"""

from __future__ import annotations

import ast
from pathlib import Path

import casvoice

ROOT = Path(casvoice.__file__).parent

# Lower layers first; a module may import from its own layer or below.
LAYERS = [
    ("constants", "errors", "_backend", "_generated", "layout", "progress", "atomic", "stores"),
    ("parameters",),
    ("glottis",),
    ("tract",),
    # the analysis takes arrays (signals, a run's outputs read through the model's layouts):
    # it needs no engine, and the engines never need it
    ("analysis",),
    ("coupled", "presets"),
    ("engines",),
    ("continuation", "inverse"),
    ("experiments", "sweeps"),
    ("plots", "results_io"),
    ("cli", "bench", "__main__"),
]


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    mods = {_name(p): p for p in ROOT.rglob("*.py")}
    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                cands = [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                cands = [a.name for a in node.names]
            else:
                continue
            # importing an ancestor package is implied by importing any of its modules
            deps.update(c for c in cands if c in mods and c != name
                        and not name.startswith(c + "."))
        graph[name] = deps
    return graph


def _rank(mod: str) -> int:
    if mod == "casvoice":
        return len(LAYERS)  # the public API gathers everything
    rel = mod.removeprefix("casvoice.")
    for i, layer in enumerate(LAYERS):
        if any(rel == p or rel.startswith(p + ".") for p in layer):
            return i
    raise AssertionError(f"{mod} is in no layer: add it to tests/test_architecture.py")


def test_imports_point_downstream():
    graph = _graph()
    assert len(graph) > 40
    upward = [f"{a} -> {b}" for a, deps in graph.items() for b in deps if _rank(b) > _rank(a)]
    assert not upward, "imports against the layering:\n" + "\n".join(sorted(upward))


def test_no_import_cycles():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node, path):
        state[node] = 1
        for dep in sorted(graph[node]):
            assert state.get(dep) != 1, "import cycle: " + " -> ".join([*path, node, dep])
            if dep not in state:
                visit(dep, [*path, node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
