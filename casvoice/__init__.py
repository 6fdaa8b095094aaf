"""casvoice: a symbolic-numeric CasADi toolkit for physical models of voice production.

The public API, re-exported here; each object lives in the module its name suggests.
"""

from . import continuation, errors, experiments, plots, sweeps, tract
from .analysis.iaif import iaif, simulation_iaif
from .analysis.metrics import PulseMetrics, pulse_metrics
from .analysis.mode_plots import plot_fold_modes
from .analysis.modes import fold_modes
from .analysis.pulses import FantPulse, LFPulse, fant_fit
from .continuation import periodic_orbit
from .coupled import CoupledModel, coupled_presets
from .engines import SCHEMES, Simulation, simulate
from .engines.coupled import CoupledSimulation, simulate_coupled
from .engines.reference import simulate_reference
from .experiments import straight_tube_sweep
from .inverse import fit_pulse, invert_stiffness
from .parameters import (
    PRESETS,
    STATE_NAMES,
    THESIS_INITIAL_STATE,
    GlottisParameters,
    Preset,
    get_preset,
)
from .sweeps import run_sweep

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "SCHEMES",
    "STATE_NAMES",
    "THESIS_INITIAL_STATE",
    "CoupledModel",
    "CoupledSimulation",
    "FantPulse",
    "GlottisParameters",
    "LFPulse",
    "Preset",
    "PulseMetrics",
    "Simulation",
    "continuation",
    "coupled_presets",
    "errors",
    "experiments",
    "fant_fit",
    "fit_pulse",
    "fold_modes",
    "get_preset",
    "iaif",
    "invert_stiffness",
    "periodic_orbit",
    "plot_fold_modes",
    "plots",
    "pulse_metrics",
    "run_sweep",
    "simulate",
    "simulate_coupled",
    "simulate_reference",
    "simulation_iaif",
    "straight_tube_sweep",
    "sweeps",
    "tract",
]
