"""Webster FEM (spec §5): P1 assembly of M, K, R, b (3.18) and Crank–Nicolson stepping (3.19).

All matrices are symmetric tridiagonal and are kept as their diagonals (``*_diag``, length
N+1) and off-diagonals (``*_off``, length N). Every formula comes from
:mod:`casvoice._generated.webster` (derived in ``derivations/webster.py``), and every function
here runs unchanged on NumPy arrays and on CasADi SX/MX vectors, so the same code builds the
NumPy oracle and the compiled simulation graph:

* :func:`assemble` — nodal geometry → :class:`TractArrays` (NumPy or CasADi);
* :func:`cn_step` — one CN step with any Δt (shortened steps included), an O(N) LDLᵀ
  ("Thomas") solve that factorises inside the graph;
* :func:`trbdf2_step` — one L-stable TR-BDF2 step (the accurate scheme's tract step): a CN
  stage over γΔt and a BDF2 stage with the same matrix;
* :func:`casadi_assembly`, :func:`casadi_cn_step` — the same as ``casadi.Function`` with the
  geometry (node positions and nodal values) as *inputs*, so one compiled function serves every
  tube length with N elements.

**Discrete energy.** With ρ ξ̇ = μ and M μ̇ = −K ξ − R μ + b (3.17), the quantity
``E = μᵀ M μ + ρ ξᵀ K ξ`` (J; the acoustic energy ∫ (A π²/(2ρc²Σ²) + ρ A ψ_s²/2) ds of the
FE field) obeys ``dE/dt = 2 μᵀ b − 2 μᵀ R μ``, and one CN step satisfies exactly
``Eⁿ − Eⁿ⁻¹ = 2Δt (μ̄ᵀ b̄ − μ̄ᵀ R μ̄)`` with bars the averages of the two time levels
(proved in ``derivations/webster.py``). See :func:`energy`, :func:`step_work`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
from scipy.linalg import lapack

from .._generated import webster as W
from ..constants import C_AIR, RHO_AIR

_CA = (ca.SX, ca.MX, ca.DM)


class TractArrays(NamedTuple):
    """The banded semi-discrete system (3.17)–(3.18); entries are NumPy arrays or CasADi.

    m_diag, m_off : M (m³/Pa), diagonal (N+1) and off-diagonal (N).
    k_diag, k_off : K (m).
    r_diag : diagonal of R (m⁴ s/kg), zero except the mouth node.
    a_inlet : A(0) (m²); the load is b_1 = A(0) v_o/2.
    rho : air density (kg/m³).
    ds_last : length of the last element (m), for the mouth velocity.
    """

    m_diag: object
    m_off: object
    k_diag: object
    k_off: object
    r_diag: object
    a_inlet: object
    rho: object
    ds_last: object


def _is_ca(*xs) -> bool:
    return any(isinstance(x, _CA) for x in xs)


def _cat(parts, casadi: bool):
    if casadi:
        return ca.vertcat(*parts)
    return np.concatenate([np.atleast_1d(np.asarray(p, dtype=float)) for p in parts])


def _n(x) -> int:
    return x.shape[0] if _is_ca(x) else len(x)


def assemble(s, area, sigma_inv2, theta, rho, c) -> TractArrays:
    """Assemble M, K, R, b of (3.18) from nodal values (NumPy arrays or CasADi column vectors).

    Parameters
    ----------
    s : node positions (m), length N+1, increasing (elements need not be equal).
    area : A at the nodes (m²). sigma_inv2 : Σ⁻² = 1 + η²/4 at the nodes (1 for a straight tube).
    theta : normalized mouth resistance (``inf`` gives R = 0, a lossless closed mouth).
    rho, c : air density (kg/m³) and speed of sound (m/s).

    A and α = A Σ⁻² (= A/Σ²) are linear between nodes and integrated exactly (spec §5).
    """
    cas = _is_ca(s, area, sigma_inv2, theta, rho, c)
    n = _n(s)
    alpha = area * sigma_inv2
    ds = s[1:n] - s[0 : n - 1]
    (m00, m01), (_, m11) = W.mass_element(alpha[0 : n - 1], alpha[1:n], ds, rho, c)
    (k00, k01), (_, k11) = W.stiffness_element(area[0 : n - 1], area[1:n], ds)
    m_diag = _cat([m00[0], m00[1:] + m11[:-1], m11[-1]], cas)
    k_diag = _cat([k00[0], k00[1:] + k11[:-1], k11[-1]], cas)
    if not cas and np.isinf(theta):
        r_last = 0.0
    else:
        r_last = W.mouth_resistance(area[n - 1], theta, rho, c)
    r_diag = _cat([np.zeros(n - 1), r_last], cas)
    return TractArrays(m_diag, m01, k_diag, k01, r_diag, area[0], rho, ds[n - 2])


def mouth_velocity(xi_before, xi_mouth, ds_last):
    """Particle velocity at the mouth (m/s): −∂ξ/∂s of the P1 field on the last element,
    (ξ_N − ξ_{N+1})/Δs_N. The one definition used by the tract engines and the coupled one."""
    return (xi_before - xi_mouth) / ds_last


def tri_matvec(d, e, x):
    """y = T x for the symmetric tridiagonal T with diagonal d and off-diagonal e."""
    cas = _is_ca(d, e, x)
    n = _n(x)
    y = d * x
    upper = e * x[1:n]
    lower = e * x[0 : n - 1]
    return y + _cat([upper, 0.0], cas) + _cat([0.0, lower], cas)


def ldl_factor(d, e):
    """LDLᵀ of a symmetric positive definite tridiagonal matrix: returns (D, l), O(N).

    NumPy input uses LAPACK ``dpttrf``; CasADi input builds the same recursion symbolically
    (``D_0 = d_0``, ``l_i = e_i/D_i``, ``D_{i+1} = d_{i+1} − l_i e_i``).
    """
    if not _is_ca(d, e):
        D, l, info = lapack.dpttrf(np.asarray(d, float), np.asarray(e, float))
        if info != 0:
            raise np.linalg.LinAlgError(f"tridiagonal matrix not positive definite (info={info})")
        return D, l
    n = _n(d)
    D = [d[0]]
    l = []
    for i in range(n - 1):
        l.append(e[i] / D[i])
        D.append(d[i + 1] - l[i] * e[i])
    return ca.vertcat(*D), ca.vertcat(*l)


def ldl_solve(D, l, b):
    """Solve (L D Lᵀ) x = b for the factors of :func:`ldl_factor` (NumPy: ``dpttrs``)."""
    if not _is_ca(D, l, b):
        x, info = lapack.dpttrs(D, l, np.asarray(b, float))
        return x
    n = _n(b)
    y = [b[0]]
    for i in range(1, n):
        y.append(b[i] - l[i - 1] * y[i - 1])
    x = [None] * n
    x[n - 1] = y[n - 1] / D[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = y[i] / D[i] - l[i] * x[i + 1]
    return ca.vertcat(*x)


def cn_matrices(dt, arrays: TractArrays):
    """Diagonals of the CN matrices of (3.19): (lhs_d, lhs_o, rhs_d, rhs_o)."""
    a = arrays
    lhs_d = W.cn_lhs(a.k_diag, a.m_diag, a.r_diag, dt, a.rho)
    lhs_o = W.cn_lhs(a.k_off, a.m_off, 0.0, dt, a.rho)
    rhs_d = W.cn_rhs(a.k_diag, a.m_diag, a.r_diag, dt, a.rho)
    rhs_o = W.cn_rhs(a.k_off, a.m_off, 0.0, dt, a.rho)
    return lhs_d, lhs_o, rhs_d, rhs_o


def cn_step(xi, mu, vo_prev, vo_new, dt, arrays: TractArrays, factor=None):
    """One Crank–Nicolson step (3.19) of length ``dt`` (s); NumPy or CasADi SX/MX.

    ``xi`` (m²/s, velocity potential) and ``mu`` (Pa, pressure) are the nodal values at the
    old time; ``vo_prev``, ``vo_new`` the glottal velocity v_o (m/s) at the old and new time
    (trapezoidal load, as the reference code). ``factor`` optionally passes precomputed
    :func:`ldl_factor` of the left-hand matrix for this ``dt`` (NumPy speed-up); otherwise the
    factorisation is done here, O(N), so ``dt`` may change from step to step.
    Returns ``(xi_new, mu_new)``.
    """
    cas = _is_ca(xi, mu, vo_prev, vo_new, dt, *arrays)
    lhs_d, lhs_o, rhs_d, rhs_o = cn_matrices(dt, arrays)
    n = _n(xi)
    load = dt * W.inlet_load(arrays.a_inlet, (vo_prev + vo_new) / 2)
    rhs = tri_matvec(rhs_d, rhs_o, xi) + 2 * tri_matvec(arrays.m_diag, arrays.m_off, mu)
    rhs = _cat([rhs[0] + load, rhs[1:n]], cas)
    D, l = ldl_factor(lhs_d, lhs_o) if factor is None else factor
    xi_new = ldl_solve(D, l, rhs)
    mu_new = W.cn_mu_update(xi_new, xi, mu, dt, arrays.rho)
    return xi_new, mu_new


def trbdf2_step(xi, mu, vo_prev, vo_new, dt, arrays: TractArrays, factor=None):
    """One TR-BDF2 step (γ = 2 − √2) of (3.17) of length ``dt`` (s); NumPy or CasADi SX/MX.

    A trapezoidal stage over γΔt, which is :func:`cn_step` with γΔt and v_o interpolated
    linearly to t + γΔt, then a BDF2 stage over the whole step whose elimination of μ has the
    same left-hand matrix (``derivations/webster.py`` §5): lhs(γΔt) ξⁿ = M(μ̂ + cξ̂) + ρRξ̂ +
    (γΔt/2) bⁿ, c = 2ρ/(γΔt), with ŷ = :func:`~casvoice._generated.webster.bdf2_extrapolation`.
    Second order like CN, but L-stable: modes the grid cannot resolve (ωΔt ≫ 1) are damped,
    not kept at modulus one. Not energy-conserving: a mode loses 1 − |R(iωΔt)|² ∝ (ωΔt)⁴
    of its energy per step; at Δt = 2e-5 s that is 6e-6 per period at 400 Hz, 3e-4 at
    1.5 kHz and 6e-3 at 4 kHz (an added bandwidth of 0.0004, 0.07 and 3.6 Hz, far below the
    radiation's). ``factor`` optionally
    passes :func:`ldl_factor` of ``cn_matrices(γΔt)``'s left-hand matrix.
    Returns ``(xi_new, mu_new)``.
    """
    cas = _is_ca(xi, mu, vo_prev, vo_new, dt, *arrays)
    g = W.TRBDF2_GAMMA
    if factor is None:
        lhs_d, lhs_o, _, _ = cn_matrices(g * dt, arrays)
        factor = ldl_factor(lhs_d, lhs_o)
    xi_g, mu_g = cn_step(xi, mu, vo_prev, vo_prev + g * (vo_new - vo_prev), g * dt, arrays,
                         factor)
    xi_h, mu_h = W.bdf2_extrapolation(xi_g, xi), W.bdf2_extrapolation(mu_g, mu)
    n = _n(xi)
    c = 2 * arrays.rho / (g * dt)
    rhs = tri_matvec(arrays.m_diag, arrays.m_off, mu_h + c * xi_h) + arrays.rho * (
        arrays.r_diag * xi_h)
    rhs = _cat([rhs[0] + g * dt / 2 * W.inlet_load(arrays.a_inlet, vo_new), rhs[1:n]], cas)
    xi_new = ldl_solve(*factor, rhs)
    return xi_new, W.bdf2_mu_update(xi_new, xi_h, dt, arrays.rho)


def energy(xi, mu, arrays: TractArrays):
    """Discrete acoustic energy E = μᵀMμ + ρ ξᵀKξ (J), conserved by CN when R = 0, b = 0."""
    return _dot(mu, tri_matvec(arrays.m_diag, arrays.m_off, mu)) + arrays.rho * _dot(
        xi, tri_matvec(arrays.k_diag, arrays.k_off, xi)
    )


def step_work(mu_old, mu_new, vo_prev, vo_new, dt, arrays: TractArrays):
    """(supplied, dissipated) work (J) of one CN step: Eⁿ − Eⁿ⁻¹ = supplied − dissipated.

    supplied = 2Δt μ̄_1 b̄_1 (inlet), dissipated = 2Δt μ̄ᵀRμ̄ (mouth resistance).
    """
    mbar = (mu_old + mu_new) / 2
    bbar = W.inlet_load(arrays.a_inlet, (vo_prev + vo_new) / 2)
    return 2 * dt * mbar[0] * bbar, 2 * dt * _dot(mbar, arrays.r_diag * mbar)


def _dot(a, b):
    return ca.dot(a, b) if _is_ca(a, b) else float(np.dot(a, b))


def outputs(xi, mu, arrays: TractArrays) -> dict:
    """Supraglottal pressure p_c = μ_1 (Pa), mouth pressure μ_{N+1} (Pa), mouth velocity
    −(ξ_{N+1} − ξ_N)/Δs (m/s), spec §5. (Mouth volume flow: A(L) times the velocity.)"""
    return {
        "p_c": mu[0],
        "p_mouth": mu[-1],
        "v_mouth": mouth_velocity(xi[-2], xi[-1], arrays.ds_last),
    }


@dataclass(frozen=True)
class TractSystem:
    """The assembled tract of a geometry (NumPy): nodal data and the banded matrices.

    Attributes: ``s`` node positions (m), ``area`` (m²), ``sigma_inv2`` (1), ``arrays``
    (:class:`TractArrays`), ``theta``, ``rho`` (kg/m³), ``c`` (m/s).
    """

    s: np.ndarray
    area: np.ndarray
    sigma_inv2: np.ndarray
    arrays: TractArrays
    theta: float
    rho: float
    c: float

    @property
    def n_elements(self) -> int:
        return len(self.s) - 1

    def sparse(self):
        """(M, K, R) as scipy.sparse CSR matrices."""
        import scipy.sparse as sps  # on demand: ~0.2 s of import the engines never need

        a = self.arrays

        def tri(d, e):
            return sps.diags([e, d, e], [-1, 0, 1], format="csr")

        return tri(a.m_diag, a.m_off), tri(a.k_diag, a.k_off), sps.diags(a.r_diag, format="csr")

    def dense(self):
        """(M, K, R) as dense arrays."""
        a = self.arrays

        def tri(d, e):
            return np.diag(d) + np.diag(e, 1) + np.diag(e, -1)

        return tri(a.m_diag, a.m_off), tri(a.k_diag, a.k_off), np.diag(a.r_diag)

    def banded(self, which: str = "M") -> np.ndarray:
        """Upper banded storage (2, N+1) of M or K, as for ``scipy.linalg.eig_banded``."""
        d, e = {
            "M": (self.arrays.m_diag, self.arrays.m_off),
            "K": (self.arrays.k_diag, self.arrays.k_off),
        }[which]
        return np.vstack([np.concatenate([[0.0], e]), d])


def tract_system(
    geometry,
    n_elements: int = 100,
    theta: float = 0.06,
    rho: float = RHO_AIR,
    c: float = C_AIR,
    curved: bool = True,
) -> TractSystem:
    """Assemble the Webster FEM of a :class:`~casvoice.tract.TractGeometry` on N equal elements.

    The geometry is interpolated linearly onto the nodes (A, r_h, Σ⁻², spec §5 step 5);
    ``curved=False`` sets Σ ≡ 1. ``theta`` is the normalized mouth resistance (inf: R = 0).
    """
    s, area, sig = geometry.nodal(n_elements)[:3]
    if not curved:
        sig = np.ones_like(sig)
    arrays = assemble(s, area, sig, float(theta), float(rho), float(c))
    return TractSystem(s, area, sig, arrays, float(theta), float(rho), float(c))


def casadi_assembly(n_elements: int, kind=ca.SX) -> ca.Function:
    """``webster_assembly(s, A, sigma_inv2, theta, rho, c) -> (m_diag, m_off, k_diag, k_off,
    r_diag)`` with the N+1 node positions and nodal values as inputs (reusable across lengths)."""
    n = n_elements + 1
    s, A, sig = kind.sym("s", n), kind.sym("A", n), kind.sym("sigma_inv2", n)
    theta, rho, c = kind.sym("theta"), kind.sym("rho"), kind.sym("c")
    a = assemble(s, A, sig, theta, rho, c)
    return ca.Function(
        "webster_assembly",
        [s, A, sig, theta, rho, c],
        [a.m_diag, a.m_off, a.k_diag, a.k_off, a.r_diag],
        ["s", "A", "sigma_inv2", "theta", "rho", "c"],
        ["m_diag", "m_off", "k_diag", "k_off", "r_diag"],
    )


def casadi_cn_step(n_elements: int, kind=ca.SX) -> ca.Function:
    """``webster_cn_step(xi, mu, vo_prev, vo_new, dt, m_diag, m_off, k_diag, k_off, r_diag,
    a_inlet, rho, ds_last) -> (xi_new, mu_new)``: :func:`cn_step` as a CasADi Function, the
    system arrays as inputs (factorised inside the graph, O(N), any Δt)."""
    n = n_elements + 1
    xi, mu = kind.sym("xi", n), kind.sym("mu", n)
    vo_prev, vo_new, dt = kind.sym("vo_prev"), kind.sym("vo_new"), kind.sym("dt")
    arr = TractArrays(
        kind.sym("m_diag", n),
        kind.sym("m_off", n - 1),
        kind.sym("k_diag", n),
        kind.sym("k_off", n - 1),
        kind.sym("r_diag", n),
        kind.sym("a_inlet"),
        kind.sym("rho"),
        kind.sym("ds_last"),
    )
    xn, mn = cn_step(xi, mu, vo_prev, vo_new, dt, arr)
    names = ["xi", "mu", "vo_prev", "vo_new", "dt", *TractArrays._fields]
    return ca.Function(
        "webster_cn_step",
        [xi, mu, vo_prev, vo_new, dt, *arr],
        [xn, mn],
        names,
        ["xi_new", "mu_new"],
    )


class CNStepper:
    """Fast NumPy Crank–Nicolson stepper for a fixed Δt (factorisation and matrices cached).

    Same arithmetic as :func:`cn_step` (tested against it), without the generic dispatch:
    ``xi, mu = stepper(xi, mu, vo_prev, vo_new)``.
    """

    def __init__(self, arrays: TractArrays, dt: float):
        self.arrays, self.dt = arrays, float(dt)
        lhs_d, lhs_o, self.rhs_d, self.rhs_o = cn_matrices(self.dt, arrays)
        self.D, self.l = ldl_factor(lhs_d, lhs_o)
        self.m2_d, self.m2_o = 2 * arrays.m_diag, 2 * arrays.m_off
        self.c_mu = 2 * arrays.rho / self.dt
        self.c_load = self.dt * W.inlet_load(arrays.a_inlet, 0.5)

    def __call__(self, xi, mu, vo_prev=0.0, vo_new=0.0):
        r = self.rhs_d * xi + self.m2_d * mu
        r[:-1] += self.rhs_o * xi[1:] + self.m2_o * mu[1:]
        r[1:] += self.rhs_o * xi[:-1] + self.m2_o * mu[:-1]
        r[0] += self.c_load * (vo_prev + vo_new)
        xi_new, _ = lapack.dpttrs(self.D, self.l, r)
        return xi_new, self.c_mu * (xi_new - xi) - mu


@dataclass
class TractResponse:
    """The tract driven by a glottal velocity: signals at every time level (SI units).

    t : time (s), ``t[0] = 0``; p_c : pressure μ_1 at the glottis end (Pa); p_mouth : μ_{N+1}
    (Pa); v_mouth : mouth particle velocity (m/s); energy : the discrete energy (J) every
    ``energy_every`` levels, NaN elsewhere; xi, mu : the final state at the nodes.
    """

    t: np.ndarray
    p_c: np.ndarray
    p_mouth: np.ndarray
    v_mouth: np.ndarray
    energy: np.ndarray
    xi: np.ndarray
    mu: np.ndarray


def simulate(system: TractSystem, vo, dt: float, xi0=None, mu0=None,
             energy_every: int = 1) -> TractResponse:
    """Drive the tract with a glottal velocity sequence ``vo`` (m/s, one value per time level,
    ``vo[0]`` at t = 0) with fixed step ``dt`` (s); NumPy reference loop.
    """
    a = system.arrays
    n = system.n_elements + 1
    xi = np.zeros(n) if xi0 is None else np.array(xi0, float)
    mu = np.zeros(n) if mu0 is None else np.array(mu0, float)
    vo = np.asarray(vo, float)
    step = CNStepper(a, dt)
    steps = len(vo)
    p_c, p_m, v_m = np.empty(steps), np.empty(steps), np.empty(steps)
    en = np.full(steps, np.nan)
    for k in range(steps):
        if k:
            xi, mu = step(xi, mu, vo[k - 1], vo[k])
        p_c[k], p_m[k], v_m[k] = mu[0], mu[-1], mouth_velocity(xi[-2], xi[-1], a.ds_last)
        if k % energy_every == 0:
            en[k] = energy(xi, mu, a)
    return TractResponse(dt * np.arange(steps), p_c, p_m, v_m, en, xi, mu)
