"""Periodic orbits of the glottis and their stability (Floquet multipliers); continuation in a
parameter is the next step (roadmap)."""

from .orbits import PeriodicOrbit, periodic_orbit, poincare_map

__all__ = ["PeriodicOrbit", "periodic_orbit", "poincare_map"]
