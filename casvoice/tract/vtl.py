"""Optional real vocal-tract shapes from VocalTractLab (extra ``casvoice[vtl]``).

Uses the PyPI package ``vocaltractlab-cython`` (≥ 0.0.17, GPL-3) at run time; none of its data
is copied into casvoice. Its default speaker ``JD3`` has the German vowel shapes ``a e i o u 2
y E I O U Y 9 @ 6`` (SAMPA; ``2`` is [ø:], the thesis' vowel).

VocalTractLab gives 129 cross-sections (area in cm², position along the centerline in cm)
and the midsagittal centerline (cm). Its centerline has kinks (at the incisors and lips) where
three-point curvature with circular radii √(A/π) exceeds η = 1, so by default the curvature
is taken from a smoothing spline of the centerline (``smoothing`` = the ``lam`` of
:func:`scipy.interpolate.make_smoothing_spline`, arc length in m; ``None`` gives the raw
three-point curvature of spec §5, which fails validation for several shapes).

Linux aarch64 has no wheel of vocaltractlab-cython and its source build fails there; the
error raised without the extra (:class:`~casvoice.errors.MissingExtraError`) names the
machine (``platform.machine()``) and says so.
"""

from __future__ import annotations

import platform

import numpy as np

from ..errors import GeometryError, MissingExtraError
from .tube import TractGeometry, three_point_curvature

VOWELS = ("a", "e", "i", "o", "u", "2", "y", "E", "I", "O", "U", "Y", "9", "@", "6")


def _missing_message(machine: str) -> str:
    """Why the extra is missing and what to do, for the CPU architecture ``machine``."""
    msg = (
        "VocalTractLab shapes need the optional package vocaltractlab-cython: "
        f"pip install 'casvoice[vtl]' (this machine: {machine or 'unknown platform'})"
    )
    if machine.lower() == "aarch64":
        msg += (
            f". On {machine} vocaltractlab-cython has no wheel and its source build fails, so "
            "the extra cannot be installed here (0.0.17 has wheels for Linux x86_64 and macOS "
            "arm64): use a CSV table (casvoice.tract.read_csv) or the built-in geometries"
        )
    return msg


def _vtl():
    try:
        import vocaltractlab_cython as vtl  # the optional extra, imported on first use
    except ImportError:
        raise MissingExtraError(_missing_message(platform.machine())) from None
    return vtl


def spline_curvature(s, points, lam) -> np.ndarray:
    """|κ| (1/m) of smoothing splines x(s), y(s) through planar ``points`` (m) at ``s`` (m)."""
    from scipy.interpolate import make_smoothing_spline  # lazily: only VocalTractLab needs it

    sx = make_smoothing_spline(s, points[:, 0], lam=lam)
    sy = make_smoothing_spline(s, points[:, 1], lam=lam)
    d1 = np.column_stack([sx(s, 1), sy(s, 1)])
    d2 = np.column_stack([sx(s, 2), sy(s, 2)])
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return np.abs(cross) / np.linalg.norm(d1, axis=1) ** 3


def from_vocaltractlab(shape: str = "2", smoothing: float | None = 1e-6) -> TractGeometry:
    """The vocal tract of VocalTractLab's shape ``shape`` (speaker JD3) as a TractGeometry.

    Areas (m²) and arc length (m) from ``get_cross_sections``, centerline from
    ``get_centerline``; circular perimeters. Raises
    :class:`~casvoice.errors.MissingExtraError` without the extra and
    :class:`~casvoice.errors.GeometryError` for an unknown shape.
    """
    vtl = _vtl()
    try:
        state = vtl.get_shape(shape, "tract")
    except Exception as exc:  # VtlApiError
        raise GeometryError(
            f"VocalTractLab has no tract shape {shape!r} (speaker JD3 vowels: {' '.join(VOWELS)})"
        ) from exc
    cross = vtl.get_cross_sections(state)
    line = vtl.get_centerline(state)
    s = np.asarray(cross["positions"], float) * 1e-2
    area = np.asarray(cross["areas"], float) * 1e-4
    points = np.asarray(line[:, :2], float) * 1e-2
    kappa = (
        three_point_curvature(points)
        if smoothing is None
        else spline_curvature(s, points, smoothing)
    )
    return TractGeometry(
        s,
        area,
        curvature=kappa,
        name=f"vtl:{shape}",
        centerline=points,
        source=f"VocalTractLab (vocaltractlab-cython), speaker JD3, "
        f"shape {shape!r}, smoothing={smoothing}",
    )
