"""Webster's horn equation with curvature (spec §5): the sound-speed factor Σ, the P1
element integrals of the semi-discrete system (3.17)–(3.18), and the Crank–Nicolson
elimination (3.19) with its discrete energy identity.

Results proved here (``check()``):

1. Σ⁻² = 1 + η²/4 is the disc average of Ξ⁻² = (1 − r κ cos θ)² over a cross-section of
   radius R (η = R κ).
2. The 2×2 element matrices of ``M_ij = (1/(2ρc²)) ∫ v_i v_j α ds`` (α = A/Σ²) and
   ``K_ij = ½ ∫ v_i' v_j' A ds`` are exact when A and α are linear on the element, and two
   assembled elements give the interior rows printed in spec §5.
3. Eliminating μⁿ from the trapezoidal rule applied to (3.17) gives exactly (3.19), for any
   step Δt (so shortened steps are just another Δt).
4. The discrete energy ``E = μᵀ M μ + ρ ξᵀ K ξ`` obeys, for one CN step,
   ``Eⁿ − Eⁿ⁻¹ = 2 Δt (μ̄ᵀ b̄ − μ̄ᵀ R μ̄)`` with μ̄ = (μⁿ + μⁿ⁻¹)/2, b̄ = (bⁿ + bⁿ⁻¹)/2, i.e.
   CN conserves E exactly when R = 0 and b = 0, and otherwise E changes by exactly the
   supplied minus the dissipated work. (E is the acoustic energy ∫ (A p²/(2ρc²Σ²) +
   ρ A ψ_s²/2) ds of the FE field, in J.)
5. TR-BDF2 (Bank et al. 1985) with γ = 2 − √2, the accurate scheme's tract step: a
   trapezoidal stage over γΔt (so (3.19) with γΔt) and a BDF2 stage over the whole step.
   The BDF2 stage's weight (1 − γ)/(2 − γ) equals γ/2, so eliminating μ from it gives the
   *same* left-hand matrix as the trapezoidal stage, γΔt/2 K + 2ρ/(γΔt) M + ρR: one LDLᵀ
   factorisation serves both stages. Its stability function is second order and vanishes
   at infinity (L-stable): the tract's unresolved high modes are damped instead of kept at
   modulus one as CN keeps them.

Run ``python -m derivations webster`` to check and regenerate
``casvoice/_generated/webster.py``.
"""

from __future__ import annotations

import sympy as sp

try:
    from ._emit import Generated
except ImportError:  # run as a script
    from _emit import Generated

r, R_, kappa, th = sp.symbols("r R kappa theta_", nonnegative=True)
eta = sp.symbols("eta", nonnegative=True)
u = sp.symbols("u", real=True)  # local coordinate on an element, u ∈ [0, 1]
alpha0, alpha1, A0, A1, ds = sp.symbols("alpha0 alpha1 A0 A1 ds", positive=True)
rho, c, theta, A_L, v_o = sp.symbols("rho c theta A_L v_o", positive=True)
dt = sp.symbols("dt", positive=True)
Kx, Mx, Rx = sp.symbols("K M R", real=True)  # matrix entries (diagonals) for the CN formulas
xi_new, xi_old, mu_old = sp.symbols("xi_new xi_old mu_old", real=True)


def disc_average():
    """(1/πR²) ∫_disc (1 − r κ cos θ)² r dr dθ, the disc average of Ξ⁻²."""
    integrand = (1 - r * kappa * sp.cos(th)) ** 2 * r
    total = sp.integrate(sp.integrate(integrand, (th, 0, 2 * sp.pi)), (r, 0, R_))
    return sp.simplify(total / (sp.pi * R_**2))


def sigma_inv2_expr():
    """Σ⁻² = 1 + η²/4 (dimensionless)."""
    return 1 + eta**2 / 4


def hats():
    """P1 hat functions on one element in the local coordinate u = (s − s_k)/Δs."""
    return (1 - u, u)


def mass_element():
    """Element mass matrix (1/(2ρc²)) ∫ v_i v_j α ds for α linear on the element (m³/Pa)."""
    v = hats()
    alpha = alpha0 * (1 - u) + alpha1 * u
    m = sp.Matrix(
        2, 2, lambda i, j: sp.integrate(v[i] * v[j] * alpha * ds, (u, 0, 1)) / (2 * rho * c**2)
    )
    return m.applyfunc(sp.factor)


def stiffness_element():
    """Element stiffness matrix ½ ∫ v_i' v_j' A ds, A linear (m)."""
    dv = (-1 / ds, 1 / ds)
    a = A0 * (1 - u) + A1 * u
    k = sp.Matrix(2, 2, lambda i, j: sp.integrate(dv[i] * dv[j] * a * ds, (u, 0, 1)) / 2)
    return k.applyfunc(sp.factor)


def mouth_resistance():
    """R_{N+1,N+1} = A(L)/(2θρc) (m⁴ s/kg), (3.18)."""
    return A_L / (2 * theta * rho * c)


def inlet_load():
    """b_1 = A(0) v_o / 2 (m³/s), (3.18)."""
    return A0 * v_o / 2


def cn_lhs():
    """Entry of the CN left-hand matrix Δt/2 K + 2ρ/Δt M + ρ R, (3.19)."""
    return dt / 2 * Kx + 2 * rho / dt * Mx + rho * Rx


def cn_rhs():
    """Entry of the CN right-hand matrix −Δt/2 K + 2ρ/Δt M + ρ R, (3.19)."""
    return -dt / 2 * Kx + 2 * rho / dt * Mx + rho * Rx


def cn_mu_update():
    """μⁿ = (2ρ/Δt)(ξⁿ − ξⁿ⁻¹) − μⁿ⁻¹, (3.19)."""
    return 2 * rho / dt * (xi_new - xi_old) - mu_old


#: TR-BDF2's stage fraction γ = 2 − √2 (exact), and the BDF2 stage's coefficients.
TRBDF2_GAMMA = 2 - sp.sqrt(2)
BDF2_WEIGHT = (1 - TRBDF2_GAMMA) / (2 - TRBDF2_GAMMA)
BDF2_C_STAGE = 1 / (TRBDF2_GAMMA * (2 - TRBDF2_GAMMA))
BDF2_C_OLD = (1 - TRBDF2_GAMMA) ** 2 / (TRBDF2_GAMMA * (2 - TRBDF2_GAMMA))
y_stage, y_old = sp.symbols("y_stage y_old", real=True)
xi_hat = sp.symbols("xi_hat", real=True)


def bdf2_extrapolation():
    """ŷ = y_γ/(γ(2−γ)) − (1−γ)²/(γ(2−γ)) yⁿ⁻¹, the known part of TR-BDF2's BDF2 stage
    yⁿ − (1−γ)/(2−γ) Δt f(yⁿ) = ŷ."""
    return BDF2_C_STAGE * y_stage - BDF2_C_OLD * y_old


def bdf2_mu_update():
    """μⁿ = (2ρ/(γΔt))(ξⁿ − ξ̂) from ξⁿ − (γΔt/2) μⁿ/ρ = ξ̂ (the BDF2 stage of ρ ξ̇ = μ)."""
    return 2 * rho / (TRBDF2_GAMMA * dt) * (xi_new - xi_hat)


def _check_trbdf2(n=2):
    """The TR-BDF2 facts used by the accurate scheme's tract step (see the module text)."""
    g = TRBDF2_GAMMA
    assert sp.simplify(BDF2_WEIGHT - g / 2) == 0, "BDF2 weight ≠ γ/2"
    assert sp.simplify(BDF2_C_STAGE - BDF2_C_OLD - 1) == 0, "BDF2 stage not consistent"
    # Stability function on y' = λy (z = λΔt): second order, L-stable.
    z = sp.symbols("z")
    y_g = (1 + g * z / 2) / (1 - g * z / 2)
    Rz = (BDF2_C_STAGE * y_g - BDF2_C_OLD) / (1 - BDF2_WEIGHT * z)
    err = sp.series(Rz - sp.exp(z), z, 0, 3).removeO()
    assert sp.simplify(err) == 0, "TR-BDF2 is not second order"
    assert sp.limit(Rz, z, sp.oo) == 0, "TR-BDF2 is not L-stable"
    # The BDF2 stage on (3.17), μ eliminated: lhs(γΔt) ξⁿ = M μ̂ + (2ρ/(γΔt) M + ρR) ξ̂
    # + (γΔt/2) bⁿ, then μⁿ from bdf2_mu_update; generic symmetric M, K, diagonal R.
    M, K, R = _generic_system(n)
    xh = sp.Matrix(sp.symbols(f"xh_0:{n}", real=True))
    ph = sp.Matrix(sp.symbols(f"ph_0:{n}", real=True))
    b1 = sp.Matrix(sp.symbols(f"b1_0:{n}", real=True))
    x1 = sp.Matrix(sp.symbols(f"x1_0:{n}", real=True))
    h1 = g * dt
    lhs = h1 / 2 * K + 2 * rho / h1 * M + rho * R
    rhs = M * ph + (2 * rho / h1 * M + rho * R) * xh + h1 / 2 * b1
    p1 = sp.Matrix([bdf2_mu_update().subs({xi_new: x1[i], xi_hat: xh[i]}) for i in range(n)])
    w = BDF2_WEIGHT
    res1 = x1 - w * dt * p1 / rho - xh
    res2 = M * p1 - w * dt * (-K * x1 - R * p1 + b1) - M * ph
    assert sp.simplify(res1) == sp.zeros(n, 1), "BDF2 stage: μ update"
    assert sp.simplify(res2 - (lhs * x1 - rhs)) == sp.zeros(n, 1), "BDF2 stage: elimination"


def _generic_sym(n, name):
    syms = sp.symbols(f"{name}0:{n * (n + 1) // 2}", real=True)
    it = iter(syms)
    S = sp.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            S[i, j] = S[j, i] = next(it)
    return S


def _generic_system(n):
    """Generic symmetric n×n M and K and a diagonal R, for the proofs of the time steps."""
    return _generic_sym(n, "m"), _generic_sym(n, "k"), sp.diag(*sp.symbols(f"r0:{n}", real=True))


def _check_cn(n=2):
    """Trapezoidal rule on (3.17) ⇔ (3.19), and the energy identity, for generic symmetric
    n×n M, K and diagonal R (a proof for every n follows the same lines; n = 2 suffices to
    exercise the non-commuting matrix algebra)."""
    M, K, R = _generic_system(n)
    x0 = sp.Matrix(sp.symbols(f"x0_0:{n}", real=True))
    p0 = sp.Matrix(sp.symbols(f"p0_0:{n}", real=True))
    b0 = sp.Matrix(sp.symbols(f"b0_0:{n}", real=True))
    b1 = sp.Matrix(sp.symbols(f"b1_0:{n}", real=True))
    x1 = sp.Matrix(sp.symbols(f"x1_0:{n}", real=True))
    bbar = (b0 + b1) / 2
    # (3.19): solve for ξⁿ, then μⁿ.
    lhs = dt / 2 * K + 2 * rho / dt * M + rho * R
    rhs = (-dt / 2 * K + 2 * rho / dt * M + rho * R) * x0 + 2 * M * p0 + dt * bbar
    p1 = 2 * rho / dt * (x1 - x0) - p0
    # Trapezoidal rule on ρ ξ̇ = μ and M μ̇ = −K ξ − R μ + b, with this (ξⁿ, μⁿ):
    res1 = rho * (x1 - x0) / dt - (p0 + p1) / 2
    res2 = M * (p1 - p0) / dt + K * (x1 + x0) / 2 + R * (p1 + p0) / 2 - bbar
    assert sp.expand(res1) == sp.zeros(n, 1), "CN: μ update is not the trapezoidal rule"
    # res2 must vanish exactly when (3.19)'s ξ equation holds: res2 = (lhs ξⁿ − rhs)/Δt.
    assert sp.expand(res2 - (lhs * x1 - rhs) / dt) == sp.zeros(n, 1), "CN: (3.19) elimination"
    # Energy identity along any pair satisfying the trapezoidal rule.
    sol = sp.solve(list(res2), list(x1), dict=True)[0]
    x1s = x1.subs(sol)
    p1s = p1.subs(sol)

    def energy(x, p):
        return (p.T * M * p)[0] + rho * (x.T * K * x)[0]

    pbar = (p0 + p1s) / 2
    work = 2 * dt * ((pbar.T * bbar)[0] - (pbar.T * R * pbar)[0])
    diff = sp.simplify(sp.together(energy(x1s, p1s) - energy(x0, p0) - work))
    assert diff == 0, "CN: discrete energy identity fails"


def check():
    """Symbolic proofs (raise AssertionError on failure)."""
    # 1. Σ⁻² is the disc average of (1 − rκ cos θ)², i.e. 1 + (Rκ)²/4.
    avg = disc_average()
    assert sp.simplify(avg - sigma_inv2_expr().subs(eta, R_ * kappa)) == 0, "Σ⁻² ≠ 1 + η²/4"
    # 2. Element matrices, and the interior rows of spec §5 from two adjacent elements.
    m = mass_element()
    k = stiffness_element()
    a_m, a_0, a_p = sp.symbols("a_m a_0 a_p", positive=True)
    mL = m.subs({alpha0: a_m, alpha1: a_0})
    mR = m.subs({alpha0: a_0, alpha1: a_p})
    pref = 1 / (2 * rho * c**2)
    assert sp.simplify(mL[1, 1] + mR[0, 0] - pref * ds * (a_m / 12 + a_0 / 2 + a_p / 12)) == 0
    assert sp.simplify(mL[1, 0] - pref * ds * (a_m + a_0) / 12) == 0
    kL = k.subs({A0: a_m, A1: a_0})
    kR = k.subs({A0: a_0, A1: a_p})
    assert sp.simplify(kL[1, 1] + kR[0, 0] - (a_m / 2 + a_0 + a_p / 2) / (2 * ds)) == 0
    assert sp.simplify(kL[1, 0] + (a_m + a_0) / (4 * ds)) == 0
    # Exactness: the element integrals are polynomial in u of degree ≤ 3 and integrated
    # symbolically; a 2-point Gauss rule (exact to degree 3) agrees.
    g = [sp.Rational(1, 2) - sp.sqrt(3) / 6, sp.Rational(1, 2) + sp.sqrt(3) / 6]
    v = hats()
    alpha = alpha0 * (1 - u) + alpha1 * u
    for i in range(2):
        for j in range(2):
            gauss = sum((v[i] * v[j] * alpha).subs(u, gi) for gi in g) / 2 * ds * pref
            assert sp.simplify(gauss - m[i, j]) == 0, "mass element not exact"
    # Symmetry and the constant null vector of K (Neumann–Neumann).
    assert m.is_symmetric() and k.is_symmetric()
    assert sp.simplify(k * sp.Matrix([1, 1])) == sp.zeros(2, 1)
    # 3./4. CN elimination and the energy identity.
    _check_cn(2)
    # 5. TR-BDF2: one matrix for both stages, second order, L-stable.
    _check_trbdf2(2)
    # The uniform-tube eigenvalue of P1 with consistent mass is second-order accurate:
    # ω_h²/ω² = (6/(kh)²)(1 − cos kh)/(2 + cos kh) = 1 + (kh)²/12 + O((kh)⁴).
    kh = sp.symbols("kh", positive=True)
    ratio = 6 / kh**2 * (1 - sp.cos(kh)) / (2 + sp.cos(kh))
    ser = sp.series(ratio, kh, 0, 4).removeO()
    assert sp.simplify(ser - (1 + kh**2 / 12)) == 0, "P1 dispersion not O(h²)"


def derive() -> list[Generated]:
    m = mass_element()
    k = stiffness_element()
    return [
        Generated(
            "sigma_inv2",
            (eta,),
            sigma_inv2_expr(),
            "Σ⁻² = 1 + η²/4 (dimensionless), the disc average of (1 − rκ cos θ)², spec §5.",
        ),
        Generated(
            "mass_element",
            (alpha0, alpha1, ds, rho, c),
            m,
            "P1 element mass matrix ((m00, m01), (m10, m11)) of M_ij = (1/(2ρc²)) ∫ v_i v_j A/Σ²"
            " ds, (3.18), exact for α = A/Σ² linear between the nodal values alpha0, alpha1"
            " (m²) on an element of length ds (m); units m³/Pa.",
        ),
        Generated(
            "stiffness_element",
            (A0, A1, ds),
            k,
            "P1 element stiffness matrix ((k00, k01), (k10, k11)) of K_ij = ½ ∫ v_i' v_j' A ds,"
            " (3.18), exact for A linear between the nodal areas A0, A1 (m²); units m.",
        ),
        Generated(
            "mouth_resistance",
            (A_L, theta, rho, c),
            mouth_resistance(),
            "R_{N+1,N+1} = A(L)/(2θρc) (m⁴ s/kg), (3.18).",
        ),
        Generated(
            "inlet_load",
            (A0, v_o),
            inlet_load(),
            "b_1 = A(0) v_o/2 (m³/s), (3.18).",
        ),
        Generated(
            "cn_lhs",
            (Kx, Mx, Rx, dt, rho),
            cn_lhs(),
            "CN left-hand matrix entry Δt/2 K + 2ρ/Δt M + ρR, (3.19) (elementwise on diagonals).",
        ),
        Generated(
            "cn_rhs",
            (Kx, Mx, Rx, dt, rho),
            cn_rhs(),
            "CN right-hand matrix entry −Δt/2 K + 2ρ/Δt M + ρR, (3.19) (elementwise).",
        ),
        Generated(
            "cn_mu_update",
            (xi_new, xi_old, mu_old, dt, rho),
            cn_mu_update(),
            "μⁿ = (2ρ/Δt)(ξⁿ − ξⁿ⁻¹) − μⁿ⁻¹ (Pa), (3.19).",
        ),
        Generated(
            "bdf2_extrapolation",
            (y_stage, y_old),
            bdf2_extrapolation(),
            "ŷ = (y_γ − (1−γ)² yⁿ⁻¹)/(γ(2−γ)), γ = 2 − √2: the known part of TR-BDF2's BDF2"
            " stage (elementwise; any quantity: ξ, μ or σ).",
        ),
        Generated(
            "bdf2_mu_update",
            (xi_new, xi_hat, dt, rho),
            bdf2_mu_update(),
            "μⁿ = (2ρ/(γΔt))(ξⁿ − ξ̂) (Pa), TR-BDF2's BDF2 stage of ρ ξ̇ = μ; Δt the whole step.",
        ),
    ]


CONSTANTS: dict = {"TRBDF2_GAMMA": float(TRBDF2_GAMMA)}
