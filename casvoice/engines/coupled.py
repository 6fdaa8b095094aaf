"""The coupled glottis + Webster tract, one compiled graph (spec §6).

One step: the (branched) glottis step of the chosen engine with the supraglottal pressure
p_c = gain · μ_1 (gain 0 in feed-forward; held over the step by the thesis scheme,
extrapolated linearly by the accurate one), then the tract step over the step actually taken,
driven by v_o: Crank–Nicolson (3.19) with the trapezoidal load for the thesis scheme, the
L-stable TR-BDF2 for the accurate one (``scheme.tract_method``, :mod:`.tract_step`). A full
step uses LDLᵀ factors precomputed for Δt (no division) and a blocked substitution
(:func:`.tract_step.block_solve`); a shortened switching step of the thesis scheme
refactorises inside the graph. Branches sit
behind CasADi conditionals, so only the taken one runs. Long runs of the accurate scheme
step the TR-BDF2 tract in its eigenbasis instead (:mod:`.modal_step`, :func:`use_modal`):
the same discrete map at about half the cost a step.

Chunks are unrolled MX graphs of step calls (the tract's ~900 constant inputs are passed by
pointer, not copied per step as ``mapaccum`` would), nested in an outer ``mapaccum``.
Geometry, parameters and initial state are inputs: one compiled function per
(scheme, N) serves every tube, parameter set and feedback setting.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from .._generated import webster as W
from ..coupled_model import CoupledModel
from ..errors import ParameterError
from ..layout import Layout
from ..presets import get_preset
from ..tract.fem import TractSystem, mouth_velocity
from ..tract.steps import get_tract_method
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
from .modal_step import (
    basis,
    modal_inputs,
    modal_layout,
    modal_pieces,
    modal_state_layout,
    to_modal,
    to_nodal,
)
from .results import RunState, Simulation, run_state, simulation_from
from .run import N_OUTER, STEPS_INNER
from .scheme import STEP_INPUTS, STEP_OUTPUTS, Scheme, get_scheme
from .sx import data_inputs
from .tract_step import tract_inputs, tract_layout, tract_step

#: Per-step outputs: the glottis' (:data:`~.scheme.STEP_OUTPUTS`), then the supraglottal
#: pressure μ_1 (Pa), the mouth pressure μ_{N+1} (Pa) and the mouth particle velocity (m/s).
Y = STEP_OUTPUTS.then("p_c", "p_mouth", "v_mouth")
#: Inputs ``p``: the glottis step's, then the factor on μ_1 that gives p_c (0: feed-forward).
P_LAYOUT = STEP_INPUTS.then("pc_gain")

_CACHE: dict = {}


@functools.lru_cache(maxsize=32)  # read at every renormalisation of a tangent run
def state_layout(scheme: Scheme, n: int) -> Layout:
    """The coupled carried state: the scheme's glottis state, the tract's ξ and σ = μ + (2ρ/Δt) ξ
    at its ``n`` nodes, and whatever else the scheme carries (``scheme.coupled_carry``)."""
    return scheme.z.then(("xi", n), ("sigma", n), *scheme.coupled_carry)


def initial_state(scheme: Scheme, zg: np.ndarray, n: int) -> np.ndarray:
    """Carried state of the coupled step: glottis ``zg`` and the tract at rest (ξ = σ = 0)."""
    return np.concatenate([zg, np.zeros(2 * n), scheme.coupled_carry_initial(zg)])


@dataclass(frozen=True)
class StepPieces:
    """The coupled step's two halves (:func:`step_pieces`): ``glottis(z, p) -> (zg_next, y,
    shortened)`` (MX in, MX out: the scheme's branched glottis step; ``shortened`` nonzero
    where the step stops at a located switch), and the tract's ``tract_full`` and
    ``tract_short``, each ``(z, zg_next, y, q) -> (z_next, y_out)``: the full step with the
    precomputed factors, and the step of the length h = y_t − z_t that refactorises."""

    glottis: object
    tract_full: ca.Function
    tract_short: ca.Function


def step_function(scheme: str | Scheme, n: int, flow_cutoff: str = "eps") -> ca.Function:
    """``step(z, p, q) -> (z_next, y)``: ``z`` in :func:`state_layout`, ``p`` in
    :data:`P_LAYOUT`, ``q`` in :func:`~.tract_step.tract_layout`, ``y`` in :data:`Y`.

    Built from SX functions that all take the whole carried state by pointer (MX slicing
    would copy ~230 numbers a step): the scheme's branched glottis step with
    p_c = gain · μ_1 taken over the step as the scheme says (``scheme.coupled_pc``: held by
    the thesis scheme, as the reference algorithm does; extrapolated linearly by the accurate
    one, which keeps the coupling second order), and the tract's full and shortened steps
    behind a conditional (:func:`step_pieces`).
    """
    sch = get_scheme(scheme)
    key = ("step", sch.name, n, flow_cutoff)
    if key in _CACHE:
        return _CACHE[key]
    _CACHE[key] = _joined_step(step_pieces(sch, n, flow_cutoff),
                               f"coupled_{sch.name}_{flow_cutoff}_{n}", "tract",
                               state_layout(sch, n).size, tract_layout(n).size)
    return _CACHE[key]


def _joined_step(pieces: StepPieces, name: str, tract_name: str, nz: int, nq: int
                 ) -> ca.Function:
    """The step ``(z, p, q) -> (z_next, y)`` of ``pieces``: the glottis half, then the tract's
    shortened or full step behind a conditional (the glottis' ``shortened`` picks)."""
    tract = ca.Function.if_else(tract_name, pieces.tract_short, pieces.tract_full)
    zm, pm, qm = ca.MX.sym("z", nz), ca.MX.sym("p", P_LAYOUT.size), ca.MX.sym("q", nq)
    zg_n, y, shortened = pieces.glottis(zm, pm)
    z_next, y_out = tract(shortened, zm, zg_n, y, qm)
    return ca.Function(name, [zm, pm, qm], [z_next, y_out], ["z", "p", "q"], ["z_next", "y"])


def step_pieces(scheme: str | Scheme, n: int, flow_cutoff: str = "eps") -> StepPieces:
    """The pieces :func:`step_function` joins (:class:`StepPieces`), built once."""
    sch = get_scheme(scheme)
    key = ("pieces", sch.name, n, flow_cutoff)
    if key in _CACHE:
        return _CACHE[key]
    ZL = state_layout(sch, n)
    QL = tract_layout(n)
    z = ca.SX.sym("z", ZL.size)
    # The tract carries σ = μ + (2ρ/Δt) ξ, so μ_1 = σ_1 − (2ρ/Δt) ξ_1.
    glottis = _glottis_piece(sch, z, ZL, lambda P, dt: z[ZL["sigma"]][0]
                             - 2 * P.rho / dt * z[ZL["xi"]][0], flow_cutoff)
    xi, sigma = z[ZL["xi"]], z[ZL["sigma"]]

    zgn = ca.SX.sym("zg_next", sch.z.size)
    yg = ca.SX.sym("y", STEP_OUTPUTS.size)
    q = ca.SX.sym("q", QL.size)
    h = yg[STEP_OUTPUTS["t"]] - z[ZL["t"]]  # the step actually taken (shortened at a switch)
    v_old, v_new = z[ZL["v_o"]], zgn[sch.z["v_o"]]
    carry = sch.coupled_carry_next(sigma[0] - q[QL["c_sigma"]] * xi[0], z, ZL)
    outs = []
    for factored in (False, True):
        if factored and get_tract_method(sch.tract_method).staged:
            # in MX, so that its stages are calls of one compiled function (see .tract_step)
            outs.append(_staged_full_tract(sch, n, ZL, QL))
            continue
        xi_n, sigma_n, mu_ends = tract_step(xi, sigma, v_old, v_new, h, q, n, factored,
                                             sch.tract_method)
        v_mouth = mouth_velocity(xi_n[n - 2], xi_n[n - 1], q[QL["ds_last"]])
        outs.append(
            ca.Function(
                f"tract_{'full' if factored else 'short'}",
                [z, zgn, yg, q],
                [ca.vertcat(zgn, xi_n, sigma_n, *carry), ca.vertcat(yg, mu_ends, v_mouth)],
                data_inputs(4, (3,)),  # q: the tract's precomputed arrays
            )
        )
    _CACHE[key] = StepPieces(glottis, tract_full=outs[1], tract_short=outs[0])
    return _CACHE[key]


def _glottis_piece(sch: Scheme, z, layout: Layout, mu1_of, flow_cutoff: str):
    """The scheme's branched glottis step on the carried SX state ``z`` (``layout``) with
    p_c = gain · μ_1 taken over the step as the scheme says (``scheme.coupled_pc``);
    ``mu1_of(P, dt)`` reads μ_1 (Pa) from ``z``."""
    ps = ca.SX.sym("p", P_LAYOUT.size)
    P = G.unpack(ps[P_LAYOUT["params"]])
    dt = ps[P_LAYOUT["dt"]]
    p_c = sch.coupled_pc(ps[P_LAYOUT["pc_gain"]], mu1_of(P, dt), z, layout)
    return sch.branched_step(z, ps, P, dt, p_c, flow_cutoff, prefix="glottis")


def modal_step_function(scheme: str | Scheme, n: int, flow_cutoff: str = "eps") -> ca.Function:
    """``step(z, p, q) -> (z_next, y)`` as :func:`step_function`, with the tract in its
    eigenbasis (:mod:`.modal_step`): ``z`` in :func:`.modal_step.modal_state_layout`, ``q``
    in :func:`.modal_step.modal_layout`. The TR-BDF2 schemes' simulations run it."""
    sch = get_scheme(scheme)
    key = ("modal-step", sch.name, n, flow_cutoff)
    if key in _CACHE:
        return _CACHE[key]
    _CACHE[key] = _joined_step(modal_step_pieces(sch, n, flow_cutoff),
                               f"coupled_modal_{sch.name}_{flow_cutoff}_{n}", "modal_tract",
                               modal_state_layout(sch, n).size, modal_layout(n).size)
    return _CACHE[key]


def modal_step_pieces(scheme: str | Scheme, n: int, flow_cutoff: str = "eps") -> StepPieces:
    """The pieces of :func:`modal_step_function` (:class:`StepPieces` on the modal state
    and inputs of :mod:`.modal_step`), built once."""
    sch = get_scheme(scheme)
    key = ("modal-pieces", sch.name, n, flow_cutoff)
    if key not in _CACHE:
        ML = modal_state_layout(sch, n)
        z = ca.SX.sym("z", ML.size)
        glottis = _glottis_piece(sch, z, ML, lambda P, dt: z[ML["mu1"]], flow_cutoff)
        full, short = modal_pieces(sch, n)
        _CACHE[key] = StepPieces(glottis, tract_full=full, tract_short=short)
    return _CACHE[key]


def _staged_full_tract(sch: Scheme, n: int, ZL: Layout, QL: Layout) -> ca.Function:
    """The full tract step of a staged method (TR-BDF2) as an MX function with the inputs
    and outputs of the SX ``tract_full``: the scalars and the few vector operations around
    the stages in MX, the stages calls of :func:`.tract_step.stage_function`."""
    z = ca.MX.sym("z", ZL.size)
    zgn = ca.MX.sym("zg_next", sch.z.size)
    yg = ca.MX.sym("y", STEP_OUTPUTS.size)
    q = ca.MX.sym("q", QL.size)
    xi, sigma = z[ZL["xi"]], z[ZL["sigma"]]
    h = yg[STEP_OUTPUTS["t"]] - z[ZL["t"]]
    xi_n, sigma_n, mu_ends = tract_step(xi, sigma, z[ZL["v_o"]], zgn[sch.z["v_o"]], h, q, n,
                                        True, sch.tract_method)
    carry = sch.coupled_carry_next(sigma[0] - q[QL["c_sigma"]] * xi[0], z, ZL)
    v_mouth = mouth_velocity(xi_n[n - 2], xi_n[n - 1], q[QL["ds_last"]])
    return ca.Function("tract_full", [z, zgn, yg, q],
                       [ca.vertcat(zgn, xi_n, sigma_n, *carry), ca.vertcat(yg, mu_ends, v_mouth)],
                       {"is_diff_in": [True, True, True, False]})


def chunk_function(
    scheme: str,
    n: int,
    flow_cutoff: str = "eps",
    compile: bool | None = None,
    steps_inner: int = STEPS_INNER,
    n_outer: int = N_OUTER,
    modal: bool = False,
):
    """``(F, compiled)``; ``F(z, p, q) -> (z, Y, Z)`` runs ``steps_inner * n_outer`` steps;
    ``Z`` holds the carried state every ``steps_inner`` steps. ``modal``: of
    :func:`modal_step_function` (z and q in its layouts), else of :func:`step_function`."""
    scheme = get_scheme(scheme).name
    key = ("chunk", scheme, n, flow_cutoff, compile, steps_inner, n_outer, modal)
    if key in _CACHE:
        return _CACHE[key]
    recipe = (f"coupled-chunk:{scheme}:{n}:{flow_cutoff}:{steps_inner}:{n_outer}"
              + (":modal" if modal else ""))

    def build():
        step = (modal_step_function if modal else step_function)(scheme, n, flow_cutoff)
        # The state after every inner chunk comes out too: decimated snapshots, for free.
        return unrolled_chunk(step, steps_inner, n_outer,
                              f"{step.name()}_{steps_inner}x{n_outer}", snapshots=True)

    # a sweep's worker: the parent built this chunk and hands its library down
    _CACHE[key] = recipe_compiled(recipe, build, compile)
    return _CACHE[key]


@dataclass
class CoupledSimulation(Simulation):
    """A :class:`Simulation` of the coupled model plus the tract's signals (SI units).

    p_c : supraglottal pressure μ_1 (Pa); p_mouth : mouth pressure μ_{N+1} (Pa);
    v_mouth : mouth particle velocity (m/s); system : the assembled tract; ``end``: the
    tract state (xi, mu) at time ``end["t"]``, the last step of the run (at or just before the
    requested end), with the acoustic work supplied/dissipated up to then (J);
    ``final_state``: the whole carried state there, to continue the run (``state=``).
    """

    p_c: np.ndarray = None
    p_mouth: np.ndarray = None
    v_mouth: np.ndarray = None
    system: TractSystem = None
    model: CoupledModel = None
    end: dict = None  # state and work totals at the end of the last computed chunk
    snapshots: dict = None  # tract state every STEPS_INNER steps: t (s), xi, mu (n_snap, N+1)
    tract_basis: str = None  # how the tract was stepped: "nodal", or "modal" (use_modal)

    @property
    def mouth_flow(self) -> np.ndarray:
        """Mouth volume flow A(L) v_mouth (m³/s)."""
        return self.system.area[-1] * self.v_mouth


@dataclass(frozen=True)
class BoundRun:
    """A coupled model bound to a step: what its compiled steps read, packed once — the
    engine's runs and the periodic orbits' sections (:mod:`casvoice.continuation.
    coupled_orbits`) both start from it, so that the two never pack the model differently.

    model; system : its assembled tract; dt : the step (s); tract_method : the tract step's
    name; p : the step's input vector (:data:`P_LAYOUT`); q : the tract's
    (:func:`~.tract_step.tract_layout`)."""

    model: CoupledModel
    system: TractSystem
    dt: float
    tract_method: str
    p: np.ndarray
    q: np.ndarray

    @property
    def n(self) -> int:
        """The tract's nodes, N + 1."""
        return self.system.n_elements + 1


def bind(model: CoupledModel, dt: float, tract_method: str, system: TractSystem | None = None
         ) -> BoundRun:
    """:class:`BoundRun` of ``model`` with step ``dt`` (s) and the tract step
    ``tract_method`` (``system``: its tract if already assembled)."""
    system = model.system() if system is None else system
    p = P_LAYOUT.pack(params=model.parameters.vector(), dt=dt, pc_gain=model.pc_gain())
    return BoundRun(model, system, float(dt), str(tract_method), p,
                    tract_inputs(system, dt, tract_method))


def _simulate_coupled(model: CoupledModel, duration: float, dt: float, scheme: str | Scheme,
                      opts: RunOptions) -> CoupledSimulation:
    """The coupled engine behind :func:`~casvoice.engines.simulate`, whose arguments these
    are (``opts``: its keyword options): glottis + tract from ``model.initial_state`` with the
    tract at rest, or from ``opts.state`` (of the same scheme; the tract's state is mapped
    through normalised arc length, so a run on one tube can continue on another);
    ``flow_cutoff`` None takes the model's (``"zero"`` with its reference conventions)."""
    initial_mode, state, every, observe = opts.initial_mode, opts.state, opts.every, opts.observe
    params = model.parameters.validated()
    flow_cutoff = model.flow_cutoff if opts.flow_cutoff is None else opts.flow_cutoff
    sch = get_scheme(scheme)
    system = model.system()
    n = system.n_elements + 1
    if state is not None:
        if initial_mode is not None:
            raise ParameterError("give either a state to continue from, or initial_mode")
        z = coupled_z_from(run_state(state, sch, coupled=True), sch, system, dt, params.rho)
        ZL = state_layout(sch, n)
        x0, t_begin = z[ZL["x"]], float(z[ZL["t"]])
    else:
        x0, t_begin = np.asarray(model.initial_state, dtype=float), 0.0
    check_run_arguments(x0, dt, duration, sch, flow_cutoff, every=every, observe=observe,
                        progress=opts.progress)
    modal = use_modal(sch, system, round(duration / dt), opts.tract_basis)
    # the snapshots are held three times at the end: per chunk, concatenated, as ξ and μ
    # (and once more in the modal coordinates)
    check_memory("simulate_coupled", duration, dt, every, Y.size,
                 state_size=state_layout(sch, n).size, steps_inner=STEPS_INNER,
                 n_outer=N_OUTER, observe=observe, snapshot_copies=4.0 if modal else 3.0)
    if opts.strict:
        sch.check_step_size(dt, params, tract_f1_hz=model.tract_f1_hz())
    t0 = time.perf_counter()
    F, compiled = chunk_function(sch, n, flow_cutoff, opts.compile, modal=modal)
    if state is None:
        mode0 = resolve_initial_mode(x0, params, initial_mode)
        z = initial_state(sch, sch.initial_z(x0, 0.0, mode0), n)
    run = bind(model, dt, sch.tract_method, system)
    p, q = run.p, run.q
    y0 = initial_column(z, sch, system, dt, params.rho)
    work = TractWork(system)

    def observed(Yk):
        work(Yk)
        if observe is not None:
            observe(Yk)

    if modal:  # the run in modal coordinates; its snapshots back in the nodal ones
        qm = modal_inputs(system, dt)
        z_run, inputs = to_modal(z, state_layout(sch, n), sch, system, dt, params.rho, qm), [p, qm]
    else:
        z_run, inputs = z, [p, q]
    Y_all, n_keep, _, (Z,), dec = run_chunks(
        F, z_run, inputs, y0, duration, dt, params, sch, opts.strict, opts.progress,
        label="coupled", every=every, observe=observed, t0=t_begin,
    )
    if modal:
        Z = to_nodal(Z, state_layout(sch, n), sch, system, dt, params.rho, qm)
    steps = n_keep if dec is None else dec["steps"]
    z_end = state_after(steps, z, Z, STEPS_INNER, lambda: step_function(sch, n, flow_cutoff),
                        [p, q])
    sim = coupled_simulation(model, sch, dt, Y_all[:, : n_keep + 1], Z, z_end,
                             t_begin + duration, work, time.perf_counter() - t0, compiled,
                             flow_cutoff, decimated=dec, every=every)
    sim.tract_basis = "modal" if modal else "nodal"
    return sim


#: ``tract_basis="auto"`` runs the modal tract step (:mod:`.modal_step`) from this many steps
#: on: its basis (one eigendecomposition, ~30 ms for N = 100, kept with the tract) is then
#: paid back by the cheaper steps (~0.5 µs saved a step). Shorter runs (a sweep's points)
#: take the nodal step, whose factors cost ~0.1 ms.
MODAL_MIN_STEPS = 50_000
TRACT_BASES = ("auto", "modal", "nodal")


def use_modal(scheme: Scheme, system: TractSystem, steps: float, tract_basis: str = "auto"
              ) -> bool:
    """Whether a run of ``steps`` steps of ``scheme`` on ``system`` takes the modal tract step:
    ``tract_basis`` ``"nodal"`` never, ``"modal"`` always (a ParameterError where the scheme's
    tract step is not TR-BDF2 or the tract has no usable eigenbasis), ``"auto"`` for the
    TR-BDF2 tract from :data:`MODAL_MIN_STEPS` on where the basis exists. The two agree to
    ~1e-11 a step and 2e-11 over a run's first 2000 steps (``tests/test_tract_modal.py``)."""
    if tract_basis not in TRACT_BASES:
        raise ParameterError(f"tract_basis must be one of {', '.join(TRACT_BASES)}, got "
                             f"{tract_basis!r}")
    if tract_basis == "nodal":
        return False
    if scheme.tract_method != "trbdf2":
        if tract_basis == "modal":
            raise ParameterError(f"tract_basis='modal' needs the TR-BDF2 tract (the accurate "
                                 f"scheme); the {scheme.name} scheme steps it with "
                                 f"{scheme.tract_method!r}")
        return False
    if tract_basis == "auto" and steps < MODAL_MIN_STEPS:
        return False
    try:
        basis(system)
    except ParameterError:
        if tract_basis == "modal":
            raise
        return False
    return True


def initial_column(z: np.ndarray, scheme: Scheme, system: TractSystem, dt: float,
                   rho: float) -> np.ndarray:
    """The outputs (:data:`Y`) of the carried state ``z`` itself: a run's first column (no
    switch, ddW1 0; μ from σ = μ + (2ρ/Δt) ξ)."""
    ZL = state_layout(scheme, system.n_elements + 1)
    xi0 = z[ZL["xi"]]
    mu0 = z[ZL["sigma"]] - 2 * rho / dt * xi0
    x0, mode0, t0 = z[ZL["x"]], float(z[ZL["mode"]]), float(z[ZL["t"]])
    return np.concatenate([initial_outputs(x0, mode0, t0),
                           [mu0[0], mu0[-1],
                            mouth_velocity(xi0[-2], xi0[-1], system.arrays.ds_last)]])


def coupled_simulation(model: CoupledModel, scheme: Scheme, dt: float, Yr: np.ndarray,
                       Z: np.ndarray, z_end: np.ndarray, t_stop: float, work: TractWork,
                       wall: float, compiled: bool, flow_cutoff, decimated=None,
                       every: int = 1) -> CoupledSimulation:
    """The :class:`CoupledSimulation` of a run of ``model`` with step ``dt`` (s): ``Yr`` its
    outputs (:data:`Y` rows; the first point first, one column a step up to ``t_stop`` s),
    ``Z`` the carried states of its snapshots (one column each), ``z_end`` the carried state
    after its last step, ``work`` its acoustic work summed chunk by chunk, ``wall`` (s) and
    ``compiled`` its cost; ``decimated`` and ``every`` as :func:`run_chunks` gives them."""
    params = model.parameters
    system = model.system()
    ZL = state_layout(scheme, system.n_elements + 1)
    c_sigma = 2 * params.rho / dt
    return simulation_from(
        Yr,
        params,
        dt,
        scheme,
        wall,
        compiled,
        flow_cutoff,
        cls=CoupledSimulation,
        decimated=decimated,
        every=every,
        p_c=Yr[Y["p_c"]],
        p_mouth=Yr[Y["p_mouth"]],
        v_mouth=Yr[Y["v_mouth"]],
        system=system,
        model=model,
        snapshots=_snapshots(Z, ZL, c_sigma, t_stop),
        final_state=RunState(scheme.name, z_end, float(dt), system.n_elements + 1,
                             float(params.rho)),
        end=dict(
            t=float(z_end[ZL["t"]]),
            xi=z_end[ZL["xi"]],
            mu=z_end[ZL["sigma"]] - c_sigma * z_end[ZL["xi"]],
            work_supplied=work.supplied,
            work_dissipated=work.dissipated,
        ),
    )


@with_run_options
def simulate_coupled(model: CoupledModel | str, duration: float = 0.5, dt: float = 2e-5,
                     scheme: str | Scheme = "thesis", **options) -> CoupledSimulation:
    """Deprecated (removed in the next release): :func:`casvoice.simulate` with the same
    arguments, for a coupled model (``model``: a CoupledModel or the name of a coupled
    preset; anything else is refused, as before). Emits a DeprecationWarning."""
    warn_deprecated("simulate_coupled", "casvoice.simulate(model, ...) with the same arguments")
    opts = run_options("simulate_coupled", options)
    if isinstance(model, str):
        model = get_preset(model)
    if not isinstance(model, CoupledModel):
        raise ParameterError(f"simulate_coupled needs a CoupledModel or the name of a coupled "
                             f"preset, got {type(model).__name__}")
    return _simulate_coupled(model, duration, dt, scheme, opts)


def coupled_z_from(state: RunState, scheme: Scheme, system: TractSystem, dt: float,
                   rho: float) -> np.ndarray:
    """The coupled carried state to start a run from ``state``: its glottis part, and its
    tract (ξ, μ) mapped to this tract's nodes through the normalised arc length s/L (the
    identity with the same N; linear interpolation otherwise), σ rebuilt for this ``dt``. A
    state of the glottis alone starts the tract at rest."""
    n = system.n_elements + 1
    zg = state.glottis_z(scheme)
    if state.n_nodes is None:
        return initial_state(scheme, zg, n)
    SL = state_layout(scheme, state.n_nodes)
    old = state.z
    xi = old[SL["xi"]]
    mu = old[SL["sigma"]] - 2 * state.rho / state.dt * xi
    if state.n_nodes != n:
        u_old, u_new = np.linspace(0, 1, state.n_nodes), np.linspace(0, 1, n)
        xi, mu = np.interp(u_new, u_old, xi), np.interp(u_new, u_old, mu)
    ZL = state_layout(scheme, n)
    z = np.empty(ZL.size)
    z[: scheme.z.size] = zg
    z[ZL["xi"]] = xi
    z[ZL["sigma"]] = mu + 2 * rho / dt * xi
    carry = old[SL.size - len(scheme.coupled_carry): SL.size]
    for name, v in zip(scheme.coupled_carry, carry):
        z[ZL[name]] = v
    return z


def _snapshots(Z, ZL: Layout, c: float, t_stop: float) -> dict:
    """Decimated tract states from the chunk outputs (one every STEPS_INNER steps of a
    simulation) up to the time ``t_stop`` (s); μ recovered from the carried σ = μ + c ξ."""
    t = Z[ZL["t"]]
    keep = t <= t_stop * (1 + 1e-12)
    xi = Z[ZL["xi"], keep].T
    return {"t": t[keep], "xi": xi, "mu": Z[ZL["sigma"], keep].T - c * xi}


class TractWork:
    """Acoustic work (J) over every computed step, summed chunk by chunk from the outputs
    alone (see fem.step_work): supplied 2h μ̄_1 b̄_1 at the glottis end, dissipated
    2h μ̄ᵀ R μ̄ at the mouth. Each chunk is joined to the last step of the one before. Exact
    for the Crank–Nicolson tract (stored = supplied − dissipated); for TR-BDF2 the same
    trapezoidal sums, which then also exceed the stored energy by the scheme's own numerical
    loss (positive, ~1 % at Δt = 2e-5 s)."""

    def __init__(self, system: TractSystem):
        self.a_inlet, self.r = system.arrays.a_inlet, system.arrays.r_diag[-1]
        self.supplied = self.dissipated = 0.0
        self.last = None

    def __call__(self, Yk):
        rows = Yk[[Y["t"], Y["v_o"], Y["p_c"], Y["p_mouth"]]]
        if self.last is not None:
            rows = np.concatenate([self.last, rows], axis=1)
        self.last = rows[:, -1:].copy()
        t, v, m1, mN = rows
        h = np.diff(t)
        vbar = (v[1:] + v[:-1]) / 2
        self.supplied += float(np.sum(h * (m1[1:] + m1[:-1]) * W.inlet_load(self.a_inlet, vbar)))
        self.dissipated += float(np.sum(h * (self.r / 2) * (mN[1:] + mN[:-1]) ** 2))
