"""Execute the notebooks and store their outputs, so a reader browsing the repository sees them.

    python notebooks/execute.py            # every notebook here, in place
    python notebooks/execute.py 03_coupled.ipynb

The stored outputs are those of the short runs (``CASVOICE_FAST=1``), executed exactly as
``tests/test_notebooks.py`` executes them; that test runs every notebook again and fails when
what it prints or draws no longer matches what is stored, so the stored outputs cannot drift
from the code. What only this machine decides is left out: the stderr stream (progress bars,
compile notes) and the cells' timing metadata; a printed line that says ``wall time``, or
``differs between machines`` (a chaotic run: its last bits of rounding grow to the whole
signal), is compared as present, not by its words and numbers. The documentation site runs
the notebooks again at build time.
"""

import os
import re
import sys
import tempfile
from pathlib import Path
from unittest import mock

import nbclient
import nbformat

HERE = Path(__file__).resolve().parent
NOTEBOOKS = sorted(HERE.glob("*.ipynb"))

#: The environment a stored run and the test's run share: short runs, and figures drawn inline
#: as PNG (an Agg backend would draw them nowhere).
ENVIRONMENT = {"CASVOICE_FAST": "1",
               "MPLBACKEND": "module://matplotlib_inline.backend_inline"}


def execute(path, timeout=900):
    """The notebook at ``path`` run top to bottom in a fresh kernel, outputs normalised (stderr
    and timing metadata removed). Raises nbclient's CellExecutionError on a failing cell."""
    nb = nbformat.read(path, as_version=4)
    with mock.patch.dict(os.environ, ENVIRONMENT):  # the kernel inherits it; restored after
        nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                                resources={"metadata": {"path": str(Path(path).parent)}}
                                ).execute()
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = _coalesced([o for o in cell.outputs
                                       if not (o.output_type == "stream" and o.name == "stderr")])
            cell.metadata.pop("execution", None)
    return nb


def _coalesced(outputs):
    """Consecutive prints joined into one stream output: where the kernel cuts a stream into
    pieces depends on timing, not on what was printed."""
    out = []
    for o in outputs:
        if (o.output_type == "stream" and out and out[-1].output_type == "stream"
                and out[-1].name == o.name):
            out[-1] = nbformat.v4.new_output("stream", name=o.name, text=out[-1].text + o.text)
        else:
            out.append(o)
    return out


#: Words that mark a printed line as this machine's: compared as present only.
MACHINE_DEPENDENT = ("wall time", "differs between machines")

_NUMBER = re.compile(r"[-+−]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _numbers(text):
    return [float(m.replace("−", "-")) for m in _NUMBER.findall(text)]


def _last_digit(printed):
    """One unit of the last digit printed: 0.01 for "3.14", 1e-14 for "3.4e-13"."""
    mantissa, _, exponent = printed.lower().replace("−", "-").partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (int(exponent or 0) - decimals)


def _same_number(a, b, printed_b):
    """Equal as printed results of the same computation on another machine: within 1e-3
    relative, or one unit of the last printed digit (a value at a rounding boundary), or both
    at the level of rounding errors (below 1e-9: residuals, tolerances)."""
    return (abs(a - b) <= max(1e-3 * max(abs(a), abs(b)), 1.01 * _last_digit(printed_b))
            or max(abs(a), abs(b)) < 1e-9)


#: A temporary folder's name (tempfile's random part) is new at every run.
_TEMPORARY = re.compile(re.escape(tempfile.gettempdir()) + r"/tmp\w+")


def _text(output):
    text = (output.text if output.output_type == "stream"
            else output.get("data", {}).get("text/plain", ""))
    return _TEMPORARY.sub("<temporary folder>", text)


def differences(stored, fresh):
    """Where ``fresh`` (a new run) differs from ``stored``: a list of readable lines, empty when
    they agree. Compared per code cell: the outputs' kinds and, for printed text, the words
    exactly and the numbers by :func:`_same_number`; figures by their presence (the pixels of a
    figure differ across machines' font rendering)."""
    out = []
    cells = [(i, s, f) for i, (s, f) in enumerate(zip(stored.cells, fresh.cells))
             if s.cell_type == "code"]
    if len(stored.cells) != len(fresh.cells):
        out.append(f"{len(stored.cells)} cells stored, {len(fresh.cells)} run")
    for i, s, f in cells:
        outs_s, outs_f = _coalesced(s.outputs), _coalesced(f.outputs)
        kinds_s = [(o.output_type, sorted(o.get("data", {}))) for o in outs_s]
        kinds_f = [(o.output_type, sorted(o.get("data", {}))) for o in outs_f]
        if kinds_s != kinds_f:
            out.append(f"cell {i}: outputs stored {kinds_s}, run {kinds_f}")
            continue
        for o_s, o_f in zip(outs_s, outs_f):
            for line_s, line_f in zip(_text(o_s).splitlines(), _text(o_f).splitlines()):
                if any(w in line_s and w in line_f for w in MACHINE_DEPENDENT):
                    continue
                words_s, words_f = _NUMBER.sub("#", line_s), _NUMBER.sub("#", line_f)
                printed = _NUMBER.findall(line_s)
                ok = words_s == words_f and all(
                    _same_number(a, b, p) for a, b, p in
                    zip(_numbers(line_f), _numbers(line_s), printed))
                if not ok:
                    out.append(f"cell {i}: stored {line_s!r}\n{'':>10}run    {line_f!r}")
            if len(_text(o_s).splitlines()) != len(_text(o_f).splitlines()):
                out.append(f"cell {i}: {len(_text(o_s).splitlines())} lines stored, "
                           f"{len(_text(o_f).splitlines())} run")
    return out


def main(names):
    paths = [HERE / n for n in names] if names else NOTEBOOKS
    for path in paths:
        nbformat.write(execute(path), path)
        print(f"stored the outputs of {path.name}")


if __name__ == "__main__":
    main(sys.argv[1:])
