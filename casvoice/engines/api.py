"""``simulate()``: one entry point for the glottis alone and the coupled model.

It takes a model (:class:`~casvoice.parameters.GlottisParameters`, a glottis
:class:`~casvoice.parameters.Preset`, a :class:`~casvoice.coupled_model.CoupledModel`) or a preset's
name, and returns a :class:`~.results.Simulation`; a coupled run returns its subclass
:class:`~.coupled.CoupledSimulation`, which adds the tract's signals under the same field names.
Its keyword options are declared once (:class:`~.driver.RunOptions`) and handed to the engine
(:mod:`.run`, :mod:`.coupled`); ``simulate_glottis`` and ``simulate_coupled`` are deprecated
aliases that the library does not call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import ParameterError
from ..parameters import GlottisParameters, Preset
from ..presets import get_preset
from .driver import run_options, with_run_options
from .run import Simulation, _simulate_glottis
from .scheme import Scheme

if TYPE_CHECKING:
    from ..coupled_model import CoupledModel
    from .coupled import CoupledSimulation


@with_run_options
def simulate(
    model: GlottisParameters | Preset | CoupledModel | str = "glottis",
    duration: float = 0.5,
    dt: float = 2e-5,
    scheme: str | Scheme = "thesis",
    x0=None,
    **options,
) -> Simulation | CoupledSimulation:
    """Simulate a model for ``duration`` seconds with steps of ``dt`` seconds.

    Parameters
    ----------
    model : glottis parameters, a glottis preset or its name (``casvoice presets``), or a
        coupled model (or a coupled preset's name): glottis + tract from
        ``model.initial_state`` with the tract at rest
    duration : simulated time (s), at least one step
    dt : time step (s); each scheme refuses a step too long for it (``StepSizeError``)
    scheme : ``"thesis"`` (the thesis' algorithm: fixed-step RK4, the mode frozen in a step)
        or ``"accurate"`` (switches located inside the step), or a scheme object
    x0 : initial 9-state of the glottis (m, m/s); default the preset's, or the thesis'
        closed-glottis initial state. For a coupled model, pass ``model.with_(initial_state=...)``.

    Other Parameters
    ----------------
    initial_mode : ``"open"``, ``"closed"``, or None to take it from the initial state
        (ΔW1 > ε)
    flow_cutoff : ``"eps"`` (flow zero while ΔW1 ≤ ε) or ``"zero"`` (reference code: while
        ΔW1 ≤ 0); None: the model's (``"eps"`` but for a coupled model with the reference
        conventions)
    compile : force (True) or forbid (False) C compilation; default: compile when possible
    strict : raise :class:`~casvoice.errors.StepSizeError` when the step is too long for the
        scheme: the thesis scheme's condition on ΔW1 (checked as the run goes), the accurate
        scheme's resolution of the fastest linear oscillation (checked before it starts)
    progress : the caller's display; None or False (default): none; True: a bar on stderr;
        a :class:`~casvoice.progress.ProgressBar` (what the command line passes: the bar on a
        terminal, for runs longer than 2 s); or a callable ``progress(done, total)``, called
        after each chunk with the simulated time done and the duration (s)
    every : keep every ``every``-th step in the results (long runs: memory); the switch
        times are kept in full. Analysis of every step goes through ``observe``.
    observe : called with the full-rate outputs (rows :data:`~.scheme.STEP_OUTPUTS`, then for
        a coupled model those of :data:`~.coupled.Y`) of the initial point and of each
        chunk, e.g. :class:`casvoice.analysis.metrics.PulseMetricsObserver`
    state : a :class:`~.results.RunState` to continue from (another run's ``final_state``),
        or its ``to_json()`` dict (its time, state and mode; ``x0`` and ``initial_mode``
        must then be None); the run lasts ``duration`` from there, and a run split in two
        equals the unbroken one to rounding. A coupled model continues a coupled state only
        (a glottis-alone state has no tract); its tract's state is mapped through the
        normalised arc length, so a run on one tube can continue on another
    tract_basis : how a coupled model's TR-BDF2 tract (the accurate scheme's) is stepped:
        ``"nodal"`` (two tridiagonal solves a step), ``"modal"`` (in the tract's eigenbasis:
        one 2 × 2 update per mode, ~half the cost, after one eigendecomposition of ~30 ms
        per tract; :mod:`~.modal_step`), or ``"auto"``: modal from
        :data:`~.coupled.MODAL_MIN_STEPS` steps on, where the tract has a well-conditioned
        basis. The two agree to rounding (~1e-12 a step). The glottis alone has no tract:
        anything but ``"auto"`` is refused there.

    The keyword options above are declared in :class:`~.driver.RunOptions`. Bad arguments
    raise :class:`~casvoice.errors.ParameterError` naming them. Memory: before
    anything is done the run's allocations are estimated (the results, their pulse
    metrics, snapshots, switches, the observer's; :func:`~.driver.estimate_memory`) and a
    run that needs more than its budget is refused with a ParameterError naming the
    duration and the ``every`` that fit. The budget is half the memory available
    (MemAvailable of /proc/meminfo, or a container's limit), or the environment variable
    ``CASVOICE_MEMORY_BUDGET`` in bytes (``inf``: no limit; :func:`~.driver.memory_budget`).
    """
    opts = run_options("simulate", options)
    if isinstance(model, str):
        model = get_preset(model)
    if isinstance(model, (GlottisParameters, Preset)):
        return _simulate_glottis(model, duration, dt, scheme, x0, opts)
    # The coupled engine (and the tract, SciPy's linear algebra) only when needed: the glottis
    # alone starts ~0.3 s faster from the shell.
    from ..coupled_model import CoupledModel
    from .coupled import _simulate_coupled

    if isinstance(model, CoupledModel):
        if x0 is not None:
            raise ParameterError("x0 is not an argument for a coupled model; use "
                                 "model.with_(initial_state=x0)")
        return _simulate_coupled(model, duration, dt, scheme, opts)
    raise ParameterError(f"simulate takes GlottisParameters, a Preset, a CoupledModel or a "
                         f"preset name, got {type(model).__name__}")
