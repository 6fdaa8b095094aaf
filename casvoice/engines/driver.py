"""The chunk driver every engine runs on: calls a compiled chunk function until the run's
end, writing its outputs through CasADi's zero-copy buffers, checks each chunk (divergence,
the scheme's step condition), and the checks a run must pass before it starts (arguments,
memory, initial mode). The engines (:mod:`.run`, :mod:`.coupled`) build on it."""

from __future__ import annotations

import math
import os

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import DivergenceError, ParameterError
from ..parameters import STATE_NAMES, GlottisParameters
from ..progress import Progress
from .scheme import STEP_OUTPUTS, Scheme

Y = STEP_OUTPUTS

# A run is declared diverged when the folds interpenetrate by more than this many channel
# heights H0 (ΔW1 < −2 H0) or the inlet closes (ΔW2 ≤ 0). The weak Hertz contact lets the
# folds overlap by ~H0 in violent but bounded runs (a uniform 3 cm² tube with feedback),
# which the accurate engine must still be able to simulate.
MAX_INTERPENETRATION_H0 = 2.0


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
    writes its ``Y`` straight into the next block of one preallocated flat buffer (grown by a
    quarter if a run needs more chunks than estimated). ``head`` (the initial point's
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
