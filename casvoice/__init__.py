"""casvoice: a symbolic-numeric CasADi toolkit for physical models of voice production.

The public API, re-exported here; each object lives in the module its name suggests.
"""

from . import errors

__version__ = "0.1.0"

# Every public name is loaded on first use (PEP 562): ``import casvoice`` (and so the command
# line and the sweep workers) pays only for what it touches. scipy.signal / scipy.optimize /
# matplotlib alone are ~1 s of import.
_LAZY = {
    "continuation": ("casvoice.continuation", None),
    "plots": ("casvoice.plots", None),
    "sweeps": ("casvoice.sweeps", None),
    "tract": ("casvoice.tract", None),
    "experiments": ("casvoice.experiments", None),
    "PulseMetrics": ("casvoice.analysis.metrics", "PulseMetrics"),
    "pulse_metrics": ("casvoice.analysis.metrics", "pulse_metrics"),
    "plot_fold_modes": ("casvoice.analysis.mode_plots", "plot_fold_modes"),
    "fold_modes": ("casvoice.analysis.modes", "fold_modes"),
    "periodic_orbit": ("casvoice.continuation", "periodic_orbit"),
    "CoupledModel": ("casvoice.coupled", "CoupledModel"),
    "SCHEMES": ("casvoice.engines", "SCHEMES"),
    "Simulation": ("casvoice.engines", "Simulation"),
    "simulate": ("casvoice.engines", "simulate"),
    "CoupledSimulation": ("casvoice.engines.coupled", "CoupledSimulation"),
    "simulate_coupled": ("casvoice.engines.coupled", "simulate_coupled"),
    "simulate_reference": ("casvoice.engines.reference", "simulate_reference"),
    "fit_pulse": ("casvoice.inverse", "fit_pulse"),
    "invert_stiffness": ("casvoice.inverse", "invert_stiffness"),
    "PRESETS": ("casvoice.presets", "PRESETS"),
    "STATE_NAMES": ("casvoice.parameters", "STATE_NAMES"),
    "THESIS_INITIAL_STATE": ("casvoice.parameters", "THESIS_INITIAL_STATE"),
    "GlottisParameters": ("casvoice.parameters", "GlottisParameters"),
    "Preset": ("casvoice.parameters", "Preset"),
    "get_preset": ("casvoice.presets", "get_preset"),
    "get_scheme": ("casvoice.engines", "get_scheme"),
    "simulate_glottis": ("casvoice.engines", "simulate_glottis"),
    "Layout": ("casvoice.layout", "Layout"),
    "run_sweep": ("casvoice.sweeps", "run_sweep"),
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
        obj = obj if attr is None else getattr(obj, attr)
        globals()[name] = obj  # later look-ups skip __getattr__
        return obj
    raise AttributeError(f"module 'casvoice' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "PRESETS",
    "SCHEMES",
    "STATE_NAMES",
    "THESIS_INITIAL_STATE",
    "CoupledModel",
    "CoupledSimulation",
    "FantPulse",
    "GlottisParameters",
    "Layout",
    "LFPulse",
    "Preset",
    "PulseMetrics",
    "Simulation",
    "continuation",
    "errors",
    "experiments",
    "fant_fit",
    "fit_pulse",
    "fold_modes",
    "get_preset",
    "get_scheme",
    "iaif",
    "invert_stiffness",
    "periodic_orbit",
    "plot_fold_modes",
    "plots",
    "pulse_metrics",
    "run_sweep",
    "simulate",
    "simulate_coupled",
    "simulate_glottis",
    "simulate_reference",
    "simulation_iaif",
    "straight_tube_sweep",
    "sweeps",
    "tract",
]
