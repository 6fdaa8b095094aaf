"""Simulation engines: the schemes (thesis, accurate), the glottis and coupled engines, their
compilation, and the NumPy oracle. :func:`simulate` is the one entry point.

The coupled engine's names load on first use: it pulls in the tract and SciPy's linear
algebra, which a run of the glottis alone does not need.
"""

from .api import simulate
from .run import SCHEMES, Simulation, simulate_glottis
from .scheme import Scheme, get_scheme

_LAZY = {"CoupledSimulation", "simulate_coupled"}


def __getattr__(name):
    if name in _LAZY:
        from . import coupled

        return getattr(coupled, name)
    raise AttributeError(f"module 'casvoice.engines' has no attribute {name!r}")


__all__ = ["SCHEMES", "CoupledSimulation", "Scheme", "Simulation", "get_scheme", "simulate",
           "simulate_coupled", "simulate_glottis"]
