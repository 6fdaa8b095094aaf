"""Imaging-slice pipeline (spec §5) on synthetic shapes with known answers.

* Torus sector (centerline a circle of radius Rc): κ = 1/Rc exactly; cross-section area is
  the polygon's (→ π r² for a regular polygon, with the known polygon error).
* Cone (straight axis in a general direction, radius linear in s): κ = 0, A = π r(s)².

Slices are non-perpendicular: (a) the exact normal section sheared along the tangent into a
tilted plane (the pipeline is then exact to rounding), and (b) true plane sections of the
torus tilted by β, where projecting along the tangent is only approximate; its error is
measured to shrink as β².
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from casvoice.errors import GeometryError
from casvoice.tract.slices import fan, from_slices, process_slices, tangents

RC, R = 0.08, 0.012


def _shoelace(u, v):
    un, vn = np.roll(u, -1), np.roll(v, -1)
    a = 0.5 * (u * vn - un * v)
    A = a.sum()
    return A, ((u + un) / 3 * a).sum() / A, ((v + vn) / 3 * a).sum() / A


def _section(m=64, nonconvex=True):
    """A 2-D section centred on its area centroid: a non-convex lobed shape with uneven
    angular sampling (vertex mean ≠ centroid), or a regular m-gon of radius R."""
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    if not nonconvex:
        return R * np.cos(th), R * np.sin(th)
    th = th + 0.3 * np.sin(th)
    rr = R * (1 + 0.35 * np.cos(3 * th) + 0.15 * np.sin(2 * th))
    u, v = rr * np.cos(th), rr * np.sin(th)
    _, cx, cy = _shoelace(u, v)
    return u - cx, v - cy


def _frame_torus(phi):
    c = np.array([RC * np.cos(phi), RC * np.sin(phi), 0.0])
    er = np.array([np.cos(phi), np.sin(phi), 0.0])
    t = np.array([-np.sin(phi), np.cos(phi), 0.0])
    return c, er, np.array([0.0, 0.0, 1.0]), t


def _sheared_slices(frames, u, v, rng, tilt=1.0):
    out = []
    for c, e1, e2, t in frames:
        w = rng.normal(size=2) * tilt  # slopes of the slice plane against the normal plane
        pts = c + np.outer(u, e1) + np.outer(v, e2) + np.outer(u * w[0] + v * w[1], t)
        out.append(pts)
    return out


def _is_nonconvex(u, v):
    du, dv = np.roll(u, -1) - u, np.roll(v, -1) - v
    cross = du * np.roll(dv, -1) - dv * np.roll(du, -1)
    return np.any(cross > 0) and np.any(cross < 0)


def test_torus_sheared_nonconvex_slices_exact():
    rng = np.random.default_rng(1)
    u, v = _section()
    assert _is_nonconvex(u, v)
    area, _, _ = _shoelace(u, v)
    perim = np.sum(np.hypot(np.roll(u, -1) - u, np.roll(v, -1) - v))
    phis = np.linspace(0, np.pi / 2, 25)
    res = process_slices(_sheared_slices([_frame_torus(p) for p in phis], u, v, rng))
    assert np.allclose(res.area, area, rtol=1e-12)
    assert np.allclose(res.perimeter, perim, rtol=1e-12)
    assert np.allclose(res.curvature, 1 / RC, rtol=1e-10)
    chord = 2 * RC * np.sin((phis[1] - phis[0]) / 2)
    assert res.s[-1] == pytest.approx(24 * chord, rel=1e-12)
    exact_centres = np.array([_frame_torus(p)[0] for p in phis])
    assert np.max(np.linalg.norm(res.centers - exact_centres, axis=1)) < 1e-14
    t_exact = np.array([_frame_torus(p)[3] for p in phis])
    assert np.allclose(res.tangents, t_exact, atol=1e-12)


def test_torus_regular_polygon_reproduces_pi_r2_to_polygon_error():
    rng = np.random.default_rng(2)
    m = 48
    u, v = _section(m, nonconvex=False)
    phis = np.linspace(0.1, 1.4, 15)
    g = from_slices(_sheared_slices([_frame_torus(p) for p in phis], u, v, rng, 0.5))
    poly_area = m / 2 * R**2 * np.sin(2 * np.pi / m)
    poly_perim = 2 * m * R * np.sin(np.pi / m)
    assert np.allclose(g.area, poly_area, rtol=1e-12)
    assert np.allclose(g.circumference, poly_perim, rtol=1e-12)
    # ... which is π R² and 2πR to the polygon error O((2π/m)²).
    assert np.all(np.abs(g.area / (np.pi * R**2) - 1) < (2 * np.pi / m) ** 2 / 6 * 1.01)
    assert np.allclose(g.eta, np.sqrt(poly_area / np.pi) / RC, rtol=1e-10)
    assert g.centerline.shape == (15, 3)


def _torus_plane_section(phi, beta, m=96):
    """True intersection of the torus with the plane through c(φ) whose normal is the
    tangent tilted by β about the radial direction."""
    c, er, ez, t = _frame_torus(phi)
    n = np.cos(beta) * t + np.sin(beta) * np.cross(er, t)
    e2 = np.cross(n, er)

    def F(p):
        return (np.hypot(p[0], p[1]) - RC) ** 2 + p[2] ** 2 - R**2

    pts = []
    for th in np.linspace(0, 2 * np.pi, m, endpoint=False):
        d = np.cos(th) * er + np.sin(th) * e2
        pts.append(c + brentq(lambda q, d=d: F(c + q * d), 0, 3 * R, xtol=1e-15) * d)
    return np.array(pts)


def test_torus_true_tilted_plane_sections_error_is_second_order_in_tilt():
    m = 96
    poly_area = m / 2 * R**2 * np.sin(2 * np.pi / m)
    phis = np.linspace(0, np.pi / 2, 13)
    errs = []
    for beta in (0.1, 0.2):
        slices = [_torus_plane_section(p, beta * (-1) ** i, m) for i, p in enumerate(phis)]
        res = process_slices(slices)
        errs.append((np.max(np.abs(res.area / poly_area - 1)),
                     np.max(np.abs(res.curvature * RC - 1))))
    errs = np.array(errs)
    assert np.all(errs[1] < 1e-3)  # 11° tilt: 0.1 % in area and κ
    ratio = errs[1] / errs[0]
    assert np.all((ratio > 3.5) & (ratio < 4.5)), ratio


def test_cone_sheared_slices_exact_area_and_zero_curvature():
    rng = np.random.default_rng(3)
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    origin = np.array([0.01, 0.02, -0.03])
    s = np.linspace(0, 0.15, 20) ** 1.2 / 0.15**0.2  # uneven spacing
    r0, r1 = 0.004, 0.015
    m = 80
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    slices = []
    for si in s:
        r = r0 + (r1 - r0) * si / s[-1]
        w = rng.normal(size=2)
        u, v = r * np.cos(th), r * np.sin(th)
        slices.append(origin + si * axis + np.outer(u, e1) + np.outer(v, e2)
                      + np.outer(u * w[0] + v * w[1], axis))
    g = from_slices(slices, name="cone")
    r = r0 + (r1 - r0) * s / s[-1]
    assert np.allclose(g.s, s, rtol=1e-12, atol=1e-15)
    assert np.allclose(g.area, m / 2 * r**2 * np.sin(2 * np.pi / m), rtol=1e-12)
    assert np.allclose(g.circumference, 2 * m * r * np.sin(np.pi / m), rtol=1e-12)
    assert np.max(g.curvature) < 1e-9
    assert np.allclose(g.hydraulic_radius, 2 * g.area / g.circumference)


def test_tangents_exact_on_unevenly_spaced_circle():
    phi = np.array([0.0, 0.1, 0.35, 0.4, 0.9, 1.2])
    pts = np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])
    t = tangents(pts)
    assert np.allclose(t, np.column_stack([-np.sin(phi), np.cos(phi), 0 * phi]), atol=1e-12)


def test_fan_area_signed_for_nonconvex_and_orientation():
    u, v = _section()
    pts = np.column_stack([u, v, np.zeros_like(u)])
    area, _, centroid = fan(pts, np.array([0.003, -0.002, 0.0]), np.array([0, 0, 1.0]))
    assert area == pytest.approx(_shoelace(u, v)[0], rel=1e-13)
    assert np.allclose(centroid, 0, atol=1e-16)
    area_rev, _, _ = fan(pts[::-1], np.zeros(3), np.array([0, 0, 1.0]))
    assert area_rev == pytest.approx(area)


def test_slice_errors_name_the_slice():
    ok = np.column_stack([np.cos(np.arange(5)), np.sin(np.arange(5)), np.zeros(5)])
    with pytest.raises(GeometryError, match="slice 1: expected an"):
        process_slices([ok, ok[:, :2], ok + [0, 0, 1]])
    bad = ok.copy()
    bad[2, 0] = np.nan
    with pytest.raises(GeometryError, match="slice 2: boundary points contain NaN"):
        process_slices([ok, ok + [0, 0, 1], bad + [0, 0, 2]])
    with pytest.raises(GeometryError, match="at least 3 slices"):
        process_slices([ok, ok + [0, 0, 1]])
    with pytest.raises(GeometryError, match="same centre"):
        process_slices([ok, ok, ok + [0, 0, 1]])
