"""Tract geometry from imaging slices: the pipeline of spec §5.

Input: a sequence of slices, each a closed polygon of 3-D boundary points (m), ordered from
the glottis to the mouth, in planes that need not be perpendicular to the tract.

1. Centerline points = centres of mass of the slices (the area centroid of each slice
   polygon in its own plane, whose normal is the polygon's vector area); arc length by summed
   chord lengths.
2. Tangent at each centerline point (that of the circle through it and its two neighbours,
   exact on circular arcs for any spacing; reflected across the end chord at the ends);
   each slice is projected along the tangent onto the plane normal to it.
3. Area of each projected slice by a triangle fan from the centre, with signed triangles so
   that non-convex slices are right; circumference = polygon perimeter, r_h = 2A/C. The
   centerline point is moved to the area-weighted centroid of the projected slice.
4. Curvature at each interior point from three consecutive centerline points,
   κ = 2 sin(turning angle)/chord (ends: the neighbour's value); Σ⁻² = 1 + (A/4π) κ².
5. Linear interpolation of A, r_h, Σ⁻² onto the FEM nodes happens in
   :meth:`TractGeometry.nodal`.

Steps 1–3 are repeated from the corrected centres until they move less than ``tol``
(``iterations=1`` is the single pass as the thesis describes it). The result is exact
(to rounding, for the polygon given) when each slice's projection along the true tangent is
the true normal section, e.g. a normal section sheared along the tangent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError
from .tube import TractGeometry, three_point_curvature


@dataclass(frozen=True)
class SliceResult:
    """Per-slice output of the pipeline (all in m / m² / 1/m).

    centers (n, 3): corrected centerline points; tangents (n, 3): unit tangents;
    s (n,): arc length; area, perimeter, curvature (n,); projected: the projected polygons;
    iterations: passes used.
    """

    centers: np.ndarray
    tangents: np.ndarray
    s: np.ndarray
    area: np.ndarray
    perimeter: np.ndarray
    curvature: np.ndarray
    projected: tuple
    iterations: int

    @property
    def hydraulic_radius(self) -> np.ndarray:
        return 2 * self.area / self.perimeter


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def tangents(points) -> np.ndarray:
    """Unit tangents of a polyline: T_i ∝ (P_{i+1} − P_i) L_{i−1}/L_i + (P_i − P_{i−1})
    L_i/L_{i−1} (the tangent at P_i of the circle through P_{i−1}, P_i, P_{i+1}); at the ends
    the neighbour's tangent reflected across the end chord (again exact on a circle)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        raise GeometryError("need at least 2 slices to define a centerline")
    d = np.diff(p, axis=0)
    L = np.linalg.norm(d, axis=1)
    if np.any(L <= 0):
        i = int(np.flatnonzero(L <= 0)[0])
        raise GeometryError(
            f"slices {i} and {i + 1} have the same centre: arc length s does "
            f"not increase at s = {L[:i].sum():.6g} m"
        )
    if len(p) == 2:
        return np.repeat(_unit(d), 2, axis=0)
    inner = d[1:] * (L[:-1] / L[1:])[:, None] + d[:-1] * (L[1:] / L[:-1])[:, None]
    T = _unit(inner)
    u0, u1 = d[0] / L[0], d[-1] / L[-1]
    t0 = 2 * np.dot(T[0], u0) * u0 - T[0]
    t1 = 2 * np.dot(T[-1], u1) * u1 - T[-1]
    return np.vstack([t0, T, t1])


def project(points, center, normal) -> np.ndarray:
    """Project points along ``normal`` onto the plane through ``center`` normal to it."""
    p = np.asarray(points, dtype=float)
    n = normal / np.linalg.norm(normal)
    return p - np.outer((p - center) @ n, n)


def fan(points, center, normal):
    """Signed triangle-fan area (m²), perimeter (m) and area-weighted centroid (m) of a closed
    planar polygon (vertices in order, not repeated) seen along ``normal``."""
    p = np.asarray(points, dtype=float)
    q = np.roll(p, -1, axis=0)
    a = 0.5 * np.cross(p - center, q - center) @ normal
    total = a.sum()
    if total == 0:
        raise GeometryError("slice has zero area")
    centroid = ((center + p + q) / 3 * a[:, None]).sum(axis=0) / total
    perimeter = np.linalg.norm(q - p, axis=1).sum()
    return abs(total), perimeter, centroid


def slice_centroid(points):
    """Area centroid (m) and unit normal of a closed (nearly) planar 3-D polygon; the normal
    is that of the vector area ½ Σ p_k × p_{k+1} (Newell), oriented by the vertex order."""
    p = np.asarray(points, dtype=float)
    c0 = p.mean(axis=0)
    q = np.roll(p, -1, axis=0)
    vec_area = 0.5 * np.cross(p - c0, q - c0).sum(axis=0)
    norm = np.linalg.norm(vec_area)
    if norm == 0:
        raise GeometryError("slice has zero area")
    normal = vec_area / norm
    return fan(p, c0, normal)[2], normal


def process_slices(slices, iterations: int = 50, tol: float = 1e-12) -> SliceResult:
    """Run steps 1–4 of the pipeline on ``slices`` (sequence of (m_i, 3) arrays, m)."""
    polys = []
    for i, sl in enumerate(slices):
        a = np.asarray(sl, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
            raise GeometryError(
                f"slice {i}: expected an (m, 3) array of m >= 3 boundary "
                f"points, got shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise GeometryError(f"slice {i}: boundary points contain NaN or inf")
        polys.append(a)
    if len(polys) < 3:
        raise GeometryError(f"need at least 3 slices for curvature, got {len(polys)}")
    centers = np.array([slice_centroid(p)[0] for p in polys])
    scale = max(np.ptp(np.vstack(polys), axis=0).max(), 1e-300)
    passes = 0
    for _ in range(max(1, int(iterations))):
        passes += 1
        T = tangents(centers)
        proj = [project(p, c, t) for p, c, t in zip(polys, centers, T, strict=True)]
        res = [fan(p, c, t) for p, c, t in zip(proj, centers, T, strict=True)]
        new = np.array([r[2] for r in res])
        moved = np.max(np.linalg.norm(new - centers, axis=1))
        centers = new
        if moved < tol * scale:
            break
    area = np.array([r[0] for r in res])
    perim = np.array([r[1] for r in res])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centers, axis=0), axis=1))])
    kappa = three_point_curvature(centers)
    return SliceResult(centers, tangents(centers), s, area, perim, kappa, tuple(proj), passes)


def from_slices(
    slices, name: str = "slices", iterations: int = 50, tol: float = 1e-12
) -> TractGeometry:
    """A :class:`TractGeometry` from imaging slices (spec §5 pipeline, steps 1–4)."""
    r = process_slices(slices, iterations, tol)
    return TractGeometry(
        r.s,
        r.area,
        r.perimeter,
        r.curvature,
        name=name,
        centerline=r.centers,
        source=f"{len(r.s)} slices, {r.iterations} pass(es)",
    )
