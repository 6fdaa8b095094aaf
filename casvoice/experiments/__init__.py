"""Experiments of the thesis built from the engines: each defines its sweep points, the task
run at every point (a picklable function of JSON values) and what is recorded.

The names below load their module on first use: a sweep (its parent and every worker, which
imports the task's module) loads the straight tubes without the maps' continuation and
Lyapunov machinery (importing the experiment 0.74 → 0.66 s, docs/speed.md).
"""

# (the function regime_map stays in its module: exported here, its name would hide the module
# casvoice.experiments.regime_map; it is casvoice.regime_map at the top level)
_MAPS = ("Axis", "MapModel", "RegimeMap", "asymmetric")
_TUBES = ("LOCK_RTOL", "TUBE_SETS", "TubeSet", "carried_point", "continue_tube_orbits",
          "lengths_for", "lock_in_range", "straight_tube_sweep", "tube_point")


def __getattr__(name):
    if name in _MAPS:
        from . import regime_map

        return getattr(regime_map, name)
    if name in _TUBES:
        from . import straight_tube

        return getattr(straight_tube, name)
    raise AttributeError(f"module 'casvoice.experiments' has no attribute {name!r}")


__all__ = sorted(_MAPS + _TUBES)
