"""Every notebook in notebooks/ runs top to bottom (short runs: CASVOICE_FAST=1), and what it
prints and draws is what the repository stores, so a reader browsing it sees current outputs.

The stored outputs are written by ``python notebooks/execute.py`` (the same execution as here);
a change of the code that changes a printed number beyond rounding, or a figure that appears or
goes, fails this test until the outputs are stored again.
"""

import ast
import importlib.util
import json
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
pytest.importorskip("nbclient")
pytest.importorskip("matplotlib_inline")

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
sys.path.insert(0, str(NOTEBOOK_DIR))
import execute  # noqa: E402  (notebooks/execute.py: the one way the notebooks are run)

NOTEBOOKS = execute.NOTEBOOKS


def _error_outputs(nb):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if o.output_type == "error"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_and_matches_its_stored_outputs(path):
    stored = nbformat.read(path, as_version=4)
    assert any(c.get("outputs") for c in stored.cells if c.cell_type == "code"), (
        f"{path.name} is stored without outputs: python notebooks/execute.py {path.name}")
    assert not _error_outputs(stored)
    fresh = execute.execute(path)
    assert not _error_outputs(fresh)
    diff = execute.differences(stored, fresh)
    assert not diff, (f"{path.name}: the stored outputs are stale (python notebooks/execute.py "
                      f"{path.name}):\n" + "\n".join(diff))


def test_comparison_tells_rounding_from_change():
    """The comparison itself, on outputs written here: the same result printed on another
    machine (a last digit at a rounding boundary, a residual at rounding level, another wall
    time, a chaotic run's line marked as the machine's) agrees; a changed value, word or a
    figure gone does not."""
    v4 = nbformat.v4

    def nb(*outputs):
        cell = v4.new_code_cell("x")
        cell.outputs = list(outputs)
        return v4.new_notebook(cells=[cell])

    def out(text):
        return v4.new_output("stream", name="stdout", text=text)

    fig = v4.new_output("display_data", data={"image/png": "AAAA", "text/plain": "<Figure>"})
    base = nb(out("F0 = 118.25 Hz after 4 steps (residual 3.1e-13)\nwall time 12.0 ms\n"), fig)
    same = nb(out("F0 = 118.26 Hz after 4 steps (residual 8.0e-14)\nwall time 35.5 ms\n"), fig)
    moved = nb(out("F0 = 119.30 Hz after 4 steps (residual 3.1e-13)\nwall time 12.0 ms\n"), fig)
    reworded = nb(out("F0 = 118.25 Hz after 4 Newton steps (residual 3.1e-13)\nwall time 12 ms\n"),
                  fig)
    no_figure = nb(out("F0 = 118.25 Hz after 4 steps (residual 3.1e-13)\nwall time 12.0 ms\n"))
    assert execute.differences(base, same) == []
    # the kernel cuts a stream where timing says, and a temporary folder is new at each run
    split = nb(out("F0 = 118.25 Hz after 4 steps "), out("(residual 3.1e-13)\nwall time 1 ms\n"),
               fig)
    assert execute.differences(base, split) == []
    chaos = nb(out("chaotic (differs between machines) at 3 points: lambda 69 to 105\n"))
    assert execute.differences(chaos, nb(out("chaotic (differs between machines) at 2 points: "
                                             "lambda 88 to 91\n"))) == []
    tmp = execute.tempfile.gettempdir()
    assert execute.differences(nb(out(f"refused: {tmp}/tmpab12cd/set1.jsonl\n")),
                               nb(out(f"refused: {tmp}/tmpZZ99yy/set1.jsonl\n"))) == []
    for changed in (moved, reworded, no_figure):
        assert execute.differences(base, changed)


def _deep_imports(code: str) -> list[str]:
    """The casvoice modules deeper than ``casvoice.<subpackage>`` that ``code`` (a code cell)
    imports: ``casvoice.a.b`` by ``import``, by ``from casvoice.a.b import x``, or as
    ``from casvoice.a import b`` when b is a module. IPython's ``%`` and ``!`` lines are
    dropped first (not Python)."""
    code = "\n".join(line for line in code.splitlines()
                     if not line.lstrip().startswith(("%", "!")))
    deep = []
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            modules = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module] + [f"{node.module}.{a.name}" for a in node.names
                                       if _is_module(f"{node.module}.{a.name}")]
        else:
            continue
        deep += [m for m in modules if m.split(".")[0] == "casvoice" and m.count(".") >= 2]
    return deep


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # the parent is a module, not a package: a name in it
        return False


def test_notebooks_import_only_public_paths():
    """A notebook shows how to use casvoice, so it imports only what casvoice or one of its
    subpackages exports (``casvoice``, ``casvoice.analysis``, …), never a module below a
    subpackage (``casvoice.analysis.speech``): the layout below may move. Read from the
    stored notebooks' code cells, nothing executed."""
    assert _deep_imports("from casvoice.analysis.speech import speech_iaif\n"
                         "import casvoice.analysis.iaif as i\n"
                         "from casvoice.analysis import spectra\n%matplotlib inline") == [
        "casvoice.analysis.speech", "casvoice.analysis.iaif", "casvoice.analysis.spectra"]
    assert _deep_imports("import casvoice as cv\nfrom casvoice import tract, speech_iaif\n"
                         "from casvoice.presets import PRESETS\nimport numpy.linalg") == []
    found = {}
    for path in NOTEBOOKS:
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        for i, cell in enumerate(cells):
            if cell["cell_type"] == "code":
                for module in _deep_imports("".join(cell["source"])):
                    found.setdefault(path.name, []).append(f"cell {i}: {module}")
    assert NOTEBOOKS and not found, f"imports below casvoice.<subpackage>: {found}"
