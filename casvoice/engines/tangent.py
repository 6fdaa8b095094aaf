"""The tangent-linear run: the coupled engine's accurate step carried with K tangent vectors.

``tangent_chunk_function(n, k)`` is the engine's own step (the pieces of
:func:`.coupled.step_function`, the graph every coupled simulation compiles) with its
derivative in the state: one call advances the carried state z and a tangent matrix V (one
column per direction) by :data:`TANGENT_STEPS` steps, V' = ∂step/∂z · V at every step (the
glottis half by forward AD, the tract half by its own linear step,
:func:`tangent_step_function`). The derivative passes through
the located switches (the shortened step that lands on the contact, whose length depends on
the state), so this is the tangent of the hybrid flow, as the Floquet multipliers of
:mod:`casvoice.continuation.coupled_orbits` are — but compiled: no Python per step (the
maps' Lyapunov exponents, :mod:`casvoice.continuation.lyapunov`, run it over every point).

The parameters get zero seeds, and the tract pieces' precomputed arrays are marked
not differentiable (:func:`.sx.data_inputs`), so a direction does not carry a derivative
through every use of the ~900 tract numbers.

``modal=True`` builds the same from the modal step (:func:`.coupled.modal_step_function`:
the tract in its eigenbasis, :mod:`.modal_step`), whose full step is linear in the state
too: 2.3 against 4.2 µs a tangent step (k = 1, N = 100), the map's rows of one tube sharing
the basis (:func:`casvoice.continuation.lyapunov.tangent_lyapunov`'s ``tract_basis``).
"""

from __future__ import annotations

import casadi as ca

from .compile import recipe_compiled, unrolled_chunk
from .coupled import P_LAYOUT, modal_step_pieces, state_layout, step_function, step_pieces
from .modal_step import modal_layout, modal_state_layout
from .scheme import STEP_OUTPUTS, get_scheme
from .tract_step import tract_layout

#: Steps per call of the tangent chunk: ``TANGENT_INNER`` inlined, iterated ``TANGENT_OUTER``
#: times. 500 steps (10 ms at Δt = 2e-5 s) between renormalisations: a direction contracting
#: at 1000 1/s shrinks by e⁻¹⁰ in one call, far from underflow, and the renormalisation's
#: Python (the flow direction, the quotient; ~0.2 ms) is a tenth of the call's cost (it was a
#: fifth at 250 steps).
TANGENT_INNER, TANGENT_OUTER = 25, 20
TANGENT_STEPS = TANGENT_INNER * TANGENT_OUTER
#: The scheme the tangent runs (the maps' and the orbits' scheme).
SCHEME = "accurate"

_CACHE: dict = {}


def tangent_step_function(n: int, k: int, modal: bool = False) -> ca.Function:
    """``step(w, p, q) -> (w_next, y)``: the coupled accurate step of :func:`.coupled.
    step_function` (``n`` tract nodes) on w = [z; vec(V)], V the ``k`` tangent columns
    (column-major), V_next = ∂z_next/∂z · V; ``y`` the step's outputs (:data:`.coupled.Y`).
    ``modal``: of :func:`.coupled.modal_step_function` instead, z, V and q in the modal
    layouts of :mod:`.modal_step` (the same discrete map in other coordinates).

    The glottis half is differentiated by CasADi's forward mode (through its located
    switch). The tract half is linear in the state for a fixed step length h (every term of
    the full step, (3.19) and its TR-BDF2 stages, is a product of precomputed arrays with
    ξ, σ or the load h·v_o), so on a full step its tangent is the full step itself applied
    to the tangent, at the nominal h: half the cost of its forward derivative, which would
    also recompute the nominal step. A shortened step (h depends on the state: it ends at
    the located switch) takes the forward derivative of the shortened tract step."""
    key = ("step", n, k, modal)
    if key in _CACHE:
        return _CACHE[key]
    sch = get_scheme(SCHEME)
    if modal:  # the modal full step is linear in the state too: T z̃ + H v₁ and its readings
        pieces = modal_step_pieces(SCHEME, n)
        nz, nq = modal_state_layout(sch, n).size, modal_layout(n).size
    else:
        pieces = step_pieces(SCHEME, n)
        nz, nq = state_layout(sch, n).size, tract_layout(n).size
    ng = sch.z.size
    t_at = sch.z["t"]
    np_ = P_LAYOUT.size
    # the glottis half as one function, for its forward derivative
    z0, p0 = ca.MX.sym("z", nz), ca.MX.sym("p", np_)
    glottis = ca.Function("glottis_half", [z0, p0], list(pieces.glottis(z0, p0)))
    ny = glottis.size1_out(1)

    # the tract's tangent, both branches with one signature
    z, zg, y, q = (ca.MX.sym(s_, m) for s_, m in (("z", nz), ("zg", ng), ("y", ny), ("q", nq)))
    zt, yt = ca.MX.sym("z_next", nz), ca.MX.sym("y_out", pieces.tract_full.size1_out(1))
    dz, dzg, dy = ca.MX.sym("dz", nz, k), ca.MX.sym("dzg", ng, k), ca.MX.sym("dy", ny, k)
    args = [z, zg, y, q, zt, yt, dz, dzg, dy]
    e_t = ca.DM.zeros(ny)
    e_t[STEP_OUTPUTS["t"]] = 1.0
    cols = []
    for j in range(k):
        # h = y_t − z_t inside the full step: give the tangent column the nominal h
        y_j = y + e_t * (dz[t_at, j] - z[t_at])
        cols.append(pieces.tract_full.call([dz[:, j], dzg[:, j], y_j, q], True, False)[0])
    linear = ca.Function("tract_full_tangent", args, [ca.horzcat(*cols)])
    fwd = pieces.tract_short.forward(k)
    short = ca.Function("tract_short_tangent", args,
                        [fwd.call([z, zg, y, q, zt, yt, dz, dzg, dy, ca.MX(nq, k)],
                                  True, False)[0]])
    tract_tangent = ca.Function.if_else("tract_tangent", short, linear)  # cond: shortened
    tract = ca.Function.if_else("tract", pieces.tract_short, pieces.tract_full)

    w = ca.MX.sym("w", nz * (1 + k))
    p, q = ca.MX.sym("p", np_), ca.MX.sym("q", nq)
    z, V = w[:nz], ca.reshape(w[nz:], nz, k)
    zg_n, y, shortened = glottis.call([z, p], True, False)
    dzg, dy, _ = glottis.forward(k).call([z, p, zg_n, y, shortened, V, ca.MX(np_, k)],
                                         True, False)
    z_next, y_out = tract(shortened, z, zg_n, y, q)
    dz_next = tract_tangent(shortened, z, zg_n, y, q, z_next, y_out, V, dzg, dy)
    _CACHE[key] = ca.Function(f"coupled_{'modal_' if modal else ''}tangent{k}_{n}", [w, p, q],
                              [ca.vertcat(z_next, ca.vec(dz_next)), y_out], ["w", "p", "q"],
                              ["w_next", "y"])
    return _CACHE[key]


def tangent_chunk_function(n: int, k: int = 2, compile: bool | None = None,
                           modal: bool = False):
    """``(F, compiled)``: ``F(w, p, q) -> (w_end, Y)`` runs :data:`TANGENT_STEPS` steps of
    :func:`tangent_step_function` (``Y``: the step outputs, one column a step; ``modal`` as
    there). Compiled once per (n, k, modal) and cached on disk like the engine's chunks
    (minutes the first time: the forward derivative of every piece of the step is
    generated), handed to a sweep's workers by its recipe."""
    get_scheme(SCHEME)
    key = ("chunk", n, k, compile, modal)
    if key in _CACHE:
        return _CACHE[key]
    recipe = (f"coupled-tangent:{n}:{k}:{TANGENT_INNER}:{TANGENT_OUTER}"
              + (":modal" if modal else ""))

    def build():
        step = tangent_step_function(n, k, modal)
        return unrolled_chunk(step, TANGENT_INNER, TANGENT_OUTER,
                              f"{step.name()}_{TANGENT_INNER}x{TANGENT_OUTER}")

    _CACHE[key] = recipe_compiled(recipe, build, compile)
    return _CACHE[key]


def shifted_step_function(n: int, compile: bool | None = None):
    """``(F, compiled)``: ``F(z, p, q, dc) -> z_next``, one accurate coupled step from the
    carried state ``z`` of another step length: σ = μ + cξ carries c = 2ρ/Δt, so σ is
    shifted by dc·ξ before the step (dc = c_step − c_z, ``p`` and ``q`` bound for the
    step's own Δt) and back after. The flow direction of the Lyapunov run
    (:class:`casvoice.continuation.lyapunov._FlowDirection`) takes one such step of
    10⁻³ Δt at every renormalisation; compiled, it costs microseconds, not a Python call
    of every step piece."""
    key = ("shifted", n, compile)
    if key in _CACHE:
        return _CACHE[key]

    def build():
        sch = get_scheme(SCHEME)
        ZL = state_layout(sch, n)
        step = step_function(SCHEME, n)
        z, dc = ca.MX.sym("z", ZL.size), ca.MX.sym("dc")
        p, q = ca.MX.sym("p", step.size1_in(1)), ca.MX.sym("q", step.size1_in(2))
        rows = list(range(*ZL["sigma"].indices(ZL.size)))
        cols = list(range(*ZL["xi"].indices(ZL.size)))
        # σ rows pick up ξ (sparse: a dense 215 × 215 product cost 0.3 ms a call)
        shift = ca.DM(ca.Sparsity.triplet(ZL.size, ZL.size, rows, cols), 1.0)
        zn = step.call([z + dc * ca.mtimes(shift, z), p, q], True, False)[0]
        return ca.Function(f"coupled_shifted_step_{n}", [z, p, q, dc],
                           [zn - dc * ca.mtimes(shift, zn)], ["z", "p", "q", "dc"], ["z_next"])

    _CACHE[key] = recipe_compiled(f"coupled-shifted-step:{n}", build, compile)
    return _CACHE[key]
