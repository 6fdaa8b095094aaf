"""Mechanics of one vocal fold: Lagrangian → mass and stiffness matrices (2.2)–(2.5),
and the mass partition (2.22) from the fold's depth profile.

Run ``python -m derivations`` to check these results and regenerate
``casvoice/_generated/mechanics.py``.
"""

from __future__ import annotations

import sympy as sp

try:
    from ._emit import Generated
except ImportError:  # run as a script
    from _emit import Generated

t = sp.symbols("t")
m1, m2, m3, k1, k2, L, l = sp.symbols("m1 m2 m3 k1 k2 L l", positive=True)
rho_h, h = sp.symbols("rho_h h", positive=True)
m_tot, T_mom, I_mom = sp.symbols("m_tot T_mom I_mom", positive=True)
x = sp.symbols("x", real=True)

# Fold depth profile a(x) (m), spec §1: the printed parabola.
PROFILE = -sp.Rational(159861, 1000) * (
    x - sp.Rational(5812, 1000) * sp.Rational(1, 1000)
) ** 2 + sp.Rational(54, 10) * sp.Rational(1, 1000)


def lagrangian_matrices():
    """M, K from T and V (2.2), (2.3) by the Euler–Lagrange equations (2.4)."""
    w1, w2 = sp.Function("w1")(t), sp.Function("w2")(t)
    a = (L / 2 + l) / L
    b = (L / 2 - l) / L
    T = (
        sp.Rational(1, 2) * m1 * w1.diff(t) ** 2
        + sp.Rational(1, 2) * m2 * w2.diff(t) ** 2
        + sp.Rational(1, 2) * m3 * ((w1.diff(t) + w2.diff(t)) / 2) ** 2
    )
    V = (
        sp.Rational(1, 2) * k1 * (a * w1 + b * w2) ** 2
        + sp.Rational(1, 2) * k2 * (b * w1 + a * w2) ** 2
    )
    Lag = T - V
    q = [w1, w2]
    eqs = [sp.expand(Lag.diff(qi.diff(t)).diff(t) - Lag.diff(qi)) for qi in q]
    acc = [qi.diff(t, 2) for qi in q]
    M = sp.Matrix(2, 2, lambda i, j: eqs[i].coeff(acc[j]))
    K = sp.Matrix(2, 2, lambda i, j: eqs[i].coeff(q[j]))
    return sp.simplify(M), sp.simplify(K), a, b


def profile_moments():
    """m, T, I of the printed profile (per unit h ρ_h) for thickness L."""
    return (
        sp.integrate(PROFILE, (x, 0, L)),
        sp.integrate(x * PROFILE, (x, 0, L)),
        sp.integrate(x**2 * PROFILE, (x, 0, L)),
    )


def mass_partition():
    """Solve (2.22) for (m_j1, m_j2, m_j3) given m, T, I and L."""
    sol = sp.solve(
        [
            sp.Eq(m1 + m2 + m3, m_tot),
            sp.Eq(L / 2 * m3 + L * m1, T_mom),
            sp.Eq((L / 2) ** 2 * m3 + L**2 * m1, I_mom),
        ],
        [m1, m2, m3],
        dict=True,
    )[0]
    return sp.simplify(sol[m1]), sp.simplify(sol[m2]), sp.simplify(sol[m3])


def check():
    """Symbolic proofs: the Lagrangian gives exactly the matrices printed as (2.5)."""
    M, K, a, b = lagrangian_matrices()
    M_spec = sp.Matrix([[m1 + m3 / 4, m3 / 4], [m3 / 4, m2 + m3 / 4]])
    K_spec = sp.Matrix(
        [
            [a**2 * k1 + b**2 * k2, a * b * (k1 + k2)],
            [a * b * (k1 + k2), b**2 * k1 + a**2 * k2],
        ]
    )
    assert sp.simplify(M - M_spec) == sp.zeros(2, 2), "M differs from (2.5)"
    assert sp.simplify(K - K_spec) == sp.zeros(2, 2), "K differs from (2.5)"
    # The partition reproduces m, T, I by construction.
    p1, p2, p3 = mass_partition()
    assert sp.simplify(p1 + p2 + p3 - m_tot) == 0
    assert sp.simplify(L / 2 * p3 + L * p1 - T_mom) == 0
    assert sp.simplify(L**2 / 4 * p3 + L**2 * p1 - I_mom) == 0


def report() -> str:
    """The I discrepancy of spec §1, in numbers (profile vs published masses)."""
    vals = {L: sp.Rational(68, 10000), rho_h: 1020, h: sp.Rational(18, 1000)}
    mom = [sp.N((h * rho_h * mi).subs(vals)) for mi in profile_moments()]
    pub = (1.686e-4, 0.595e-4, 2.531e-4)
    Lv = 6.8e-3
    m_pub = sum(pub)
    T_pub = Lv / 2 * pub[2] + Lv * pub[0]
    I_pub = (Lv / 2) ** 2 * pub[2] + Lv**2 * pub[0]
    return (
        f"profile:   m = {float(mom[0]):.4e} kg, T = {float(mom[1]):.4e} kg m, I = {float(mom[2]):.4e} kg m^2\n"
        f"published: m = {m_pub:.4e} kg, T = {T_pub:.4e} kg m, I = {I_pub:.4e} kg m^2"
    )


def derive() -> list[Generated]:
    M, K, _, _ = lagrangian_matrices()
    p = mass_partition()
    mom = profile_moments()
    return [
        Generated("mass_matrix", (m1, m2, m3), M, "Fold mass matrix M_j (kg), (2.5)."),
        Generated(
            "stiffness_matrix",
            (k1, k2, L, l),
            K,
            "Fold stiffness matrix K_j (N/m), (2.5); springs at L/2 ± l.",
        ),
        Generated(
            "mass_partition",
            (m_tot, T_mom, I_mom, L),
            p,
            "Point masses (m_j1, m_j2, m_j3) (kg) from mass m, first moment T, second moment I, (2.22).",
        ),
        Generated(
            "profile_moments",
            (L,),
            mom,
            "Integrals of the printed depth profile a(x) over [0, L]: (∫a, ∫x a, ∫x² a) in m², m³, m⁴;"
            " multiply by h ρ_h for m, T, I.",
        ),
    ]


CONSTANTS: dict = {}
