"""Aerodynamic load on the folds: integrate the Bernoulli pressure (2.16) into the force
pair (2.19)–(2.21); prove the ΔW1 ↔ ΔW2 swap; derive the series that evaluates the
removable singularity at ΔW1 = ΔW2 accurately.

The package evaluates

    F_A1 = (c / ΔW1²) φ(ΔW2/ΔW1 − 1) − c_p p_c,    F_A2 = (c / ΔW2²) φ(ΔW1/ΔW2 − 1) + c_p p_c,
    φ(d) = (log1p(d) − d) / d²  =  Σ_{n≥0} (−1)^{n+1} dⁿ / (n + 2)   (|d| < 1),

which this script proves equal to (2.20)–(2.21). φ is smooth at d = 0 (φ(0) = −1/2); the
closed form loses digits as d → 0 (log1p(d) − d ≈ −d²/2), so |d| < PHI_SERIES_RADIUS uses
the truncated series, whose remainder there is below 1e-17 relative.
"""

from __future__ import annotations

import sympy as sp
from sympy.codegen.cfunctions import log1p

try:
    from ._emit import Generated
except ImportError:  # run as a script
    from _emit import Generated

x = sp.symbols("x", real=True)
dW1, dW2, L, h, rho, v, H1, p_c, H0 = sp.symbols("dW1 dW2 L h rho v_o H1 p_c H0", positive=True)
d = sp.symbols("d", real=True)

PHI_SERIES_RADIUS = 0.02
PHI_SERIES_TERMS = 10  # remainder ≤ r^10/12 ≈ 9e-19 at r = 0.02 (relative to |φ| ≈ 1/2)


def pressure_drop():
    """p − p_sub along the channel, (2.16) (mass conservation (2.13) + Bernoulli (2.15))."""
    H = dW2 + (x / L) * (dW1 - dW2)
    return -sp.Rational(1, 2) * rho * v**2 * H1**2 / H**2


def integrated_forces():
    """(F_A1, F_A2) by integrating (2.17), (2.18) with the p_c moment term."""
    dp = pressure_drop()
    total = h * sp.integrate(dp, (x, 0, L))
    moment = h * sp.integrate(x * dp, (x, 0, L)) - p_c * h * (H1 / 2) * (H0 - H1) / 2
    FA1 = moment / L
    FA2 = total - FA1
    return sp.simplify(total), FA1, FA2


def spec_forces():
    """(2.19)–(2.21) as printed in the spec."""
    c = rho * v**2 * h * L * H1**2 / 2
    cp = H1 * (H0 - H1) * h / (4 * L)
    total = -c / (dW1 * dW2)
    FA1 = c * (-1 / (dW1 * (dW2 - dW1)) + sp.log(dW2 / dW1) / (dW1 - dW2) ** 2) - cp * p_c
    FA2 = c * (1 / (dW2 * (dW2 - dW1)) - sp.log(dW2 / dW1) / (dW1 - dW2) ** 2) + cp * p_c
    return total, FA1, FA2, c, cp


def phi_closed(dd):
    return (log1p(dd) - dd) / dd**2


def phi_series(dd, terms=PHI_SERIES_TERMS):
    return sum((-1) ** (n + 1) * dd**n / sp.Integer(n + 2) for n in range(terms))


def _same(a, b, subs_list):
    """Numerically compare two expressions at several points (for logs that simplify poorly)."""
    for s in subs_list:
        va, vb = complex(sp.N(a.subs(s), 30)), complex(sp.N(b.subs(s), 30))
        if abs(va - vb) > 1e-20 * max(1.0, abs(vb)):
            return False
    return True


def check():
    total_i, FA1_i, FA2_i = integrated_forces()
    total_s, FA1_s, FA2_s, c, cp = spec_forces()
    pts = [
        {
            dW1: sp.Rational(p1),
            dW2: sp.Rational(p2),
            L: sp.Rational(3, 2),
            h: sp.Rational(7, 5),
            rho: sp.Rational(6, 5),
            v: sp.Rational(9, 4),
            H1: sp.Rational(1, 3),
            H0: sp.Rational(5, 2),
            p_c: sp.Rational(pc),
        }
        for p1, p2, pc in [("1/5", "3", "0"), ("2", "1/7", "5/3"), ("3/4", "4/5", "-2")]
    ]
    # (2.19) exactly; (2.20)/(2.21) equal the integrated moment balance.
    assert sp.simplify(total_i - total_s) == 0, "(2.19) does not follow from (2.17)"
    assert _same(FA1_i, FA1_s, pts), "(2.20) does not follow from (2.18)"
    assert _same(FA2_i, FA2_s, pts), "(2.21) does not follow from (2.17)-(2.18)"
    # Swap: with p_c = 0, F_A2(ΔW1, ΔW2) = F_A1(ΔW2, ΔW1).
    a, b = sp.symbols("a b", positive=True)
    swapped = FA1_s.subs(p_c, 0).subs({dW1: a, dW2: b}).subs({a: dW2, b: dW1}, simultaneous=True)
    assert sp.simplify(sp.expand_log(swapped - FA2_s.subs(p_c, 0), force=True)) == 0, "swap fails"
    # φ form: F_A1 = c/ΔW1² φ(ΔW2/ΔW1 − 1) − c_p p_c, F_A2 = c/ΔW2² φ(ΔW1/ΔW2 − 1) + c_p p_c.
    FA1_phi = c / dW1**2 * phi_closed(dW2 / dW1 - 1) - cp * p_c
    FA2_phi = c / dW2**2 * phi_closed(dW1 / dW2 - 1) + cp * p_c
    assert _same(FA1_phi.rewrite(sp.log), FA1_s, pts), "φ form of (2.20) wrong"
    assert _same(FA2_phi.rewrite(sp.log), FA2_s, pts), "φ form of (2.21) wrong"
    # The series is the Taylor expansion of φ at 0.
    taylor = sp.series((sp.log(1 + d) - d) / d**2, d, 0, PHI_SERIES_TERMS).removeO()
    assert sp.expand(taylor - phi_series(d)) == 0, "series coefficients wrong"
    # Limits: φ(0) = −1/2 gives F_A1 = F_A2 = −c/(2ΔW²) for a parallel channel.
    assert sp.limit(phi_closed(d).rewrite(sp.log), d, 0) == -sp.Rational(1, 2)


def derive() -> list[Generated]:
    total_s, _, _, c, cp = spec_forces()
    return [
        Generated(
            "phi_closed",
            (d,),
            phi_closed(d),
            "φ(d) = (log1p(d) − d)/d² (dimensionless); inaccurate for |d| ≲ 1e-3, singular at 0.",
        ),
        Generated(
            "phi_series",
            (d,),
            sp.horner(phi_series(d), wrt=d),
            f"Taylor series of φ at 0 with {PHI_SERIES_TERMS} terms (Horner form); use for |d| < PHI_SERIES_RADIUS.",
        ),
        Generated(
            "bernoulli_coefficient",
            (rho, v, h, L, H1),
            c,
            "c = ρ v_o² h L H1²/2 (N m²) of (2.19)–(2.21).",
        ),
        Generated(
            "pc_coefficient",
            (H1, H0, h, L),
            cp,
            "c_p = H1 (H0 − H1) h/(4L) (m²): force per unit supraglottal pressure p_c, (2.20).",
        ),
        Generated(
            "force_sum",
            (dW1, dW2, rho, v, h, L, H1),
            total_s,
            "F_A1 + F_A2 (N), (2.19).",
        ),
    ]


CONSTANTS = {"PHI_SERIES_RADIUS": PHI_SERIES_RADIUS, "PHI_SERIES_TERMS": PHI_SERIES_TERMS}
