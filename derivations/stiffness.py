"""Natural frequencies of one fold and the inverse stiffness problem (2.23), in closed form.

Without damping, the transfer function of a fold is ``G(s) = (s² M + K)⁻¹`` and its natural
angular frequencies are the imaginary parts of the roots of ``r(s) = det(s² M + K)``. At
``s = iω``, ``r(iω) = det(K − λ M)`` with ``λ = ω²``: a quadratic in ``λ``.

**Inverse problem (2.23).** Given ``f1 < f2`` and the spring offset ``l``, find ``(k1, k2)``
with ``r(2πi f1) = r(2πi f2) = 0``. Then ``λ1 = (2π f1)²``, ``λ2 = (2π f2)²`` are the
eigenvalues of ``M⁻¹K``, so with ``S = λ1 + λ2``, ``P = λ1 λ2``

    tr(M⁻¹K)  = A k1 + B k2 = S            (linear; A, B > 0 depend on masses and l/L)
    det(M⁻¹K) = E k1 k2     = P            (bilinear; det K = (2l/L)² k1 k2, E = (2l/L)²/det M)

Eliminating ``k2`` gives ``A k1² − S k1 + B P/E = 0`` with discriminant
``D = S² − 4 A B P / E``, and the two branches

    thesis:  k1 = (S − √D)/(2A),   k2 = (S + √D)/(2B)      (smaller k1; the published 124 / 69)
    other:   k1 = (S + √D)/(2A),   k2 = (S − √D)/(2B)

(emitted in the cancellation-free form ``(S − √D)/(2A) = 2BP/(E (S + √D))``).

Both are positive whenever real (``k1 k2 = P/E > 0``, ``A k1 + B k2 = S > 0``).

**Existence.** With ``ρ = f2/f1``, ``R = ρ + 1/ρ``, ``q = l/L``: ``D = P (R² − G(q))`` with

    G(q) = ((α + β q²)² − 4 d² q²) / (det M q²),
    α = (s̄ − c)/2, β = 2 (s̄ + c), s̄ = (M11 + M22)/2, d = (M22 − M11)/2, c = M12,

so a real solution exists iff ``margin = 1 − G(q)/R² ≥ 0``: independent of the frequency scale.
``G(q) ≤ R²`` is the quadratic inequality ``β q² − γ q + α ≤ 0``, ``γ = √(4d² + R² det M)``:

    admissible l/L:  q ∈ [q_lo, q_hi] = [(γ − √(γ² − 4αβ))/(2β), (γ + √(γ² − 4αβ))/(2β)]
                     (intersected with the physical (0, 1/2));
    admissible f2/f1 for given l/L:  ρ ≥ ρ_min(q) = (√G + √(G − 4))/2.

``min_q G = 4`` at ``q* = √(α/β) < 1/2``: at ``l = q* L`` every ratio ``f2/f1 > 1`` is
attainable, so the admissible ``l/L`` interval is never empty, but it shrinks to ``q*`` as
``f2/f1 → 1``.

Run ``python -m derivations stiffness`` to check these results and regenerate
``casvoice/_generated/stiffness.py``.
"""

from __future__ import annotations

import functools

import sympy as sp

try:
    from ._emit import Generated
    from .mechanics import L, k1, k2, l, lagrangian_matrices, m1, m2, m3
except ImportError:  # run as a script
    from _emit import Generated
    from mechanics import L, k1, k2, l, lagrangian_matrices, m1, m2, m3

s = sp.symbols("s")  # Laplace variable (1/s)
f, f1, f2 = sp.symbols("f f1 f2", positive=True)  # frequencies (Hz)
q, ratio = sp.symbols("q ratio", positive=True)  # l/L, f2/f1 (dimensionless)
lam = sp.symbols("lam", positive=True)  # λ = ω² (1/s²)
delta = sp.symbols("delta", positive=True)  # stands for √D in the proofs

CONSTANTS: dict = {}


def _require(ok, what: str) -> None:
    """Raise (not ``assert``: survives ``python -O``) when a symbolic proof fails."""
    if not ok:
        raise AssertionError(f"derivations/stiffness.py: {what}")


@functools.lru_cache(maxsize=1)
def _MK():
    M, K, _, _ = lagrangian_matrices()
    return M, K


def characteristic_polynomial():
    """r(s) = det(s² M + K), a quadratic in s² (units N²/m²)."""
    M, K = _MK()
    return sp.expand((s**2 * M + K).det())


def r_at_frequency():
    """r(2πi f) = det(K − (2πf)² M), real (N²/m²)."""
    M, K = _MK()
    return sp.expand((K - (2 * sp.pi * f) ** 2 * M).det())


def invariants():
    """(A, B, E): tr(M⁻¹K) = A k1 + B k2, det(M⁻¹K) = E k1 k2."""
    M, K = _MK()
    MiK = M.inv() * K
    tr = sp.simplify(MiK.trace())
    A = sp.factor(tr.subs({k1: 1, k2: 0}))
    B = sp.factor(tr.subs({k1: 0, k2: 1}))
    E = sp.simplify(MiK.det() / (k1 * k2))
    return A, B, E, tr


def inverse_solution():
    """S, P, D and the two branches ((k1, k2)_thesis, (k1, k2)_other) as functions of f1, f2."""
    A, B, E, _ = invariants()
    lam1, lam2 = (2 * sp.pi * f1) ** 2, (2 * sp.pi * f2) ** 2
    S, P = lam1 + lam2, lam1 * lam2
    D = sp.factor(sp.simplify(S**2 - 4 * A * B * P / E))
    return A, B, E, S, P, D


def branches(root):
    """Both branches with ``root`` standing for √D (a symbol in the proofs, sqrt(D) emitted)."""
    A, B, E, S, P, D = inverse_solution()
    # (S − √D)/(2A) = 2BP/(E(S + √D)) since (S − √D)(S + √D) = 4ABP/E: no cancellation.
    thesis = (2 * B * P / (E * (S + root)), (S + root) / (2 * B))
    other = ((S + root) / (2 * A), 2 * A * P / (E * (S + root)))
    return thesis, other


def mass_coefficients():
    """α, β, d², det M of the existence condition (see module docstring)."""
    M, _ = _MK()
    sbar = (M[0, 0] + M[1, 1]) / 2
    dd = (M[1, 1] - M[0, 0]) / 2
    c = M[0, 1]
    alpha = (sbar - c) / 2
    beta = 2 * (sbar + c)
    return sp.simplify(alpha), sp.simplify(beta), sp.expand(dd**2), sp.expand(M.det())


def existence():
    """G(q), margin(ρ, q), (q_lo, q_hi)(ρ), ρ_min(q), q*."""
    alpha, beta, d2, detM = mass_coefficients()
    R = ratio + 1 / ratio
    G = ((alpha + beta * q**2) ** 2 - 4 * d2 * q**2) / (detM * q**2)
    margin = 1 - G / R**2
    gamma = sp.sqrt(4 * d2 + R**2 * detM)
    root = sp.sqrt(gamma**2 - 4 * alpha * beta)
    q_lo = (gamma - root) / (2 * beta)
    q_hi = (gamma + root) / (2 * beta)
    rho_min = (sp.sqrt(G) + sp.sqrt(G - 4)) / 2
    q_star = sp.sqrt(alpha / beta)
    return G, margin, (q_lo, q_hi), rho_min, q_star


def _reduce(expr, root, D):
    """Numerator of ``expr`` reduced modulo root² = D (so √D identities become polynomial)."""
    num, _ = sp.fraction(sp.together(expr))
    rem = sp.rem(sp.Poly(sp.expand(num), root), sp.Poly(root**2 - D, root))
    return sp.simplify(rem.as_expr())


def check():
    """Symbolic proofs of every claim in the module docstring."""
    M, K = _MK()
    r = characteristic_polynomial()
    rf = r_at_frequency()
    # r(2πi f) is r(s) at s = 2πi f (s enters only as s²).
    _require(sp.expand(r.subs(s, 2 * sp.pi * sp.I * f) - rf) == 0, "r(2πi f) ≠ det(K − ω²M)")
    # det K = (2l/L)² k1 k2 (the bilinear invariant), tr linear in (k1, k2).
    _require(sp.simplify(K.det() - (2 * l / L) ** 2 * k1 * k2) == 0, "det K ≠ (2l/L)² k1 k2")
    A, B, E, tr = invariants()
    _require(sp.simplify(tr - A * k1 - B * k2) == 0, "tr(M⁻¹K) not linear in k1, k2")
    _require(sp.simplify(E - (2 * l / L) ** 2 / M.det()) == 0, "E ≠ (2l/L)²/det M")

    # (2.23): both closed-form branches satisfy r(2πi f1) = r(2πi f2) = 0, for √D a root of D.
    _, _, _, S, P, D = inverse_solution()
    for name, (kk1, kk2) in zip(("thesis", "other"), branches(delta), strict=True):
        for ft in (f1, f2):
            res = rf.subs(f, ft).subs({k1: kk1, k2: kk2}, simultaneous=True)
            _require(_reduce(res, delta, D) == 0, f"{name} branch: r(2πi {ft}) ≠ 0")
        # and their product is the bilinear invariant
        _require(_reduce(kk1 * kk2 - P / E, delta, D) == 0, f"{name} branch: k1 k2 ≠ P/E")

    # Existence: D = P (R² − G(q)) with q = l/L, i.e. sign D = sign margin.
    G, margin, (q_lo, q_hi), rho_min, q_star = existence()
    R = ratio + 1 / ratio
    D_q = D.subs(f2, ratio * f1).subs(l, q * L)
    P_q = P.subs(f2, ratio * f1)
    _require(sp.simplify(D_q - P_q * R**2 * margin) == 0, "D ≠ P R² margin")
    # The interval ends are the zeros of the margin; q* is the minimiser with G(q*) = 4.
    pts = [
        {m1: sp.Rational(17, 10), m2: sp.Rational(3, 5), m3: sp.Rational(5, 2),
         ratio: sp.Rational(21, 20)},
        {m1: sp.Rational(1, 2), m2: sp.Rational(2), m3: sp.Rational(1, 3),
         ratio: sp.Rational(3, 2)},
    ]
    for p in pts:
        for qe in (q_lo, q_hi):
            val = margin.subs(q, qe).subs(p)
            _require(abs(sp.N(val, 40)) < 1e-30, "margin ≠ 0 at an end of the l/L interval")
        _require(abs(sp.N(G.subs(q, q_star).subs(p), 40) - 4) < 1e-30, "G(q*) ≠ 4")
        _require(sp.N(q_star.subs(p)) < sp.Rational(1, 2), "q* ≥ 1/2")
        qq = sp.Rational(3, 10)
        val = margin.subs(ratio, rho_min.subs(q, qq)).subs(q, qq).subs(p)
        _require(abs(sp.N(val, 40)) < 1e-30, "margin ≠ 0 at ρ_min(q)")
    _require(sp.simplify(sp.diff(G, q).subs(q, q_star)) == 0, "q* is not stationary for G")
    # G − 4 = (α/q − β q)²/det M + 4(αβ − d² − det M)/det M, and αβ − d² = det M: so G ≥ 4.
    alpha, beta, d2, detM = mass_coefficients()
    _require(sp.expand(alpha * beta - d2 - detM) == 0, "αβ − d² ≠ det M")
    _require(sp.simplify(G - 4 - (alpha / q - beta * q) ** 2 / detM) == 0, "G − 4 not a square")


def report() -> str:
    """The spec §1 example in numbers (published masses, l = 0.35 L, f = 100 / 105 Hz)."""
    _, _, _, _, _, D = inverse_solution()
    G, margin, (q_lo, q_hi), rho_min, q_star = existence()
    vals = {m1: 1.686e-4, m2: 0.595e-4, m3: 2.531e-4, L: 6.8e-3, l: 0.35 * 6.8e-3, f1: 100, f2: 105}
    rD = sp.sqrt(D.subs(vals))
    (a1, a2), (b1, b2) = (tuple(float(e.subs(vals)) for e in br) for br in branches(rD))
    mv = {m1: vals[m1], m2: vals[m2], m3: vals[m3], ratio: 1.05, q: 0.35}
    lo, hi, qs, rmin = (float(e.subs(mv)) for e in (q_lo, q_hi, q_star, rho_min))
    return (
        f"100/105 Hz, l = 0.35 L: thesis k = ({a1:.3f}, {a2:.3f}) N/m, "
        f"other k = ({b1:.3f}, {b2:.3f}) N/m\n"
        f"admissible l/L for f2/f1 = 1.05: [{lo:.4f}, {hi:.4f}]; q* = {qs:.4f}; "
        f"min f2/f1 at l = 0.35 L: {rmin:.5f}"
    )


def derive() -> list[Generated]:
    A, B, E, S, P, D = inverse_solution()
    thesis, other = branches(sp.sqrt(D))
    G, margin, (q_lo, q_hi), rho_min, q_star = existence()
    fa = (f1, f2, m1, m2, m3, L, l)
    ma = (m1, m2, m3)
    return [
        Generated(
            "characteristic_polynomial",
            (s, k1, k2, m1, m2, m3, L, l),
            characteristic_polynomial(),
            "r(s) = det(s² M + K) (N²/m²) of one fold; roots s = ±iω at the natural frequencies.",
        ),
        Generated(
            "r_at_frequency",
            (f, k1, k2, m1, m2, m3, L, l),
            r_at_frequency(),
            "r(2πi f) = det(K − (2πf)² M) (N²/m²), real; zero at a natural frequency f (Hz),"
            " (2.23).",
        ),
        Generated(
            "trace_coefficients",
            ma + (L, l),
            (A, B, E),
            "(A, B, E) with tr(M⁻¹K) = A k1 + B k2 (1/kg each) and det(M⁻¹K) = E k1 k2 (1/kg²).",
        ),
        Generated(
            "stiffness_discriminant",
            fa,
            D,
            "Discriminant D (1/s⁴) of the inverse problem (2.23); real (k1, k2) exist iff D ≥ 0.",
        ),
        Generated(
            "stiffness_branches",
            fa,
            (thesis, other),
            "Closed-form solutions of (2.23): ((k1, k2)_thesis, (k1, k2)_other) in N/m for targets"
            " f1, f2 (Hz); thesis = smaller k1. NaN (NumPy) when D < 0.",
        ),
        Generated(
            "existence_margin",
            (ratio, q) + ma,
            margin,
            "1 − G(l/L)/(ρ + 1/ρ)² (dimensionless), ρ = f2/f1; ≥ 0 iff (2.23) has real solutions.",
        ),
        Generated(
            "admissible_l_ratio",
            (ratio,) + ma,
            (q_lo, q_hi),
            "Interval (q_lo, q_hi) of l/L with real solutions of (2.23) for f2/f1 = ratio;"
            " intersect with (0, 1/2).",
        ),
        Generated(
            "min_frequency_ratio",
            (q,) + ma,
            rho_min,
            "Smallest f2/f1 with real solutions of (2.23) at l/L = q (dimensionless).",
        ),
        Generated(
            "optimal_l_ratio",
            ma,
            q_star,
            "l/L = q* at which every f2/f1 > 1 is attainable (min of G, G(q*) = 4).",
        ),
    ]
