"""The glottis engine: its step functions, its compiled chunks and its run.

The schemes (:mod:`.thesis`, :mod:`.accurate`, found by name with
:func:`~.scheme.get_scheme`) define one step as SX expressions of the carried state ``z`` and
the inputs ``p = (parameters, Δt)`` (layout :data:`~.scheme.STEP_INPUTS`); this module
freezes it into a ``casadi.Function`` with named slots, iterates it in chunks of steps,
compiles it once per model structure (cached on disk), and checks each chunk for divergence
and for the scheme's step condition before continuing, so a bad run stops early with a
specific error (the driver: :mod:`.driver`; the results: :mod:`.results`).
:func:`~casvoice.engines.simulate` runs it (the glottis alone); the coupled engine
(:mod:`.coupled`) uses the same driver.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import ParameterError
from ..parameters import THESIS_INITIAL_STATE, GlottisParameters, Preset
from ..presets import get_preset
from . import accurate, thesis  # noqa: F401  (registers the schemes)
from .compile import recipe_compiled, unrolled_chunk
from .driver import (
    RunOptions,
    check_memory,
    check_run_arguments,
    initial_outputs,
    resolve_initial_mode,
    run_chunks,
    run_options,
    state_after,
    warn_deprecated,
    with_run_options,
)
from .results import RunState, Simulation, run_state, simulation_from
from .scheme import STEP_INPUTS, STEP_OUTPUTS, Scheme, get_scheme, scheme_names

__all__ = ["SCHEMES", "STEPS_INNER", "N_OUTER", "RunState", "Simulation", "branched_step_function",
           "chunk_function", "step_function"]

#: The registered scheme names.
SCHEMES = scheme_names()
Y = STEP_OUTPUTS
# Steps per compiled call = STEPS_INNER * N_OUTER: STEPS_INNER branched steps inlined into one
# MX graph, iterated N_OUTER times by mapaccum. Branched, because an SX if_else evaluates
# both sides: both force laws, and the switch search, on every step (thesis 0.46 → 0.33
# µs/step, accurate 2.9 → 0.32 µs/step).
STEPS_INNER, N_OUTER = 250, 8

_FUNCTION_CACHE: dict = {}


def _parameter_symbols():
    p = ca.SX.sym("p", STEP_INPUTS.size)
    return p, G.unpack(p[STEP_INPUTS["params"]]), p[STEP_INPUTS["dt"]]


def step_function(scheme: str | Scheme, flow_cutoff: str = "eps") -> ca.Function:
    """The frozen one-step SX function ``step(z, p) -> (z_next, y)`` of a scheme: ``z`` in
    the scheme's layout ``scheme.z``, ``p`` in :data:`~.scheme.STEP_INPUTS`, ``y`` in
    :data:`~.scheme.STEP_OUTPUTS`."""
    sch = get_scheme(scheme)
    key = ("step", sch.name, flow_cutoff)
    if key not in _FUNCTION_CACHE:
        p, P, dt = _parameter_symbols()
        z, z_next, y = sch.build_step(P, dt, flow_cutoff=flow_cutoff)
        # cse: the RK stages rebuild identical subexpressions (M, K, coefficients); CSE halves
        # the instruction count.
        _FUNCTION_CACHE[key] = ca.Function(
            f"glottis_{sch.name}_{flow_cutoff}_step", [z, p], [z_next, y],
            ["z", "p"], ["z_next", "y"], {"cse": True}
        )
    return _FUNCTION_CACHE[key]


def branched_step_function(scheme: str | Scheme = "thesis", flow_cutoff: str = "eps") -> ca.Function:
    """The step as an MX function over CasADi conditionals (``scheme.branched_step``): only
    the taken branch runs; same slots and results as :func:`step_function`."""
    sch = get_scheme(scheme)
    sch.check_flow_cutoff(flow_cutoff)
    key = ("branched", sch.name, flow_cutoff)
    if key not in _FUNCTION_CACHE:
        p, P, dt = _parameter_symbols()
        z = ca.SX.sym("z", sch.z.size)
        call = sch.branched_step(z, p, P, dt, flow_cutoff=flow_cutoff,
                                 prefix=f"glottis_{sch.name}_{flow_cutoff}")
        zm, pm = ca.MX.sym("z", sch.z.size), ca.MX.sym("p", p.shape[0])
        z_next, y, _ = call(zm, pm)
        _FUNCTION_CACHE[key] = ca.Function(f"glottis_{sch.name}_{flow_cutoff}_branched",
                                           [zm, pm], [z_next, y], ["z", "p"], ["z_next", "y"])
    return _FUNCTION_CACHE[key]


def chunk_function(scheme: str | Scheme, flow_cutoff: str = "eps", compile: bool | None = None):
    """``(F, compiled)``: ``F(z, p) -> (z, Y, Z)`` runs one chunk of ``STEPS_INNER * N_OUTER``
    steps of the branched step, ``STEPS_INNER`` calls inlined, iterated by ``mapaccum``;
    ``Z`` holds the carried state every ``STEPS_INNER`` steps (to find the state at any
    step: :func:`state_after`)."""
    scheme = get_scheme(scheme).name
    key = ("chunk", scheme, flow_cutoff, compile)
    if key not in _FUNCTION_CACHE:
        recipe = f"glottis-chunk:{scheme}:{flow_cutoff}:{STEPS_INNER}:{N_OUTER}"

        def build():
            step = branched_step_function(scheme, flow_cutoff)
            return unrolled_chunk(step, STEPS_INNER, N_OUTER,
                                  f"{step.name()}_{STEPS_INNER}x{N_OUTER}", snapshots=True)

        _FUNCTION_CACHE[key] = recipe_compiled(recipe, build, compile)
    return _FUNCTION_CACHE[key]


def _simulate_glottis(params: GlottisParameters | Preset, duration: float, dt: float,
                      scheme: str | Scheme, x0, opts: RunOptions) -> Simulation:
    """The glottis engine behind :func:`~casvoice.engines.simulate`, whose arguments these
    are (``opts``: its keyword options): the glottis alone (lumped flow constants) from
    ``x0``, or from ``opts.state``; ``params`` already a GlottisParameters or a glottis
    Preset; ``flow_cutoff`` None is ``"eps"``."""
    initial_mode, state, every, observe = opts.initial_mode, opts.state, opts.every, opts.observe
    flow_cutoff = opts.flow_cutoff or "eps"
    if opts.tract_basis != "auto":
        raise ParameterError(f"tract_basis={opts.tract_basis!r} is for a coupled model: the "
                             "glottis alone has no tract")
    if isinstance(params, Preset):
        default = params.initial_state if state is None else None
        params, x0 = params.parameters, (default if x0 is None else x0)
    params = params.validated()
    sch = get_scheme(scheme)
    if state is not None:
        if x0 is not None or initial_mode is not None:
            raise ParameterError("give either a state to continue from, or x0/initial_mode")
        z = run_state(state, sch).glottis_z(sch)
        x0, mode0, t0 = z[sch.z["x"]], float(z[sch.z["mode"]]), float(z[sch.z["t"]])
    x0 = np.asarray(THESIS_INITIAL_STATE if x0 is None else x0, dtype=float)
    check_run_arguments(x0, dt, duration, sch, flow_cutoff, every=every, observe=observe,
                        progress=opts.progress)
    check_memory("simulate", duration, dt, every, Y.size, state_size=sch.z.size,
                 steps_inner=STEPS_INNER, n_outer=N_OUTER, observe=observe)
    if opts.strict:
        sch.check_step_size(dt, params)

    t_start = time.perf_counter()
    F, compiled = chunk_function(sch, flow_cutoff, opts.compile)
    if state is None:
        mode0, t0 = resolve_initial_mode(x0, params, initial_mode), 0.0
        z = sch.initial_z(x0, t0, mode0)
    p = STEP_INPUTS.pack(params=params.vector(), dt=dt)
    Yall, n, _, (Z,), dec = run_chunks(F, z, [p], initial_outputs(x0, mode0, t0), duration, dt,
                                       params, sch, opts.strict, opts.progress, every=every,
                                       observe=observe, t0=t0)
    steps = n if dec is None else dec["steps"]
    z_end = state_after(steps, z, Z, STEPS_INNER, lambda: branched_step_function(sch, flow_cutoff),
                        [p])
    return simulation_from(Yall[:, : n + 1], params, dt, sch, time.perf_counter() - t_start,
                           compiled, flow_cutoff, decimated=dec, every=every,
                           final_state=RunState(sch.name, z_end, float(dt)))


@with_run_options
def simulate_glottis(params: GlottisParameters | Preset | str = "glottis", duration: float = 0.5,
                     dt: float = 2e-5, scheme: str | Scheme = "thesis", x0=None,
                     **options) -> Simulation:
    """Deprecated (removed in the next release): :func:`casvoice.simulate` with the same
    arguments, for the glottis alone (``params``: GlottisParameters, a glottis Preset or its
    name; anything else is refused, as before). Emits a DeprecationWarning."""
    warn_deprecated("simulate_glottis", "casvoice.simulate(params, ...) with the same arguments")
    opts = run_options("simulate_glottis", options)
    if isinstance(params, str):
        params = get_preset(params)
    if not isinstance(params, (GlottisParameters, Preset)):
        raise ParameterError(f"simulate_glottis needs GlottisParameters, a glottis preset or its "
                             f"name, got {type(params).__name__}")
    return _simulate_glottis(params, duration, dt, scheme, x0, opts)
