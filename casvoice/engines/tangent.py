"""The tangent-linear run: the coupled engine's accurate step carried with K tangent vectors.

``tangent_chunk_function(n, k)`` is the engine's own step (:func:`.coupled.step_function`,
the graph every coupled simulation compiles) with its forward derivative in the state: one
call advances the carried state z and a tangent matrix V (one column per direction) by
:data:`TANGENT_STEPS` steps, V' = ∂step/∂z · V at every step. The derivative passes through
the located switches (the shortened step that lands on the contact, whose length depends on
the state), so this is the tangent of the hybrid flow, as the Floquet multipliers of
:mod:`casvoice.continuation.coupled_orbits` are — but compiled: no Python per step (the
maps' Lyapunov exponents, :mod:`casvoice.continuation.lyapunov`, run it over every point).

The parameters get zero seeds, and the tract pieces' precomputed arrays are marked
not differentiable (:func:`.sx.data_inputs`), so a direction does not carry a derivative
through every use of the ~900 tract numbers.
"""

from __future__ import annotations

import casadi as ca

from .compile import recipe_compiled, unrolled_chunk
from .coupled import step_function
from .scheme import get_scheme

#: Steps per call of the tangent chunk: ``TANGENT_INNER`` inlined, iterated ``TANGENT_OUTER``
#: times. 250 steps (5 ms at Δt = 2e-5 s) between renormalisations: a direction contracting at
#: 1000 1/s shrinks by e⁻⁵ in one call, far from underflow, and the call's overhead is <1 %.
TANGENT_INNER, TANGENT_OUTER = 25, 10
TANGENT_STEPS = TANGENT_INNER * TANGENT_OUTER
#: The scheme the tangent runs (the maps' and the orbits' scheme).
SCHEME = "accurate"

_CACHE: dict = {}


def tangent_step_function(n: int, k: int) -> ca.Function:
    """``step(w, p, q) -> (w_next, y)``: the coupled accurate step of :func:`.coupled.
    step_function` (``n`` tract nodes) on w = [z; vec(V)], V the ``k`` tangent columns
    (column-major), V_next = ∂z_next/∂z · V; ``y`` the step's outputs (:data:`.coupled.Y`)."""
    key = ("step", n, k)
    if key not in _CACHE:
        step = step_function(SCHEME, n)
        nz = step.size1_in(0)
        w = ca.MX.sym("w", nz * (1 + k))
        p, q = ca.MX.sym("p", step.size1_in(1)), ca.MX.sym("q", step.size1_in(2))
        z, V = w[:nz], ca.reshape(w[nz:], nz, k)
        z_next, y = step.call([z, p, q], True, False)
        fwd = step.forward(k)
        # zero seeds for p and q: constants (and marked so in the step's pieces)
        dz, _ = fwd.call([z, p, q, z_next, y, V, ca.MX(p.shape[0], k), ca.MX(q.shape[0], k)],
                         True, False)
        _CACHE[key] = ca.Function(f"coupled_tangent{k}_{n}", [w, p, q],
                                  [ca.vertcat(z_next, ca.vec(dz)), y], ["w", "p", "q"],
                                  ["w_next", "y"])
    return _CACHE[key]


def tangent_chunk_function(n: int, k: int = 2, compile: bool | None = None):
    """``(F, compiled)``: ``F(w, p, q) -> (w_end, Y)`` runs :data:`TANGENT_STEPS` steps of
    :func:`tangent_step_function` (``Y``: the step outputs, one column a step). Compiled once
    per (n, k) and cached on disk like the engine's chunks (minutes the first time: the
    forward derivative of every piece of the step is generated), handed to a sweep's
    workers by its recipe."""
    get_scheme(SCHEME)
    key = ("chunk", n, k, compile)
    if key in _CACHE:
        return _CACHE[key]
    recipe = f"coupled-tangent:{n}:{k}:{TANGENT_INNER}:{TANGENT_OUTER}"

    def build():
        step = tangent_step_function(n, k)
        return unrolled_chunk(step, TANGENT_INNER, TANGENT_OUTER,
                              f"{step.name()}_{TANGENT_INNER}x{TANGENT_OUTER}")

    _CACHE[key] = recipe_compiled(recipe, build, compile)
    return _CACHE[key]
