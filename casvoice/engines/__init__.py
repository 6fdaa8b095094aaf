"""Simulation engines: the thesis scheme, the accurate scheme, compilation, the NumPy oracle."""

from .run import SCHEMES, Simulation, simulate

__all__ = ["SCHEMES", "Simulation", "simulate"]
