"""Periodic orbits and their continuation.

* :mod:`.arclength`: one generic pseudo-arclength engine for fixed points of maps (any
  residual with its Jacobians), with fold, period-doubling, torus and user-event detection
  and branch switching at a period doubling; its :class:`~.arclength.Branch` is the one
  branch type;
* :mod:`.sections`: the Poincaré sections (the opening, a level of ΔW1), the one pass from a
  section back to it with optional tangents, and the one Newton on P(x) = x;
* :mod:`.orbits`: periodic orbits of the glottis (Poincaré map at the opening, Floquet
  multipliers by AD through the located switches) and their natural-parameter continuation;
* :mod:`.level_section`: the glottis' orbits on a level of ΔW1, which survives the grazing,
  continued through it;
* :mod:`.coupled_orbits`: orbits of the coupled glottis + tract model and their monodromy;
* :mod:`.coupled_branch`: their branches in one parameter (the tube length of the F0–F1
  experiment, or a glottis parameter) and the period-2 branches at period doublings.
* :mod:`.records`: the rows of a branch as the commands print and store them, and the
  glottis' branch with its store (:func:`~.records.continue_level_branch`).
* :mod:`.ends`: where a branch on a level section must move its section (the level near
  the orbit's extremes), and its physical end at a Hopf point (the amplitude going to zero).
"""

from .arclength import (
    Branch,
    ContinuationError,
    EventFunction,
    Problem,
    continue_branch,
    iterate_map,
    map_problem,
    switch_period_doubling,
)
from .coupled_orbits import CoupledOrbit, CoupledSection, coupled_orbit
from .level_section import continue_level_orbits, level_map
from .orbits import PeriodicOrbit, continue_orbit, periodic_orbit, poincare_map
from .records import BranchRecords, continue_level_branch
from .sections import LevelSection, OpeningSection, find_orbit, section_map

__all__ = ["Branch", "BranchRecords", "LevelSection", "continue_level_branch", "OpeningSection", "find_orbit",
           "section_map", "ContinuationError", "CoupledOrbit", "CoupledSection",
           "EventFunction", "PeriodicOrbit", "Problem", "continue_branch",
           "continue_level_orbits", "continue_orbit", "coupled_orbit", "iterate_map",
           "level_map", "map_problem", "periodic_orbit", "poincare_map",
           "switch_period_doubling"]


def __getattr__(name):
    if name == "ArclengthBranch":  # the two branch classes became one
        import warnings

        warnings.warn("casvoice.continuation.ArclengthBranch is deprecated: use "
                      "casvoice.continuation.Branch (the one branch type)", DeprecationWarning,
                      stacklevel=2)
        return Branch
    raise AttributeError(f"module 'casvoice.continuation' has no attribute {name!r}")
