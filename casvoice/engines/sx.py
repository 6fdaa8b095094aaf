"""Small SX helpers shared by the step builders of :mod:`.thesis` and :mod:`.accurate`."""

from __future__ import annotations

import casadi as ca


def safe(den, tiny=1e-300):
    """A denominator that is never exactly zero (keeps unused if_else branches NaN-free, so
    reverse-mode AD through them stays finite)."""
    return ca.if_else(ca.fabs(den) > tiny, den, tiny)


def select(cond, a, b):
    """``if_else`` that folds a Python-constant condition away (branch-specialised steps)."""
    if isinstance(cond, bool):
        return a if cond else b
    return ca.if_else(cond, a, b)


def is_constant(mode) -> bool:
    """True for a Python-number mode (the step is specialised to it at build time)."""
    return isinstance(mode, (int, float))


def data_inputs(n_inputs: int, data: tuple[int, ...]) -> dict:
    """Options of an SX step piece: CSE, and its inputs at the indices ``data`` marked
    not differentiable. Only for inputs that are numerical data, not parameters: the
    tract's precomputed arrays q (LDLᵀ factors, products, end weights, computed in NumPy
    from the geometry, so no derivative in them reaches a user's parameter). Without the
    mark CasADi's forward mode carries zero seeds through every use of the ~900 tract
    numbers (measured: a coupled tangent step with two directions 28.6 against 14.6 µs,
    :mod:`.tangent`). The glottis parameters stay differentiable: the steps' Jacobians in
    them are part of the engine's contract (tests/test_engines.py)."""
    return {"cse": True, "is_diff_in": [k not in data for k in range(n_inputs)]}
