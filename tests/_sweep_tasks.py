"""Module-level tasks for the sweep-runner tests (worker processes import them by name)."""

import os

from casvoice.errors import ParameterError


def square(x):
    """x² — or a ParameterError for negative x (a point that fails)."""
    if x < 0:
        raise ParameterError(f"x = {x} must be non-negative")
    return {"y": x * x, "pid": os.getpid()}


def interrupt_at(x, stop=3):
    """Like :func:`square`, but a Ctrl-C arrives while point ``stop`` runs."""
    if x == stop:
        raise KeyboardInterrupt
    return {"y": x * x}


def crash_at(x, stop=2):
    """The worker process dies (as if killed) at point ``stop``."""
    if x == stop:
        os._exit(3)
    return {"y": x * x}


def not_a_dict(x):
    return x
