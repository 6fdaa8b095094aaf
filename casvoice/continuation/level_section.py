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
from .arclength import (
    Branch,
    ContinuationError,
    EventFunction,
    Restart,
    continue_branch,
    map_problem,
)
from .ends import (
    RELEVEL_MARGIN,
    HopfWatch,
    join_segment,
    margin,
    orient,
    period_jump,
    relevel_point,
    section_stuck,
)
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
#: How many times a branch may move to a new level (where the section's margin on the orbit
#: falls below :data:`~.ends.RELEVEL_MARGIN`, or the orbit stopped crossing it).
MAX_RELEVELS = 40
#: The largest relative change of the period between consecutive points: a corrector that
#: lands on a k-period return (the level crossed only every k-th period) is rejected. The
#: glottis' own period moves by a few % per default step; the k-period return by ≥ 100 %.
MAX_PERIOD_CHANGE = 0.25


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
    ``multipliers`` (by descending modulus), ``min_dW1`` (m) and whether it ``closes``; on a
    branch's point, ``steps_before``: the steps the branch took on earlier levels (a
    restart from the point goes on counting from there)."""

    x0: np.ndarray
    period: float
    multipliers: np.ndarray
    min_dW1: float
    closes: bool
    params: GlottisParameters
    level: float
    steps_before: int = 0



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
                          restart: Restart | None = None, amplitudes=(),
                          steps_before: int = 0):
    """Follow the glottis' periodic orbit in ``parameter`` from ``start`` towards ``stop``
    (its SI units) by pseudo-arclength continuation on Σ_L, through grazings.

    The first orbit is found from a simulation of ``settle`` s at ``start``; the level L is
    the mid-range of its ΔW1 unless given. It is held while it lies well inside the orbit's
    range of ΔW1; where its margin (:func:`~.ends.margin`) falls below
    :data:`~.ends.RELEVEL_MARGIN`, or the corrector fails because the orbit no longer crosses
    it, the branch moves to the mid-range of its last orbit and goes on the way it was going
    (at most :data:`MAX_RELEVELS` times). The parameter is scaled by |start| and the state by
    its orbit's magnitudes, so ``ds`` is a relative step. A corrector whose orbit's period
    jumped by more than :data:`MAX_PERIOD_CHANGE` (a return every k-th period) is retried
    shorter. Where the oscillation's amplitude goes to zero the branch ends, ``stopped ==
    "hopf"`` (:class:`~.ends.HopfWatch`; the estimate in ``branch.end_mu``).
    Returns ``(branch, level)``: a :class:`casvoice.continuation.arclength.Branch` whose
    points carry the multipliers and stability and their orbit (``point.orbit``, a
    :class:`LevelOrbit` with its level), with the grazing (``"grazing"`` events:
    min ΔW1 = ε) and the bifurcations located, and the last level used (m).

    restart : go on from a point of an earlier run of the same branch (its
        :attr:`~casvoice.continuation.arclength.Point.restart`, with the ``level`` that run
        used): no simulation, and the points are those the unbroken run would have found
        after it (the restart point itself is not among them)
    amplitudes : with ``restart``, the (μ, max − min ΔW1 in m) of the earlier run's points
        that steps went on from, in order (what its :class:`~.ends.HopfWatch` saw), so that
        the resumed branch ends at its Hopf point where the unbroken one does;
        steps_before : with ``restart``, its point's :attr:`LevelOrbit.steps_before`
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

    lo, hi = min(start, stop), max(start, stop)
    settings = dict(ds=ds, ds_max=ds_max, ds_min=1e-6, mu_range=(lo, hi), tol=1e-11,
                    locate_tol=1e-9)
    direction = 1 if stop > start else -1
    if restart is None:
        sim = simulate(base, duration=settle, scheme="accurate", dt=dt)
        if level is None:
            level = level_for(sim, settle / 2)

        # Newton first, at the start value, for a good point to begin from (the corrector
        # refines it anyway: not strict)
        def start_map(x):
            m = level_map(x, base, level, dt)
            return m.x1, m.jac_x, None

        x0 = find_orbit(start_map, state_on_level(sim, level, settle / 2), tol=1e-13,
                        max_iter=20, strict=False).x
        scale = np.append(np.maximum(np.abs(x0), 1e-3 * np.max(np.abs(x0))), abs(start) or 1.0)
        mu0 = float(start)
    else:
        x0, mu0, scale = restart.x, restart.mu, restart.scale

    def problem(lv):
        def map_fn(x, mu):
            m = level_map(x, at(mu), lv, dt)
            return m.x1, m.jac_x, m.jac_p[:, k_par]

        def grazing(x, mu):
            return level_map(x, at(mu), lv, dt).min_dW1 - params.eps

        def accept(previous, new):  # another orbit (a multiple of the period), not the branch
            t0 = level_map(previous.x, at(previous.mu), lv, dt).period
            return period_jump(t0, level_map(new.x, at(new.mu), lv, dt).period,
                               limit=MAX_PERIOD_CHANGE)

        return map_problem(map_fn, events=[EventFunction("grazing", grazing)], accept=accept)

    def probe(lv, x, mu, d):
        """The change of (μ, period) along d, scaled: what orients a re-levelled tangent."""
        d = 1e-4 * d / np.linalg.norm(d / scale)
        t0 = level_map(x, at(mu), lv, dt).period
        t1 = level_map(x + d[:-1], at(mu + d[-1]), lv, dt).period
        return np.array([d[-1] / scale[-1], (t1 - t0) / t0])

    def relevel(lv, x, mu, t_old):
        """A new level through the orbit at (x, μ) (its mid-range), the orbit's point on it
        and the start tangent there, signed to go on the way the branch went."""
        m = level_map(x, at(mu), lv, dt)
        new = mid_level([m.min_dW1, m.max_dW1])
        if not new > params.eps:
            raise CasvoiceError(f"no section level above eps: ΔW1 spans {m.min_dW1:.3g} to "
                                f"{m.max_dW1:.3g} m")
        x_new = level_map(m.x1, at(mu), new, dt).x1
        mn = level_map(x_new, at(mu), new, dt)
        jz = np.hstack([(mn.jac_x - np.eye(x_new.size)) * scale[:-1],
                        (mn.jac_p[:, k_par] * scale[-1])[:, None]])
        null = np.linalg.svd(jz)[2][-1] * scale
        forward = probe(lv, x, mu, np.asarray(t_old, float))
        return new, x_new, orient(null, forward, lambda d: probe(new, x_new, mu, d))

    hopf, whole, notes, tangent, relevels = HopfWatch(parameter), Branch(), [], None, 0
    for mu, amplitude in amplitudes:
        hopf.add(mu, amplitude)
    # the steps of the segments before this one (on other levels): max_steps counts them
    steps_before = int(steps_before) if restart is not None else 0
    first = restart is None
    while True:
        if restart is not None:  # resumed where the unbroken run moved its level: move here
            try:
                m = level_map(restart.x, at(restart.mu), level, dt)
                if margin(m.min_dW1, m.max_dW1, level) < RELEVEL_MARGIN:
                    level, x0, tangent = relevel(level, restart.x, restart.mu, restart.tangent)
                    steps_before, relevels = steps_before + restart.steps, relevels + 1
                    mu0, restart, first = restart.mu, None, False
                    notes.append(f"{level * 1e3:.4g} mm at {parameter} = {mu0:.6g}")
            except CasvoiceError:  # no orbit there: the restart below says so
                pass
        ended: dict = {}
        skip = [not first and restart is None]

        def watch(pt, lv=level, skip=skip, ended=ended, relevels=relevels,
                  before=steps_before):
            if skip[0]:  # a re-levelled segment's first point: the last one's orbit again
                skip[0] = False
                return True
            m = level_map(pt.x, at(pt.mu), lv, dt)
            pt.orbit = LevelOrbit(np.asarray(pt.x, float), m.period,
                                  sorted_multipliers(m.jac_x), m.min_dW1,
                                  bool(m.min_dW1 <= params.eps), at(pt.mu), lv, before)
            if on_point is not None and on_point(pt) is False:
                return False
            if pt.ds_next is None or pt.label is not None:
                return True  # a located event inside a step: no step goes on from it
            hopf.add(pt.mu, m.max_dW1 - m.min_dW1)
            why = hopf.end()
            if why:
                ended["hopf"] = why
                return False
            if margin(m.min_dW1, m.max_dW1, lv) < RELEVEL_MARGIN and pt.steps > 0 \
                    and relevels < MAX_RELEVELS:
                ended["relevel"] = pt
                return False
            return True

        try:
            branch = continue_branch(problem(level), x0, mu0, scale=scale, on_point=watch,
                                     direction=direction if tangent is None else 1,
                                     tangent=tangent, restart=restart,
                                     max_steps=max_steps - steps_before, **settings)
        except ContinuationError as exc:
            if first or restart is not None:
                raise
            # a re-levelled segment that cannot start: the branch ends before it
            whole.stopped, whole.error = "ds_min", exc
            whole.message = f"after moving the section to ΔW1 = {notes[-1]}: {exc}"
            notes = []
            break
        pts = branch.points if first or restart is not None else branch.points[1:]
        whole.parameter = parameter
        first, restart, tangent = False, None, None
        if join_segment(whole, branch, pts, max_steps, ended, hopf):
            break
        last = relevel_point(branch, ended, relevels, MAX_RELEVELS)
        if last is None:
            break
        try:
            level, x0, tangent = relevel(level, last.x, last.mu, last.tangent)
        except (CasvoiceError, np.linalg.LinAlgError) as exc:
            section_stuck(whole, ended, f"{parameter} = {last.mu:.6g}", exc)
            break
        mu0, relevels, steps_before = last.mu, relevels + 1, steps_before + last.steps
        notes.append(f"{level * 1e3:.4g} mm at {parameter} = {mu0:.6g}")
    if notes:
        times = "once" if len(notes) == 1 else f"{len(notes)} times"
        whole.message += f" (the section moved {times}, last to ΔW1 = {notes[-1]})"
    return whole, level


def level_orbit(params: GlottisParameters, x0, level: float, dt: float = 2e-5) -> LevelOrbit:
    """The orbit of a converged branch point: its map at ``x0``, period and multipliers."""
    m = level_map(x0, params, level, dt)
    return LevelOrbit(np.asarray(x0, float), m.period, sorted_multipliers(m.jac_x), m.min_dW1,
                      bool(m.min_dW1 <= params.eps), params, level)
