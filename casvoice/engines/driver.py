"""The chunk driver every engine runs on: calls a compiled chunk function until the run's
end, writing its outputs through CasADi's zero-copy buffers, checks each chunk (divergence,
the scheme's step condition), the options of a run (:class:`RunOptions`, declared once), and
the checks a run must pass before it starts (arguments, memory, initial mode). The engines
(:mod:`.run`, :mod:`.coupled`) build on it."""

from __future__ import annotations

import inspect
import math
import os
import warnings
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import DivergenceError, ParameterError
from ..parameters import STATE_NAMES, GlottisParameters
from ..progress import check_progress, open_progress
from .scheme import STEP_OUTPUTS, Scheme

if TYPE_CHECKING:
    from collections.abc import Callable

    from ..progress import ProgressBar
    from .results import RunState

Y = STEP_OUTPUTS

# A run is declared diverged when the folds interpenetrate by more than this many channel
# heights H0 (ΔW1 < −2 H0) or the inlet closes (ΔW2 ≤ 0). The weak Hertz contact lets the
# folds overlap by ~H0 in violent but bounded runs (a uniform 3 cm² tube with feedback),
# which the accurate engine must still be able to simulate.
MAX_INTERPENETRATION_H0 = 2.0


@dataclass(frozen=True)
class RunOptions:
    """The keyword options of a run and their defaults, declared once: what
    :func:`~casvoice.engines.simulate` takes (and documents) after its positional arguments,
    handed to the engines as one object."""

    initial_mode: str | None = None
    flow_cutoff: str | None = None
    compile: bool | None = None
    strict: bool = True
    progress: bool | ProgressBar | Callable[[float, float], None] | None = None
    every: int = 1
    observe: Callable[[np.ndarray], None] | None = None
    state: RunState | dict | None = None
    tract_basis: str = "auto"


def run_options(caller: str, options: dict) -> RunOptions:
    """``options`` (keyword arguments of ``caller``) as :class:`RunOptions`; an unknown
    name is a TypeError, as Python's own for a function's unknown keyword."""
    names = [f.name for f in fields(RunOptions)]
    unknown = [k for k in options if k not in names]
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}; its "
                        f"options are {', '.join(names)}")
    return RunOptions(**options)


def with_run_options(f):
    """Show ``f``'s ``**options`` as the keyword-only parameters of :class:`RunOptions`
    with their defaults, so that help(), IDEs and ``inspect.signature`` list every option
    where it is declared once."""
    sig = inspect.signature(f)
    params = [p for p in sig.parameters.values() if p.kind is not p.VAR_KEYWORD]
    params += [inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY, default=o.default,
                                 annotation=o.type) for o in fields(RunOptions)]
    f.__signature__ = sig.replace(parameters=params)
    return f


def warn_deprecated(old: str, new: str) -> None:
    """A DeprecationWarning that ``old`` goes in the next release and ``new`` replaces it,
    pointing at the line that called ``old`` (the caller of the function calling this)."""
    warnings.warn(f"{old} is deprecated and will be removed in the next release; use {new}",
                  DeprecationWarning, stacklevel=3)


def state_after(steps: int, z0, Z, steps_inner: int, step, inputs) -> np.ndarray:
    """The carried state after ``steps`` steps of a run from ``z0``: the snapshot ``Z`` (one
    column every ``steps_inner`` steps) at or before it, then single ``step`` calls (the
    same step the chunks inline, interpreted: at most ``steps_inner`` − 1 of them).
    ``step``: the step function, or a callable without arguments that builds it (only
    called when single steps are needed: building the graph costs ~0.5 s)."""
    j = steps // steps_inner
    z = np.array(z0, dtype=float) if j == 0 else np.array(Z[:, j - 1], dtype=float)
    rest = steps - j * steps_inner
    if rest and not isinstance(step, ca.Function):
        step = step()
    for _ in range(rest):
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
        n_chunks = max(n_chunks, 1)
        if self.every == 1:
            size = self.head + self.block_size * n_chunks
        else:
            # Decimated: the kept steps are those whose index in the whole run is a multiple
            # of every, not a share of each chunk (an every longer than a chunk keeps none of
            # most chunks): one column each, and one to spare for the rounding.
            steps = n_chunks * (self.block_size // self.head)
            size = self.head * (math.ceil(steps / self.every) + 2)
        self.flat = np.empty(size)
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


# --- memory ---------------------------------------------------------------------------
#
# A run is estimated before anything is compiled or allocated, and refused if it would take
# more than its budget. What it allocates, per part:
#
# * kept steps: the per-step outputs (``rows`` numbers of 8 bytes a kept step) in one buffer
#   preallocated for the longest the run can take, and, kept in full (``every`` = 1), what
#   the analysis of the result allocates on top: :func:`~casvoice.analysis.metrics.
#   pulse_metrics` holds a few arrays as long as the run (the flow, ΔW1, a padded copy,
#   the window's intervals) at its peak, :data:`ANALYSIS_BYTES_PER_STEP`;
# * computed steps, kept or not: the carried-state snapshots (one column of ``state_size``
#   numbers every ``steps_inner`` steps, held per chunk and then concatenated: twice, three
#   times where the coupled engine turns them into ξ and μ), the located switches of a
#   decimated run (two lists of small arrays, concatenated at the end), and the observer's
#   own (its ``memory_bytes(steps, chunks, switches)``);
# * the working set of one chunk: the scratch block of a decimated run and the
#   chunk-sized temporaries of the checks and observers.
#
# The number of switches is bounded by MAX_SWITCH_RATE_HZ (two a glottal period at F0 up to
# MAX_F0_HZ; the presets' F0 stays below 300 Hz up to the p_sub bound, the tubes' below
# 600 Hz, locked onto F1), and by one a step. Each switch of the thesis scheme can also cost
# one extra (shortened) step, which the buffer is preallocated for.

#: The largest F0 (Hz) the estimate allows for: it bounds the switches (two a period).
MAX_F0_HZ = 2000.0
MAX_SWITCH_RATE_HZ = 2 * MAX_F0_HZ
#: Bytes a kept step costs the analysis of a full-rate result (pulse_metrics' temporaries),
#: measured with tracemalloc at 36 (glottis) and 24 (coupled), rounded up
#: (tests/test_memory_budget.py holds the estimate to the measured peak).
ANALYSIS_BYTES_PER_STEP = 48.0
#: Bytes a located switch costs a decimated run (time and direction, listed per chunk and
#: concatenated at the end), and a chunk with switches (the two small arrays' headers).
SWITCH_BYTES, SWITCH_CHUNK_BYTES = 18.0, 256.0
#: The working set: this many chunk blocks (outputs of one chunk) and chunk-length arrays.
WORK_BLOCKS, WORK_ARRAYS = 3, 32

#: Share of the memory available a run may take, and the variable that sets the budget in
#: bytes instead (``inf``: no limit).
MEMORY_SHARE = 0.5
MEMORY_BUDGET_ENV = "CASVOICE_MEMORY_BUDGET"


def _meminfo_available() -> float | None:
    """MemAvailable of /proc/meminfo (bytes): free memory plus what the kernel can reclaim
    (caches) without swapping; None where there is no such file."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:  # other systems: the free pages (less than available: caches are not counted)
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_room() -> float | None:
    """Bytes this process's cgroup (a container's limit) still allows: its limit less its
    working set (usage less the inactive file cache, as the kernel's OOM killer sees it);
    None without a limit. cgroup v2 first, then v1."""
    for limit_f, usage_f, stat_f, key in (
        ("memory.max", "memory.current", "memory.stat", "inactive_file"),
        ("memory/memory.limit_in_bytes", "memory/memory.usage_in_bytes", "memory/memory.stat",
         "total_inactive_file"),
    ):
        try:
            root = "/sys/fs/cgroup/"
            with open(root + limit_f) as f:
                text = f.read().strip()
            if text == "max":
                return None
            limit = float(text)
            if limit >= 2.0**60:  # v1's "no limit"
                return None
            with open(root + usage_f) as f:
                usage = float(f.read())
            inactive = 0.0
            with open(root + stat_f) as f:
                for line in f:
                    name, _, value = line.partition(" ")
                    if name == key:
                        inactive = float(value)
            return max(limit - (usage - inactive), 0.0)
        except (OSError, ValueError):
            continue
    return None


def memory_budget() -> tuple[float | None, str]:
    """``(bytes, what)``: the memory a run may take, and a phrase saying where it comes from.

    ``CASVOICE_MEMORY_BUDGET`` (bytes; ``inf`` for no limit) if set, else
    :data:`MEMORY_SHARE` of the memory available now: MemAvailable of /proc/meminfo (free
    memory and reclaimable caches), or less where a container's cgroup limit leaves less.
    ``None`` where neither is known (no check)."""
    text = os.environ.get(MEMORY_BUDGET_ENV)
    if text is not None and text.strip():
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value > 0:  # NaN included
            raise ParameterError(
                f"{MEMORY_BUDGET_ENV} = {text!r} must be a positive number of bytes (e.g. "
                "8e9), or inf for no limit"
            )
        return value, f"the {MEMORY_BUDGET_ENV} budget"
    avail = _meminfo_available()
    room = _cgroup_room()
    if room is not None and (avail is None or room < avail):
        avail, where = room, "the container's memory limit"
    else:
        where = "available"
    if avail is None:
        return None, "unknown"
    return MEMORY_SHARE * avail, (f"{MEMORY_SHARE:.0%} of the {format_bytes(avail)} {where}; "
                                  f"{MEMORY_BUDGET_ENV} (bytes) sets another budget")


def check_every(every) -> int:
    """``every`` as an int, or :class:`ParameterError`: keep every ``every``-th step, a
    positive whole number."""
    if isinstance(every, (bool, np.bool_)) or not isinstance(every, (int, np.integer)) \
            or every < 1:
        raise ParameterError(f"every = {every!r} must be a positive whole number of steps "
                             "(keep every every-th step; 1 keeps them all)")
    return int(every)


def max_switches(duration: float, dt: float) -> int:
    """An upper bound on the mode switches of a run of ``duration`` (s) with steps of ``dt``
    (s): two a glottal period at F0 up to :data:`MAX_F0_HZ`, at most one a step."""
    return int(min(math.ceil(duration / dt) + 1, math.ceil(MAX_SWITCH_RATE_HZ * duration)))


def planned_chunks(duration: float, dt: float, steps_per_chunk: int) -> int:
    """Chunks the result buffer is preallocated for: the steps of ``duration`` (s) at ``dt``
    (s), 1 % more (the rounding of the summed step times), one more per switch (the thesis
    scheme's shortened switching steps; :func:`max_switches`), and two chunks."""
    steps = duration / dt
    extra = max(0.01 * steps, max_switches(duration, dt))
    return math.ceil((steps + extra) / steps_per_chunk) + 2


@dataclass(frozen=True)
class MemoryEstimate:
    """What a run will allocate (bytes), by part: ``kept`` grows with the kept steps (the
    results and their analysis), ``computed`` with every computed step whatever ``every``
    (snapshots, switches, the observer), ``working`` is one chunk's; ``steps`` the steps the
    run takes (at most), ``every`` as given. :attr:`total` is their sum."""

    kept: float
    computed: float
    working: float
    steps: int
    every: int

    @property
    def total(self) -> float:
        return self.kept + self.computed + self.working


def estimate_memory(duration: float, dt: float, every: int, rows: int, *, state_size: int,
                    steps_inner: int, n_outer: int, observe=None,
                    snapshot_copies: float = 2.0) -> MemoryEstimate:
    """The memory a run of ``duration`` (s) with steps of ``dt`` (s) allocates (see the
    notes above :data:`MAX_F0_HZ`): ``rows`` outputs a step, one kept every ``every``; a
    carried state of ``state_size`` numbers, snapshot every ``steps_inner`` steps, chunks of
    ``steps_inner * n_outer`` steps; ``observe``'s ``memory_bytes(steps, chunks, switches)``
    where it has one; ``snapshot_copies`` how many times the snapshots are held at once."""
    every = check_every(every)
    spc = steps_inner * n_outer
    chunks = planned_chunks(duration, dt, spc)
    steps = chunks * spc
    block = 8.0 * rows * spc
    if every == 1:
        kept = (8.0 * rows + ANALYSIS_BYTES_PER_STEP) * (steps + 1)
        switches_bytes = 0.0
    else:
        kept = 8.0 * rows * (math.ceil(steps / every) + 2)
        sw = max_switches(duration, dt)
        switches_bytes = SWITCH_BYTES * sw + SWITCH_CHUNK_BYTES * min(chunks, sw)
    snapshots = snapshot_copies * 8.0 * state_size * n_outer * chunks
    observer = 0.0
    if observe is not None and hasattr(observe, "memory_bytes"):
        observer = float(observe.memory_bytes(steps, chunks, max_switches(duration, dt)))
    working = WORK_BLOCKS * block + WORK_ARRAYS * 8.0 * spc
    return MemoryEstimate(kept, snapshots + switches_bytes + observer, working, steps, every)


def check_memory(label: str, duration: float, dt: float, every: int, rows: int,
                 **layout) -> MemoryEstimate:
    """Estimate a run (:func:`estimate_memory`; ``layout``: its other arguments) and refuse
    it, before any work, if it needs more than :func:`memory_budget`: the error says how much
    it needs, how much is allowed, and how to fit (the longest duration that does, at this
    ``dt`` and ``every``; the smallest ``every`` that does, where one does). Returns the
    estimate."""
    est = estimate_memory(duration, dt, every, rows, **layout)
    budget, where = memory_budget()
    if budget is None or est.total <= budget:
        return est

    def fits(d, k):
        return estimate_memory(d, dt, k, rows, **layout).total <= budget

    fixes = []
    if fits(dt, every):  # the longest duration that fits: the estimate grows with it
        d, bad = dt, duration
        for _ in range(60):  # geometric bisection: the bounds may span decades
            mid = math.sqrt(d * bad)
            d, bad = (mid, bad) if fits(mid, every) else (d, mid)
        fixes.append(f"a duration of at most {_down(d):.3g} s (--duration)")
    top = est.steps + 1  # every beyond the run's steps keeps no step
    if every < top and fits(duration, top):  # the smallest every that fits
        lo, hi = every, top
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if fits(duration, mid) else (mid, hi)
        fixes.append(f"every = {hi} or more (--every: keep one step in {hi})")
    raise ParameterError(
        f"{label}: {est.steps:.3g} steps of dt = {dt:g} s over duration = {duration:g} s "
        f"(every = {est.every}) need {format_bytes(est.total)} of memory "
        f"({format_bytes(est.kept)} for the kept steps and their analysis, "
        f"{format_bytes(est.computed)} for what every computed step adds: snapshots, "
        f"switches, observers), more than the {format_bytes(budget)} allowed ({where}); use "
        + (" or ".join(fixes) if fixes else "a shorter run or a larger budget")
    )


def _down(x: float, digits: int = 3) -> float:
    """``x`` > 0 rounded down to ``digits`` significant digits (an upper bound to quote)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / scale) * scale


def format_bytes(n: float) -> str:
    """A number of bytes for a message: in MiB below a GiB, else in GiB (binary units)."""
    return f"{n / 2**20:.3g} MiB" if n < 2**30 else f"{n / 2**30:.3g} GiB"


def check_chunk(Yk, params: GlottisParameters, dt: float, scheme: Scheme, strict: bool,
                t_end: float):
    """Check a chunk's outputs ``Yk`` (:data:`~.scheme.STEP_OUTPUTS` rows first, one column
    a step) up to ``t_end`` (s): :class:`DivergenceError` at a NaN/inf, at folds past the
    interpenetration bound or a closed inlet; with ``strict``, the scheme's own checks."""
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
                        flow_cutoff: str = "eps", every: int = 1, observe=None,
                        progress=None) -> None:
    """Named errors for a run that cannot start: the initial state, Δt, the duration, the
    flow convention, ``every``, the observer and the progress display."""
    if x0.shape != (G.N_STATE,):
        raise ParameterError(f"x0 must have {G.N_STATE} entries {STATE_NAMES}, got shape {x0.shape}")
    if not np.all(np.isfinite(x0)):
        bad = [n for n, v in zip(STATE_NAMES, x0) if not math.isfinite(v)]
        raise ParameterError(f"initial state x0 is not finite in {bad}; give finite positions "
                             "(m), velocities (m/s) and flow velocity (m/s)")
    for name, v in (("time step dt", dt), ("duration", duration)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                                np.floating)):
            raise ParameterError(f"{name} = {v!r} must be a number of seconds")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"time step dt = {dt!r} s must be positive")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s must be positive")
    if duration < dt * (1 - 1e-12):
        raise ParameterError(f"duration = {duration:g} s is shorter than one step dt = {dt:g} s; "
                             "lengthen the run or shorten the step")
    scheme.check_flow_cutoff(flow_cutoff)
    check_every(every)
    if observe is not None and not callable(observe):
        raise ParameterError(f"observe = {observe!r} must be callable with each chunk's "
                             "outputs, e.g. a PulseMetricsObserver, or None")
    check_progress(progress)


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
    ``progress`` is the caller's display (:func:`~casvoice.progress.open_progress`), told the
    simulated time done after each chunk; None draws nothing.
    """
    every = check_every(every)
    ny = len(y0)
    t_now = t0
    steps_per_chunk = F.size2_out(1) * (F.size1_out(1) // ny)
    # Room for the thesis scheme's shortened switching steps (one a switch) and the rounding
    # of the summed step times, which make a run take a little more than duration/dt steps:
    # a run that outgrew its buffer would copy it, holding both for a moment.
    chunks = planned_chunks(duration, dt, steps_per_chunk)
    chunk = ChunkRunner(F, z, inputs, chunks, head=y0, every=every)
    t_stop = t0 + duration  # the run ends at the last step at or before t_stop
    # The step times are sums of steps, so their rounding grows with t itself and the number
    # of steps (measured: 2e-12 s after 5000 steps at t = 2.2 s): a tolerance relative to
    # the duration alone dropped a run's last step once a chained map had reached t ~ 2 s.
    # A thousandth of a step is far above that rounding (until t·steps ~ 1e8 s) and far
    # below any step (a shortened switching step ending that close to t_stop is immaterial).
    tol = 1e-12 * duration + 1e-3 * dt
    t_end = t_stop + tol
    sw_t, sw_open, steps = [], [], 0
    if observe is not None:
        observe(np.asarray(y0, float).reshape(ny, 1))
    with open_progress(progress, duration, f"{label}[{scheme.name}]") as bar:
        while t_now < t_stop - tol:
            Yk = unstack(chunk.run(), ny)
            check_chunk(Yk, params, dt, scheme, strict, t_stop)
            t_now = float(Yk[Y["t"], -1])
            if every > 1 or observe is not None:
                inside = Yk[:, : int(np.searchsorted(Yk[Y["t"]], t_end, side="right"))]
                if observe is not None and inside.shape[1]:
                    observe(inside)
                if every > 1:
                    steps += inside.shape[1]
                    sw = inside[Y["t_switch"]] >= 0
                    if sw.any():  # two small arrays a chunk with switches (their headers)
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
