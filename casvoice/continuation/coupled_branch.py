"""Branches of the coupled model's periodic orbits in one parameter (issue 9 §5): the tube
length of the straight-tube experiment, or any glottis parameter, by the generic
pseudo-arclength engine of :mod:`.arclength` on the coupled Poincaré map of
:mod:`.coupled_orbits`.

The unknowns are the orbit's point on the level section Σ_L = {ΔW1 = L, rising} (210
numbers at N = 100: the glottis, ξ − ξ_0 and μ at the nodes) and the parameter μ. The
residual is P(s, μ) − s with ∂P/∂s by AD through the located switches (the structured
monodromy of :class:`.coupled_orbits._LinearTract`) and **∂P/∂μ by a central finite
difference** (step 1e-5 relative): the model is rebuilt in NumPy for each μ (the tube's
geometry and FEM matrices, or the glottis parameter vector), which AD does not see. The
level L and the crossing's re-arm threshold are fixed for the whole branch, so the section
exists on both sides of a grazing (where closure appears or disappears) and the branch is
followed through it; the grazing itself is located as the zero of min over the orbit of
ΔW1 − ε. Folds, period doublings and tori come from the engine's multiplier tests; every
point is marked stable when all its multipliers lie inside the unit circle.

The arclength is measured on scaled variables: each glottis coordinate by its magnitude on
the first orbit, each of the two tract blocks (ξ, μ) by its RMS there times the square root
of its size (so a block counts as one coordinate, not as a hundred), and μ by |start|, so
``ds`` is a relative step; then each block is weighted down by its sensitivity to μ on the
first orbit (:data:`STATE_SHARE`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..coupled_model import CoupledModel
from ..errors import CasvoiceError, ParameterError
from ..threads import single_threaded
from .arclength import (
    Branch,
    ContinuationError,
    EventFunction,
    Restart,
    continue_branch,
    map_problem,
    switch_period_doubling,
)
from .coupled_orbits import CoupledLevelMap, CoupledSection, compose_maps, coupled_orbit
from .ends import (
    MAX_PERIOD_CHANGE,  # noqa: F401  (its home was here: the docstrings name it)
    RELEVEL_MARGIN,
    HopfWatch,
    join_segment,
    margin,
    orient,
    relevel_point,
    section_stuck,
)
from .ends import period_jump as _period_jump
from .sections import mid_level

#: Relative step of the central difference ∂P/∂μ.
FD_STEP = 1e-5
#: The most each block of the state (glottis, ξ, μ) may move along the first tangent,
#: relative to the parameter. The orbit's state at the section instant changes by tens of
#: percent per percent of tube length, and with ripples a few millimetres long (the phase of
#: the tract's higher modes at that instant turns with the length): weighted equally it
#: would turn the tangent by more than ``max_turn`` between steps of a millimetre. Weighted
#: down, the parameter steers the arclength (steps of ~2 % of the length), and a fold, where
#: the parameter turns back, is still passed, by smaller steps.
STATE_SHARE = 0.1
#: How many times a branch may move to a new section level: where the section's margin on
#: the orbit falls below :data:`~.ends.RELEVEL_MARGIN`, or after the corrector failed
#: because the orbit stopped crossing the level.
MAX_RELEVELS = 40
#: A fold of a period-k branch whose first pass returns this close to its start (relative
#: to |s|, :meth:`CoupledFamily.merged`) is the period doubling the orbit is born at: the
#: branch ends there (``stopped == "event"``), or it would go back along the same orbit
#: started from its other cycle. Set 1's period-2 branch at 800 Pa: 2.2e-5 at that located
#: fold (0.397309 m), 7.8e-3 and 4.4e-2 at the points 3 µm and 0.09 mm before it.
MERGED = 1e-3
#: ... and a corrected point whose first pass returns within this is the period-1 orbit
#: itself (1e-11 on set 1's, beyond that doubling): rejected, so that the fold is located
#: first (:meth:`CoupledFamily.accept`).
ONE_ORBIT = 1e-6
#: The arclength step (scaled) of the probe that orients a re-levelled segment's tangent.
PROBE_STEP = 1e-4


class SectionCache:
    """The coupled model's sections and their maps at parameter values ``key`` (a tuple),
    built by ``make(*key) -> CoupledModel`` on the fixed section (``level``, ``rearm``, m;
    ``dt``, s), the oldest dropped first once ``sections`` (``maps``) are kept: the corrector,
    the event test and the finite differences ask for the same ones. With ``returns`` = k > 1
    a map is P^k (:func:`~.coupled_orbits.compose_maps`), its passes cached one by one."""

    def __init__(self, make: Callable, level: float, rearm: float, dt: float, *,
                 sections: int = 6, maps: int = 12, returns: int = 1,
                 switching: str = "ramp"):
        self.make, self.level, self.rearm, self.dt = make, float(level), float(rearm), float(dt)
        self.returns, self.switching = int(returns), switching
        self.kept = (int(sections), int(maps) * self.returns)
        self._sections: OrderedDict = OrderedDict()
        self._maps: OrderedDict = OrderedDict()

    def section(self, key: tuple) -> CoupledSection:
        if key not in self._sections:
            try:
                model = self.make(*key)
            except ParameterError as exc:  # out of the model's domain: a failed step
                raise CasvoiceError(str(exc)) from None
            self._sections[key] = CoupledSection(model, self.level, self.dt, rearm=self.rearm,
                                                 switching=self.switching)
            if len(self._sections) > self.kept[0]:
                self._sections.popitem(last=False)
        return self._sections[key]

    def map(self, s, key: tuple, jacobian: bool = True) -> CoupledLevelMap:
        if self.returns == 1:
            return self._pass(s, key, jacobian)
        passes = [self._pass(s, key, jacobian)]
        for _ in range(self.returns - 1):
            passes.append(self._pass(passes[-1].s1, key, jacobian))
        return compose_maps(passes)

    def _pass(self, s, key: tuple, jacobian: bool) -> CoupledLevelMap:
        full = (np.asarray(s, float).tobytes(), *key)
        hit = self._maps.get(full)
        if hit is not None and (hit.jac is not None or not jacobian):
            return hit
        m = self.section(key).map(s, jacobian=jacobian)
        self._maps[full] = m
        if len(self._maps) > self.kept[1]:
            self._maps.popitem(last=False)
        return m


class CoupledFamily:
    """The coupled model along a parameter: ``make(mu) -> CoupledModel`` and the fixed
    section (``level``, ``rearm``, m; ``dt``, s). Sections and maps are cached
    (:class:`SectionCache`).

    ``relevels`` counts the sections the branch moved through before this one, and
    ``steps_before`` the continuation steps it took on them (what a restart on this section
    needs to go on as the unbroken branch did). ``returns`` = k: the family's orbits are
    period-k, fixed points of P^k (its maps are P^k's). ``switching``: the maps' step with a
    switch (:data:`~.coupled_orbits.SWITCHINGS`)."""

    def __init__(self, make: Callable[[float], CoupledModel], level: float, rearm: float,
                 dt: float = 2e-5, *, relevels: int = 0, steps_before: int = 0,
                 returns: int = 1, switching: str = "ramp"):
        self.make, self.level, self.rearm, self.dt = make, float(level), float(rearm), float(dt)
        self.relevels, self.steps_before = int(relevels), int(steps_before)
        self.returns, self.switching = int(returns), switching
        self._cache = SectionCache(make, level, rearm, dt, returns=self.returns,
                                   switching=switching)

    def section(self, mu: float) -> CoupledSection:
        return self._cache.section((float(mu),))

    def map(self, s, mu: float, jacobian: bool = True) -> CoupledLevelMap:
        return self._cache.map(s, (float(mu),), jacobian)

    def map_fn(self, s, mu):
        """(P, ∂P/∂s, ∂P/∂μ) for :func:`~.arclength.map_problem`; ∂P/∂μ by central difference."""
        m = self.map(s, mu)
        h = FD_STEP * max(abs(mu), 1e-12)
        up, down = self.map(s, mu + h, False), self.map(s, mu - h, False)
        return m.s1, m.jac, (up.s1 - down.s1) / (2 * h)

    def accept(self, previous, new) -> str | None:
        """Reject a corrected point whose period differs from the previous point's by more
        than :data:`MAX_PERIOD_CHANGE`: the corrector, started far from the branch (the
        tract's field turns fast with the parameter), converged onto another orbit.

        Of a period-k family, also a point on the period-1 orbit taken k times (first pass
        within :data:`ONE_ORBIT` of its start: a fixed point of P^k too, beyond the doubling
        the period-k orbit is born at) and one whose cycles come out rotated (its periods
        match the previous point's best in another order: the corrector went to another
        of the orbit's k points on the section; measured on set 1's period-2 branch at
        0.3939 m, its cycles' periods swapped, 4.66 + 4.83 → 4.84 + 4.68 ms)."""
        old, m = self.map(previous.x, previous.mu), self.map(new.x, new.mu)
        if self.returns > 1:
            gap = self.merged(new.x, new.mu)
            if gap < ONE_ORBIT:
                return (f"its first cycle returns within {gap:.2g} of its start: the period-1 "
                        f"orbit taken {self.returns} times, not the branch")
            t0 = np.array([p.period for p in old.passes])
            t1 = np.array([p.period for p in m.passes])
            miss = [np.abs(np.roll(t1, -r) - t0).sum() for r in range(self.returns)]
            # (decisively: near the doubling the cycles' periods are nearly equal, and their
            # order means nothing; the swap measured moved them by 3.3 % of the whole period)
            if int(np.argmin(miss)) != 0 and miss[0] > 0.01 * old.period:
                return ("its cycles came out in another order (periods "
                        + " + ".join(f"{1e3 * t:.4g}" for t in t1) + " ms after "
                        + " + ".join(f"{1e3 * t:.4g}" for t in t0)
                        + "): another of the orbit's points on the section")
        return _period_jump(old.period, m.period, "period", "another orbit, not the branch")

    def merged(self, s, mu) -> float | None:
        """Of a period-k family (k > 1): how far the orbit's first pass returns from its
        start, relative to |s|; ≈ 0 where the period-k orbit is a period-1 orbit taken k
        times (the period doubling it is born at: a fold of P^k). None for k = 1."""
        if self.returns == 1:
            return None
        s = np.asarray(s, float)
        return float(np.linalg.norm(self.map(s, mu, False).passes[0].s1 - s)
                     / np.linalg.norm(s))

    def relevel(self, s, mu) -> tuple[CoupledFamily, np.ndarray]:
        """A family on a new section through the orbit at (s, μ), the mid-range of its ΔW1
        (re-armed as :func:`~.coupled_orbits.coupled_orbit` does), and the orbit's point on
        it: for a branch whose oscillation no longer spans the old level."""
        m = self.map(s, mu, False)
        eps = self.section(mu).params.eps
        # the band every cycle spans (the whole range of a period-1 orbit)
        level = mid_level([m.span_min, m.span_max])
        if not level > eps:
            raise CasvoiceError(f"no section level above eps: ΔW1 spans {m.span_min:.3g} to "
                                f"{m.span_max:.3g} m")
        fam = CoupledFamily(self.make, level, 0.5 * (level + max(m.span_min, eps)), self.dt,
                            relevels=self.relevels + 1, steps_before=self.steps_before,
                            returns=self.returns, switching=self.switching)
        old = self.section(mu)
        s_new = fam.section(mu).run_to_level(old.carried(np.asarray(s, float))).s1
        return fam, s_new

    def grazing(self, s, mu) -> float:
        """min over the orbit of ΔW1 − ε (m): zero where closure appears or disappears (of
        a period-k orbit, its deepest cycle's)."""
        return self.map(s, mu).min_dW1 - self.section(mu).params.eps


def _scale(s0: np.ndarray, SL, start: float, ds_dmu: np.ndarray | None = None) -> np.ndarray:
    """The arclength's scales (see the module text). With ``ds_dmu``, the first orbit's
    sensitivity to μ, each block is further weighted down until it moves along that first
    tangent at most a tenth as much as the parameter (:data:`STATE_SHARE`)."""
    x = np.abs(s0[SL["x"]])
    sc = np.empty(s0.size + 1)
    sc[SL["x"]] = np.maximum(x, 1e-3 * x.max())
    for block in ("xi", "mu"):
        v = s0[SL[block]]
        rms = float(np.sqrt(np.mean(v**2))) or 1.0
        sc[SL[block]] = rms * math.sqrt(v.size)
    sc[-1] = abs(start) or 1.0
    if ds_dmu is not None:
        for block in ("x", "xi", "mu"):
            q = SL[block]
            share = np.linalg.norm(ds_dmu[q] / sc[q]) * sc[-1]  # block motion per scaled μ
            sc[q] *= max(1.0, share / STATE_SHARE)
    return sc


def _relevel(fam: CoupledFamily, s, mu: float, tangent, start: float):
    """Move the branch at its point (s, μ) (section coordinates of ``fam``; ``tangent``, its
    unit tangent there in the caller's units) to a new section through that orbit
    (:meth:`CoupledFamily.relevel`). Returns ``(family, s_new, tangent_new)``: the new
    family, the point on it, and the start tangent there (the null vector of [P_s − I, P_μ],
    caller's units) signed to go on the way the branch went, judged by the parameter and
    the period (:func:`~.ends.orient`)."""
    new, s_new = fam.relevel(s, mu)
    s, tangent = np.asarray(s, float), np.asarray(tangent, float)
    mu_scale = abs(start) or 1.0

    def probe(family, x, d):
        d = PROBE_STEP * d / np.linalg.norm(d / sc)
        m0 = family.map(x, mu, False)
        m1 = family.map(x + d[:-1], mu + d[-1], False)
        return np.array([d[-1] / mu_scale, (m1.period - m0.period) / m0.period])

    sc = np.append(np.ones(s.size), mu_scale)
    forward = probe(fam, s, tangent)
    _, jac, p_mu = new.map_fn(s_new, mu)
    ds_dmu = -np.linalg.solve(jac - np.eye(jac.shape[0]), p_mu)
    sc = _scale(s_new, new.section(mu).SL, start, ds_dmu)
    jz = np.hstack([(jac - np.eye(jac.shape[0])) * sc[:-1], (p_mu * sc[-1])[:, None]])
    null = np.linalg.svd(jz)[2][-1] * sc
    return new, s_new, orient(null, forward, lambda d: probe(new, s_new, d))


@dataclass(frozen=True)
class CoupledRestart:
    """Where an interrupted coupled branch goes on: the
    :attr:`~.arclength.Point.restart` of one of its points and the section it lay on
    (``level``, ``rearm``, m; ``relevels`` and ``steps_before`` of its
    :class:`CoupledFamily`)."""

    point: Restart
    level: float
    rearm: float
    relevels: int = 0
    steps_before: int = 0
    returns: int = 1


@single_threaded()  # small dense linear algebra: see casvoice.threads
def continue_coupled_orbits(make: Callable[[float], CoupledModel], start: float, stop: float,
                            *, dt: float = 2e-5, level: float | None = None,
                            settle: float = 0.4, ds: float = 0.02, ds_max: float = 0.05,
                            ds_min: float = 1e-5, max_steps: int = 200,
                            on_point=None, restart: CoupledRestart | None = None,
                            name: str = "the parameter", amplitudes=(), returns: int = 1,
                            switching: str = "ramp") -> tuple[Branch, CoupledFamily]:
    """Follow the coupled model's periodic orbit from μ = ``start`` towards ``stop``.

    make : μ → the :class:`~casvoice.coupled_model.CoupledModel` at that parameter value (it may
        raise :class:`~casvoice.errors.ParameterError` outside the model's domain: a failed
        step there, and the continuation stops with ``stopped == "ds_min"`` if it cannot get
        past it)
    dt : the accurate scheme's step (s); level : the section level (m), default the
        mid-range of ΔW1 over the second half of a ``settle`` s simulation at ``start``
        (:func:`~.coupled_orbits.coupled_orbit`, which also gives the first orbit)
    ds, ds_max, ds_min : relative arclength steps (see the module text); max_steps : the most
        steps (over all sections); on_point : ``on_point(point, family)`` for each accepted
        :class:`~.arclength.Point` as soon as it is found (return False to stop), e.g. to
        write it out; ``family.map(point.x, point.mu)`` has its period and min ΔW1 (cached)
    Returns ``(branch, family)``: the :class:`~.arclength.Branch` (points with multipliers,
    stability and the ``"grazing"`` test; located folds, period doublings, tori, grazings)
    and the last :class:`CoupledFamily` (its cached maps give each point's period and min
    ΔW1).

    Where the section's margin on the orbit (:func:`~.ends.margin`: the level's distance
    from the extremes of ΔW1, the re-arm's from its minimum) falls below
    :data:`~.ends.RELEVEL_MARGIN` at a point, or the corrector fails down to ``ds_min``
    because the orbit no longer crosses the level, the branch moves to a new section through
    that orbit (:meth:`CoupledFamily.relevel`) and goes on the way it was going (the new
    tangent signed by the parameter and the period, :func:`~.ends.orient`, so also at a
    fold), at most :data:`MAX_RELEVELS` times; ``branch.message`` says where. Points of
    different segments have their state on different sections (their period, multipliers
    and parameter are section-independent). Where the oscillation's amplitude goes to zero
    (:class:`~.ends.HopfWatch`) the branch ends, ``stopped == "hopf"``, with the Hopf
    point's estimate in ``branch.end_mu`` and the message.
    name : the parameter's name in the messages; amplitudes : with ``restart``, the (μ,
        max − min ΔW1 in m) of the earlier run's points that steps went on from, in order
        (what its Hopf test saw), so that a resumed branch ends where the unbroken one does

    restart : go on from a point of an earlier run of the same branch (a
        :class:`CoupledRestart` built from a point and the family ``on_point`` was given with
        it): no simulation, and the points are those the unbroken run would have found after
        it (the restart point itself is not among them)
    returns : k, for a branch of period-k orbits (fixed points of P^k): the first found
        from the simulation at ``start`` (:func:`~.coupled_orbits.coupled_orbit`), its
        multipliers, events and stability P^k's; a step whose whole period jumps (a cycle
        stopped crossing the level), lands on the period-1 orbit or rotates the cycles is
        rejected (:meth:`CoupledFamily.accept`), and the branch ends ``stopped == "event"``
        at a fold where it merges into the period-1 orbit it is born from (:data:`MERGED`;
        that fold is left out of ``events``: it is the period-1 orbit's doubling)
    switching : the maps' step with a switch of the glottis
        (:data:`~.coupled_orbits.SWITCHINGS`: ``"ramp"``, the compiled engine's, or
        ``"split"``, :mod:`casvoice.engines.switch_step`)
    """
    if start == stop:
        raise ParameterError("start and stop must differ")
    lo, hi = min(start, stop), max(start, stop)
    whole = Branch()
    direction, notes, point_restart = 1 if stop > start else -1, [], None
    if restart is None:
        try:
            first = make(float(start))
        except ParameterError as exc:
            raise ParameterError(
                f"the start value {start:g} is outside the model's domain: {exc}"
            ) from None
        orbit = coupled_orbit(first, level=level, dt=dt, settle=settle, returns=returns,
                              switching=switching)
        fam = CoupledFamily(make, orbit.level, orbit.section.rearm, dt, returns=returns,
                            switching=switching)
        s0, mu0 = orbit.s0, float(start)
    else:
        fam = CoupledFamily(make, restart.level, restart.rearm, dt, relevels=restart.relevels,
                            steps_before=restart.steps_before, returns=restart.returns,
                            switching=switching)
        point_restart = restart.point
        s0, mu0 = point_restart.x, point_restart.mu
    continuing = restart is not None  # whether a point of this branch came before
    # A period-k branch is predicted along the secant and guarded by the chord's angle, as
    # the two-parameter curves are: on set 1's period-2 branch at 800 Pa the tangent's own
    # test stopped 0.02 mm before its fold at 0.3053 m ("the tangent turned by 68°"), these
    # 0.01 mm before it (both where the section moved three times in 0.3 mm; on a fixed
    # section, level 0.324 mm and re-arm 0.26 mm, the secant and chord passed the fold).
    guide = {} if returns == 1 else {"predictor": "secant", "turn_test": "chord"}
    hopf = HopfWatch(name)
    for mu, amplitude in amplitudes:
        hopf.add(mu, amplitude)
    tangent = None  # the oriented start tangent of a re-levelled segment
    while True:
        if point_restart is not None and fam.relevels < MAX_RELEVELS:
            # resumed where the unbroken run moved its section: move it here too
            try:
                m = fam.map(point_restart.x, point_restart.mu, False)
                if margin(m.span_min, m.span_max, fam.level, fam.rearm) < RELEVEL_MARGIN:
                    fam, s0, tangent = _relevel(fam, point_restart.x, point_restart.mu,
                                                point_restart.tangent, start)
                    fam.steps_before = restart.steps_before + point_restart.steps
                    mu0, point_restart = point_restart.mu, None
                    notes.append(f"re-levelled to ΔW1 = {fam.level * 1e3:.4g} mm at {mu0:.6g}")
            except (CasvoiceError, np.linalg.LinAlgError):  # no orbit there: the restart says so
                pass
        problem = map_problem(fam.map_fn, events=[EventFunction("grazing", fam.grazing)],
                              accept=fam.accept)
        ended: dict = {}
        skip = [continuing and point_restart is None]

        def watch(pt, f=fam, skip=skip, ended=ended):
            if skip[0]:  # a re-levelled segment's first point: the last one's orbit again
                skip[0] = False
                return True
            if on_point is not None and on_point(pt, f) is False:
                return False
            gap = f.merged(pt.x, pt.mu) if pt.label == "fold" else None
            if gap is not None and gap < MERGED:
                ended["merged"] = pt
                return False
            if pt.ds_next is None or pt.label is not None:
                return True  # a located event inside a step: no step goes on from it
            m = f.map(pt.x, pt.mu, False)
            hopf.add(pt.mu, m.max_dW1 - m.min_dW1)
            why = hopf.end()
            if why:
                ended["hopf"] = why
                return False
            # (not at the range's end, where the branch stops anyway: a new section's first
            # point would lie outside the range by rounding)
            inside = lo + 1e-9 * (hi - lo) < pt.mu < hi - 1e-9 * (hi - lo)
            if (margin(m.span_min, m.span_max, f.level, f.rearm) < RELEVEL_MARGIN
                    and f.relevels < MAX_RELEVELS and pt.steps > 0 and inside):
                ended["relevel"] = pt
                return False
            return True

        try:
            if point_restart is None:
                _, jac, p_mu = fam.map_fn(s0, mu0)
                ds_dmu = -np.linalg.solve(jac - np.eye(jac.shape[0]), p_mu)
                scale = _scale(s0, fam.section(mu0).SL, start, ds_dmu)
            else:
                scale = point_restart.scale
            branch = continue_branch(
                problem, s0, mu0, direction=direction if tangent is None else 1,
                ds=ds, ds_min=ds_min, ds_max=ds_max,
                mu_range=(lo, hi), max_steps=max_steps - fam.steps_before,
                scale=scale, tol=1e-7, on_point=watch, locate_tol=1e-7,
                restart=point_restart, tangent=tangent, **guide)
        except (CasvoiceError, np.linalg.LinAlgError) as exc:
            # a segment that cannot start: the first is no branch (no solution there); a
            # later one (re-levelled, or resumed) ends the branch with the points found kept
            if not continuing:
                raise
            why = f"after {notes[-1]}: {exc}" if notes else str(exc)
            whole.stopped, whole.message = "ds_min", why
            whole.error = exc if isinstance(exc, ContinuationError) else ContinuationError(
                why, cause=exc)
            break
        # a re-levelled segment begins with the point the last one ended on: not twice (a
        # restart's segment begins after its restart point)
        pts = branch.points[1:] if continuing and point_restart is None else branch.points
        continuing, point_restart, tangent = True, None, None
        if join_segment(whole, branch, pts, max_steps, ended, hopf):
            break
        if "merged" in ended:
            # the end, not a fold of the period-k orbits: P^k's multiplier +1 there is the
            # period-1 orbit's −1 (its doubling's curve is that orbit's, returns=1)
            pt = ended["merged"]
            whole.events = [e for e in whole.events if e.point is not pt]
            whole.stopped, whole.error, whole.end_mu = "event", None, float(pt.mu)
            whole.message = (f"the period-{fam.returns} orbit merged at {pt.mu:.6g} into the "
                             "period-1 orbit it is born from (that orbit's period doubling)")
            break
        last = relevel_point(branch, ended, fam.relevels, MAX_RELEVELS)
        if last is None:
            break
        steps_done = fam.steps_before + last.steps
        try:
            fam, s0, tangent = _relevel(fam, last.x, last.mu, last.tangent, start)
        except (CasvoiceError, np.linalg.LinAlgError) as exc:
            section_stuck(whole, ended, f"{last.mu:.6g}", exc)
            break
        fam.steps_before = steps_done
        mu0 = last.mu
        notes.append(f"re-levelled to ΔW1 = {fam.level * 1e3:.4g} mm at {mu0:.6g}")
    if notes:
        whole.message += " (" + "; ".join(notes) + ")"
    return whole, fam


@single_threaded()  # small dense linear algebra: see casvoice.threads
def continue_doubled_orbits(family: CoupledFamily, event, mu_range: tuple[float, float], *,
                            amplitude: float = 2e-3, ds: float = 0.01, ds_max: float = 0.03,
                            ds_min: float = 1e-5, max_steps: int = 100,
                            on_point=None, restart: Restart | None = None) -> Branch:
    """The branch of period-2 orbits born at a located period doubling (``event``, of a
    branch of :func:`continue_coupled_orbits` on ``family``), followed by pseudo-arclength
    continuation of the fixed points of P∘P (:func:`~.arclength.switch_period_doubling`:
    the first point leaves the period-1 orbit along the multiplier −1's eigenvector by
    ``amplitude``, in the scaled variables), within ``mu_range`` (lo, hi; e.g. the period-1
    branch's), on the family's section. ``on_point(point, family)`` as for
    :func:`continue_coupled_orbits`; a point's two periods are ``family.map(point.x, mu)``
    and the map of its image. Multipliers and stability are those of P∘P. A point whose
    double period jumps by more than :data:`MAX_PERIOD_CHANGE` is rejected: one of its two
    cycles stopped crossing the level (the branch then ends there, with ``ds_min``).
    ``restart``: go on from a point of an earlier run of this doubled branch (its
    :attr:`~.arclength.Point.restart`), without switching again.
    """
    if restart is None:
        x, mu = np.asarray(event.point.x, float), float(event.mu)
        _, jac, p_mu = family.map_fn(x, mu)
        ds_dmu = -np.linalg.solve(jac - np.eye(jac.shape[0]), p_mu)
        scale = _scale(x, family.section(mu).SL, mu, ds_dmu)
    else:
        scale = restart.scale
    lo, hi = sorted(float(v) for v in mu_range)

    def double_period(pt) -> float:
        m1 = family.map(pt.x, pt.mu, False)
        return m1.period + family.map(m1.s1, pt.mu, False).period

    def accept(previous, new):
        return _period_jump(double_period(previous), double_period(new), "double period",
                            "a cycle stopped crossing the level, or another orbit")

    return switch_period_doubling(
        family.map_fn, event, amplitude, scale=scale, tol=1e-7, ds=ds, ds_max=ds_max,
        ds_min=ds_min, max_steps=max_steps, mu_range=(lo, hi), accept=accept, pd_tol=1e-3,
        on_point=None if on_point is None else (lambda pt: on_point(pt, family)),
        restart=restart)
