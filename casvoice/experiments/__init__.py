"""Experiments of the thesis built from the engines: each defines its sweep points, the task
run at every point (a picklable function of JSON values) and what is recorded."""

from .regime_map import Axis, MapModel, RegimeMap, asymmetric, regime_map
from .straight_tube import (
    TUBE_SETS,
    TubeSet,
    carried_point,
    continue_tube_orbits,
    lengths_for,
    lock_in_range,
    straight_tube_sweep,
    tube_point,
)

__all__ = ["TUBE_SETS", "Axis", "MapModel", "RegimeMap", "TubeSet", "asymmetric",
           "carried_point", "continue_tube_orbits", "lengths_for", "lock_in_range",
           "regime_map", "straight_tube_sweep", "tube_point"]
