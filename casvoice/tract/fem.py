"""Webster FEM (spec §5): P1 assembly of M, K, R, b (3.18); the steps (3.19) are in :mod:`.steps`.

All matrices are symmetric tridiagonal and are kept as their diagonals (``*_diag``, length
N+1) and off-diagonals (``*_off``, length N). Every formula comes from
:mod:`casvoice._generated.webster` (derived in ``derivations/webster.py``), and every function
here runs unchanged on NumPy arrays and on CasADi SX/MX vectors, so the same code builds the
NumPy oracle and the compiled simulation graph:

* :func:`assemble` — nodal geometry → :class:`TractArrays` (NumPy or CasADi);
* the time steps — Crank–Nicolson (3.19) and the L-stable TR-BDF2 (the accurate scheme's
  tract step), each written once as an object of :mod:`.steps` (``steps.CN.step``,
  ``steps.TR_BDF2.step``: any Δt, shortened steps included, an O(N) LDLᵀ ("Thomas") solve
  that factorises inside the graph); :func:`simulate` drives the tract with CN;
* :func:`casadi_assembly` — the assembly as a ``casadi.Function`` with the geometry (node
  positions and nodal values) as *inputs*, so one compiled function serves every tube length
  with N elements.

**Discrete energy.** With ρ ξ̇ = μ and M μ̇ = −K ξ − R μ + b (3.17), the quantity
``E = μᵀ M μ + ρ ξᵀ K ξ`` (J; the acoustic energy ∫ (A π²/(2ρc²Σ²) + ρ A ψ_s²/2) ds of the
FE field) obeys ``dE/dt = 2 μᵀ b − 2 μᵀ R μ``, and one CN step satisfies exactly
``Eⁿ − Eⁿ⁻¹ = 2Δt (μ̄ᵀ b̄ − μ̄ᵀ R μ̄)`` with bars the averages of the two time levels
(proved in ``derivations/webster.py``). See :func:`energy`, :func:`step_work`.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from .._backend import pick
from .._generated import webster as W
from ..constants import C_AIR, RHO_AIR
from .steps import (
    CN,
    TR_BDF2,
    Stepper,
    cn_matrices,  # noqa: F401  (its home before the steps had a module)
    tri_matvec,
)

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


def ldl_factor(d, e):
    """LDLᵀ of a symmetric positive definite tridiagonal matrix: returns (D, l), O(N).

    NumPy input uses LAPACK ``dpttrf``; CasADi input builds the same recursion symbolically
    (``D_0 = d_0``, ``l_i = e_i/D_i``, ``D_{i+1} = d_{i+1} − l_i e_i``).
    """
    return pick(d, e).ldl_factor(d, e)


def ldl_solve(D, l, b):
    """Solve (L D Lᵀ) x = b for the factors of :func:`ldl_factor` (NumPy: ``dpttrs``)."""
    return pick(D, l, b).ldl_solve(D, l, b)


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"casvoice.tract.fem.{old} is deprecated and will be removed in the next "
                  f"release; use {new}", DeprecationWarning, stacklevel=3)


def cn_step(xi, mu, vo_prev, vo_new, dt, arrays: TractArrays, factor=None):
    """Deprecated: :meth:`casvoice.tract.steps.CN.step <.steps.TractMethod.step>` (the same
    arguments, ``dt`` called ``h``); one Crank–Nicolson step (3.19), returns (ξ', μ')."""
    _deprecated("cn_step", "casvoice.tract.CN.step (same arguments)")
    return CN.step(xi, mu, vo_prev, vo_new, dt, arrays, factor)


def trbdf2_step(xi, mu, vo_prev, vo_new, dt, arrays: TractArrays, factor=None):
    """Deprecated: :meth:`casvoice.tract.steps.TR_BDF2.step <.steps.TractMethod.step>` (the
    same arguments); one TR-BDF2 step, returns (ξ', μ')."""
    _deprecated("trbdf2_step", "casvoice.tract.TR_BDF2.step (same arguments)")
    return TR_BDF2.step(xi, mu, vo_prev, vo_new, dt, arrays, factor)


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

    def fingerprint(self) -> bytes:
        """A digest of the tract's arrays (and so of N): equal for two systems of one
        geometry, which a map's row builds at every point; what is computed from the
        arrays alone (the modal basis, F1) is kept by it."""
        h = hashlib.sha1()
        for a in self.arrays:
            h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
        return h.digest()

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
    """Deprecated: build the Function from :meth:`casvoice.tract.CN.step
    <.steps.TractMethod.step>`. ``webster_cn_step(xi, mu, vo_prev, vo_new, dt, m_diag, m_off,
    k_diag, k_off, r_diag, a_inlet, rho, ds_last) -> (xi_new, mu_new)``."""
    _deprecated("casadi_cn_step", "a casadi.Function of casvoice.tract.CN.step")
    n = n_elements + 1
    xi, mu = kind.sym("xi", n), kind.sym("mu", n)
    vo_prev, vo_new, dt = kind.sym("vo_prev"), kind.sym("vo_new"), kind.sym("dt")
    arr = TractArrays(*(kind.sym(f, k) for f, k in zip(
        TractArrays._fields, (n, n - 1, n, n - 1, n, 1, 1, 1), strict=True)))
    xn, mn = CN.step(xi, mu, vo_prev, vo_new, dt, arr)
    return ca.Function("webster_cn_step", [xi, mu, vo_prev, vo_new, dt, *arr], [xn, mn],
                       ["xi", "mu", "vo_prev", "vo_new", "dt", *TractArrays._fields],
                       ["xi_new", "mu_new"])


class CNStepper(Stepper):
    """Deprecated: :meth:`casvoice.tract.CN.stepper(arrays, dt) <.steps.TractMethod.stepper>`,
    the NumPy Crank–Nicolson step for a fixed Δt."""

    def __init__(self, arrays: TractArrays, dt: float):
        _deprecated("CNStepper", "casvoice.tract.CN.stepper(arrays, dt)")
        super().__init__(CN, arrays, dt)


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
    step = CN.stepper(a, dt)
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
