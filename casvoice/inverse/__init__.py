"""Inverse problems on the frozen model: stiffness from natural frequencies (2.23), the flow
constants from a target glottal pulse (spec §7)."""

from .pulsefit import PulseFit, fit_pulse, pulse_flow, reference_lf_target, sine_driven_pulse
from .stiffness import (
    AdmissibleRanges,
    StiffnessResult,
    admissible_ranges,
    invert_stiffness,
    natural_frequencies,
)

__all__ = [
    "AdmissibleRanges",
    "PulseFit",
    "fit_pulse",
    "pulse_flow",
    "reference_lf_target",
    "sine_driven_pulse",
    "StiffnessResult",
    "admissible_ranges",
    "invert_stiffness",
    "natural_frequencies",
]
