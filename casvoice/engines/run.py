"""The glottis engine and the chunk driver that every engine runs on.

The schemes (:mod:`.thesis`, :mod:`.accurate`, found by name with
:func:`~.scheme.get_scheme`) define one step as SX expressions of the carried state ``z`` and
the inputs ``p = (parameters, Δt)`` (layout :data:`~.scheme.STEP_INPUTS`); this module
freezes it into a ``casadi.Function`` with named slots, iterates it in chunks of steps,
compiles it once per model structure (cached on disk), and checks each chunk for divergence
and for the scheme's step condition before continuing, so a bad run stops early with a
specific error. :func:`simulate_glottis` runs the glottis alone; the coupled engine
(:mod:`.coupled`) reuses the driver (:func:`run_chunks`, :func:`simulation_from`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import DivergenceError, ParameterError
from ..parameters import STATE_NAMES, THESIS_INITIAL_STATE, GlottisParameters, Preset
from ..progress import Progress
from . import accurate, thesis  # noqa: F401  (registers the schemes)
from .compile import compile_function, unrolled_chunk
from .scheme import STEP_INPUTS, STEP_OUTPUTS, Scheme, get_scheme, scheme_names

#: The registered scheme names.
SCHEMES = scheme_names()
Y = STEP_OUTPUTS
# Steps per compiled call = STEPS_INNER * N_OUTER: STEPS_INNER branched steps inlined into one
# MX graph, iterated N_OUTER times by mapaccum. Branched, because an SX if_else evaluates
# both sides: both force laws, and the switch search, on every step (thesis 0.46 → 0.33
# µs/step, accurate 2.9 → 0.32 µs/step).
STEPS_INNER, N_OUTER = 250, 8

# A run is declared diverged when the folds interpenetrate by more than this many channel
# heights H0 (ΔW1 < −2 H0) or the inlet closes (ΔW2 ≤ 0). The weak Hertz contact lets the
# folds overlap by ~H0 in violent but bounded runs (a uniform 3 cm² tube with feedback),
# which the accurate engine must still be able to simulate.
MAX_INTERPENETRATION_H0 = 2.0


@dataclass
class Simulation:
    """Result of a glottis simulation (SI units).

    ``t`` (s) has the initial time first; ``x`` (m, m/s) the states in
    :data:`casvoice.parameters.STATE_NAMES` order; ``mode`` 1 open / 0 closed;
    ``switch_times`` (s) and ``switch_to_open`` (bool) the located mode switches (all of
    them, also in a decimated run); ``every``: the results hold every ``every``-th step.
    """

    t: np.ndarray
    x: np.ndarray
    mode: np.ndarray
    switch_times: np.ndarray
    switch_to_open: np.ndarray
    params: GlottisParameters
    dt: float
    scheme: str
    wall_s: float
    compiled: bool
    flow_cutoff: str = "eps"
    every: int = 1
    steps: int = -1  # steps taken up to the duration (set by the engines)
    final_state: RunState | None = None  # the carried state at the last step

    def __post_init__(self):
        if self.steps < 0:
            self.steps = len(self.t) - 1

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def state(self, name: str) -> np.ndarray:
        """One state's time series by name (:data:`~casvoice.parameters.STATE_NAMES`)."""
        return self.x[:, G.X[name]]

    @property
    def dW1(self) -> np.ndarray:
        """Opening at the narrow end ΔW1 (m)."""
        return G.narrow_opening(self.state("w11"), self.state("w21"), self.params.g)

    @property
    def dW2(self) -> np.ndarray:
        """Opening at the wide end ΔW2 (m)."""
        return G.wide_opening(self.state("w12"), self.state("w22"), self.params.H0)

    @property
    def glottal_area(self) -> np.ndarray:
        """A_g = h ΔW1 where ΔW1 > 0, else 0 (m²), spec §7."""
        return self.params.h * np.maximum(self.dW1, 0.0)

    @property
    def flow(self) -> np.ndarray:
        """Glottal volume flow A_o v_o (m³/s)."""
        return self.params.A_o * self.state("v_o")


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
        step = branched_step_function(scheme, flow_cutoff)
        F = unrolled_chunk(step, STEPS_INNER, N_OUTER, f"{step.name()}_{STEPS_INNER}x{N_OUTER}",
                           snapshots=True)
        _FUNCTION_CACHE[key] = compile_function(F, compile=compile)
    return _FUNCTION_CACHE[key]


@dataclass(frozen=True)
class RunState:
    """Everything a run carries at time ``t``, to continue it exactly where it stopped.

    scheme : the scheme's name; z : the carried vector in the scheme's layout (the glottis
    state of ``scheme.z``; in a coupled run followed by the tract's ξ and σ = μ + (2ρ/Δt) ξ at
    its ``n_nodes`` nodes and the scheme's extra numbers, see
    :func:`casvoice.engines.coupled.state_layout`); dt : the step it was taken with (s);
    rho : the air density of the tract's σ (kg/m³); n_nodes : tract nodes, None for the
    glottis alone. ``Simulation.final_state`` is one; ``simulate(..., state=...)`` starts
    from one, and a run split in two this way equals the unbroken run to rounding.
    """

    scheme: str
    z: np.ndarray
    dt: float
    n_nodes: int | None = None
    rho: float | None = None

    @property
    def _glottis(self):
        sch = get_scheme(self.scheme)
        return sch.z, self.z[: sch.z.size]

    @property
    def t(self) -> float:
        """Time (s)."""
        lay, zg = self._glottis
        return float(zg[lay["t"]])

    @property
    def x(self) -> np.ndarray:
        """The 9 glottis states (m, m/s)."""
        lay, zg = self._glottis
        return zg[lay["x"]]

    @property
    def mode(self) -> float:
        """1 open, 0 closed."""
        lay, zg = self._glottis
        return float(zg[lay["mode"]])

    def to_json(self) -> dict:
        return {"scheme": self.scheme, "z": [float(v) for v in self.z], "dt": self.dt,
                "n_nodes": self.n_nodes, "rho": self.rho}

    @classmethod
    def from_json(cls, d: dict) -> RunState:
        try:
            return cls(str(d["scheme"]), np.array(d["z"], dtype=float), float(d["dt"]),
                       None if d.get("n_nodes") is None else int(d["n_nodes"]),
                       None if d.get("rho") is None else float(d["rho"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"not a run state ({exc}): it needs scheme, z and dt") from None

    def glottis_z(self, scheme: Scheme) -> np.ndarray:
        """The glottis part of the carried state, for ``scheme`` (it must be the same)."""
        if scheme.name != self.scheme:
            raise ParameterError(
                f"a state of the {self.scheme} scheme cannot start a run of the {scheme.name} "
                "scheme (they carry different numbers); use the same scheme"
            )
        return np.array(self.z[: scheme.z.size], dtype=float)


def state_after(steps: int, z0, Z, steps_inner: int, step, inputs) -> np.ndarray:
    """The carried state after ``steps`` steps of a run from ``z0``: the snapshot ``Z`` (one
    column every ``steps_inner`` steps) at or before it, then single ``step`` calls (the
    same step the chunks inline, interpreted: at most ``steps_inner`` − 1 of them)."""
    j = steps // steps_inner
    z = np.array(z0, dtype=float) if j == 0 else np.array(Z[:, j - 1], dtype=float)
    for _ in range(steps - j * steps_inner):
        z = np.array(step(z, *inputs)[0], dtype=float).ravel()
    return z


class ChunkRunner:
    """Calls ``F(z, *inputs) -> (z, Y)`` repeatedly through CasADi's zero-copy buffer interface.

    Converting DM outputs to NumPy costs twice the simulation itself; instead each call
    writes its ``Y`` straight into the next block of one preallocated flat buffer (grown by
    doubling if a run needs more chunks than estimated). ``head`` (the initial point's
    outputs) fills the front of the buffer, so that the result read as (ny, steps + 1) in
    Fortran order has the initial point as its first column and the results built from it
    are views, not copies.
    """

    def __init__(self, F: ca.Function, z0, inputs, n_chunks: int, head=(), every: int = 1):
        self.z = np.array(z0, dtype=float)
        self.inputs = [np.array(a, dtype=float) for a in inputs]
        self.z_out = np.zeros(F.size1_out(0))
        self.rows, self.cols = F.size_out(1)
        self.block_size = self.rows * self.cols
        self.head = len(head)  # the initial point: one column of outputs
        self.every = int(every)
        self.steps_done = 0
        kept = self.block_size if self.every == 1 else -(-self.block_size // self.every) + self.head
        self.flat = np.empty(self.head + kept * max(n_chunks, 1))
        self.flat[: self.head] = head
        self.used = self.head
        # Decimated runs: the chunk goes to a scratch block, every K-th step on to the result.
        self.scratch = np.empty(self.block_size) if self.every > 1 else None
        self._buf, self._eval = F.buffer()
        self._buf.set_arg(0, memoryview(self.z))
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i + 1, memoryview(a))
        self._buf.set_res(0, memoryview(self.z_out))
        if self.scratch is not None:
            self._buf.set_res(1, memoryview(self.scratch))
        # Further outputs (e.g. decimated state snapshots) are kept, one array per chunk.
        self.extra = [np.zeros(F.size_out(k), order="F") for k in range(2, F.n_out())]
        for k, a in enumerate(self.extra):
            self._buf.set_res(k + 2, memoryview(a.reshape(-1, order="F")))
        self.extra_chunks: list[list[np.ndarray]] = [[] for _ in self.extra]

    def _room(self, size: int) -> None:
        if self.used + size > self.flat.shape[0]:
            # a quarter more: the estimate is off by a chunk or two at most (rounding of t)
            grown = np.empty(self.flat.shape[0] + max(size, (self.flat.shape[0] - self.head) // 4))
            grown[: self.used] = self.flat[: self.used]
            self.flat = grown

    def run(self) -> np.ndarray:
        """Advance one chunk; returns a view of its full-rate (stacked) outputs, ``(rows,
        cols)``."""
        if self.scratch is None:
            self._room(self.block_size)
            block = self.flat[self.used : self.used + self.block_size]
            self._buf.set_res(1, memoryview(block))
        else:
            block = self.scratch
        self._eval()
        self.z[:] = self.z_out
        if self.scratch is None:
            self.used += self.block_size
        else:
            steps = block.reshape(-1, self.head)  # one row per step (ny outputs, as the head)
            first = (-(self.steps_done + 1)) % self.every  # the next step index ≡ 0 mod K
            kept = steps[first :: self.every].ravel()
            self._room(kept.shape[0])
            self.flat[self.used : self.used + kept.shape[0]] = kept
            self.used += kept.shape[0]
            self.steps_done += steps.shape[0]
        for k, a in enumerate(self.extra):
            self.extra_chunks[k].append(a.copy(order="F"))
        return block.reshape(self.rows, self.cols, order="F")

    def result(self) -> np.ndarray:
        """Everything written so far, ``head`` first (flat)."""
        return self.flat[: self.used]


def unstack(Y: np.ndarray, ny: int) -> np.ndarray:
    """(unroll·ny, n) → (ny, unroll·n), steps in time order."""
    return np.asarray(Y).reshape(ny, -1, order="F")


def resolve_initial_mode(x0, params: GlottisParameters, mode=None) -> float:
    """The mode at the start: ``"open"``/``"closed"`` (or 1/0) as given, or, with ``None``,
    from the *initial state* (open where ΔW1 > ε; the reference code wrongly used the rest
    position).

    A state exactly on the switching surface ΔW1 = ε is legitimately either, and rounding
    decides which side a computed ΔW1 − ε falls on (it differs between compiled and
    interpreted functions, and between CPUs): a run started there, such as the Poincaré map's
    from the opening section, must say which mode it starts in.
    """
    if mode is None:
        dW1 = G.narrow_opening(x0[G.X["w11"]], x0[G.X["w21"]], params.g)
        return G.OPEN if dW1 > params.eps else G.CLOSED
    named = {"open": G.OPEN, "closed": G.CLOSED}
    if isinstance(mode, str):
        if mode not in named:
            raise ParameterError(f"initial_mode = {mode!r}: use 'open', 'closed' or None "
                                 "(from the state)")
        return named[mode]
    if isinstance(mode, (bool, np.bool_)) or mode not in (0, 1):
        raise ParameterError(f"initial_mode = {mode!r}: use 'open', 'closed' or None "
                             "(from the state)")
    return float(mode)


# Memory a run may take for its result arrays before it is refused up front: this share of
# the memory available now (the rest is the interpreter, the libraries and the analysis).
MEMORY_SHARE = 0.5


def check_memory(steps: int, rows: int, label: str, dt: float, duration: float) -> None:
    """Refuse a run whose per-step outputs would not fit in memory, before allocating."""
    need = 8.0 * rows * (steps + 1)
    try:
        avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not on every platform
        return
    if need > MEMORY_SHARE * avail:
        raise ParameterError(
            f"{label}: {steps:.3g} steps of dt = {dt:g} s over {duration:g} s need "
            f"{need / 2**30:.3g} GiB for the per-step results, more than "
            f"{MEMORY_SHARE:.0%} of the {avail / 2**30:.3g} GiB available; shorten the run or "
            "lengthen dt"
        )


def _check_chunk(Yk, params: GlottisParameters, dt: float, scheme: Scheme, strict: bool,
                 t_end: float):
    # Only the steps up to t_end count: the last chunk runs past the requested duration.
    t = Yk[Y["t"]]
    Yk = Yk[:, : max(int(np.searchsorted(t, t_end * (1 + 1e-12), side="right")), 1)]
    t = Yk[Y["t"]]
    # One sum is the cheap test: any NaN/inf makes it non-finite (an overflowing sum of
    # finite values would only trigger the exact check below).
    if not math.isfinite(float(Yk.sum())) and not np.isfinite(Yk).all():
        bad = ~np.all(np.isfinite(Yk), axis=0)
        k = int(np.argmax(bad))
        t_bad = float(t[k - 1] if k else t[0])
        raise DivergenceError(
            f"the run diverged (NaN/inf in the state) at t = {t_bad:.6g} s; check the "
            "parameters (e.g. p_sub, stiffnesses, masses) or reduce dt",
            time=t_bad,
        )
    if strict:
        scheme.check_outputs(Yk, params, dt)
    # ΔW1 below −bound (interpenetration), or ΔW2 ≤ 0 (a closed inlet).
    bound = MAX_INTERPENETRATION_H0 * params.H0
    dW1 = G.narrow_opening(Yk[Y["w11"]], Yk[Y["w21"]], params.g)
    dW2 = G.wide_opening(Yk[Y["w12"]], Yk[Y["w22"]], params.H0)
    if float(dW1.min()) < -bound or float(dW2.min()) <= 0:
        k = int(np.argmax((dW1 < -bound) | (dW2 <= 0)))
        raise DivergenceError(
            f"the folds left the physical range at t = {t[k]:.6g} s (dW1 = {dW1[k]:.3g} m, "
            f"dW2 = {dW2[k]:.3g} m; interpenetration beyond {bound:g} m or a "
            "closed inlet): raise k_H or the stiffnesses, or lower p_sub",
            time=float(t[k]),
        )


def simulate_glottis(
    params: GlottisParameters | Preset | str = "glottis",
    duration: float = 0.5,
    dt: float = 2e-5,
    scheme: str | Scheme = "thesis",
    x0=None,
    *,
    initial_mode: str | None = None,
    flow_cutoff: str = "eps",
    compile: bool | None = None,
    strict: bool = True,
    progress: bool | None = None,
    every: int = 1,
    observe=None,
    state: RunState | None = None,
) -> Simulation:
    """Simulate the glottis alone (lumped flow constants) from ``x0``, or from a ``state``.

    Parameters
    ----------
    params : GlottisParameters, a glottis Preset or its name
    duration : simulated time (s), at least one step
    dt : time step (s); each scheme refuses a step too long for it (``StepSizeError``)
    scheme : ``"thesis"`` (spec §4) or ``"accurate"`` (switch located inside the step), or a
        scheme object
    x0 : initial 9-state (m, m/s); default the preset's, or the spec §8 closed-glottis state
    initial_mode : ``"open"``, ``"closed"``, or None to take it from ``x0`` (ΔW1 > ε)
    flow_cutoff : ``"eps"`` (flow zero while ΔW1 ≤ ε) or ``"zero"`` (reference code: while ΔW1 ≤ 0)
    compile : force (True) or forbid (False) C compilation; default: compile when possible
    strict : raise :class:`StepSizeError` when the step is too long for the scheme: the
        thesis scheme's condition on ΔW1 (checked as the run goes), the accurate scheme's
        resolution of the fastest linear oscillation (checked before it starts)
    progress : show a progress bar (default: on a terminal, for runs longer than 2 s)
    every : keep every ``every``-th step in the results (long runs: memory); the switch
        times are kept in full. Analysis of every step goes through ``observe``.
    observe : called with the full-rate outputs (rows :data:`~.scheme.STEP_OUTPUTS`) of the
        initial point and of each chunk, e.g.
        :class:`casvoice.analysis.metrics.PulseMetricsObserver`
    state : a :class:`RunState` to continue from (its time, state and mode; ``x0`` and
        ``initial_mode`` must then be None); the run lasts ``duration`` from there
    """
    from ..presets import get_preset

    if isinstance(params, str):
        params = get_preset(params)
    if isinstance(params, Preset):
        default = params.initial_state if state is None else None
        params, x0 = params.parameters, (default if x0 is None else x0)
    if not isinstance(params, GlottisParameters):
        raise ParameterError(f"simulate_glottis needs GlottisParameters, a glottis preset or its "
                             f"name, got {type(params).__name__}")
    params = params.validated()
    sch = get_scheme(scheme)
    if state is not None:
        if x0 is not None or initial_mode is not None:
            raise ParameterError("give either a state to continue from, or x0/initial_mode")
        z = state.glottis_z(sch)
        x0, mode0, t0 = z[sch.z["x"]], float(z[sch.z["mode"]]), float(z[sch.z["t"]])
    x0 = np.asarray(THESIS_INITIAL_STATE if x0 is None else x0, dtype=float)
    check_run_arguments(x0, dt, duration, sch, flow_cutoff)
    check_memory(int(duration / dt) // every, Y.size, "simulate", dt, duration)
    if strict:
        sch.check_step_size(dt, params)

    t_start = time.perf_counter()
    F, compiled = chunk_function(sch, flow_cutoff, compile)
    if state is None:
        mode0, t0 = resolve_initial_mode(x0, params, initial_mode), 0.0
        z = sch.initial_z(x0, t0, mode0)
    p = STEP_INPUTS.pack(params=params.vector(), dt=dt)
    Yall, n, _, (Z,), dec = run_chunks(F, z, [p], initial_outputs(x0, mode0, t0), duration, dt,
                                       params, sch, strict, progress, every=every,
                                       observe=observe, t0=t0)
    steps = n if dec is None else dec["steps"]
    z_end = state_after(steps, z, Z, STEPS_INNER, branched_step_function(sch, flow_cutoff), [p])
    return simulation_from(Yall[:, : n + 1], params, dt, sch, time.perf_counter() - t_start,
                           compiled, flow_cutoff, decimated=dec, every=every,
                           final_state=RunState(sch.name, z_end, float(dt)))


def initial_outputs(x0, mode0: float, t0: float = 0.0) -> np.ndarray:
    """The per-step outputs (:data:`~.scheme.STEP_OUTPUTS`) of the initial point: no switch,
    ddW1 0."""
    return Y.pack(t=t0, x=x0, mode=mode0, ddW1=0.0, t_switch=-1.0)


def check_run_arguments(x0, dt: float, duration: float, scheme: Scheme,
                        flow_cutoff: str = "eps") -> None:
    """Named errors for a run that cannot start: the initial state, Δt, the duration and the
    flow convention."""
    if x0.shape != (G.N_STATE,):
        raise ParameterError(f"x0 must have {G.N_STATE} entries {STATE_NAMES}, got shape {x0.shape}")
    if not np.all(np.isfinite(x0)):
        bad = [n for n, v in zip(STATE_NAMES, x0) if not math.isfinite(v)]
        raise ParameterError(f"initial state x0 is not finite in {bad}; give finite positions "
                             "(m), velocities (m/s) and flow velocity (m/s)")
    for name, v in (("time step dt", dt), ("duration", duration)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
            raise ParameterError(f"{name} = {v!r} must be a number of seconds")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"time step dt = {dt!r} s must be positive")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s must be positive")
    if duration < dt * (1 - 1e-12):
        raise ParameterError(f"duration = {duration:g} s is shorter than one step dt = {dt:g} s; "
                             "lengthen the run or shorten the step")
    scheme.check_flow_cutoff(flow_cutoff)


def run_chunks(F, z, inputs, y0, duration, dt, params, scheme: Scheme, strict, progress,
               label="simulate", every: int = 1, observe=None, t0: float = 0.0):
    """Call the chunk function until ``duration``, checking every chunk.

    ``y0`` are the outputs of the initial point (one per output row). Returns
    ``(Y, n_kept, z_final, extras, switches)``: ``Y`` (ny, 1 + steps) has ``y0`` first and
    every computed step (every ``every``-th with decimation), including the last chunk's
    overshoot past ``duration`` (so that ``z_final``, the carried state after the last chunk,
    matches the last step); ``n_kept`` counts the columns up to ``duration``; ``extras`` are
    the chunk function's further outputs, concatenated; ``decimated`` None, or with
    ``every > 1`` a dict of the located switches ``(times, to_open)`` up to ``duration`` at full
    rate and the number of ``steps`` taken up to then.
    ``observe(Yk)`` is called with ``y0`` (one column) and then with each chunk's full-rate
    outputs up to ``duration``: analysis that must see every step (pulse metrics of a
    decimated run). The run starts at ``t0`` (s, the time in ``z``) and lasts ``duration``.
    """
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ParameterError(f"every = {every!r} must be a positive whole number of steps")
    ny = len(y0)
    t_now = t0
    steps_per_chunk = F.size2_out(1) * (F.size1_out(1) // ny)
    # Room for 1 % more steps, and two chunks: the thesis scheme's shortened switching steps
    # (two a glottal period) and the rounding of the summed step times make a run take a
    # little more than duration/dt steps, and a run that outgrows its buffer copies it.
    chunks = math.ceil(1.01 * duration / dt / steps_per_chunk) + 2
    chunk = ChunkRunner(F, z, inputs, chunks, head=y0, every=every)
    t_stop = t0 + duration  # the run ends at the last step at or before t_stop
    t_end = t_stop + 1e-12 * duration
    sw_t, sw_open, steps = [], [], 0
    if observe is not None:
        observe(np.asarray(y0, float).reshape(ny, 1))
    with Progress(duration, f"{label}[{scheme.name}]", enabled=progress) as bar:
        while t_now < t_stop - 1e-12 * duration:
            Yk = unstack(chunk.run(), ny)
            _check_chunk(Yk, params, dt, scheme, strict, t_stop)
            t_now = float(Yk[Y["t"], -1])
            if every > 1 or observe is not None:
                inside = Yk[:, : int(np.searchsorted(Yk[Y["t"]], t_end, side="right"))]
                if observe is not None and inside.shape[1]:
                    observe(inside)
                if every > 1:
                    steps += inside.shape[1]
                    sw = inside[Y["t_switch"]] >= 0
                    sw_t.append(inside[Y["t_switch"], sw])
                    sw_open.append(inside[Y["mode"], sw] > 0.5)
            bar.update(t_now - t0, f"t = {t_now:.3f} s")
    Yall = unstack(chunk.result(), ny)
    n = int(np.searchsorted(Yall[Y["t"], 1:], t_end, side="right"))
    extras = [np.concatenate(c, axis=1) for c in chunk.extra_chunks]
    decimated = None
    if every > 1:
        decimated = dict(switches=(np.concatenate(sw_t) if sw_t else np.empty(0),
                                   np.concatenate(sw_open) if sw_open else np.empty(0, bool)),
                         steps=steps)
    return Yall, n, chunk.z, extras, decimated


def simulation_from(Yr, params, dt, scheme: Scheme, wall, compiled, flow_cutoff, cls=None,
                    decimated=None, every: int = 1, **extra):
    """Assemble a :class:`Simulation` (or ``cls``) from the outputs ``Yr`` (ny, 1 + steps;
    :data:`~.scheme.STEP_OUTPUTS` rows first), initial point first; the arrays are views.
    ``decimated`` (of :func:`run_chunks`) gives the full-rate switches and step count."""
    t_switch, mode = Yr[Y["t_switch"], 1:], Yr[Y["mode"]]
    if decimated is None:
        sw = t_switch >= 0
        switches, steps = (t_switch[sw], mode[1:][sw] > 0.5), Yr.shape[1] - 1
    else:
        switches, steps = decimated["switches"], decimated["steps"]
    return (cls or Simulation)(
        t=Yr[Y["t"]],
        x=Yr[Y["x"]].T,
        mode=mode,
        switch_times=switches[0],
        switch_to_open=switches[1],
        params=params,
        dt=dt,
        scheme=scheme.name,
        wall_s=wall,
        compiled=compiled,
        flow_cutoff=flow_cutoff,
        every=every,
        steps=steps,
        **extra,
    )
