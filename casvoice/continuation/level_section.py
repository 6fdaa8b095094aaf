"""Periodic orbits of the glottis on a section that survives a grazing, and their
pseudo-arclength continuation in any parameter (issue 9 §4–5, the glottis alone).

The opening section of :mod:`.orbits` (ΔW1 = ε crossed upwards) ceases to exist where the
folds stop closing: a grazing of the switching surface, near p_sub = 290 Pa for the
reference glottis. The section here is a *level* of the opening instead,

    Σ_L = {ΔW1 = L, ΔW1 rising},

with L between the extremes of ΔW1 on the orbit (well above ε, so a step never crosses Σ_L
and the switching surface at once). It exists whether or not the glottis closes, and the
map P_L on it is continuous across the grazing: only its Jacobian changes, by the saltation
of the closing and opening that appear or disappear.

The map runs the accurate scheme's fixed steps from a state on Σ_L (t = 0, open) to the next
upward crossing of ΔW1 = L, which is located inside its step by Illinois iterations on
sub-steps (:func:`casvoice.engines.accurate.switch_point` with the level as its guard).
Its Jacobians ∂P/∂x and ∂P/∂μ (μ: any glottis parameter) are products of the step
Jacobians by AD through the located switches, as for the opening section. The grazing
function g = min over the orbit of ΔW1 − ε (sampled, refined by the parabola through the
three samples around the minimum) is zero where closure appears or disappears; it is a user
event of the continuation (:func:`casvoice.continuation.arclength.continue_branch`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from ..engines import accurate
from ..engines.run import step_function
from ..engines.scheme import STEP_INPUTS, STEP_OUTPUTS
from ..errors import CasvoiceError, ParameterError
from ..parameters import GlottisParameters
from ._sampling import Buffered, SampledMinimum
from .arclength import Branch, EventFunction, Restart, continue_branch, map_problem
from .orbits import OrbitMeasures

Z, Y = accurate.Z, STEP_OUTPUTS
_CACHE: dict = {}


def _functions():
    """``(step_jac, plain_jacs, level_point)``, built once: the accurate step with its
    Jacobians w.r.t. the carried state and the inputs (every step that switches); the same
    for a step that does not switch, one function per mode, compiled (the other 99 % of
    steps: the switch search is left out, ~15× cheaper); and the crossing of a level L of
    ΔW1 inside a step from an open state: (τ, x there, and their Jacobians w.r.t. z, p)."""
    if "f" not in _CACHE:
        from ..engines.compile import compile_function

        step = step_function(accurate.ACCURATE)
        z = ca.SX.sym("z", Z.size)
        p = ca.SX.sym("p", STEP_INPUTS.size)
        level = ca.SX.sym("L")
        z_next, y = step(z, p)
        step_jac = ca.Function("step_jacs", [z, p], [z_next, y, ca.jacobian(z_next, z),
                                                     ca.jacobian(z_next, p)], {"cse": True})
        P, dt = G.unpack(p[STEP_INPUTS["params"]]), p[STEP_INPUTS["dt"]]
        plain = {}
        for mode, name in ((G.OPEN, "open"), (G.CLOSED, "closed")):
            x_full, crossing = accurate.full_step(z, P, dt, mode=mode)
            zn = ca.vertcat(x_full, z[Z["t"]] + dt, mode)  # in the order of Z
            f = ca.Function(f"plain_step_jacs_{name}", [z, p],
                            [zn, crossing, ca.densify(ca.jacobian(zn, z)),
                             ca.densify(ca.jacobian(zn, p))], {"cse": True})
            plain[mode] = Buffered(compile_function(f)[0])
        x = z[Z["x"]]
        x_full = accurate.imex_step(x, G.OPEN, dt, 0.0, P)
        tau, x_at = accurate.switch_point(
            x, x_full, G.OPEN, P, dt, guard=lambda X: G.openings(X, P)[0] - level)
        level_point = ca.Function("level_point", [z, p, level],
                                  [tau, x_at, ca.jacobian(x_at, z), ca.jacobian(x_at, p)],
                                  {"cse": True})
        _CACHE["f"] = (step_jac, plain, level_point)
    return _CACHE["f"]


@dataclass
class LevelMap:
    """One application of P_L: ``x1`` the state at the next crossing (m, m/s), ``period``
    the time taken (s), ``jac_x`` = ∂x1/∂x0 (9 × 9), ``jac_p`` = ∂x1/∂p (9 × the parameter
    vector, GlottisParameters.names() order, then Δt), ``min_dW1`` the smallest ΔW1 on the
    way (m), ``switches`` the mode switches on the way."""

    x1: np.ndarray
    period: float
    jac_x: np.ndarray
    jac_p: np.ndarray
    min_dW1: float
    switches: int


def level_map(x0, params: GlottisParameters, level: float, dt: float = 2e-5,
              max_period: float = 0.05) -> LevelMap:
    """P_L from ``x0`` (a state with ΔW1 = ``level`` (m), rising; t = 0, open mode).

    Raises :class:`CasvoiceError` if ΔW1 does not fall below the level and rise through it
    again within ``max_period`` seconds (no oscillation around that level), and
    :class:`ParameterError` for a level at or below ε, where the section would meet the
    switching surface."""
    params = params.validated()
    if not level > params.eps:
        raise ParameterError(f"section level L = {level:g} m must lie above eps = "
                             f"{params.eps:g} m (between the extremes of ΔW1 on the orbit)")
    step_jac, plain, level_point = _functions()
    p = STEP_INPUTS.pack(params=params.vector(), dt=dt)
    z = accurate.initial_z(np.asarray(x0, float), 0.0, G.OPEN)
    Jz, Jp = np.eye(Z.size), np.zeros((Z.size, STEP_INPUTS.size))
    below, switches = False, 0
    lowest = SampledMinimum()
    for _ in range(int(max_period / dt) + 1):
        zn, crossed, jz, jp = plain[G.OPEN if z[Z["mode"]] > 0.5 else G.CLOSED](z, p)
        if not crossed.item():  # the step as the plain (no switch) function took it
            z_next = zn.ravel()
            y = np.full(Y.size, -1.0)  # no switch: t_switch < 0
        else:
            z_next, y, jz, jp = (np.array(a) for a in step_jac(z, p))
            z_next, y = z_next.ravel(), y.ravel()
        d0 = G.narrow_opening(z[Z["w11"]], z[Z["w21"]], params.g)
        d1 = G.narrow_opening(z_next[Z["w11"]], z_next[Z["w21"]], params.g)
        lowest.add(d0)
        crossing = below and d0 < level <= d1
        if crossing:
            if y[Y["t_switch"]] >= 0:
                raise CasvoiceError(
                    f"the step that crosses ΔW1 = {level:g} m also switches the mode: "
                    "choose a level farther from eps")
            tau, x_at, dxz, dxp = (np.array(a) for a in level_point(z, p, level))
            jac_x = (dxz @ Jz)[:, Z["x"]]
            jac_p = dxz @ Jp + dxp
            return LevelMap(x_at.ravel(), float(z[Z["t"]] + tau.item()), jac_x, jac_p,
                            lowest.value(min(d0, d1)), switches)
        switches += int(y[Y["t_switch"]] >= 0)
        below = below or d1 < level
        Jz, Jp = jz @ Jz, jz @ Jp + jp
        z = z_next
    raise CasvoiceError(f"ΔW1 did not fall below and rise through {level:g} m within "
                        f"{max_period:g} s: no oscillation around that level")


@dataclass
class LevelOrbit(OrbitMeasures):
    """A periodic orbit through Σ_L: the state ``x0`` there, its ``period`` (s), Floquet
    ``multipliers`` (by descending modulus), ``min_dW1`` (m) and whether it ``closes``."""

    x0: np.ndarray
    period: float
    multipliers: np.ndarray
    min_dW1: float
    closes: bool
    params: GlottisParameters
    level: float



def state_on_level(sim, level: float, after: float) -> np.ndarray:
    """A simulated state where ΔW1 rises through ``level`` after ``after`` seconds, linearly
    interpolated between the steps around the crossing (a guess for Newton)."""
    d = sim.dW1
    k = np.flatnonzero((d[:-1] < level) & (d[1:] >= level) & (sim.t[:-1] >= after))
    if len(k) == 0:
        raise CasvoiceError(f"ΔW1 never rises through {level:g} m after {after:g} s")
    k = int(k[0])
    w = (level - d[k]) / (d[k + 1] - d[k])
    return (1 - w) * sim.x[k] + w * sim.x[k + 1]


def _level_for(sim, after: float) -> float:
    """The mid-range of ΔW1 after ``after`` s: a section level between its extremes."""
    d = sim.dW1[sim.t >= after]
    return float(0.5 * (d.min() + d.max()))


def start_on_level(params: GlottisParameters, dt: float = 2e-5, settle: float = 0.3):
    """``(x, level)``: a guess on the level section for Newton and the level (m), from a
    simulation of ``settle`` s: the mid-range of ΔW1 over its second half, and the state
    where ΔW1 next rises through it. Raises :class:`CasvoiceError` when the folds do not
    oscillate there."""
    from ..engines.run import simulate_glottis

    sim = simulate_glottis(params, duration=settle, scheme="accurate", dt=dt, progress=False)
    level = _level_for(sim, settle / 2)
    if not level > params.eps:
        raise CasvoiceError(f"ΔW1 stays near eps = {params.eps:g} m: the folds do not "
                            "oscillate around a level above it")
    return state_on_level(sim, level, settle / 2), level


def continue_level_orbits(parameter: str, start: float, stop: float,
                          params: GlottisParameters | None = None, *, dt: float = 2e-5,
                          level: float | None = None, settle: float = 0.3, ds: float = 0.02,
                          ds_max: float = 0.1, max_steps: int = 200, on_point=None,
                          restart: Restart | None = None):
    """Follow the glottis' periodic orbit in ``parameter`` from ``start`` towards ``stop``
    (its SI units) by pseudo-arclength continuation on Σ_L, through grazings.

    The first orbit is found from a simulation of ``settle`` s at ``start``; the level L is
    the mid-range of its ΔW1 unless given, and is held for the whole branch. The parameter is
    scaled by |start| and the state by its orbit's magnitudes, so ``ds`` is a relative step.
    Returns ``(branch, level)``: a :class:`casvoice.continuation.arclength.Branch` whose
    points carry the multipliers and stability, with the grazing (``"grazing"`` events:
    min ΔW1 = ε) and the bifurcations located, and the level used (m).

    restart : go on from a point of an earlier run of the same branch (its
        :attr:`~casvoice.continuation.arclength.Point.restart`, with the ``level`` that run
        used): no simulation, and the points are those the unbroken run would have found
        after it (the restart point itself is not among them)
    """
    from ..engines.run import simulate_glottis

    params = (params or GlottisParameters()).validated()
    names = GlottisParameters.names()
    if parameter not in names:
        raise ParameterError(f"unknown parameter {parameter!r}; choose one of {names}")
    k_par = names.index(parameter)
    base = params.with_(**{parameter: start})
    if restart is not None and level is None:
        raise ParameterError("a restart needs the section level its branch was continued on")

    def at(mu):
        try:
            return params.with_(**{parameter: float(mu)})
        except ParameterError as exc:  # out of the model's domain: a failed step
            raise CasvoiceError(str(exc)) from None

    def map_fn(x, mu):
        m = level_map(x, at(mu), level, dt)
        return m.x1, m.jac_x, m.jac_p[:, k_par]

    def grazing(x, mu):
        return level_map(x, at(mu), level, dt).min_dW1 - params.eps

    problem = map_problem(map_fn, events=[EventFunction("grazing", grazing)])
    lo, hi = min(start, stop), max(start, stop)
    settings = dict(direction=1 if stop > start else -1, ds=ds, ds_max=ds_max, ds_min=1e-6,
                    mu_range=(lo, hi), max_steps=max_steps, tol=1e-11, on_point=on_point,
                    locate_tol=1e-9)
    if restart is not None:
        return continue_branch(problem, restart.x, restart.mu, restart=restart,
                               **settings), level
    sim = simulate_glottis(base, duration=settle, scheme="accurate", dt=dt, progress=False)
    if level is None:
        level = _level_for(sim, settle / 2)
    # Newton first, at the start value, for a good point to begin from
    x0 = state_on_level(sim, level, settle / 2)
    for _ in range(20):
        m = level_map(x0, base, level, dt)
        r = m.x1 - x0
        if np.linalg.norm(r) < 1e-13 * np.linalg.norm(x0):
            break
        x0 = x0 - np.linalg.solve(m.jac_x - np.eye(G.N_STATE), r)
    scale = np.append(np.maximum(np.abs(x0), 1e-3 * np.max(np.abs(x0))), abs(start) or 1.0)
    branch: Branch = continue_branch(problem, x0, start, scale=scale, **settings)
    return branch, level


def level_orbit(params: GlottisParameters, x0, level: float, dt: float = 2e-5) -> LevelOrbit:
    """The orbit of a converged branch point: its map at ``x0``, period and multipliers."""
    m = level_map(x0, params, level, dt)
    mult = np.linalg.eigvals(m.jac_x)
    mult = mult[np.argsort(-np.abs(mult))]
    return LevelOrbit(np.asarray(x0, float), m.period, mult, m.min_dW1,
                      bool(m.min_dW1 <= params.eps), params, level)
