"""The coupled glottis + Webster tract, one compiled graph (spec §6).

One step: the (branched) glottis step of the chosen engine with the supraglottal pressure
p_c = gain · μ_1 (gain 0 in feed-forward; held over the step by the thesis scheme,
extrapolated linearly by the accurate one), then the Crank–Nicolson tract step (3.19) over
the step actually taken, driven by the trapezoidal load of v_o. A full step uses the LDLᵀ
factors precomputed for Δt (no division) and a blocked substitution (:func:`_block_solve`);
a shortened switching step of the thesis scheme refactorises inside the graph. Branches sit
behind CasADi conditionals, so only the taken one runs.

Chunks are unrolled MX graphs of step calls (the tract's ~900 constant inputs are passed by
pointer, not copied per step as ``mapaccum`` would), nested in an outer ``mapaccum``.
Geometry, parameters and initial state are inputs: one compiled function per
(scheme, N) serves every tube, parameter set and feedback setting.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from .._generated import webster as W
from ..coupled import SOLVE_BLOCK, CoupledModel, tract_inputs, tract_layout
from ..parameters import GlottisParameters
from ..tract.fem import TractArrays, TractSystem, cn_step, tri_matvec
from . import accurate, thesis
from .compile import compile_function, unrolled_chunk
from .run import (
    N_OUTER,
    STEPS_INNER,
    Simulation,
    _initial_mode,
    check_run_arguments,
    initial_outputs,
    run_chunks,
    simulation_from,
)

Y_NAMES = (*thesis.Y_NAMES, "p_c", "p_mouth", "v_mouth")

_CACHE: dict = {}


def _arrays(q, n: int) -> TractArrays:
    L = tract_layout(n)
    sc = q[L["scalars"]]
    return TractArrays(q[L["m2_diag"]] / 2, q[L["m2_off"]] / 2, q[L["k_diag"]], q[L["k_off"]],
                       q[L["r_diag"]], sc[0], sc[1], sc[2])


def _tract_step(xi, sigma, v0, v1, h, q, n: int, factored: bool):
    """CN step (3.19) on the carried pair (ξ, σ = μ + c ξ), c = 2ρ/Δt; returns (ξ', σ', μ'_ends)
    with μ'_ends = (μ'_1, μ'_{N+1}).

    With A = h/2 K + cM + ρR, (3.19) becomes ξ' = −ξ + A⁻¹(2Mσ + 2ρRξ + h b̄),
    μ' = c ξ' − σ, σ' = 2c ξ' − σ: one tridiagonal product instead of two, ~13 operations a
    node. A full step uses the factors precomputed for Δt (no division); a shortened step
    (h < Δt) goes back to μ and takes the general step of :func:`casvoice.tract.fem.cn_step`.
    """
    L = tract_layout(n)
    c = q[L["c_sigma"]][0]
    if not factored:
        xi_n, mu_n = cn_step(xi, sigma - c * xi, v0, v1, h, _arrays(q, n))
        return xi_n, mu_n + c * xi_n, ca.vertcat(mu_n[0], mu_n[n - 1])
    a_inlet, rho = q[L["scalars"]][0], q[L["scalars"]][1]
    rhs = tri_matvec(q[L["m2_diag"]], q[L["m2_off"]], sigma)
    rhs0 = rhs[0] + h * W.inlet_load(a_inlet, (v0 + v1) / 2)
    rhsN = rhs[n - 1] + 2 * rho * q[L["r_diag"]][n - 1] * xi[n - 1]
    r = [rhs0] + [rhs[i] for i in range(1, n - 1)] + [rhsN]
    x = _block_solve(r, q[L["D_inv"]], q[L["l"]], q[L["g_fwd"]], q[L["g_bwd"]], SOLVE_BLOCK)
    xi_n = ca.vertcat(*x) - xi
    # σ' = 2c ξ' − σ for the state; μ' = c ξ' − σ only where it is an output (glottis, mouth).
    sigma_n = (2 * c) * xi_n - sigma
    mu_ends = c * ca.vertcat(xi_n[0], xi_n[n - 1]) - ca.vertcat(sigma[0], sigma[n - 1])
    return xi_n, sigma_n, mu_ends


def _block_solve(r, Dinv, l, g_fwd, g_bwd, b: int):
    """Solve (L D Lᵀ) x = r, blocked so that the serial dependency chain is n/b long, not n.

    The substitutions y_i = r_i − l_{i−1} y_{i−1} and x_i = y_i/D_i − l_i x_{i+1} are latency
    bound: each node waits for its neighbour. Each block of b nodes first sweeps from zero
    (independent of the other blocks), then adds its base value times the precomputed
    product of −l (:func:`casvoice.coupled.block_gains`): one multiply-add a node more, a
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


# Extra carried numbers after (glottis z, ξ, σ): the accurate scheme keeps (μ_1, t) of the
# previous step to extrapolate p_c over the step.
N_EXTRA = {"thesis": 0, "accurate": 2}


def _glottis_pieces(scheme: str, z, ps, npar: int, ng: int, n: int, flow_cutoff: str):
    """The glottis part of the coupled step; returns ``call(zm, pm) -> (zg_next, y, switched)``.

    The pieces are the branched steps of :mod:`.thesis` and :mod:`.accurate`, SX functions
    of the whole carried state ``z`` (taken by pointer). p_c = gain · μ_1:
    * thesis: held over the step (spec §4), as the reference algorithm does;
    * accurate: extrapolated linearly in time from this step's and the previous step's μ_1.
      Holding it would make the coupling, and the whole scheme, first order in Δt; the
      extrapolation makes it second order, the order of the Crank–Nicolson tract
      (tests/test_coupled.py; holding measured ≈ 1.4 over the same Δt range).
    """
    P = G.unpack(ps[:npar])
    dt = ps[npar]
    gain = ps[npar + 1]
    # The tract carries σ = μ + (2ρ/Δt) ξ, so μ_1 = σ_1 − (2ρ/Δt) ξ_1.
    mu1 = z[ng + n] - 2 * P.rho / dt * z[ng]
    if scheme == "thesis":
        return thesis.branched_step(z, ps, P, dt, gain * mu1, flow_cutoff, prefix="glottis")
    t, mu1_prev, t_prev = z[ng - 2], z[ng + 2 * n], z[ng + 2 * n + 1]
    slope = (mu1 - mu1_prev) / (t - t_prev)
    return accurate.branched_step(z, ps, P, dt, lambda tau: gain * (mu1 + tau * slope),
                                  prefix="glottis")


def initial_state(scheme: str, zg: np.ndarray, n: int) -> np.ndarray:
    """Carried state of the coupled step: glottis ``zg``, the tract at rest (ξ = σ = 0) and,
    for the accurate scheme, a previous point with the same μ_1 (no extrapolated trend)."""
    extra = [0.0, zg[-2] - 1.0] if N_EXTRA[scheme] else []
    return np.concatenate([zg, np.zeros(2 * n), extra])


def step_function(scheme: str, n: int, flow_cutoff: str = "eps") -> ca.Function:
    """``step(z, p, q) -> (z_next, y)``; z = (glottis z, ξ, σ[, μ_1 and t of the previous
    step: accurate]), p = (parameters, Δt, p_c gain).

    Built from SX functions that all take the whole carried state by pointer (MX slicing
    would copy ~230 numbers a step): the glottis pieces (:func:`_glottis_pieces`), and the
    tract's full and shortened steps behind a conditional.
    """
    key = ("step", scheme, n, flow_cutoff)
    if key in _CACHE:
        return _CACHE[key]
    npar = len(GlottisParameters.names())
    eng = thesis if scheme == "thesis" else accurate
    ng = eng.NZ
    t_index = ng - 4 if scheme == "thesis" else ng - 2
    nq = tract_layout(n)["size"]

    nz = ng + 2 * n + N_EXTRA[scheme]
    z = ca.SX.sym("z", nz)
    ps = ca.SX.sym("p", npar + 2)
    glottis = _glottis_pieces(scheme, z, ps, npar, ng, n, flow_cutoff)

    zgn = ca.SX.sym("zg_next", ng)
    yg_s = ca.SX.sym("y", len(thesis.Y_NAMES))
    q = ca.SX.sym("q", nq)
    xi, mu = z[ng : ng + n], z[ng + n : ng + 2 * n]  # mu holds σ = μ + (2ρ/Δt) ξ
    h = yg_s[0] - z[t_index]
    L = tract_layout(n)
    # accurate: this step's (μ_1, t) become the previous point of the next step
    extra = [mu[0] - q[L["c_sigma"]][0] * xi[0], z[t_index]] if N_EXTRA[scheme] else []
    outs = []
    for factored in (False, True):
        xi_n, sigma_n, mu_ends = _tract_step(xi, mu, z[8], zgn[8], h, q, n, factored)
        v_mouth = -(xi_n[n - 1] - xi_n[n - 2]) / q[L["scalars"]][2]
        outs.append(
            ca.Function(
                f"tract_{'full' if factored else 'short'}",
                [z, zgn, yg_s, q],
                [ca.vertcat(zgn, xi_n, sigma_n, *extra), ca.vertcat(yg_s, mu_ends, v_mouth)],
                {"cse": True},
            )
        )
    tract = ca.Function.if_else("tract", outs[0], outs[1])  # cond → shortened-step branch

    zm = ca.MX.sym("z", nz)
    pm = ca.MX.sym("p", npar + 2)
    qm = ca.MX.sym("q", nq)
    zg_n, y, shortened = glottis(zm, pm)
    z_next, y_out = tract(shortened, zm, zg_n, y, qm)
    f = ca.Function(f"coupled_{scheme}_{flow_cutoff}_{n}", [zm, pm, qm], [z_next, y_out])
    _CACHE[key] = f
    return f


def chunk_function(
    scheme: str,
    n: int,
    flow_cutoff: str = "eps",
    compile: bool | None = None,
    steps_inner: int = STEPS_INNER,
    n_outer: int = N_OUTER,
):
    """``(F, compiled)``; ``F(z, p, q) -> (z, Y, Z)`` runs ``steps_inner * n_outer`` steps;
    ``Z`` holds the carried state every ``steps_inner`` steps."""
    key = ("chunk", scheme, n, flow_cutoff, compile, steps_inner, n_outer)
    if key in _CACHE:
        return _CACHE[key]
    step = step_function(scheme, n, flow_cutoff)
    # The state after every inner chunk comes out too: decimated snapshots, for free.
    F = unrolled_chunk(step, steps_inner, n_outer, f"{step.name()}_{steps_inner}x{n_outer}",
                       snapshots=True)
    _CACHE[key] = compile_function(F, compile=compile)
    return _CACHE[key]


@dataclass
class CoupledSimulation(Simulation):
    """A :class:`Simulation` of the coupled model plus the tract's signals (SI units).

    p_c : supraglottal pressure μ_1 (Pa); p_mouth : mouth pressure μ_{N+1} (Pa);
    v_mouth : mouth particle velocity (m/s); system : the assembled tract; ``end``: the
    tract state (xi, mu) at time ``end["t"]`` (the last computed step, at or just after the
    requested duration) with the acoustic work supplied/dissipated up to then (J).
    """

    p_c: np.ndarray = None
    p_mouth: np.ndarray = None
    v_mouth: np.ndarray = None
    system: TractSystem = None
    model: CoupledModel = None
    end: dict = None  # state and work totals at the end of the last computed chunk
    snapshots: dict = None  # tract state every STEPS_INNER steps: t (s), xi, mu (n_snap, N+1)

    @property
    def mouth_flow(self) -> np.ndarray:
        """Mouth volume flow A(L) v_mouth (m³/s)."""
        return self.system.area[-1] * self.v_mouth


def simulate_coupled(
    model: CoupledModel,
    duration: float = 0.5,
    dt: float = 2e-5,
    scheme: str = "thesis",
    *,
    flow_cutoff: str = "eps",
    compile: bool | None = None,
    strict: bool = True,
    progress: bool | None = None,
) -> CoupledSimulation:
    """Simulate glottis + tract from ``model.initial_state`` with the tract at rest."""
    params = model.parameters.validated()
    x0 = np.asarray(model.initial_state, dtype=float)
    check_run_arguments(x0, dt, duration, scheme)
    t0 = time.perf_counter()
    system = model.system()
    n = system.n_elements + 1
    F, compiled = chunk_function(scheme, n, flow_cutoff, compile)
    mode0 = _initial_mode(x0, params)
    zg = (thesis if scheme == "thesis" else accurate).initial_z(x0, 0.0, mode0)
    z = initial_state(scheme, zg, n)
    p = np.concatenate([params.vector(), [dt, model.pc_gain()]])
    q = tract_inputs(system, dt)
    y0 = np.concatenate([initial_outputs(x0, mode0), [0.0, 0.0, 0.0]])  # tract at rest
    Y_all, n_keep, z_end, (Z,) = run_chunks(
        F, z, [p, q], y0, duration, dt, params, scheme, strict, progress, label="coupled"
    )
    ng = zg.shape[0]
    supplied, dissipated = _tract_work(Y_all, system)
    Y = Y_all[:, : n_keep + 1]
    return simulation_from(
        Y,
        params,
        dt,
        scheme,
        time.perf_counter() - t0,
        compiled,
        flow_cutoff,
        cls=CoupledSimulation,
        p_c=Y[13],
        p_mouth=Y[14],
        v_mouth=Y[15],
        system=system,
        model=model,
        snapshots=_snapshots(Z, ng, n, ng - 4 if scheme == "thesis" else ng - 2,
                             2 * params.rho / dt, duration),
        end=dict(
            t=float(Y_all[0, -1]),
            xi=z_end[ng : ng + n],
            mu=z_end[ng + n : ng + 2 * n] - 2 * params.rho / dt * z_end[ng : ng + n],
            work_supplied=supplied,
            work_dissipated=dissipated,
        ),
    )


def _snapshots(Z, ng: int, n: int, t_index: int, c: float, duration: float) -> dict:
    """Decimated tract states from the chunk outputs: one every STEPS_INNER steps, up to
    ``duration``; μ recovered from the carried σ = μ + c ξ."""
    t = Z[t_index]
    keep = t <= duration * (1 + 1e-12)
    xi = Z[ng : ng + n, keep].T
    return {"t": t[keep], "xi": xi, "mu": Z[ng + n : ng + 2 * n, keep].T - c * xi}


def _tract_work(Y, system: TractSystem):
    """Acoustic work (J) over all steps of ``Y`` (initial point first), from the outputs
    alone (see fem.step_work): supplied 2h μ̄_1 b̄_1 at the glottis end, dissipated
    2h μ̄ᵀ R μ̄ at the mouth."""
    h = np.diff(Y[0])
    v, m1, mN = Y[9], Y[13], Y[14]
    vbar = (v[1:] + v[:-1]) / 2
    supplied = np.sum(h * (m1[1:] + m1[:-1]) * W.inlet_load(system.arrays.a_inlet, vbar))
    r = system.arrays.r_diag[-1]
    dissipated = np.sum(h * (r / 2) * (mN[1:] + mN[:-1]) ** 2)
    return float(supplied), float(dissipated)
