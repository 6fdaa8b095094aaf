"""casvoice: a symbolic-numeric CasADi toolkit for physical models of voice production.

The public API, re-exported here; each object lives in the module its name suggests. Public
paths are these names (``casvoice.simulate``, ``casvoice.fit_glottis``, …), the documented
subpackages' own (``casvoice.tract``, ``casvoice.continuation``, ``casvoice.inverse``,
``casvoice.experiments``, ``casvoice.engines``, ``casvoice.plots``) and the modules of
``casvoice.analysis`` (one a concept); the modules below a subpackage are its layout.
``simulate_glottis`` and ``simulate_coupled`` are deprecated aliases of :func:`simulate`
(a DeprecationWarning when called; removed in the next release).
"""

import importlib.abc
import importlib.util
import sys
import warnings
from types import ModuleType

from . import errors

__version__ = "0.1.0"

#: Modules that moved, old path → new (their names were shared with another module's): the
#: old path still imports, for one release, with a DeprecationWarning.
MOVED_MODULES = {
    "casvoice.coupled": "casvoice.coupled_model",
    "casvoice.tract.plots": "casvoice.tract.tract_plots",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports a moved module's old path as a view of the new module (its objects are the
    same objects), warning once per import."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        return ModuleType(spec.name)

    def exec_module(self, module):
        new = MOVED_MODULES[module.__name__]
        warnings.warn(f"{module.__name__} moved to {new}; the old path goes in the next "
                      "release", DeprecationWarning, stacklevel=2)
        target = importlib.import_module(new)
        module.__dict__.update({k: v for k, v in vars(target).items()
                                if not k.startswith("__")})
        module.__getattr__ = lambda name: getattr(target, name)


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())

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
    "CoupledModel": ("casvoice.coupled_model", "CoupledModel"),
    "SCHEMES": ("casvoice.engines", "SCHEMES"),
    "Simulation": ("casvoice.engines", "Simulation"),
    "simulate": ("casvoice.engines", "simulate"),
    "CoupledSimulation": ("casvoice.engines.coupled", "CoupledSimulation"),
    "RunOptions": ("casvoice.engines", "RunOptions"),
    "ProgressBar": ("casvoice.progress", "ProgressBar"),
    # the NumPy oracle the engines are tested against: its own algorithm and signature
    "simulate_reference": ("casvoice.engines.reference", "simulate_reference"),
    "continue_orbit": ("casvoice.continuation", "continue_orbit"),
    "continue_level_orbits": ("casvoice.continuation", "continue_level_orbits"),
    "coupled_orbit": ("casvoice.continuation", "coupled_orbit"),
    "continue_tube_orbits": ("casvoice.experiments", "continue_tube_orbits"),
    "fit_pulse": ("casvoice.inverse", "fit_pulse"),
    "fit_glottis": ("casvoice.inverse.glottis_fit", "fit_glottis"),
    "fit_recording": ("casvoice.inverse.recording_fit", "fit_recording"),
    "plot_recording_fit": ("casvoice.inverse.fit_plots", "plot_recording_fit"),
    "fit_area_function": ("casvoice.inverse.area_fit", "fit_area_function"),
    "plot_geometry": ("casvoice.tract.tract_plots", "plot_geometry"),
    "plot_pressure_modes": ("casvoice.tract.tract_plots", "plot_pressure_modes"),
    "plot_formant_table": ("casvoice.tract.tract_plots", "plot_formant_table"),
    "invert_stiffness": ("casvoice.inverse", "invert_stiffness"),
    "PRESETS": ("casvoice.presets", "PRESETS"),
    "STATE_NAMES": ("casvoice.parameters", "STATE_NAMES"),
    "THESIS_INITIAL_STATE": ("casvoice.parameters", "THESIS_INITIAL_STATE"),
    "GlottisParameters": ("casvoice.parameters", "GlottisParameters"),
    "Preset": ("casvoice.parameters", "Preset"),
    "get_preset": ("casvoice.presets", "get_preset"),
    "get_scheme": ("casvoice.engines", "get_scheme"),
    "Layout": ("casvoice.layout", "Layout"),
    "run_sweep": ("casvoice.sweeps", "run_sweep"),
    "straight_tube_sweep": ("casvoice.experiments", "straight_tube_sweep"),
    "regime_map": ("casvoice.experiments.regime_map", "regime_map"),
    "iaif": ("casvoice.analysis.iaif", "iaif"),
    "simulation_iaif": ("casvoice.analysis.iaif", "simulation_iaif"),
    "FantPulse": ("casvoice.analysis.pulses", "FantPulse"),
    "LFPulse": ("casvoice.analysis.pulses", "LFPulse"),
    "fant_fit": ("casvoice.analysis.pulses", "fant_fit"),
    # a recording's analysis, as the notebooks use it: casvoice.analysis.voice_quality and
    # .iaif are modules of the same name, so the functions are reached here, not there
    "read_audio": ("casvoice.analysis.audio", "read_audio"),
    "speech_iaif": ("casvoice.analysis.speech", "speech_iaif"),
    "voice_quality": ("casvoice.analysis.voice_quality", "voice_quality"),
    "spectrum": ("casvoice.analysis.spectra", "spectrum"),
    "flow_agreement": ("casvoice.analysis.iaif", "flow_agreement"),
    # deprecated aliases of simulate (they warn when called): not in __all__
    "simulate_glottis": ("casvoice.engines.run", "simulate_glottis"),
    "simulate_coupled": ("casvoice.engines.coupled", "simulate_coupled"),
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
    "ProgressBar",
    "PulseMetrics",
    "RunOptions",
    "Simulation",
    "continuation",
    "continue_level_orbits",
    "continue_orbit",
    "continue_tube_orbits",
    "coupled_orbit",
    "errors",
    "experiments",
    "fant_fit",
    "fit_area_function",
    "fit_glottis",
    "fit_pulse",
    "fit_recording",
    "flow_agreement",
    "fold_modes",
    "get_preset",
    "get_scheme",
    "iaif",
    "invert_stiffness",
    "periodic_orbit",
    "plot_fold_modes",
    "plot_formant_table",
    "plot_geometry",
    "plot_pressure_modes",
    "plot_recording_fit",
    "plots",
    "pulse_metrics",
    "read_audio",
    "regime_map",
    "run_sweep",
    "simulate",
    "simulate_reference",
    "simulation_iaif",
    "spectrum",
    "speech_iaif",
    "straight_tube_sweep",
    "sweeps",
    "tract",
    "voice_quality",
]
