"""Simulation engines: the schemes (thesis, accurate), the glottis and coupled engines, their
compilation, and the NumPy oracle. :func:`simulate` is the one entry point; its keyword
options are declared once, in :class:`RunOptions`.

The coupled engine's names load on first use: it pulls in the tract and SciPy's linear
algebra, which a run of the glottis alone does not need. ``simulate_glottis`` and
``simulate_coupled`` are deprecated aliases of :func:`simulate` (a DeprecationWarning when
called; removed in the next release).
"""

from .api import simulate
from .driver import RunOptions
from .run import SCHEMES, Simulation, simulate_glottis  # noqa: F401  (deprecated alias)
from .scheme import STEP_INPUTS, STEP_OUTPUTS, Scheme, get_scheme

_LAZY = {"CoupledSimulation", "simulate_coupled"}


def __getattr__(name):
    if name in _LAZY:
        from . import coupled

        return getattr(coupled, name)
    raise AttributeError(f"module 'casvoice.engines' has no attribute {name!r}")


__all__ = ["SCHEMES", "STEP_INPUTS", "STEP_OUTPUTS", "CoupledSimulation", "RunOptions", "Scheme",
           "Simulation", "get_scheme", "simulate"]
