"""The folders point downstream: derive → model → analysis (arrays in, numbers out) → engines →
continuation and inverse → experiments → figures → CLI.

Every import between casvoice's modules is counted, those inside functions too (a lazy
import may save start-up time, but must not hide a cycle or an upward edge).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import casvoice

ROOT = Path(casvoice.__file__).parent

# Lower layers first; a module may import from its own layer or below.
LAYERS = [
    ("constants", "errors", "_backend", "_generated", "layout", "progress", "atomic", "stores",
     "thesis_values", "threads"),
    ("parameters",),
    ("glottis",),
    ("tract",),
    # the analysis takes arrays (signals, a run's outputs read through the model's layouts):
    # it needs no engine, and the engines never need it
    ("analysis",),
    ("coupled_model", "presets"),
    ("engines",),
    ("continuation", "inverse"),
    ("experiments", "sweeps"),
    ("plots", "results_io"),
    ("report",),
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


# Imports of casvoice's own modules inside functions, outside the commands (cli/, bench),
# each with why it cannot be at the top: start-up cost that ``tests/test_startup.py``
# guards, or a package's lazy ``__getattr__``. Anything else belongs at the module's top.
LAZY_IMPORTS = {
    ("casvoice.engines", "casvoice.engines.coupled"): "the package's __getattr__",
    ("casvoice.experiments", "casvoice.experiments.regime_map"): "the package's __getattr__: "
    "a sweep's parent and workers load no maps, continuation or Lyapunov (~0.4 s each)",
    ("casvoice.experiments", "casvoice.experiments.straight_tube"): "as above",
    ("casvoice.engines.api", "casvoice.coupled_model"): "a glottis-only run loads no tract",
    ("casvoice.engines.api", "casvoice.engines.coupled"): "a glottis-only run loads no tract",
    ("casvoice.presets", "casvoice.coupled_model"): "`presets --show glottis` loads no tract",
    ("casvoice.inverse.pulsefit", "casvoice.analysis.metrics"): "the `stiffness` command "
    "loads casvoice.inverse, not the engines nor SciPy's optimisers",
    ("casvoice.inverse.pulsefit", "casvoice.analysis.pulses"): "as above",
    ("casvoice.inverse.pulsefit", "casvoice.engines"): "as above",
    ("casvoice.experiments.straight_tube", "casvoice.continuation.coupled_branch"): "a sweep "
    "worker loads no continuation",
    ("casvoice.experiments.straight_tube", "casvoice.continuation.arclength"): "as above",
    ("casvoice.experiments.straight_tube", "casvoice.continuation.records"): "as above",
    ("casvoice.experiments.straight_tube", "casvoice.engines.coupled"): "the tube family "
    "builds no compiled chunk until a sweep runs",
    ("casvoice.experiments.straight_tube", "casvoice.engines.run"): "as above",
}


def _function_imports() -> set[tuple[str, str]]:
    found = set()
    for path in ROOT.rglob("*.py"):
        name = _name(path)
        if name.startswith(("casvoice.cli", "casvoice.bench")) or name == "casvoice":
            continue
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom) and node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                    if not node.module:  # from . import x
                        mod = f"{mod}.{node.names[0].name}"
                    found.add((name, mod))
                elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                        "casvoice"):
                    found.add((name, node.module))
    return found


def test_imports_inside_functions_are_the_listed_ones():
    found = _function_imports()
    unlisted = sorted(found - set(LAZY_IMPORTS))
    assert not unlisted, ("imports inside functions without a reason (move them to the top, "
                          "or list them in LAZY_IMPORTS with why):\n"
                          + "\n".join(f"{a} -> {b}" for a, b in unlisted))
    stale = sorted(set(LAZY_IMPORTS) - found)
    assert not stale, f"LAZY_IMPORTS lists imports that are gone: {stale}"


def test_module_names_are_unique_outside_the_commands():
    """A module's name says its job: outside cli/ (named after the commands) and _generated/
    (which mirrors derivations/), no two modules share a name."""
    seen: dict[str, list[str]] = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        if path.name == "__init__.py" or rel.parts[0] in ("cli", "_generated"):
            continue
        seen.setdefault(path.stem, []).append(str(rel))
    shared = {k: v for k, v in seen.items() if len(v) > 1}
    assert not shared, f"modules sharing a name: {shared}"


def test_moved_modules_import_from_their_old_paths_with_a_warning():
    """The modules renamed so that no two share a name still import from their old paths for
    one release: a DeprecationWarning naming the new path, and the very same objects."""
    import importlib
    import sys

    for old, new in casvoice.MOVED_MODULES.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
            mod = importlib.import_module(old)
        target = importlib.import_module(new)
        public = [k for k in vars(target) if not k.startswith("_")]
        assert public and all(getattr(mod, k) is getattr(target, k) for k in public)
        sys.modules.pop(old, None)
