"""Periodic orbits of the glottis, their stability (Floquet multipliers) and their
continuation in one parameter."""

from .orbits import Branch, PeriodicOrbit, continue_orbit, periodic_orbit, poincare_map

__all__ = ["Branch", "PeriodicOrbit", "continue_orbit", "periodic_orbit", "poincare_map"]
