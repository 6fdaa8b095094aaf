"""casvoice: a symbolic-numeric CasADi toolkit for physical models of voice production.

The public API, re-exported here; each object lives in the module its name suggests.
"""

from . import continuation, errors, plots, sweeps, tract
from .analysis.metrics import PulseMetrics, pulse_metrics
from .analysis.mode_plots import plot_fold_modes
from .analysis.modes import fold_modes
from .continuation import periodic_orbit
from .coupled import CoupledModel, coupled_presets
from .engines import SCHEMES, Simulation, simulate
from .engines.coupled import CoupledSimulation, simulate_coupled
from .engines.reference import simulate_reference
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

# Loaded on first use: they pull in scipy.signal / scipy.optimize (~1 s of import), which the
# command line and the sweep workers should not pay for unless they need them.
_LAZY = {
    "experiments": ("casvoice.experiments", None),
    "straight_tube_sweep": ("casvoice.experiments", "straight_tube_sweep"),
    "iaif": ("casvoice.analysis.iaif", "iaif"),
    "simulation_iaif": ("casvoice.analysis.iaif", "simulation_iaif"),
    "FantPulse": ("casvoice.analysis.pulses", "FantPulse"),
    "LFPulse": ("casvoice.analysis.pulses", "LFPulse"),
    "fant_fit": ("casvoice.analysis.pulses", "fant_fit"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        obj = importlib.import_module(module)
        return obj if attr is None else getattr(obj, attr)
    raise AttributeError(f"module 'casvoice' has no attribute {name!r}")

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
