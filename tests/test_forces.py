"""The aerodynamic force law: quadrature truth, ΔW1 ↔ ΔW2 swap, accuracy at ΔW1 = ΔW2."""

import casadi as ca
import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from casvoice import glottis as G
from casvoice.parameters import GlottisParameters

PAR = GlottisParameters()


def _force_fn():
    p = ca.SX.sym("p", len(PAR.names()))
    P = G.unpack(p)
    d1, d2, v, pc = (ca.SX.sym(n) for n in ("d1", "d2", "v", "pc"))
    F = G.aero_force(d1, d2, v, pc, P)
    return ca.Function("F", [d1, d2, v, pc, p], [F[0], F[1]])


FORCE = _force_fn()


def force(d1, d2, v=30.0, pc=0.0):
    a, b = FORCE(d1, d2, v, pc, PAR.vector())
    return float(a), float(b)


def quadrature_force(d1, d2, v=30.0, pc=0.0):
    """(2.17)–(2.18) integrated numerically with 40-digit mpmath: independent of the closed form."""
    mp.mp.dps = 40
    p = PAR
    H1 = mp.mpf(p.A_o) / p.h
    L = mp.mpf(p.L)

    def dp(x):
        H = d2 + (x / L) * (d1 - d2)
        return -mp.mpf(p.rho) / 2 * v**2 * H1**2 / H**2

    total = p.h * mp.quad(dp, [0, L])
    moment = p.h * mp.quad(lambda x: x * dp(x), [0, L]) - pc * p.h * (H1 / 2) * (p.H0 - H1) / 2
    F1 = moment / L
    return float(F1), float(total - F1)


@pytest.mark.parametrize(
    "d1,d2,pc",
    [
        (4e-4, 1.1e-2, 0.0),
        (1e-4, 1.2e-2, 300.0),
        (2e-3, 1e-3, -50.0),
        (5e-4, 5e-4, 0.0),
        (5e-4, 5.0000001e-4, 100.0),
    ],
)
def test_matches_quadrature(d1, d2, pc):
    got = force(d1, d2, pc=pc)
    want = quadrature_force(mp.mpf(d1), mp.mpf(d2), pc=pc)
    np.testing.assert_allclose(got, want, rtol=1e-13)


@settings(max_examples=200, deadline=None)
@given(
    d1=st.floats(3e-5, 2e-2),
    ratio=st.floats(0.05, 40.0),
    v=st.floats(0.1, 200.0),
)
def test_swap_symmetry(d1, ratio, v):
    """With p_c = 0, F_A2(ΔW1, ΔW2) = F_A1(ΔW2, ΔW1) (spec §3)."""
    d2 = d1 * ratio
    F1, F2 = force(d1, d2, v)
    G1, G2 = force(d2, d1, v)
    np.testing.assert_allclose(F2, G1, rtol=5e-14)
    np.testing.assert_allclose(F1, G2, rtol=5e-14)


@settings(max_examples=200, deadline=None)
@given(d1=st.floats(3e-5, 2e-2), rel=st.floats(-0.2, 0.2))
def test_accurate_near_parallel_channel(d1, rel):
    """Near ΔW1 = ΔW2 (removable singularity) the force keeps full accuracy (vs 40-digit φ)."""
    d2 = d1 * (1 + rel)
    F1, _ = force(d1, d2)
    mp.mp.dps = 40
    dd = mp.mpf(d2) / mp.mpf(d1) - 1
    phi = mp.mpf(-1) / 2 if dd == 0 else (mp.log1p(dd) - dd) / dd**2
    p = PAR
    H1 = mp.mpf(p.A_o) / p.h
    c = mp.mpf(p.rho) * 30.0**2 * p.h * p.L * H1**2 / 2
    want = float(c / mp.mpf(d1) ** 2 * phi)
    np.testing.assert_allclose(F1, want, rtol=1e-14)


def test_parallel_limit_and_no_nan_gradient():
    """At ΔW1 = ΔW2 both forces are −c/(2ΔW²); the gradient there is finite."""
    d = 6e-4
    F1, F2 = force(d, d)
    H1 = PAR.A_o / PAR.h
    c = PAR.rho * 30.0**2 * PAR.h * PAR.L * H1**2 / 2
    np.testing.assert_allclose([F1, F2], [-c / (2 * d * d)] * 2, rtol=1e-14)
    d1, d2 = ca.SX.sym("d1"), ca.SX.sym("d2")
    J = ca.Function(
        "J", [d1, d2], [ca.jacobian(FORCE(d1, d2, 30.0, 0.0, PAR.vector())[0], ca.vertcat(d1, d2))]
    )
    assert np.all(np.isfinite(np.array(J(d, d))))


def test_contact_force_gradient_finite_at_zero():
    p = ca.SX.sym("p", len(PAR.names()))
    P = G.unpack(p)
    d = ca.SX.sym("d")
    F = G.contact_force(d, 0.0, P)[0]
    J = ca.Function("J", [d, p], [ca.jacobian(F, d)])
    assert float(J(0.0, PAR.vector())) == 0.0
    np.testing.assert_allclose(float(J(-1e-4, PAR.vector())), -1.5 * PAR.k_H * 1e-2, rtol=1e-12)
