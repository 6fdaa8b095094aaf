"""``simulate()``: run the glottis with a chosen engine, compiled and chunked.

The engines (:mod:`.thesis`, :mod:`.accurate`) define one step as SX expressions of the
carried state ``z`` and the input vector ``p = (parameters, Δt)``; this module freezes it into
a ``casadi.Function``, iterates it in chunks of steps, compiles it once per model structure
(cached on disk), and checks each chunk for divergence and for the thesis scheme's step
condition before continuing, so a bad run stops early with a specific error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import DivergenceError, ParameterError, StepSizeError
from ..parameters import STATE_NAMES, THESIS_INITIAL_STATE, GlottisParameters, Preset
from ..progress import Progress
from . import accurate, thesis
from .compile import compile_function, unrolled_chunk

SCHEMES = ("thesis", "accurate")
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
    ``switch_times`` (s) and ``switch_to_open`` (bool) the located mode switches.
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

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def state(self, name: str) -> np.ndarray:
        return self.x[:, STATE_NAMES.index(name)]

    @property
    def dW1(self) -> np.ndarray:
        """Opening at the narrow end ΔW1 (m)."""
        p = self.params
        return p.g - self.x[:, 0] + self.x[:, 2]

    @property
    def dW2(self) -> np.ndarray:
        """Opening at the wide end ΔW2 (m)."""
        p = self.params
        return p.H0 - self.x[:, 1] + self.x[:, 3]

    @property
    def glottal_area(self) -> np.ndarray:
        """A_g = h ΔW1 where ΔW1 > 0, else 0 (m²), spec §7."""
        return self.params.h * np.maximum(self.dW1, 0.0)

    @property
    def flow(self) -> np.ndarray:
        """Glottal volume flow A_o v_o (m³/s)."""
        return self.params.A_o * self.x[:, 8]


_FUNCTION_CACHE: dict = {}


def _parameter_symbols():
    npar = len(GlottisParameters.names())
    p = ca.SX.sym("p", npar + 1)
    return p, G.unpack(p[:npar]), p[npar]


def step_function(scheme: str, flow_cutoff: str = "eps") -> ca.Function:
    """The frozen one-step SX function ``step(z, p) -> (z_next, y)`` of an engine."""
    key = ("step", scheme, flow_cutoff)
    if key not in _FUNCTION_CACHE:
        p, P, dt = _parameter_symbols()
        if scheme == "thesis":
            z, z_next, y = thesis.build_step(P, dt, flow_cutoff=flow_cutoff)
        elif scheme == "accurate":
            if flow_cutoff != "eps":
                raise ParameterError(
                    "flow_cutoff='zero' (the reference code's convention) is implemented in the "
                    "thesis scheme only; use scheme='thesis' or flow_cutoff='eps'"
                )
            z, z_next, y = accurate.build_step(P, dt)
        else:
            raise ParameterError(f"unknown scheme {scheme!r}; choose one of {SCHEMES}")
        # cse: the RK stages rebuild identical subexpressions (M, K, coefficients); CSE halves
        # the instruction count.
        _FUNCTION_CACHE[key] = ca.Function(
            f"glottis_{scheme}_{flow_cutoff}_step", [z, p], [z_next, y], {"cse": True}
        )
    return _FUNCTION_CACHE[key]


def branched_step_function(scheme: str = "thesis", flow_cutoff: str = "eps") -> ca.Function:
    """The step as an MX function over CasADi conditionals (:func:`.thesis.branched_step`,
    :func:`.accurate.branched_step`): only the taken branch runs, same results as
    :func:`step_function`."""
    step_function(scheme, flow_cutoff)  # validates the arguments
    key = ("branched", scheme, flow_cutoff)
    if key not in _FUNCTION_CACHE:
        p, P, dt = _parameter_symbols()
        eng = thesis if scheme == "thesis" else accurate
        z = ca.SX.sym("z", eng.NZ)
        if scheme == "thesis":
            call = thesis.branched_step(z, p, P, dt, flow_cutoff=flow_cutoff,
                                        prefix=f"glottis_{flow_cutoff}")
        else:
            call = accurate.branched_step(z, p, P, dt, prefix="glottis_accurate")
        zm, pm = ca.MX.sym("z", eng.NZ), ca.MX.sym("p", p.shape[0])
        z_next, y, _ = call(zm, pm)
        _FUNCTION_CACHE[key] = ca.Function(f"glottis_{scheme}_{flow_cutoff}_branched",
                                           [zm, pm], [z_next, y])
    return _FUNCTION_CACHE[key]


def chunk_function(scheme: str, flow_cutoff: str = "eps", compile: bool | None = None):
    """``(F, compiled)``: ``F(z, p) -> (z, Y)`` runs one chunk of ``STEPS_INNER * N_OUTER``
    steps of the branched step, ``STEPS_INNER`` calls inlined, iterated by ``mapaccum``."""
    key = ("chunk", scheme, flow_cutoff, compile)
    if key not in _FUNCTION_CACHE:
        step = branched_step_function(scheme, flow_cutoff)
        F = unrolled_chunk(step, STEPS_INNER, N_OUTER, f"{step.name()}_{STEPS_INNER}x{N_OUTER}")
        _FUNCTION_CACHE[key] = compile_function(F, compile=compile)
    return _FUNCTION_CACHE[key]


class ChunkRunner:
    """Calls ``F(z, *inputs) -> (z, Y)`` repeatedly through CasADi's zero-copy buffer interface.

    Converting DM outputs to NumPy costs twice the simulation itself; instead each call
    writes its ``Y`` straight into the next block of one preallocated flat buffer (grown by
    doubling if a run needs more chunks than estimated). ``head`` (the initial point's
    outputs) fills the front of the buffer, so that the result read as (ny, steps + 1) in
    Fortran order has the initial point as its first column and the results built from it
    are views, not copies.
    """

    def __init__(self, F: ca.Function, z0, inputs, n_chunks: int, head=()):
        self.z = np.array(z0, dtype=float)
        self.inputs = [np.array(a, dtype=float) for a in inputs]
        self.z_out = np.zeros(F.size1_out(0))
        self.rows, self.cols = F.size_out(1)
        self.block_size = self.rows * self.cols
        self.head = len(head)
        self.flat = np.empty(self.head + self.block_size * max(n_chunks, 1))
        self.flat[: self.head] = head
        self.used = self.head
        self._buf, self._eval = F.buffer()
        self._buf.set_arg(0, memoryview(self.z))
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i + 1, memoryview(a))
        self._buf.set_res(0, memoryview(self.z_out))
        # Further outputs (e.g. decimated state snapshots) are kept, one array per chunk.
        self.extra = [np.zeros(F.size_out(k), order="F") for k in range(2, F.n_out())]
        for k, a in enumerate(self.extra):
            self._buf.set_res(k + 2, memoryview(a.reshape(-1, order="F")))
        self.extra_chunks: list[list[np.ndarray]] = [[] for _ in self.extra]

    def run(self) -> np.ndarray:
        """Advance one chunk; returns a view of its (stacked) outputs, ``(rows, cols)``."""
        if self.used + self.block_size > self.flat.shape[0]:
            grown = np.empty(self.head + 2 * (self.flat.shape[0] - self.head))
            grown[: self.used] = self.flat[: self.used]
            self.flat = grown
        block = self.flat[self.used : self.used + self.block_size]
        self._buf.set_res(1, memoryview(block))
        self._eval()
        self.z[:] = self.z_out
        self.used += self.block_size
        for k, a in enumerate(self.extra):
            self.extra_chunks[k].append(a.copy(order="F"))
        return block.reshape(self.rows, self.cols, order="F")

    def result(self) -> np.ndarray:
        """Everything written so far, ``head`` first (flat)."""
        return self.flat[: self.used]


def unstack(Y: np.ndarray, ny: int) -> np.ndarray:
    """(unroll·ny, n) → (ny, unroll·n), steps in time order."""
    return np.asarray(Y).reshape(ny, -1, order="F")


def _initial_mode(x0, params: GlottisParameters) -> float:
    """Mode from the *initial state* (the reference code wrongly used the rest position)."""
    dW1 = params.g - x0[0] + x0[2]
    return G.OPEN if dW1 > params.eps else G.CLOSED


def _check_chunk(Y, params: GlottisParameters, dt: float, scheme: str, strict: bool, t_end: float):
    # Only the steps up to t_end count: the last chunk runs past the requested duration.
    Y = Y[:, : max(int(np.searchsorted(Y[0], t_end * (1 + 1e-12), side="right")), 1)]
    t = Y[0]
    # One sum is the cheap test: any NaN/inf makes it non-finite (an overflowing sum of
    # finite values would only trigger the exact check below).
    if not math.isfinite(float(Y.sum())) and not np.isfinite(Y).all():
        bad = ~np.all(np.isfinite(Y), axis=0)
        k = int(np.argmax(bad))
        t_bad = float(t[k - 1] if k else t[0])
        raise DivergenceError(
            f"the run diverged (NaN/inf in the state) at t = {t_bad:.6g} s; check the "
            "parameters (e.g. p_sub, stiffnesses, masses) or reduce dt",
            time=t_bad,
        )
    if scheme == "thesis" and strict:
        ddW1 = Y[11]
        if max(float(ddW1.max()), -float(ddW1.min())) >= params.eps:
            change = np.abs(ddW1)
            k = int(np.argmax(change))
            suggested = 0.5 * dt * params.eps / change[k]
            raise StepSizeError(
                f"step condition of the thesis scheme violated at t = {t[k]:.6g} s: the opening "
                f"dW1 changed by {change[k]:.3g} m in one step of dt = {dt:g} s, more than the "
                f"switching threshold eps = {params.eps:g} m. Use dt <= {suggested:.2g} s, or the "
                "'accurate' scheme, which locates switches inside a step",
                dt=dt,
                suggested_dt=suggested,
            )
    # ΔW1 = g − w11 + w21 below −bound (interpenetration), or ΔW2 = H0 − w12 + w22 ≤ 0 (closed
    # inlet): tested on the differences alone, the index searched only on failure.
    bound = MAX_INTERPENETRATION_H0 * params.H0
    d1, d2 = Y[3] - Y[1], Y[4] - Y[2]
    if float(d1.min()) < -bound - params.g or float(d2.min()) <= -params.H0:
        dW1, dW2 = params.g + d1, params.H0 + d2
        k = int(np.argmax((dW1 < -bound) | (dW2 <= 0)))
        raise DivergenceError(
            f"the folds left the physical range at t = {t[k]:.6g} s (dW1 = {dW1[k]:.3g} m, "
            f"dW2 = {dW2[k]:.3g} m; interpenetration beyond {bound:g} m or a "
            "closed inlet): raise k_H or the stiffnesses, or lower p_sub",
            time=float(t[k]),
        )


def simulate(
    model: GlottisParameters | Preset | str = "glottis",
    duration: float = 0.5,
    dt: float = 2e-5,
    scheme: str = "thesis",
    x0=None,
    *,
    flow_cutoff: str = "eps",
    compile: bool | None = None,
    strict: bool = True,
    progress: bool | None = None,
) -> Simulation:
    """Simulate the glottis alone (lumped flow constants) from ``x0``.

    Parameters
    ----------
    model : GlottisParameters, Preset or preset name
    duration : simulated time (s)
    dt : time step (s); the thesis scheme needs ΔW1 to change by less than ε per step
    scheme : ``"thesis"`` (spec §4) or ``"accurate"`` (switch located inside the step)
    x0 : initial 9-state (m, m/s); default the spec §8 closed-glottis state
    flow_cutoff : ``"eps"`` (flow zero while ΔW1 ≤ ε) or ``"zero"`` (reference code: while ΔW1 ≤ 0)
    compile : force (True) or forbid (False) C compilation; default: compile when possible
    strict : raise :class:`StepSizeError` when the thesis step condition is violated
    progress : show a progress bar (default: on a terminal, for runs longer than 2 s)
    """
    from ..parameters import get_preset

    if isinstance(model, str):
        model = get_preset(model)
    if isinstance(model, Preset):
        params = model.parameters
        x0 = model.initial_state if x0 is None else x0
    else:
        params = model
    params = params.validated()
    x0 = np.asarray(THESIS_INITIAL_STATE if x0 is None else x0, dtype=float)
    check_run_arguments(x0, dt, duration, scheme)

    t_start = time.perf_counter()
    F, compiled = chunk_function(scheme, flow_cutoff, compile)
    mode0 = _initial_mode(x0, params)
    eng = thesis if scheme == "thesis" else accurate
    z = eng.initial_z(x0, 0.0, mode0)
    p = np.concatenate([params.vector(), [dt]])
    Y, n, _, _ = run_chunks(F, z, [p], initial_outputs(x0, mode0), duration, dt, params, scheme,
                            strict, progress)
    return simulation_from(Y[:, : n + 1], params, dt, scheme, time.perf_counter() - t_start,
                           compiled, flow_cutoff)


def initial_outputs(x0, mode0: float, t0: float = 0.0) -> np.ndarray:
    """The per-step outputs (:data:`.thesis.Y_NAMES`) of the initial point: no switch, ddW1 0."""
    return np.concatenate([[t0], x0, [mode0, 0.0, -1.0]])


def check_run_arguments(x0, dt: float, duration: float, scheme: str) -> None:
    if x0.shape != (G.N_STATE,):
        raise ParameterError(f"x0 must have {G.N_STATE} entries {STATE_NAMES}, got shape {x0.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"time step dt = {dt!r} s must be positive")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s must be positive")
    if scheme not in SCHEMES:
        raise ParameterError(f"unknown scheme {scheme!r}; choose one of {SCHEMES}")


def run_chunks(F, z, inputs, y0, duration, dt, params, scheme, strict, progress,
               label="simulate"):
    """Call the chunk function until ``duration``, checking every chunk.

    ``y0`` are the outputs of the initial point (one per output row). Returns
    ``(Y, n_kept, z_final, extras)``: ``Y`` (ny, 1 + steps) has ``y0`` first and every
    computed step, including the last chunk's overshoot past ``duration`` (so that
    ``z_final``, the carried state after the last chunk, matches its last column);
    ``n_kept`` counts the steps up to ``duration``; ``extras`` are the chunk function's
    further outputs, concatenated.
    """
    ny = len(y0)
    t_now = 0.0
    steps_per_chunk = F.size2_out(1) * (F.size1_out(1) // ny)
    chunk = ChunkRunner(F, z, inputs, math.ceil(duration / dt / steps_per_chunk) + 1, head=y0)
    with Progress(duration, f"{label}[{scheme}]", enabled=progress) as bar:
        while t_now < duration - 1e-12 * duration:
            Y = unstack(chunk.run(), ny)
            _check_chunk(Y, params, dt, scheme, strict, duration)
            t_now = float(Y[0, -1])
            bar.update(t_now, f"t = {t_now:.3f} s")
    Y = unstack(chunk.result(), ny)
    n = int(np.searchsorted(Y[0, 1:], duration * (1 + 1e-12), side="right"))
    extras = [np.concatenate(c, axis=1) for c in chunk.extra_chunks]
    return Y, n, chunk.z, extras


def simulation_from(Y, params, dt, scheme, wall, compiled, flow_cutoff, cls=None, **extra):
    """Assemble a :class:`Simulation` (or ``cls``) from the outputs ``Y`` (ny, 1 + steps),
    initial point first; the arrays are views of ``Y``."""
    sw = Y[12, 1:] >= 0
    return (cls or Simulation)(
        t=Y[0],
        x=Y[1:10].T,
        mode=Y[10],
        switch_times=Y[12, 1:][sw],
        switch_to_open=Y[10, 1:][sw] > 0.5,
        params=params,
        dt=dt,
        scheme=scheme,
        wall_s=wall,
        compiled=compiled,
        flow_cutoff=flow_cutoff,
        **extra,
    )
