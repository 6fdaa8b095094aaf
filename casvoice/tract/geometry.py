"""Vocal-tract geometries by name (spec §2, §5, §6): the constructors of
:class:`TractGeometry` (uniform tube, the straight expansion of spec §6, centerline + areas,
the bundled [ø]-like ``oe`` tract) and :func:`load`, which resolves a name, a CSV file or a
VocalTractLab shape.

:class:`TractGeometry` itself, :func:`three_point_curvature` and the CSV conversion
(:func:`read_csv`, :func:`write_csv`) live in :mod:`casvoice.tract.tube` and are re-exported
here. Imports point one way: this module imports :mod:`.tube` and :mod:`.vtl`; :mod:`.vtl`
and :mod:`.slices` import :mod:`.tube`; :mod:`.tube` imports :mod:`.tables`, which imports
no other module of the package. CSV format: :mod:`casvoice.tract.tables`; imaging slices:
:mod:`casvoice.tract.slices`; VocalTractLab: :mod:`casvoice.tract.vtl`.
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np

from ..errors import GeometryError
from ..parameters import THESIS_INERTANCE, THESIS_INLET_AREA
from .tube import NodalGeometry, TractGeometry, read_csv, three_point_curvature, write_csv
from .vtl import from_vocaltractlab

__all__ = [
    "EXPANSION_INLET_LENGTH",
    "EXPANSION_TRANSITION_LENGTH",
    "SPEC_TUBE_MOUTH_AREA",
    "THESIS_INERTANCE",
    "THESIS_INLET_AREA",
    "NodalGeometry",
    "TractGeometry",
    "expansion",
    "from_centerline",
    "load",
    "oe",
    "oe_thesis",
    "read_csv",
    "three_point_curvature",
    "uniform",
    "write_csv",
]



# ---- constructors --------------------------------------------------------------------------
def uniform(
    length: float = 0.17, area: float = 3e-4, curvature: float = 0.0, name: str = "uniform"
) -> TractGeometry:
    """A straight (or constant-curvature) tube of ``length`` (m) and ``area`` (m²)."""
    _positive("length", length, "m")
    _positive("area", area, "m^2")
    return TractGeometry(
        [0.0, length],
        [area, area],
        curvature=[curvature, curvature],
        name=name,
        source=f"uniform(length={length}, area={area})",
    )


#: Inlet (epilarynx-like) length of :func:`expansion` (m); see its docstring.
EXPANSION_INLET_LENGTH = 0.006
#: Mouth area of :func:`expansion` (m²): the mouth area A_m of the bundled realistic ``oe``
#: tract, as spec §6 prescribes (the tube's cross-section sets its impedance, and so how
#: strongly it couples to the glottis; tests/test_straight_tube.py checks it is oe's).
SPEC_TUBE_MOUTH_AREA = 3.5e-5
#: Transition length of :func:`expansion` (m).
EXPANSION_TRANSITION_LENGTH = 0.002


def expansion(
    length: float = 0.3,
    inlet_area: float = THESIS_INLET_AREA,
    mouth_area: float = SPEC_TUBE_MOUTH_AREA,
    inlet_length: float = EXPANSION_INLET_LENGTH,
    transition_length: float = EXPANSION_TRANSITION_LENGTH,
    name: str = "expansion",
) -> TractGeometry:
    """The straight resonator tube of spec §6: ``inlet_area`` (m², A(0) of the realistic
    tract) over ``inlet_length`` (m), a transition (radius linear in s) over
    ``transition_length`` (m), then ``mouth_area`` (m², the realistic tract's A_m: 3.5e-5 m²
    for the bundled ``oe``).

    The thesis does not give the inlet's length. Its F1 values are 2–4.5 % above c/4L; with
    the spec's mouth area, the 6 mm inlet and 2 mm transition put F1 at N = 100 within
    +0.4, −1.2, −1.0, −0.9 % of the thesis' four anchors (0.20, 0.71 m of set 1; 0.16,
    0.50 m of set 2). A grid search (inlet 2–40 mm, transition 1–20 mm) finds no better
    choice worth the change: its best, 7 mm and 2 mm, has an rms error of 0.77 % against
    0.91 %. (With the 3 cm² tube of earlier versions the same inlet gave +1.2, −0.9, 0.0,
    −0.6 %.)
    """
    for q, v, u in (
        ("length", length, "m"),
        ("inlet_area", inlet_area, "m^2"),
        ("mouth_area", mouth_area, "m^2"),
        ("inlet_length", inlet_length, "m"),
        ("transition_length", transition_length, "m"),
    ):
        _positive(q, v, u)
    if inlet_length + transition_length >= length:
        raise GeometryError(
            f"expansion: inlet_length + transition_length = "
            f"{inlet_length + transition_length} m must be < length = {length} m"
        )
    u = np.linspace(0, 1, 9)
    r0, r1 = math.sqrt(inlet_area / math.pi), math.sqrt(mouth_area / math.pi)
    s = np.concatenate([[0.0], inlet_length + transition_length * u, [length]])
    a = np.pi * np.concatenate([[r0], r0 + (r1 - r0) * u, [r1]]) ** 2
    return TractGeometry(
        s,
        a,
        name=name,
        source=(
            f"expansion(length={length}, inlet_area={inlet_area}, mouth_area={mouth_area}, "
            f"inlet_length={inlet_length}, transition_length={transition_length})"
        ),
    )


def from_centerline(
    points, area, circumference=None, name: str = "centerline", source: str = ""
) -> TractGeometry:
    """A tube from centerline points (n, 2|3) (m) and areas (m²) at those points.

    Arc length by summed chord lengths, curvature by :func:`three_point_curvature`.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise GeometryError(f"centerline points must be an (n, 2) or (n, 3) array, got {p.shape}")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if np.any(seg <= 0):
        i = int(np.flatnonzero(seg <= 0)[0]) + 1
        raise GeometryError(
            f"centerline point {i} repeats point {i - 1}: arc length s is not "
            f"increasing at s = {seg[:i].sum():.6g} m"
        )
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return TractGeometry(
        s, area, circumference, three_point_curvature(p), name=name, centerline=p, source=source
    )


def oe() -> TractGeometry:
    """The bundled [ø]-like default tract (``casvoice/data/oe.csv``, recipe in ``oe.md``)."""
    ref = resources.files("casvoice") / "data" / "oe.csv"
    with resources.as_file(ref) as path:
        g = read_csv(path, name="oe")
    return g


def oe_thesis() -> TractGeometry:
    """``oe`` refitted to the thesis' Table 3.1 formants, 660 / 1350 / 2680 / 3760 Hz uncurved
    (``casvoice/data/oe-thesis.csv``, recipe in ``oe-thesis.md``): same centerline, bend,
    A(0) and lumped inertance."""
    ref = resources.files("casvoice") / "data" / "oe-thesis.csv"
    with resources.as_file(ref) as path:
        return read_csv(path, name="oe-thesis")


def load(spec: str = "oe", length: float | None = None, area: float | None = None) -> TractGeometry:
    """Resolve a geometry name: ``oe``, ``oe-thesis``, ``uniform``, ``expansion``, a ``*.csv`` file, or
    ``vtl:SHAPE`` (VocalTractLab, extra ``[vtl]``). ``length`` (m) and ``area`` (m²) apply to
    ``uniform`` (defaults 0.17 m, 3e-4 m²) and ``expansion`` (length, default 0.3 m)."""
    key = spec.strip()
    if key.lower() == "uniform":
        return uniform(0.17 if length is None else length, 3e-4 if area is None else area)
    if key.lower() == "expansion":
        kw = {} if area is None else {"mouth_area": area}
        return expansion(0.3 if length is None else length, **kw)
    if length is not None or area is not None:
        raise GeometryError(f"--length/--area apply to 'uniform' and 'expansion', not {spec!r}")
    if key.lower() == "oe":
        return oe()
    if key.lower() == "oe-thesis":
        return oe_thesis()
    if key.lower().startswith("vtl:"):
        return from_vocaltractlab(key[4:])
    if key.lower().endswith(".csv"):
        return read_csv(key)
    raise GeometryError(
        f"unknown geometry {spec!r}: use oe, oe-thesis, uniform, expansion, FILE.csv or "
        "vtl:SHAPE"
    )


def _positive(name, value, unit):
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise GeometryError(f"{name} = {value!r} {unit} must be a positive finite number")
