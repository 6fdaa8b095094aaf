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
