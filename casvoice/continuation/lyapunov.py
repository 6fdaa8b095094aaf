"""The largest Lyapunov exponent of an oscillation's Poincaré map (1/s), the flow direction
excluded: < 0 on a stable periodic orbit (log|λ1|/T there, λ1 the largest Floquet
multiplier, T the period), ≈ 0 on a torus, > 0 for chaos (issue 19; the maps' ``lyapunov``).

Two estimates, both from the tangent dynamics by AD through the located switches:

* :func:`section_lyapunov` (the glottis alone): the Poincaré map on the level section
  Σ_L = {ΔW1 = L, rising} is iterated with its Jacobian (:func:`~.sections.section_map`),
  one tangent vector pushed through it and renormalised at every crossing;
  :data:`ALIGN_CROSSINGS` crossings turn it onto the leading direction, then
  λ = Σ log r_i / Σ T_i over at least ``periods`` crossings (r_i the growth of the vector, T_i
  the crossing's return time). The map excludes the flow direction itself (it maps it to
  the section: multiplier 0). Exact to rounding on a periodic orbit after the alignment.
* :func:`tangent_lyapunov` (the coupled model): the compiled tangent run of
  :mod:`casvoice.engines.tangent` (no Python per step: the section method's step loop costs
  ~80 µs a step with the tract), one tangent vector at fixed steps. Every
  :data:`~casvoice.engines.tangent.TANGENT_STEPS` steps it is divided by its size after
  three directions of exponent 0 are taken out: the tract's gauge (a uniform shift of ξ,
  with σ = μ + cξ shifted by c; see :func:`~.coupled_orbits.section_layout`) and a shift
  of the carried times (t, t_prev: the step reads only their difference), both exact
  symmetries removed exactly, and the flow direction f (the orbit's time shift), removed
  orthogonally in scaled coordinates, f from a step of δ = 10⁻³ Δt (:class:`_FlowDirection`).
  λ is the mean log growth per second after ``align`` s. The flow direction must be
  removed explicitly: on a closing orbit the fixed time grid locks to the contact events,
  so the step map contracts even along f (measured on set 2, 1800 Pa, 0.30 m: −43 1/s),
  and the growth of the area of two tangent vectors, which would otherwise give
  λ_P + 0 without knowing f, gives λ_P − 43 there.

``spread`` is the convergence of either: the largest distance of the running estimate from
the final one over the last half of the renormalisations.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..coupled_model import CoupledModel
from ..engines.coupled import (
    CoupledSimulation,
    TractWork,
    bind,
    coupled_simulation,
    coupled_z_from,
    initial_column,
    state_layout,
)
from ..engines.driver import check_chunk
from ..engines.modal_step import modal_inputs, to_modal, to_nodal
from ..engines.results import RunState
from ..engines.scheme import get_scheme
from ..engines.tangent import (
    SCHEME,
    TANGENT_STEPS,
    shifted_step_function,
    tangent_chunk_function,
)
from ..errors import CasvoiceError, ParameterError
from ._sampling import Buffered
from .sections import GlottisStepper, LevelSection, run_pass, section_map

#: Crossings that turn the tangent vector onto the leading direction before the estimate
#: starts (the second multiplier's share shrinks as |λ2/λ1|^n).
ALIGN_CROSSINGS = 5
#: The least number of crossings (periods) an estimate spans.
MIN_PERIODS = 20
#: The flow direction's step, in Δt (:class:`_FlowDirection`).
FLOW_STEP = 1e-3
#: The longest return time to the section (s): F0 below 20 Hz is no voice.
MAX_RETURN_S = 0.05


@dataclass(frozen=True)
class Lyapunov:
    """The largest Lyapunov exponent of the Poincaré map (module docstring).

    value : λ (1/s); spread : the largest distance of the running estimate from λ over the
    last half of the renormalisations (1/s); crossings : the periods summed (after the
    alignment; the tangent run: the elapsed time over the period); level : the section's L
    (m; None for the tangent run, which needs no section); elapsed : the time summed (s);
    method : "section" or "tangent"
    """

    value: float
    spread: float
    crossings: int
    level: float | None
    elapsed: float
    method: str = "section"


def _start_vectors(n: int, k: int = 1) -> np.ndarray:
    """Fixed unit vectors (n × k) with a share in every direction (the same at every point,
    so a map is reproducible)."""
    v = np.random.default_rng(19).standard_normal((n, k))
    return v / np.linalg.norm(v, axis=0)


def _estimate(logs, times) -> tuple[float, float]:
    running = np.cumsum(logs) / np.cumsum(times)
    lam = float(running[-1])
    half = running[len(running) // 2:]
    return lam, float(np.max(np.abs(half - lam)))


def section_lyapunov(params, state: RunState, level: float, rearm: float | None = None, *,
                     dt: float = 2e-5, periods: int = MIN_PERIODS,
                     align: int = ALIGN_CROSSINGS,
                     max_return: float = MAX_RETURN_S) -> Lyapunov:
    """λ of the glottis' (``params``) Poincaré map on Σ_L = {ΔW1 = ``level``, rising} (m;
    re-armed below ``rearm``, m), from the accurate scheme's carried ``state`` (a run's
    ``final_state``): ``align`` crossings to turn the tangent vector, then ``periods``
    crossings summed (module docstring).

    Raises :class:`ParameterError` for a level at or below ε and the section's
    :class:`~casvoice.errors.LevelLostError` when ΔW1 stops crossing it (no oscillation
    around it within ``max_return`` s)."""
    _check_state(state)
    params = params.validated()
    section = LevelSection(level, rearm)
    section.check(params)
    ps = run_pass(section, GlottisStepper(params, dt), np.asarray(state.z, float).copy(),
                  max_period=max_return)
    def advance(s, v):
        m = section_map(section, s, params, dt, max_return)
        return m.x1, m.jac_x @ v, m.period

    return _iterate(advance, ps.landing["x"].ravel(), level, align, periods)


def _iterate(advance, s, level: float, align: int, periods: int) -> Lyapunov:
    """One tangent vector through the Poincaré map ``advance(s, v) -> (s', v', T)`` from
    ``s``: ``align`` crossings, then ``periods`` summed (module docstring)."""
    v = _start_vectors(s.size)[:, 0]
    logs, times = [], []
    for i in range(align + periods):
        s, v, T = advance(s, v)
        r = float(np.linalg.norm(v))
        if not (math.isfinite(r) and r > 0):
            raise CasvoiceError(f"the tangent vector of the Poincaré map became {r!r}: the "
                                "state left the model's range")
        v = v / r
        if i >= align:
            logs.append(math.log(r))
            times.append(T)
    lam, spread = _estimate(logs, times)
    return Lyapunov(lam, spread, len(logs), float(level), float(np.sum(times)))


def _check_state(state: RunState) -> None:
    if state.scheme != SCHEME:
        raise ParameterError(f"the Lyapunov exponent steps the {SCHEME} scheme; the state is "
                             f"of the {state.scheme} scheme")


class _Quotient:
    """The coupled tangent's coordinates without its exact symmetries (module docstring),
    scaled: x (9), ξ_k − ξ_0 (k ≥ 1), μ = σ − cξ, μ_1 of the previous step and
    t_prev − t, each divided by its typical size (``scales``: x's nine, ξ's, μ's, in SI)."""

    def __init__(self, n: int, c: float, scales: dict):
        sch = get_scheme(SCHEME)
        self.ZL, self.n, self.c = state_layout(sch, n), n, c
        self.sx = np.asarray(scales["x"], float)
        self.sxi, self.smu, self.st = (float(scales[k]) for k in ("xi", "mu", "t"))

    def clean(self, V: np.ndarray) -> None:
        """Divide out (in place) the gauge and the time shift: ξ_0 = 0 with σ shifted by c ξ_0,
        and t = 0 with t_prev shifted (both exact symmetries of the step)."""
        ZL = self.ZL
        xi0 = V[ZL["xi"].start].copy()
        V[ZL["xi"]] -= xi0
        V[ZL["sigma"]] -= self.c * xi0
        t = V[ZL["t"]].copy()
        V[ZL["t_prev"]] -= t
        V[ZL["t"]] = 0.0
        V[ZL["mode"]] = 0.0

    def coords(self, V: np.ndarray) -> np.ndarray:
        """The scaled coordinates of cleaned tangent columns ``V`` (rows: as the class)."""
        ZL = self.ZL
        xi = V[ZL["xi"]]
        mu = V[ZL["sigma"]] - self.c * xi
        return np.vstack([V[ZL["x"]] / self.sx[:, None], xi[1:] / self.sxi, mu / self.smu,
                          V[ZL["mu1_prev"]][None] / self.smu,
                          V[ZL["t_prev"]][None] / self.st])


def tangent_scales(sim, since: float = 0.0) -> dict:
    """Typical sizes of the coupled state from a run ``sim`` (a CoupledSimulation), over
    its last ``1 − since`` share (``since`` in [0, 1): 0.5 leaves out a transient's first
    half): each glottis state's standard deviation, the RMS of ξ − ξ_0 and of μ over its
    snapshots (SI units; floors keep a resting state finite), and Δt for the times."""
    if not 0.0 <= since < 1.0:
        raise ParameterError(f"since = {since!r} must be a share of the run in [0, 1)")
    t = np.asarray(sim.t, float)
    t_from = t[0] + since * (t[-1] - t[0])
    x = np.asarray(sim.x, float)[t >= t_from]  # (steps, 9)
    sx = np.maximum(np.std(x, axis=0), 1e-9 + 1e-6 * np.max(np.abs(x), axis=0))
    snap = sim.snapshots
    keep = np.asarray(snap["t"], float) >= t_from
    xi = np.asarray(snap["xi"], float)[keep]
    mu = np.asarray(snap["mu"], float)[keep]
    rms = lambda a: float(np.sqrt(np.mean(a * a))) if a.size else 0.0  # noqa: E731
    return {"x": sx, "xi": max(rms(xi - xi[:, :1]), 1e-12), "mu": max(rms(mu), 1e-6),
            "t": float(sim.dt)}


class _FlowDirection:
    """The flow direction f = dz/dt of the coupled model at a carried state (SI units per
    s), from one step of δ = :data:`FLOW_STEP` Δt of the same scheme: (z(t + δ) − z)/δ, the
    tract's σ carried over to δ and back (:func:`~casvoice.engines.tangent.
    shifted_step_function`, compiled). Its error is O(ωδ): 2.5e-4 relative for a 4 kHz
    tract component at Δt = 2e-5 s. The extrapolation's previous point moves with the
    trajectory: its μ_1 at the rate of μ_1."""

    def __init__(self, model: CoupledModel, system, dt: float, rho: float):
        sch = get_scheme(SCHEME)
        self.n = system.n_elements + 1
        self.delta = FLOW_STEP * dt
        self.run = bind(model, self.delta, sch.tract_method, system)
        # through the zero-copy buffers: a plain call's DM conversions of z, p and q cost
        # ~0.15 ms, eight times the step
        self.step = Buffered(shifted_step_function(self.n)[0])
        self.ZL = state_layout(sch, self.n)
        self.c = 2 * rho / dt
        self.dc = 2 * rho / self.delta - self.c

    def __call__(self, z: np.ndarray) -> np.ndarray:
        ZL = self.ZL
        zn = self.step(z, self.run.p, self.run.q, self.dc)[0].ravel()
        f = (zn - z) / self.delta
        f[ZL["mu1_prev"]] = f[ZL["sigma"].start] - self.c * f[ZL["xi"].start]
        f[ZL["t_prev"]] = f[ZL["t"]] = 1.0
        f[ZL["mode"]] = 0.0
        return f


def tangent_lyapunov(model: CoupledModel, state: RunState, duration: float, *,
                     scales: dict, dt: float = 2e-5, align: float = 0.0,
                     period: float | None = None, tract_basis: str = "nodal") -> Lyapunov:
    """λ of the coupled ``model``'s Poincaré map by the compiled tangent run (module
    docstring) from its carried ``state`` (the accurate scheme's, a run's ``final_state``),
    over ``duration`` s after ``align`` s that turn the vector onto the leading direction;
    ``scales`` the state's typical sizes (:func:`tangent_scales`); ``period`` (s) only to
    report the periods summed (``crossings``). ``tract_basis`` ``"modal"`` steps the tract
    (state and tangent) in its eigenbasis (:mod:`casvoice.engines.modal_step`): the same
    discrete map (λ within 2e-8 relative of the nodal run's, the outputs 2e-12), a tangent
    step 2.3 against 4.2 µs, after one eigendecomposition of the tract (24-39 ms, kept by
    geometry: what a map's rows of one tube reuse); a ParameterError where the tract has no
    usable basis. ``"auto"`` takes the modal step where the basis is usable, else the
    nodal; ``"nodal"`` (default) as the engine's short runs step it. Everything around the
    chunks (the renormalisation, the flow direction, the snapshots) stays nodal.

    Raises :class:`CasvoiceError` when the tangent becomes non-finite or zero."""
    return _tangent_run(model, state, duration, scales, dt, align, period, record=False,
                        tract_basis=tract_basis)[0]


def tangent_window(model: CoupledModel, state: RunState, duration: float, *,
                   scales: dict, dt: float = 2e-5, align: float = 0.0,
                   period: float | None = None, tract_basis: str = "nodal"
                   ) -> tuple[Lyapunov, CoupledSimulation]:
    """:func:`tangent_lyapunov` (same arguments) and the run it rode on, ``align`` +
    ``duration`` s from ``state``, as the :class:`~casvoice.engines.coupled.
    CoupledSimulation` a simulation of that span would give (the nominal half of the
    tangent step is the engine's accurate step; snapshots every :data:`~casvoice.engines.
    tangent.TANGENT_STEPS` steps; its outputs checked as a simulation's are, once over the
    whole run): a map point's window and its λ from one run, where a separate window would
    step the orbit twice.

    Raises :class:`~casvoice.errors.DivergenceError` where the run leaves the model's range
    and :class:`CasvoiceError` when the tangent becomes non-finite or zero."""
    return _tangent_run(model, state, duration, scales, dt, align, period, record=True,
                        tract_basis=tract_basis)


#: The tangent run's ``tract_basis`` values (:func:`tangent_lyapunov`).
TANGENT_BASES = ("nodal", "modal", "auto")


class _Coordinates:
    """The tangent chunk's coordinates: the nodal state itself, or the modal one
    (:mod:`casvoice.engines.modal_step`), a linear map of it, applied alike to the state and
    to the tangent vector. ``tract_basis`` as :func:`tangent_lyapunov`'s."""

    def __init__(self, tract_basis: str, system, dt: float, rho: float):
        self.modal, self.args, self.q = False, None, None
        if tract_basis == "nodal":
            return
        try:
            self.q = modal_inputs(system, dt)
        except ParameterError:  # no usable basis (modal_step.basis says why)
            if tract_basis == "modal":
                raise
            return
        sch = get_scheme(SCHEME)
        self.modal = True
        self.args = (state_layout(sch, system.n_elements + 1), sch, system, dt, rho, self.q)

    def to_chunk(self, z: np.ndarray) -> np.ndarray:
        return to_modal(z, *self.args) if self.modal else z

    def from_chunk(self, z: np.ndarray) -> np.ndarray:
        return to_nodal(z, *self.args) if self.modal else z


def _tangent_run(model: CoupledModel, state: RunState, duration: float, scales: dict,
                 dt: float, align: float, period: float | None, record: bool,
                 tract_basis: str = "nodal"):
    _check_state(state)
    for name, v in (("duration", duration), ("dt", dt)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} = {v!r} s must be a positive time")
    if tract_basis not in TANGENT_BASES:
        raise ParameterError(f"tract_basis = {tract_basis!r}: choose one of {TANGENT_BASES}")
    t_wall = time.perf_counter()
    sch = get_scheme(SCHEME)
    params = model.parameters.validated()
    system = model.system()
    n = system.n_elements + 1
    run = bind(model, dt, sch.tract_method, system)
    z = coupled_z_from(state, sch, system, dt, params.rho)
    coords = _Coordinates(tract_basis, system, dt, params.rho)
    q = coords.q if coords.modal else run.q
    F, compiled = tangent_chunk_function(n, 1, modal=coords.modal)
    F = Buffered(F)  # (no DM conversions: ~0.7 ms a call)
    Q = _Quotient(n, 2 * params.rho / dt, scales)
    flow = _FlowDirection(model, system, dt, params.rho)
    nz = z.size
    live = np.arange(nz)[np.r_[Q.ZL["x"], Q.ZL["xi"], Q.ZL["sigma"], [Q.ZL["mu1_prev"]]]]
    v = np.zeros(nz)
    v[live] = _start_vectors(live.size)[:, 0]

    def normalised(v, z):
        """v cleaned of the exact symmetries and of the flow direction at z (orthogonally,
        in the scaled coordinates), and its size there."""
        Q.clean(v[:, None])
        f = flow(z)
        Q.clean(f[:, None])
        cv, cf = Q.coords(v[:, None])[:, 0], Q.coords(f[:, None])[:, 0]
        a = float(cv @ cf) / float(cf @ cf)
        v, cv = v - a * f, cv - a * cf
        r = float(np.linalg.norm(cv))
        if not (math.isfinite(r) and r > 0):
            raise CasvoiceError(f"the tangent vector became {r!r} near t = "
                                f"{float(z[Q.ZL['t']]):.4f} s: the state left the model's range")
        return v / r, r

    v, _ = normalised(v, z)
    t = float(z[Q.ZL["t"]])
    t_align, t_end = t + align, t + align + duration
    logs, times = [], []
    if record:  # the run's outputs and snapshots, as a simulation keeps them
        Ys, Zs = [initial_column(z, sch, system, dt, params.rho)[:, None]], [z[:, None]]
    zc = coords.to_chunk(z)  # the carried state in the chunk's coordinates, kept there
    while t < t_end - 0.5 * dt:
        w, Yk = F(np.concatenate([zc, coords.to_chunk(v)]), run.p, q)
        w = w.ravel()
        zc = w[:zc.size]
        z, v = coords.from_chunk(zc), coords.from_chunk(w[zc.size:])
        if record:
            Ys.append(Yk)
            Zs.append(z[:, None])
        t_new = float(z[Q.ZL["t"]])
        v, r = normalised(v, z)
        if t >= t_align - 0.5 * dt:
            logs.append(math.log(r))
            times.append(t_new - t)
        t = t_new
    if len(logs) < 2:
        raise ParameterError(f"duration = {duration:g} s is shorter than two tangent chunks "
                             f"({2 * TANGENT_STEPS * dt:g} s)")
    lam, spread = _estimate(logs, times)
    elapsed = float(np.sum(times))
    crossings = int(elapsed / period) if period else len(logs)
    lyap = Lyapunov(lam, spread, crossings, None, elapsed, method="tangent")
    if not record:
        return lyap, None
    # checked and summed once, whole: what a simulation does chunk by chunk (a NaN would
    # have stopped the loop above already, as a non-finite tangent)
    Yr = np.concatenate(Ys, axis=1)
    check_chunk(Yr, params, dt, sch, True, t)
    work = TractWork(system)
    work(Yr)
    sim = coupled_simulation(model, sch, dt, Yr, np.concatenate(Zs, axis=1), z, t, work,
                             time.perf_counter() - t_wall, compiled, model.flow_cutoff)
    return lyap, sim
