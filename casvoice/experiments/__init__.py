"""Experiments of the thesis built from the engines: each defines its sweep points, the task
run at every point (a picklable function of JSON values) and what is recorded."""

# (the function regime_map stays in its module: exported here, its name would hide the module
# casvoice.experiments.regime_map; it is casvoice.regime_map at the top level)
from .regime_map import Axis, MapModel, RegimeMap, asymmetric
from .straight_tube import (
    LOCK_RTOL,
    TUBE_SETS,
    TubeSet,
    carried_point,
    continue_tube_orbits,
    lengths_for,
    lock_in_range,
    straight_tube_sweep,
    tube_point,
)

__all__ = ["LOCK_RTOL", "TUBE_SETS", "Axis", "MapModel", "RegimeMap", "TubeSet", "asymmetric",
           "carried_point", "continue_tube_orbits", "lengths_for", "lock_in_range",
           "straight_tube_sweep", "tube_point"]
