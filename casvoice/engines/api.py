"""``simulate()``: one entry point for the glottis alone and the coupled model.

It takes a model (:class:`~casvoice.parameters.GlottisParameters`, a glottis
:class:`~casvoice.parameters.Preset`, a :class:`~casvoice.coupled.CoupledModel`) or a preset's
name, and returns a :class:`~.results.Simulation`; a coupled run returns its subclass
:class:`~.coupled.CoupledSimulation`, which adds the tract's signals under the same field names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import ParameterError
from ..parameters import GlottisParameters, Preset
from .run import Simulation, simulate_glottis
from .scheme import Scheme

if TYPE_CHECKING:
    from ..coupled import CoupledModel
    from .coupled import CoupledSimulation


def simulate(
    model: GlottisParameters | Preset | CoupledModel | str = "glottis",
    duration: float = 0.5,
    dt: float = 2e-5,
    scheme: str | Scheme = "thesis",
    x0=None,
    *,
    initial_mode: str | None = None,
    flow_cutoff: str | None = None,
    compile: bool | None = None,
    strict: bool = True,
    progress: bool | None = None,
    every: int = 1,
    observe=None,
    state=None,
) -> Simulation | CoupledSimulation:
    """Simulate a model for ``duration`` seconds with steps of ``dt`` seconds.

    model : glottis parameters, a preset or its name (``casvoice presets``), or a coupled model
    scheme : ``"thesis"`` (spec §4) or ``"accurate"`` (switches located inside the step)
    x0 : initial 9-state of the glottis (m, m/s); default the model's. For a coupled model,
        pass ``model.with_(initial_state=...)`` instead.
    initial_mode : ``"open"``, ``"closed"``, or None to take it from the state (ΔW1 > ε)
    every : keep every ``every``-th step (long runs); ``observe``: full-rate analysis of
        each chunk, e.g. :class:`casvoice.analysis.metrics.PulseMetricsObserver`
    state : a :class:`~.results.RunState` to continue from (another run's ``final_state``),
        or its ``to_json()`` dict: a run split in two equals the unbroken one to rounding. A
        coupled model continues a coupled state only (a glottis-alone state has no tract)
    flow_cutoff : ``"eps"`` or ``"zero"``; None: the model's (``"eps"`` but for a coupled model
        with the reference conventions)

    Bad arguments raise :class:`~casvoice.errors.ParameterError` naming them. A run is
    estimated before it starts and refused if it needs more memory than its budget: half
    the memory available, or ``CASVOICE_MEMORY_BUDGET`` bytes (see
    :func:`~.driver.memory_budget`); the error names the duration and ``every`` that fit.

    See :func:`~.run.simulate_glottis` for the other arguments.
    """
    kw = dict(initial_mode=initial_mode, flow_cutoff=flow_cutoff, compile=compile,
              strict=strict, progress=progress, every=every, observe=observe, state=state)
    if isinstance(model, str):
        from ..presets import get_preset

        model = get_preset(model)
    if isinstance(model, (GlottisParameters, Preset)):
        kw["flow_cutoff"] = flow_cutoff or "eps"
        return simulate_glottis(model, duration, dt, scheme, x0, **kw)
    # The coupled engine (and the tract, SciPy's linear algebra) only when needed: the glottis
    # alone starts ~0.3 s faster from the shell.
    from ..coupled import CoupledModel
    from .coupled import simulate_coupled

    if isinstance(model, CoupledModel):
        if x0 is not None:
            raise ParameterError("x0 is not an argument for a coupled model; use "
                                 "model.with_(initial_state=x0)")
        return simulate_coupled(model, duration, dt, scheme, **kw)
    raise ParameterError(f"simulate takes GlottisParameters, a Preset, a CoupledModel or a "
                         f"preset name, got {type(model).__name__}")
