"""Periodic orbits and their continuation.

* :mod:`.arclength`: one generic pseudo-arclength engine for fixed points of maps (any
  residual with its Jacobians), with fold, period-doubling, torus and user-event detection
  and branch switching at a period doubling;
* :mod:`.orbits`: periodic orbits of the glottis (Poincaré map at the opening, Floquet
  multipliers by AD through the located switches) and their natural-parameter continuation.
"""

from .arclength import Branch as ArclengthBranch
from .arclength import (
    ContinuationError,
    EventFunction,
    Problem,
    continue_branch,
    iterate_map,
    map_problem,
    switch_period_doubling,
)
from .orbits import Branch, PeriodicOrbit, continue_orbit, periodic_orbit, poincare_map

__all__ = ["ArclengthBranch", "Branch", "ContinuationError", "EventFunction", "PeriodicOrbit",
           "Problem", "continue_branch", "continue_orbit", "iterate_map", "map_problem",
           "periodic_orbit", "poincare_map", "switch_period_doubling"]
