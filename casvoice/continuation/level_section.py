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

import numpy as np

from ..engines.api import simulate
from ..errors import CasvoiceError, ParameterError
from ..parameters import GlottisParameters
from .arclength import Branch, EventFunction, Restart, continue_branch, map_problem
from .orbits import OrbitMeasures
from .sections import (
    LevelSection,
    SectionMap,
    find_orbit,
    mid_level,
    section_map,
    sorted_multipliers,
)

#: One application of P_L: ``x1``, ``period``, ``jac_x``, ``jac_p``, ``min_dW1``,
#: ``switches`` (:class:`~.sections.SectionMap`).
LevelMap = SectionMap


def level_map(x0, params: GlottisParameters, level: float, dt: float = 2e-5,
              max_period: float = 0.05) -> SectionMap:
    """P_L from ``x0`` (a state with ΔW1 = ``level`` (m), rising; t = 0, open mode): the
    :class:`~.sections.SectionMap` of the :class:`~.sections.LevelSection` at ``level``
    (``jac_p``: ∂x1/∂p, the parameter vector in GlottisParameters.names() order, then Δt).

    Raises :class:`~casvoice.errors.LevelLostError` if ΔW1 does not fall below the level and
    rise through it again within ``max_period`` seconds (no oscillation around that level),
    and :class:`ParameterError` for a level at or below ε, where the section would meet the
    switching surface."""
    return section_map(LevelSection(float(level)), x0, params, dt, max_period)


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


def level_for(sim, after: float) -> float:
    """The mid-range of ΔW1 after ``after`` s of a simulation (m): a section level between
    its extremes (:func:`~.sections.mid_level`)."""
    return mid_level(sim.dW1[sim.t >= after])


def start_on_level(params: GlottisParameters, dt: float = 2e-5, settle: float = 0.3):
    """``(x, level)``: a guess on the level section for Newton and the level (m), from a
    simulation of ``settle`` s: the mid-range of ΔW1 over its second half, and the state
    where ΔW1 next rises through it. Raises :class:`CasvoiceError` when the folds do not
    oscillate there."""
    sim = simulate(params, duration=settle, scheme="accurate", dt=dt)
    level = level_for(sim, settle / 2)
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
    sim = simulate(base, duration=settle, scheme="accurate", dt=dt)
    if level is None:
        level = level_for(sim, settle / 2)
    # Newton first, at the start value, for a good point to begin from (the corrector
    # refines it anyway: not strict)
    def start_map(x):
        m = level_map(x, base, level, dt)
        return m.x1, m.jac_x, None

    x0 = find_orbit(start_map, state_on_level(sim, level, settle / 2), tol=1e-13, max_iter=20,
                    strict=False).x
    scale = np.append(np.maximum(np.abs(x0), 1e-3 * np.max(np.abs(x0))), abs(start) or 1.0)
    branch: Branch = continue_branch(problem, x0, start, scale=scale, **settings)
    return branch, level


def level_orbit(params: GlottisParameters, x0, level: float, dt: float = 2e-5) -> LevelOrbit:
    """The orbit of a converged branch point: its map at ``x0``, period and multipliers."""
    m = level_map(x0, params, level, dt)
    return LevelOrbit(np.asarray(x0, float), m.period, sorted_multipliers(m.jac_x), m.min_dW1,
                      bool(m.min_dW1 <= params.eps), params, level)
