"""Tract geometry tables as CSV: ``s, area[, perimeter][, curvature]`` with units in the header.

Format (UTF-8 text, a byte-order mark is allowed; commas separate the values, ``.`` is the
decimal point)::

    # comment lines start with '#'
    s [m], area [m^2], perimeter [m], curvature [1/m]
    0.0, 8.24e-6, 0.0102, 0.0
    ...

Column names (case-insensitive; aliases in brackets): ``s`` (arc_length), ``area`` (A),
``perimeter`` (circumference, C), ``curvature`` (kappa). Units: lengths m, cm, mm; areas m^2,
cm^2, mm^2 (``m2`` also accepted); curvature 1/m, 1/cm, 1/mm. Every column needs a unit.
Errors (:class:`~casvoice.errors.DataFileError`) name the file, the line and the cause.

This module only turns such a file into SI columns (:func:`read_table`) and columns into a
file (:func:`write_table`); :mod:`casvoice.tract.tube` builds the
:class:`~casvoice.tract.TractGeometry` from them (``read_csv``, ``write_csv``).
"""

from __future__ import annotations

import codecs
import csv
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import DataFileError

_ALIASES = {
    "s": "s",
    "arc_length": "s",
    "arclength": "s",
    "area": "area",
    "a": "area",
    "perimeter": "perimeter",
    "circumference": "perimeter",
    "c": "perimeter",
    "curvature": "curvature",
    "kappa": "curvature",
}
_LEN = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_UNITS = {
    "s": _LEN,
    "perimeter": _LEN,
    "area": {"m^2": 1.0, "m2": 1.0, "cm^2": 1e-4, "cm2": 1e-4, "mm^2": 1e-6, "mm2": 1e-6},
    "curvature": {"1/m": 1.0, "m^-1": 1.0, "1/cm": 1e2, "cm^-1": 1e2, "1/mm": 1e3, "mm^-1": 1e3},
}
#: Line breaks of the table: \n, \r\n or \r (also used to number the line of a bad byte).
_NEWLINE = re.compile(r"\r\n|\r|\n")
_NEWLINE_BYTES = re.compile(rb"\r\n|\r|\n")


class Table(NamedTuple):
    """The columns of a geometry table in SI units: ``s`` (m), ``area`` (m²), ``perimeter``
    (m) and ``curvature`` (1/m), the last two ``None`` when the file lacks them; ``path``."""

    s: np.ndarray
    area: np.ndarray
    perimeter: np.ndarray | None
    curvature: np.ndarray | None
    path: Path


def _parse_header(cells, path, lineno):
    cols = []
    for cell in cells:
        text = cell.strip()
        if "[" not in text or not text.endswith("]"):
            raise DataFileError(
                f"{path}:{lineno}: header column {text!r} has no unit; "
                "write e.g. 's [m], area [m^2]'"
            )
        name, unit = text[:-1].split("[", 1)
        key = _ALIASES.get(name.strip().lower())
        if key is None:
            raise DataFileError(
                f"{path}:{lineno}: unknown column {name.strip()!r}; expected "
                "s, area, perimeter, curvature"
            )
        unit = unit.strip().replace(" ", "")
        scale = _UNITS[key].get(unit)
        if scale is None:
            raise DataFileError(
                f"{path}:{lineno}: unit {unit!r} of column {key!r} not "
                f"understood; use one of {', '.join(_UNITS[key])}"
            )
        if any(c[0] == key for c in cols):
            raise DataFileError(f"{path}:{lineno}: column {key!r} appears twice")
        cols.append((key, scale))
    names = [c[0] for c in cols]
    for need in ("s", "area"):
        if need not in names:
            raise DataFileError(f"{path}:{lineno}: header lacks the required column {need!r}")
    return cols


def _decode(data: bytes, path) -> str:
    """The text of a table file: UTF-8 with or without a byte-order mark, no NUL bytes."""
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise DataFileError(
            f"{path}:1: not a text CSV file casvoice can read: it is UTF-16 encoded; "
            "save it as UTF-8 ('CSV UTF-8')"
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = exc.start
        line = len(_NEWLINE_BYTES.findall(data, 0, bad)) + 1
        raise DataFileError(
            f"{path}:{line}: not a text CSV file (byte {bad} is not UTF-8: 0x{data[bad]:02x}); "
            "a geometry table is UTF-8 text such as 's [m], area [m^2]' and one line per sample"
        ) from None
    nul = data.find(b"\0")
    if nul >= 0:
        line = len(_NEWLINE_BYTES.findall(data, 0, nul)) + 1
        raise DataFileError(
            f"{path}:{line}: not a text CSV file (byte {nul} is a NUL byte); a geometry table "
            "is UTF-8 text such as 's [m], area [m^2]' and one line per sample"
        )
    return text


def _lines(text, path):
    """(line number, cells) of the non-comment, non-blank lines."""
    for lineno, line in enumerate(_NEWLINE.split(text), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if ";" in stripped or ("\t" in stripped and "," not in stripped):
            sep = "';'" if ";" in stripped else "tabs"
            raise DataFileError(
                f"{path}:{lineno}: the file uses {sep} as separator; casvoice expects commas "
                "(and '.' as the decimal point), e.g. 's [m], area [m^2]'"
            )
        try:
            cells = next(csv.reader([stripped]))
        except csv.Error as exc:
            raise DataFileError(f"{path}:{lineno}: not a CSV line: {exc}") from None
        yield lineno, cells


def read_table(path) -> Table:
    """Read a geometry table (see module docstring) into SI columns.

    Raises :class:`~casvoice.errors.DataFileError` naming the file and the line: unreadable,
    binary or non-UTF-8 file, wrong separator, header without units or with unknown columns,
    a value that is not a number, a non-positive area or perimeter, s not increasing.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DataFileError(f"cannot read geometry file {path}: {exc.strerror}") from None
    cols = None
    rows, linenos = [], []
    for lineno, cells in _lines(_decode(data, path), path):
        if cols is None:
            cols = _parse_header(cells, path, lineno)
            continue
        if len(cells) != len(cols):
            raise DataFileError(
                f"{path}:{lineno}: expected {len(cols)} values "
                f"({', '.join(c[0] for c in cols)}), got {len(cells)}"
            )
        row = []
        for (key, scale), cell in zip(cols, cells, strict=True):
            try:
                row.append(float(cell) * scale)
            except ValueError:
                raise DataFileError(
                    f"{path}:{lineno}: {key} value {cell.strip()!r} is not a number"
                ) from None
        rows.append(row)
        linenos.append(lineno)
    if cols is None:
        raise DataFileError(f"{path}: no header line (e.g. 's [m], area [m^2]')")
    if len(rows) < 2:
        raise DataFileError(f"{path}: need at least 2 data lines, got {len(rows)}")
    data = np.array(rows)
    index = {key: j for j, (key, _) in enumerate(cols)}
    # Point at the line where a physical check fails.
    for key, j in index.items():
        values = data[:, j]
        bad = ~np.isfinite(values)
        if key in ("area", "perimeter"):
            bad |= values <= 0
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            need = "a positive finite number" if key in ("area", "perimeter") else "finite"
            raise DataFileError(f"{path}:{linenos[i]}: {key} = {values[i]:.6g} must be {need}")
    steps = np.diff(data[:, index["s"]])
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DataFileError(
            f"{path}:{linenos[i]}: arc length s = {data[i, index['s']]:.6g} m "
            f"does not increase (previous {data[i - 1, index['s']]:.6g} m)"
        )

    def col(key):
        return data[:, index[key]] if key in index else None

    return Table(col("s"), col("area"), col("perimeter"), col("curvature"), path)


def write_table(path, s, area, perimeter, curvature, header_comment: str = "") -> Path:
    """Write ``s [m], area [m^2], perimeter [m], curvature [1/m]`` (UTF-8, 10 significant
    digits), ``header_comment`` as ``#`` lines above the header."""
    path = Path(path)
    lines = [f"# {ln}" for ln in header_comment.splitlines()] if header_comment else []
    lines.append("s [m],area [m^2],perimeter [m],curvature [1/m]")
    for row in zip(s, area, perimeter, curvature, strict=True):
        lines.append(",".join(f"{v:.10g}" for v in row))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
