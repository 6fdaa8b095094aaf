"""The vocal tract (spec §5): geometry, Webster FEM with curvature, resonances, plots.

Pipeline: :mod:`.geometry` (constructors and name lookup of a TractGeometry; the class and
its CSV conversion in :mod:`.tube`, the CSV text format in :mod:`.tables`, imaging slices in
:mod:`.slices`, VocalTractLab in :mod:`.vtl`) → :mod:`.fem` (assembly (3.18)) with the time
steps of :mod:`.steps` (Crank–Nicolson (3.19) :data:`CN`, TR-BDF2 :data:`TR_BDF2`) →
:mod:`.resonances` (formants, pressure modes) → :mod:`.plots`.

Imports inside the package point one way (no cycles): tables ← tube ← {slices, vtl} ←
geometry; steps ← fem ← resonances ← plots (fem takes any object with ``nodal()``, steps
any object with the fields of ``TractArrays``).
"""

from .fem import (
    CNStepper,
    TractArrays,
    TractResponse,
    TractSystem,
    assemble,
    casadi_assembly,
    casadi_cn_step,
    cn_step,
    energy,
    ldl_factor,
    ldl_solve,
    outputs,
    simulate,
    step_work,
    tract_system,
)
from .geometry import (
    THESIS_INERTANCE,
    THESIS_INLET_AREA,
    NodalGeometry,
    TractGeometry,
    expansion,
    from_centerline,
    load,
    oe,
    read_csv,
    three_point_curvature,
    uniform,
    write_csv,
)
from .resonances import Resonances, dirichlet, formants, quarter_wave, resistive, resonances
from .slices import SliceResult, from_slices, process_slices
from .steps import CN, TR_BDF2, TRACT_METHODS, TractMethod, get_tract_method
from .vtl import from_vocaltractlab

__all__ = [
    "CN",
    "CNStepper",
    "NodalGeometry",
    "Resonances",
    "SliceResult",
    "THESIS_INERTANCE",
    "THESIS_INLET_AREA",
    "TRACT_METHODS",
    "TR_BDF2",
    "TractArrays",
    "TractGeometry",
    "TractMethod",
    "TractSystem",
    "assemble",
    "casadi_assembly",
    "casadi_cn_step",
    "cn_step",
    "dirichlet",
    "energy",
    "expansion",
    "formants",
    "from_centerline",
    "from_slices",
    "from_vocaltractlab",
    "get_tract_method",
    "ldl_factor",
    "ldl_solve",
    "load",
    "oe",
    "outputs",
    "process_slices",
    "quarter_wave",
    "read_csv",
    "resistive",
    "resonances",
    "TractResponse",
    "simulate",
    "step_work",
    "three_point_curvature",
    "tract_system",
    "uniform",
    "write_csv",
]
