"""Inverse problems on the frozen model: stiffness from natural frequencies (2.23), …"""

from .stiffness import (
    AdmissibleRanges,
    StiffnessResult,
    admissible_ranges,
    invert_stiffness,
    natural_frequencies,
)

__all__ = [
    "AdmissibleRanges",
    "StiffnessResult",
    "admissible_ranges",
    "invert_stiffness",
    "natural_frequencies",
]
