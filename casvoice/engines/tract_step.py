"""The tract steps as the coupled engine compiles them: Crank–Nicolson (3.19), the thesis
scheme's, and the L-stable TR-BDF2, the accurate scheme's (``scheme.tract_method``).

The tract's constant data (its matrices, the LDLᵀ factors of the full step, the block
gains) enter the compiled step as one input vector ``q``, whose layout :func:`tract_layout`
names; :func:`tract_inputs` packs it for a :class:`~casvoice.tract.fem.TractSystem`, Δt and
the method. :func:`tract_step` is the step on the carried pair (ξ, σ = μ + (2ρ/Δt) ξ): the
method's own formulas (:mod:`casvoice.tract.steps`, written once for NumPy and CasADi), the
full step read from ``q`` and solved by the blocked substitution (:func:`block_solve`).

Why two methods: CN keeps every tract mode at modulus one, the ~100 modes far above what
Δt resolves included. In the coupled map's monodromy those show up as ~30 multipliers
within 1e-2 of the unit circle (up to 1.0009 for set 2 at 0.2143 m), which would make the
stability of a periodic orbit, and the folds where a multiplier crosses +1, a question of
rounding. TR-BDF2 damps them (none above 0.9 at the same orbits) and moves F0 by < 1e-4
(``benchmarks/tract_step_multipliers.py``). The thesis scheme keeps CN, as the thesis does.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..layout import Layout
from ..tract.fem import TractArrays, TractSystem
from ..tract.steps import (
    TRACT_METHODS,
    Carried,
    TractMethod,
    check_tract_method,
    get_tract_method,
    solve_stage,
)
from .sx import data_inputs

__all__ = ["SOLVE_BLOCK", "TRACT_METHODS", "block_gains", "block_solve", "check_tract_method",
           "factor_step", "stage_function", "tract_inputs", "tract_layout", "tract_step"]

# Block length of the full-step tridiagonal solve (see block_solve).
SOLVE_BLOCK = 4


def factor_step(method: str | TractMethod, dt: float) -> float:
    """The step whose CN left-hand matrix a full step of ``method`` factorises: Δt for CN,
    γΔt for TR-BDF2 (both of its stages use that one matrix)."""
    return get_tract_method(method).factor_step(dt)


def tract_layout(n_nodes: int) -> Layout:
    """Layout of :func:`tract_inputs` for N+1 = ``n_nodes`` nodes."""
    return Layout(("m2_diag", n_nodes), ("m2_off", n_nodes - 1), ("k_diag", n_nodes),
                  ("k_off", n_nodes - 1), ("r_diag", n_nodes),
                  ("scalars", ("a_inlet", "rho", "ds_last")), ("D_inv", n_nodes),
                  ("l", n_nodes - 1), "c_sigma", ("g_fwd", n_nodes), ("g_bwd", n_nodes))


def tract_inputs(system: TractSystem, dt: float, method: str | TractMethod = "cn") -> np.ndarray:
    """The tract input vector of the compiled coupled step (layout: :func:`tract_layout`).

    Holds 2M, K, R, the scalars (A(0), ρ, last element length), the LDLᵀ factors of the
    full step's left-hand matrix (of (3.19) with Δt for CN, with γΔt for TR-BDF2:
    :func:`factor_step`) with D inverted (a full step needs no division; shortened steps
    refactorise inside the graph) and c = 2ρ/Δt of the carried variable σ = μ + c ξ (see
    :mod:`casvoice.engines.coupled`).
    """
    a = system.arrays
    D, l = get_tract_method(method).full_factors(a, dt)
    g_fwd, g_bwd = block_gains(l, SOLVE_BLOCK)
    return tract_layout(len(a.m_diag)).pack(
        m2_diag=2 * a.m_diag, m2_off=2 * a.m_off, k_diag=a.k_diag, k_off=a.k_off,
        r_diag=a.r_diag, scalars=[a.a_inlet, a.rho, a.ds_last], D_inv=1.0 / D, l=l,
        c_sigma=2 * a.rho / dt, g_fwd=g_fwd, g_bwd=g_bwd,
    )


def block_gains(l: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Products of −l over the blocks of the blocked LDLᵀ substitution (length n each).

    Forward, node i in the block based at j = b⌊(i−1)/b⌋: g_fwd[i] = Π_{k=j}^{i−1} (−l_k), so
    y_i = s_i + g_fwd[i] y_j with s the block's own sweep from zero. Backward, node i in the
    block topped by T (T ≡ n−1 mod b, T > i): g_bwd[i] = Π_{k=i}^{T−1} (−l_k).
    """
    n = len(l) + 1
    g_fwd, g_bwd = np.ones(n), np.ones(n)
    g_fwd[1:] = _blocked_cumprod(-np.asarray(l, float), b)
    g_bwd[:-1] = _blocked_cumprod(-np.asarray(l, float)[::-1], b)[::-1]
    return g_fwd, g_bwd


def _blocked_cumprod(a: np.ndarray, b: int) -> np.ndarray:
    """Cumulative products of ``a`` restarted every ``b`` entries."""
    m = len(a)
    pad = np.ones(-(-m // b) * b)
    pad[:m] = a
    return np.cumprod(pad.reshape(-1, b), axis=1).reshape(-1)[:m]


def _arrays(q, n: int) -> TractArrays:
    L = tract_layout(n)
    return TractArrays(q[L["m2_diag"]] / 2, q[L["m2_off"]] / 2, q[L["k_diag"]], q[L["k_off"]],
                       q[L["r_diag"]], q[L["a_inlet"]], q[L["rho"]], q[L["ds_last"]])


def tract_step(xi, sigma, v0, v1, h, q, n: int, factored: bool,
               method: str | TractMethod = "cn"):
    """One tract step of ``method`` (:data:`TRACT_METHODS`) on the carried pair (ξ, σ = μ + cξ),
    c = 2ρ/Δt; returns (ξ', σ', μ'_ends) with μ'_ends = (μ'_1, μ'_{N+1}). ``h`` is the step
    taken (s); ``factored`` says it is the full Δt of the factors in ``q``: then the method's
    :meth:`~casvoice.tract.steps.TractMethod.full_step` with those factors (no division),
    else (h < Δt) back to μ and the method's general
    :meth:`~casvoice.tract.steps.TractMethod.step`, which refactorises inside the graph.

    SX arguments give one expression. MX arguments (the full step of a ``staged`` method
    only) give calls of :func:`stage_function`, the tract data passed by pointer.
    """
    m = get_tract_method(method)
    L = tract_layout(n)
    c = q[L["c_sigma"]]
    if isinstance(q, ca.MX):
        if not (factored and m.staged):
            raise ValueError(f"the {m.name} tract step in MX: only the full step of a staged "
                             "method (write it in SX)")
        return m.full_step(xi, sigma, v0, v1, h, _staged_carried(q, n))
    if not factored:
        xi_n, mu_n = m.step(xi, sigma - c * xi, v0, v1, h, _arrays(q, n))
        return xi_n, mu_n + c * xi_n, ca.vertcat(mu_n[0], mu_n[n - 1])
    return m.full_step(xi, sigma, v0, v1, h, _carried(q, n))


def _carried(q, n: int) -> Carried:
    """The full step's data read from ``q``, solved by :func:`block_solve`."""
    L = tract_layout(n)

    def solve(r):
        return ca.vertcat(*block_solve([r[i] for i in range(n)], q[L["D_inv"]], q[L["l"]],
                                       q[L["g_fwd"]], q[L["g_bwd"]], SOLVE_BLOCK))

    return Carried(q[L["m2_diag"]], q[L["m2_off"]], q[L["r_diag"]][n - 1], q[L["a_inlet"]],
                   q[L["rho"]], q[L["c_sigma"]], solve)


_STAGES: dict[int, ca.Function] = {}


def stage_function(n: int) -> ca.Function:
    """``stage(x, p, k, q) -> (y1, y2)``: :func:`~casvoice.tract.steps.solve_stage` on the
    full step's data in ``q`` (:func:`tract_layout`), one SX function per ``n`` nodes. A
    TR-BDF2 full step calls it twice: the step's cost follows its code's size (two stages
    written out, ~62 kB of machine code, do not fit the 32 kB instruction cache; one stage
    run twice does), more than its operation count."""
    if n not in _STAGES:
        x, p, k = ca.SX.sym("x", n), ca.SX.sym("p", n), ca.SX.sym("k", 8)
        q = ca.SX.sym("q", tract_layout(n).size)
        y1, y2 = solve_stage(_carried(q, n), x, p, [k[i] for i in range(8)])
        _STAGES[n] = ca.Function(f"tract_stage_{n}", [x, p, k, q], [y1, y2],
                                 data_inputs(4, (3,)))
    return _STAGES[n]


def _staged_carried(q, n: int) -> Carried:
    """The full step's data for MX: the scalars read from ``q``, the stages calls of
    :func:`stage_function` (the arrays stay in ``q``, read by pointer)."""
    L = tract_layout(n)
    f = stage_function(n)

    def stage(x, p, k):
        return tuple(f(x, p, ca.vertcat(*k), q))

    return Carried(None, None, None, q[L["a_inlet"]], q[L["rho"]], q[L["c_sigma"]], None, stage)


def block_solve(r, Dinv, l, g_fwd, g_bwd, b: int):
    """Solve (L D Lᵀ) x = r, blocked so that the serial dependency chain is n/b long, not n.

    The substitutions y_i = r_i − l_{i−1} y_{i−1} and x_i = y_i/D_i − l_i x_{i+1} are latency
    bound: each node waits for its neighbour. Each block of b nodes first sweeps from zero
    (independent of the other blocks), then adds its base value times the precomputed
    product of −l (:func:`block_gains`): one multiply-add a node more, a
    chain b times shorter. Same result up to rounding: the CN matrix is diagonally dominant,
    so |l| < 1 (≤ 0.88 for oe at Δt = 2e-5 s) and the products do not grow.
    """
    n = len(r)
    y = [r[0]] + [None] * (n - 1)
    for j in range(0, n - 1, b):
        s = 0
        for i in range(j + 1, min(j + b, n - 1) + 1):
            s = r[i] if i == j + 1 else r[i] - l[i - 1] * s
            y[i] = s  # local sweep; corrected below once y_j is known
        for i in range(j + 1, min(j + b, n - 1) + 1):
            y[i] = y[i] + g_fwd[i] * y[j]
    u = [y[i] * Dinv[i] for i in range(n)]
    x = [None] * (n - 1) + [u[n - 1]]
    for top in range(n - 1, 0, -b):
        t = 0
        for i in range(top - 1, max(top - b, 0) - 1, -1):
            t = u[i] if i == top - 1 else u[i] - l[i] * t
            x[i] = t
        for i in range(top - 1, max(top - b, 0) - 1, -1):
            x[i] = x[i] + g_bwd[i] * x[top]
    return x


