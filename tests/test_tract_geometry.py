"""TractGeometry: derived quantities against closed forms, validation messages, CSV
round trips and errors, centerline constructor, the bundled ``oe`` tract, VocalTractLab."""

from __future__ import annotations

import builtins
import math

import numpy as np
import pytest

from casvoice.errors import DataFileError, GeometryError, MissingExtraError
from casvoice.tract import geometry as G
from casvoice.tract.geometry import (
    TractGeometry,
    expansion,
    from_centerline,
    load,
    oe,
    read_csv,
    uniform,
)

RHO, MU = 1.2, 18.7e-6


def test_uniform_lumped_constants_closed_form():
    L, A = 0.17, 3e-4
    g = uniform(L, A)
    assert g.length == L and g.A_o == A and g.A_m == A
    assert g.inertance(RHO) == pytest.approx(RHO * L / A, rel=1e-14)
    # Circular: r_h = √(A/π); Hagen–Poiseuille C_VT = 8 μ A_o L/(A r_h²) = 8 π μ L/A (2.8).
    assert g.hydraulic_radius == pytest.approx(math.sqrt(A / math.pi))
    assert g.viscous_loss(MU) == pytest.approx(8 * math.pi * MU * L / A, rel=1e-12)
    assert g.lumped(RHO, MU)["C_iner"] == pytest.approx(RHO * L / A)
    # the trapezoid rule over the FEM nodes is exact for constant integrands
    nodes = g.lumped(RHO, MU, nodes=100)
    assert nodes["C_iner"] == pytest.approx(RHO * L / A, rel=1e-13)
    assert nodes["C_VT"] == pytest.approx(8 * math.pi * MU * L / A, rel=1e-13)


def test_node_trapezoid_lumped_constants():
    """The reference code's rule: C_iner = ρ Σ trapezoid(1/A) over the FEM nodes, converging
    to the exact integral as h² (a linear-area tube)."""
    g = TractGeometry([0, 0.2], [1e-5, 3e-4])
    exact = g.inertance(RHO)
    err = [abs(g.lumped(RHO, MU, nodes=n)["C_iner"] / exact - 1) for n in (200, 400)]
    assert err[0] > 1e-6 and err[0] / err[1] == pytest.approx(4, rel=0.02)


def test_linear_area_inertance_is_exact():
    """A linear from A0 to A1: ∫ds/A = L ln(A1/A0)/(A1 − A0), also for nearly equal areas."""
    for a0, a1 in ((1e-5, 3e-4), (2e-4, 2e-4 * (1 + 1e-9))):
        g = TractGeometry([0, 0.2], [a0, a1])
        exact = (
            RHO
            * 0.2
            * (math.log(a1 / a0) / (a1 - a0) if a1 != a0 * (1 + 1e-9) else 1 / a0 * (1 - 0.5e-9))
        )
        assert g.inertance(RHO) == pytest.approx(exact, rel=1e-12)


def test_viscous_loss_of_cone_closed_form():
    """Radius linear r = r0 + k s (many samples, A and r_h interpolated linearly):
    Hagen–Poiseuille C_VT = (8 μ A_o/π) ∫ ds/r⁴ → 8 μ A_o (r0⁻³ − r1⁻³)/(3π k)."""
    r0, r1, L = 2e-3, 8e-3, 0.15
    s = np.linspace(0, L, 4001)
    r = r0 + (r1 - r0) * s / L
    g = TractGeometry(s, np.pi * r**2)
    k = (r1 - r0) / L
    exact = 8 * MU * g.A_o * (r0**-3 - r1**-3) / (3 * np.pi * k)
    assert g.viscous_loss(MU) == pytest.approx(exact, rel=1e-5)


def test_curvature_ratio_and_sigma():
    g = uniform(0.1, 2e-4, curvature=30.0)
    eta = math.sqrt(2e-4 / math.pi) * 30
    assert g.eta == pytest.approx(eta)
    assert g.sigma_inv2 == pytest.approx(1 + eta**2 / 4)
    assert g.max_eta == pytest.approx(eta)
    assert np.all(g.uncurved().curvature == 0)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(s=[0, 0.1, 0.2], area=[1e-4, -1e-4, 1e-4]), r"area = -0.0001 m\^2 .* s = 0.1 m"),
        (dict(s=[0, 0.1, 0.1], area=[1e-4] * 3), r"not increasing at sample 2.*s = 0.1 m"),
        (dict(s=[0, 0.1, 0.2], area=[1e-4, np.nan, 1e-4]), r"area is nan at s = 0.1 m"),
        (
            dict(s=[0, 0.1, 0.2], area=[1e-4] * 3, curvature=[0, 200, 0]),
            r"eta = .* >= 1 at s = 0.1 m",
        ),
        (
            dict(s=[0, 0.1, 0.2], area=[1e-4] * 3, circumference=[0.01, 0.02, 0.04]),
            r"circumference C = 0.01 m at s = 0 m is below the isoperimetric",
        ),
        (dict(s=[0], area=[1e-4]), "at least 2 samples"),
        (dict(s=[0, 0.1], area=[1e-4, 1e-4, 1e-4]), "area has 3 samples"),
    ],
)
def test_validation_names_quantity_and_position(kwargs, pattern):
    with pytest.raises(GeometryError, match=pattern):
        TractGeometry(**kwargs)


def test_constructor_argument_errors():
    with pytest.raises(GeometryError, match="length"):
        uniform(-1.0, 1e-4)
    with pytest.raises(GeometryError, match="inlet_length"):
        expansion(0.005)
    with pytest.raises(GeometryError, match="unknown geometry"):
        load("nonsense")
    with pytest.raises(GeometryError, match="--length/--area"):
        load("oe", length=0.2)


def test_expansion_shape():
    g = expansion(0.3)
    assert g.length == pytest.approx(0.3)
    # spec §6: it opens to the mouth area of the realistic (oe) tract
    assert g.A_o == pytest.approx(G.THESIS_INLET_AREA) and g.A_m == pytest.approx(G.oe().A_m)
    assert expansion(0.3, mouth_area=3e-4).A_m == pytest.approx(3e-4)
    assert np.all(np.diff(g.area) >= 0)
    assert G.THESIS_INLET_AREA == pytest.approx(8.24e-6, rel=1e-3)


def test_nodal_interpolates_area_rh_sigma_linearly():
    g = TractGeometry([0, 0.1, 0.2], [1e-4, 3e-4, 2e-4], curvature=[0, 20, 0])
    nod = g.nodal(4)
    assert np.allclose(nod.s, [0, 0.05, 0.1, 0.15, 0.2])
    assert np.allclose(nod.area, [1e-4, 2e-4, 3e-4, 2.5e-4, 2e-4])
    assert nod.sigma_inv2[2] == pytest.approx(1 + 3e-4 / math.pi * 400 / 4)
    assert nod.sigma_inv2[1] == pytest.approx((1 + nod.sigma_inv2[2]) / 2)


def test_csv_round_trip_and_units(tmp_path):
    g = TractGeometry([0, 0.05, 0.17], [1e-5, 3e-4, 2e-4], [0.012, 0.07, 0.06], [0, 15, 0])
    p = g.to_csv(tmp_path / "t.csv", "test table")
    back = read_csv(p)
    for q in ("s", "area", "circumference", "curvature"):
        assert np.allclose(getattr(back, q), getattr(g, q), rtol=1e-9)
    q = tmp_path / "cm.csv"
    q.write_text("# in cm\ns [cm], A [cm^2]\n0, 1\n10, 2\n17, 3\n")
    gc = read_csv(q)
    assert gc.length == pytest.approx(0.17) and gc.A_m == pytest.approx(3e-4)
    assert np.allclose(gc.circumference, 2 * np.sqrt(np.pi * gc.area))
    assert load(str(q)).A_o == pytest.approx(1e-4)


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("s [m], area [m^2]\n0, 1e-4\n0.1, abc\n", r":3: area value 'abc' is not a number"),
        ("s [m], area\n0, 1e-4\n", r":1: header column 'area' has no unit"),
        ("s [m], area [m^2]\n0, 1e-4\n0.1\n", r":3: expected 2 values"),
        ("# c\ns [m], area [m^2]\n0, 1e-4\n0.1, 1e-4\n0.1, 1e-4\n", r":5: arc length s = 0.1 m"),
        ("s [m], area [m^2]\n0, 1e-4\n0.1, -1e-4\n", r":3: area = -0.0001 must be a positive"),
        ("s [m], area [furlong]\n0, 1\n", r":1: unit 'furlong' of column 'area'"),
        ("s [m], volume [m^3]\n0, 1\n", r":1: unknown column 'volume'"),
        ("# only comments\n", "no header line"),
        ("s [m], area [m^2]\n0, 1e-4\n", "need at least 2 data lines"),
    ],
)
def test_malformed_csv_names_the_line(tmp_path, text, pattern):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(DataFileError, match=pattern):
        read_csv(p)


def test_missing_csv_file(tmp_path):
    with pytest.raises(DataFileError, match="cannot read"):
        read_csv(tmp_path / "nope.csv")


def test_from_centerline_on_a_circle():
    """Points on a circle of radius R: three-point κ = 1/R exactly, s = summed chords."""
    R, n = 0.05, 30
    phi = np.linspace(0, np.pi / 2, n)
    pts = np.column_stack([R * np.cos(phi), R * np.sin(phi), np.zeros(n)])
    g = from_centerline(pts, np.full(n, 1e-4))
    assert np.allclose(g.curvature, 1 / R, rtol=1e-12)
    assert g.length == pytest.approx((n - 1) * 2 * R * np.sin(phi[1] / 2), rel=1e-12)
    with pytest.raises(GeometryError, match="point 2 repeats point 1"):
        from_centerline(np.vstack([pts[:2], pts[1:]]), np.full(n + 1, 1e-4))


def test_planar_centerline_from_curvature():
    """Constant κ over a quarter circle: the reconstructed centerline ends at (R, R)."""
    R = 0.04
    s = np.linspace(0, np.pi / 2 * R, 2001)
    g = TractGeometry(s, np.full_like(s, 1e-4), curvature=np.full_like(s, 1 / R))
    end = g.centerline_points()[-1]
    assert np.allclose(end, [R, R], atol=1e-8)


def test_oe_default_matches_thesis_lumped_constants():
    g = oe()
    assert 0.17 <= g.length <= 0.18
    assert g.A_o == pytest.approx(8.24e-6, rel=2e-3)
    assert g.inertance(1.2) == pytest.approx(3.30e3, rel=1e-3)
    # A 90° bend: ∫ κ ds = π/2 (trapezoid on the table).
    assert np.trapezoid(g.curvature, g.s) == pytest.approx(np.pi / 2, rel=1e-3)
    assert 0 < g.max_eta < 1
    assert g.A_m < 1e-4  # rounded lips: a small opening
    assert np.all(g.circumference >= 2 * np.sqrt(np.pi * g.area))


def test_oe_csv_is_reproduced_by_its_recipe():
    from derivations import oe_tract

    text = oe_tract.render(oe_tract.build())
    assert oe_tract._same_numbers(oe_tract.OUT.read_text(), text)


def test_load_names():
    assert load("uniform").length == pytest.approx(0.17)
    assert load("uniform", length=0.2, area=1e-4).A_o == pytest.approx(1e-4)
    assert load("expansion", length=0.4).length == pytest.approx(0.4)
    assert load("OE").name == "oe"


def test_vtl_missing_extra_message(monkeypatch):
    real_import = builtins.__import__

    def fake(name, *args, **kw):
        if name.startswith("vocaltractlab_cython"):
            raise ImportError("no vtl")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    from casvoice.tract.vtl import from_vocaltractlab

    with pytest.raises(MissingExtraError, match=r"pip install 'casvoice\[vtl\]'"):
        from_vocaltractlab("2")


def test_vtl_oe_shape():
    pytest.importorskip("vocaltractlab_cython")
    from casvoice.tract.vtl import from_vocaltractlab

    g = from_vocaltractlab("2")
    assert 0.15 < g.length < 0.2 and g.max_eta < 1
    assert g.centerline.shape == (len(g.s), 2)
    with pytest.raises(GeometryError, match="no tract shape"):
        from_vocaltractlab("not-a-vowel")


def test_vtl_missing_extra_names_the_platform(monkeypatch):
    """Without the extra the error names the machine; on aarch64 it says that no wheel exists
    (and the source build fails), so the pip hint alone would not help."""
    import platform

    real_import = builtins.__import__

    def fake(name, *args, **kw):
        if name.startswith("vocaltractlab_cython"):
            raise ImportError("no vtl")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    from casvoice.tract.vtl import from_vocaltractlab

    monkeypatch.setattr(platform, "machine", lambda: "aarch64")
    with pytest.raises(MissingExtraError, match=r"aarch64.*no wheel.*source build fails"):
        from_vocaltractlab("2")
    monkeypatch.setattr(platform, "machine", lambda: "x86_64")
    with pytest.raises(MissingExtraError, match=r"this machine: x86_64\)$"):
        from_vocaltractlab("2")


def test_oe_thesis_has_the_thesis_formants_inlet_and_inertance():
    """The bundled oe-thesis tract: its uncurved Dirichlet formants within 1 % of the thesis'
    Table 3.1 (660/1350/2680/3760 Hz), A(0) and ρ∫ds/A those of the thesis (spec §8), oe's
    bend kept (the bend lowers each formant, by under 1 %), and no rougher than oe."""
    from casvoice.parameters import THESIS_INERTANCE, THESIS_INLET_AREA
    from casvoice.tract.geometry import load, oe
    from casvoice.tract.resonances import formants

    g, ref = load("oe-thesis"), oe()
    flat = formants(g, 100, 4, curved=False)
    np.testing.assert_allclose(flat, [660, 1350, 2680, 3760], rtol=0.01)
    assert g.area[0] == pytest.approx(THESIS_INLET_AREA, rel=1e-3)
    assert g.inertance(1.2) == pytest.approx(THESIS_INERTANCE, rel=1e-6)
    np.testing.assert_array_equal(g.curvature, ref.curvature)
    bent = formants(g, 100, 4)
    assert np.all(bent < flat) and np.all(bent > 0.99 * flat)
    rough = lambda t: np.abs(np.diff(np.log(t.area), 2)).max()  # noqa: E731
    assert rough(g) <= 1.01 * rough(ref)


def test_oe_thesis_table_is_its_recipe():
    """The shipped table solves its recipe as well as a refit on this machine does: its
    least-squares cost within 1e-4 of the refit's, and its area in the recipe's family.

    Not digit for digit: the minimum is flat (8 coefficients for 4 formants and an
    inertance), and a refit's 7th digit differs between machines (1.35e-6 relative on one
    AMD x86_64 with every OpenBLAS core type), while its cost is second order in that."""
    from derivations import oe_thesis_tract as R

    fit = R.build()
    ok, why = R.shipped_is_optimal(fit)
    assert ok, why
    # the check has teeth: a table 1e-3 off the optimum along one basis function fails it
    from casvoice.inverse.area_fit import reshaped

    off = reshaped(fit.geometry, [0, 0, 1e-3])
    cost_off, misfit = R.table_cost(off)
    assert misfit < 1e-8 and cost_off > fit.cost * (1 + R.COST_RTOL)
