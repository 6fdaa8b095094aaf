"""The hybrid glottis as CasADi expressions (spec §1–3): fold mechanics, the load force in
each mode, the glottal flow (2.12), the switching guard and the flow reset.

Everything here takes a parameter namespace ``P`` (see :func:`unpack`) whose entries are
CasADi symbols (or numbers), so the engines build one graph with the parameters as inputs.
State order (9): ``(w11, w12, w21, w22, dw11, dw12, dw21, dw22, v_o)``; the mode is
``1`` (open: ΔW1 > ε, aerodynamic force and flow) or ``0`` (closed: no flow, contact force).
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca

from ._backend import CASADI as B
from ._generated import aerodynamics as aero
from ._generated import mechanics as mech
from .parameters import GlottisParameters

N_STATE = 9
OPEN, CLOSED = 1.0, 0.0


def unpack(pvec) -> SimpleNamespace:
    """Name the entries of a parameter vector (in :meth:`GlottisParameters.names` order).

    Adds the derived ``H1 = A_o/h`` (2.13) and ``C_g = 12 μ A_o L2/h`` (2.10).
    """
    names = GlottisParameters.names()
    P = SimpleNamespace(**{n: pvec[i] for i, n in enumerate(names)})
    P.H1 = P.A_o / P.h
    P.C_g = 12 * P.mu * P.A_o * P.L2 / P.h
    return P


def fold_matrices(P, j: int):
    """(M_j, K_j, B_j) of fold j ∈ {1, 2} as CasADi matrices (kg, N/m, N s/m), (2.5)."""
    m = [getattr(P, f"m{j}{i}") for i in (1, 2, 3)]
    M = ca.vertcat(*[ca.horzcat(*row) for row in mech.mass_matrix(*m, B=B)])
    K = ca.vertcat(
        *[
            ca.horzcat(*row)
            for row in mech.stiffness_matrix(
                getattr(P, f"k{j}1"), getattr(P, f"k{j}2"), P.L, P.l, B=B
            )
        ]
    )
    Bd = ca.diag(ca.vertcat(getattr(P, f"b{j}1"), getattr(P, f"b{j}2")))
    return M, K, Bd


def fold_operators(P, j: int):
    """(M_j⁻¹, K_j, B_j): the inverse in closed form, so that the dynamics need no division."""
    M, K, Bd = fold_matrices(P, j)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    Minv = ca.vertcat(ca.horzcat(M[1, 1], -M[0, 1]), ca.horzcat(-M[1, 0], M[0, 0])) / det
    return Minv, K, Bd


def openings(x, P):
    """Channel heights (ΔW1, ΔW2) at the narrow and wide ends (m), spec §1."""
    return P.g - x[0] + x[2], P.H0 - x[1] + x[3]


def guard(x, P):
    """Switching function ΔW1 − ε (m): the mode is open where it is positive."""
    return openings(x, P)[0] - P.eps


def phi(d):
    """φ(d) = (log1p(d) − d)/d², evaluated by its series near the removable singularity d = 0.

    Both branches are finite at every input (the closed form gets a dummy argument where the
    series is used) so that reverse-mode AD through ``if_else`` never meets NaN.
    """
    r = aero.PHI_SERIES_RADIUS
    small = ca.fabs(d) < r
    d_closed = ca.if_else(small, 2 * r, d)
    return ca.if_else(small, aero.phi_series(d, B=B), aero.phi_closed(d_closed, B=B))


def pc_force(p_c, P):
    """The supraglottal pressure's share (F1, F2) = (−c_p p_c, +c_p p_c) (N), (2.20)–(2.21)."""
    cp = aero.pc_coefficient(P.H1, P.H0, P.h, P.L, B=B)
    return -cp * p_c, cp * p_c


def aero_force(dW1, dW2, v, p_c, P):
    """Open-glottis load (F_A1, F_A2) (N), (2.19)–(2.21) in the φ form of derivations/aerodynamics.py.

    F_A1 = (c/ΔW1²) φ(ΔW2/ΔW1 − 1) − c_p p_c and F_A2 = −c/(ΔW1 ΔW2) − F_A1 (2.19): one
    logarithm per evaluation instead of two. The subtraction loses at most one digit for
    ΔW2/ΔW1 in the physical range (≈ 3 … 30); the swap symmetry then holds to rounding
    (tests/test_forces.py). The openings are floored at 1e-3 ε so that a state on the
    wrong side of the guard (allowed inside a thesis-scheme step) never produces NaN; a
    step that gets there violates the step condition, which the engines report.
    """
    floor = 1e-3 * P.eps
    d1 = ca.fmax(dW1, floor)
    d2 = ca.fmax(dW2, floor)
    r1 = 1 / d1  # one division; the rest are products
    c = aero.bernoulli_coefficient(P.rho, v, P.h, P.L, P.H1, B=B)
    f1p, f2p = pc_force(p_c, P)
    cr1 = c * r1
    F1a = cr1 * r1 * phi(d2 * r1 - 1)
    F1 = F1a + f1p
    F2 = -cr1 / d2 - F1a + f2p
    return F1, F2


def contact_force(dW1, p_c, P):
    """Closed-glottis load (N): Hertz contact k_H |ΔW1|^{3/2} for ΔW1 < 0 plus the p_c part.

    Written with ``if_else`` (not ``fmax(...)**1.5``) so its derivative at ΔW1 = 0 is 0, not NaN.
    """
    neg = ca.fmax(-dW1, 0)
    fH = ca.if_else(dW1 < 0, P.k_H * neg * ca.sqrt(neg), 0)
    f1p, f2p = pc_force(p_c, P)
    return fH + f1p, f2p


def load_force(x, mode, p_c, P):
    """Load force (F1, F2) in the given mode (1 open, 0 closed), spec §3.

    A Python-constant ``mode`` builds only that mode's force law.
    """
    dW1, dW2 = openings(x, P)
    if isinstance(mode, (int, float)):
        return aero_force(dW1, dW2, x[8], p_c, P) if mode > 0.5 else contact_force(dW1, p_c, P)
    Fo = aero_force(dW1, dW2, x[8], p_c, P)
    Fc = contact_force(dW1, p_c, P)
    return ca.if_else(mode > 0.5, Fo[0], Fc[0]), ca.if_else(mode > 0.5, Fo[1], Fc[1])


def mechanics_rhs(x, F, P):
    """Accelerations from (2.1): M1 Ẅ1 = −B1 Ẇ1 − K1 W1 − F,  M2 Ẅ2 = −B2 Ẇ2 − K2 W2 + F.

    Returns the time derivative of the 8 mechanical states.
    """
    Fv = ca.vertcat(F[0], F[1])
    out = []
    acc = []
    for j, sign in ((1, -1.0), (2, 1.0)):
        Minv, K, Bd = fold_operators(P, j)
        W = x[2 * (j - 1) : 2 * j]
        dW = x[4 + 2 * (j - 1) : 4 + 2 * j]
        acc.append(Minv @ (-Bd @ dW - K @ W + sign * Fv))
        out.append(dW)
    return ca.vertcat(out[0], out[1], acc[0], acc[1])


def flow_source(v, P):
    """Explicit part of (2.12): (p_sub − ½ρ (A_o/A_m)² v_o²)/(C_iner A_o) (m/s²)."""
    return (P.p_sub - 0.5 * P.rho * (P.A_o / P.A_m) ** 2 * v**2) / (P.C_iner * P.A_o)


def flow_loss_rate(dW1, P):
    """Linear loss rate of (2.12): (C_g/ΔW1³ + C_VT)/(C_iner A_o) (1/s), ΔW1 floored as in aero_force."""
    d1 = ca.fmax(dW1, 1e-3 * P.eps)
    return (P.C_g / (d1 * d1 * d1) + P.C_VT) / (P.C_iner * P.A_o)


def flow_semi_implicit(v, dW1, h, P):
    """The reference scheme's flow step (spec §2): implicit in the loss, explicit in the mouth term."""
    return (v + h * flow_source(v, P)) / (1 + h * flow_loss_rate(dW1, P))
