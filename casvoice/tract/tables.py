"""Tract geometry tables as CSV: ``s, area[, perimeter][, curvature]`` with units in the header.

Format::

    # comment lines start with '#'
    s [m], area [m^2], perimeter [m], curvature [1/m]
    0.0, 8.24e-6, 0.0102, 0.0
    ...

Column names (case-insensitive; aliases in brackets): ``s`` (arc_length), ``area`` (A),
``perimeter`` (circumference, C), ``curvature`` (kappa). Units: lengths m, cm, mm; areas m^2,
cm^2, mm^2 (``m2`` also accepted); curvature 1/m, 1/cm, 1/mm. Every column needs a unit.
Errors (:class:`~casvoice.errors.DataFileError`) name the file and the line.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..errors import DataFileError, GeometryError

_ALIASES = {
    "s": "s", "arc_length": "s", "arclength": "s",
    "area": "area", "a": "area",
    "perimeter": "perimeter", "circumference": "perimeter", "c": "perimeter",
    "curvature": "curvature", "kappa": "curvature",
}
_LEN = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_UNITS = {
    "s": _LEN,
    "perimeter": _LEN,
    "area": {"m^2": 1.0, "m2": 1.0, "cm^2": 1e-4, "cm2": 1e-4, "mm^2": 1e-6, "mm2": 1e-6},
    "curvature": {"1/m": 1.0, "m^-1": 1.0, "1/cm": 1e2, "cm^-1": 1e2, "1/mm": 1e3,
                  "mm^-1": 1e3},
}


def _parse_header(cells, path, lineno):
    cols = []
    for cell in cells:
        text = cell.strip()
        if "[" not in text or not text.endswith("]"):
            raise DataFileError(f"{path}:{lineno}: header column {text!r} has no unit; "
                                "write e.g. 's [m], area [m^2]'")
        name, unit = text[:-1].split("[", 1)
        key = _ALIASES.get(name.strip().lower())
        if key is None:
            raise DataFileError(f"{path}:{lineno}: unknown column {name.strip()!r}; expected "
                                "s, area, perimeter, curvature")
        unit = unit.strip().replace(" ", "")
        scale = _UNITS[key].get(unit)
        if scale is None:
            raise DataFileError(f"{path}:{lineno}: unit {unit!r} of column {key!r} not "
                                f"understood; use one of {', '.join(_UNITS[key])}")
        if any(c[0] == key for c in cols):
            raise DataFileError(f"{path}:{lineno}: column {key!r} appears twice")
        cols.append((key, scale))
    names = [c[0] for c in cols]
    for need in ("s", "area"):
        if need not in names:
            raise DataFileError(f"{path}:{lineno}: header lacks the required column {need!r}")
    return cols


def read_csv(path, name: str | None = None):
    """Read a geometry table (see module docstring) into a :class:`TractGeometry`."""
    from .geometry import TractGeometry

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DataFileError(f"cannot read geometry file {path}: {exc.strerror}") from None
    cols = None
    rows, linenos = [], []
    for lineno, cells in _lines(text):
        if cols is None:
            cols = _parse_header(cells, path, lineno)
            continue
        if len(cells) != len(cols):
            raise DataFileError(f"{path}:{lineno}: expected {len(cols)} values "
                                f"({', '.join(c[0] for c in cols)}), got {len(cells)}")
        row = []
        for (key, scale), cell in zip(cols, cells, strict=True):
            try:
                row.append(float(cell) * scale)
            except ValueError:
                raise DataFileError(f"{path}:{lineno}: {key} value {cell.strip()!r} is not a "
                                    "number") from None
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
        raise DataFileError(f"{path}:{linenos[i]}: arc length s = {data[i, index['s']]:.6g} m "
                            f"does not increase (previous {data[i - 1, index['s']]:.6g} m)")

    def col(key):
        return data[:, index[key]] if key in index else None

    try:
        return TractGeometry(col("s"), col("area"), col("perimeter"), col("curvature"),
                             name=name or path.stem, source=str(path))
    except GeometryError as exc:
        raise DataFileError(f"{path}: {exc}") from None


def _lines(text):
    """(line number, cells) of the non-comment, non-blank lines."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        yield lineno, next(csv.reader([stripped]))


def write_csv(geometry, path, header_comment: str = "") -> Path:
    """Write ``geometry`` as ``s [m], area [m^2], perimeter [m], curvature [1/m]``."""
    path = Path(path)
    lines = [f"# {ln}" for ln in header_comment.splitlines()] if header_comment else []
    lines.append("s [m],area [m^2],perimeter [m],curvature [1/m]")
    for row in zip(geometry.s, geometry.area, geometry.circumference, geometry.curvature,
                   strict=True):
        lines.append(",".join(f"{v:.10g}" for v in row))
    path.write_text("\n".join(lines) + "\n")
    return path
