"""Bifurcation curves in two parameters (issue 19 item 3): the grazings, folds, period
doublings and tori (Neimark–Sacker) of periodic orbits, continued in a plane (a, b) by the
pseudo-arclength engine of :mod:`.arclength`, from the events a one-parameter branch
located.

Defining systems
----------------
A curve point is a fixed point x of the map P(·; a, b) (n unknowns, n equations) that meets
one more condition g(x; a, b) = 0; with the two parameters that is n + 2 unknowns and n + 1
equations, a curve. The engine continues it with one parameter as its μ (the one along which
the curve leaves its start faster, in the scaled variables) and the other appended to x:

    F(x, q; p) = [P(x; a, b) − x,  g(x; a, b)] = 0,     (a, b) = (p, q) or (q, p).

* **grazing** (the closure's onset): g = min over the orbit of ΔW1 − ε, the caller's
  function with its gradient in x (for the coupled model by the envelope theorem:
  :meth:`CoupledPlane.grazing`).
* **torus** (Neimark–Sacker: a complex pair e^(±iθ) on the unit circle): g = |λ|² − 1 of
  the tracked pair's upper member λ (the one nearest the last accepted point's), a simple
  eigenvalue and so a smooth function of (x, a, b) while the pair stays complex. Its
  derivative is the eigenvalue's perturbation, λ_z = lᴴ J_z r / lᴴ r with J = P_x and its
  right and left eigenvectors r, l, and g_z = 2 Re(λ̄ λ_z); in x, by the Hessian's symmetry
  again, λ_x = lᴴ (D_r J) / lᴴ r with D_r J the Jacobian differenced along Re r and Im r:
  four more Jacobians. (A bialternate product or a bordered system with the angle as an
  extra unknown would avoid the eigensolver; with n ≈ 200 the eigensolver costs less than
  one monodromy.) Where the pair meets the real axis (a 1:2 resonance, θ = π, or a
  neutral saddle's origin) the curve ends: that point is refused as a failed step.
* **fold** (a multiplier at +1) and **period doubling** (−1): the minimally augmented system
  (Govaerts, *Numerical methods for bifurcations of dynamical equilibria*, 2000, §4.3): with
  A = P_x ∓ I and border vectors b, c (the left and right null vectors of A at the last
  accepted point),

      [[A, b], [cᵀ, 0]] [v; g] = [0; 1],     [[Aᵀ, c], [bᵀ, 0]] [w; h] = [0; 1],

  g vanishes exactly where A is singular, and its derivative in any variable z is
  g_z = −wᵀ A_z v. A_x v, the Hessian of P contracted with v, is the directional derivative
  of the Jacobian, (P_x(x + τv) − P_x(x − τv)) / 2τ: two more Jacobians, not n.

∂P/∂a, ∂P/∂b (and ∂A/∂a, ∂A/∂b, ∂g/∂a for the grazing) are central differences with the
caller's steps: the coupled model is rebuilt in NumPy for each parameter value, which AD does
not see (as :mod:`.coupled_branch` does for one parameter).

A curve is continued from its start in both directions until it leaves the plane's
rectangle ("range": the last point lies on its edge) or the engine stops (its ``stopped``
values: "max_steps", "ds_min" with the last failure, "error", "interrupted", "callback").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..errors import CasvoiceError, ParameterError
from .arclength import Branch, EventFunction, Problem, continue_branch
from .coupled_branch import FD_STEP, SectionCache, _period_jump, _scale
from .coupled_orbits import CoupledSection, StructuredTangent
from .sections import run_pass

#: The curves this module continues: the event kinds of a one-parameter branch they start
#: from (:mod:`.coupled_branch`'s "grazing" user event, the engine's "fold",
#: "period-doubling" and "torus").
CURVE_TYPES = ("grazing", "fold", "period-doubling", "torus")
#: The multiplier a fold and a period doubling put on the unit circle.
CRITICAL_MULTIPLIER = {"fold": 1.0, "period-doubling": -1.0}
#: Relative step (scaled variables) of the central difference of P_x along v.
HESSIAN_STEP = 1e-5
#: A multiplier is one of a complex pair when |Im λ| exceeds this share of |λ|: closer to the
#: real axis the pair's eigenvectors (and g's gradient) are ill conditioned.
PAIR_IMAG = 1e-6


class CurveError(CasvoiceError):
    """A bifurcation curve cannot start: the start is no such bifurcation, or its defining
    system does not converge there."""


# ---------------------------------------------------------------------------------------------
# the defining system


class DefiningSystem:
    """F(x, q; p) of one curve ``kind`` (module text) for the engine.

    evaluate : ``evaluate(x, a, b, jacobian) -> (P, P_x)`` (P_x None without ``jacobian``)
    n : the size of x; steps : the central differences' steps (h_a, h_b) in the
        parameters' units; free : which parameter is the engine's μ (0: a, 1: b)
    grazing : for ``kind == "grazing"``, ``grazing(x, a, b, gradient) -> (g, g_x)`` (g_x
        None without ``gradient``)
    scale : typical magnitudes of x (n), for the step of the Hessian's difference
    """

    def __init__(self, kind: str, evaluate: Callable, n: int, steps, *, free: int = 0,
                 grazing: Callable | None = None, scale=None):
        if kind not in CURVE_TYPES:
            raise ParameterError(f"unknown curve type {kind!r}; choose from {CURVE_TYPES}")
        if kind == "grazing" and grazing is None:
            raise ParameterError("a grazing curve needs the grazing function (grazing=)")
        self.kind, self.evaluate, self.n, self.grazing = kind, evaluate, int(n), grazing
        self.steps = tuple(float(h) for h in steps)
        self.free = int(free)
        self.scale = np.ones(n) if scale is None else np.asarray(scale, float)
        self.borders = None  # (b, c) of the bordered systems
        self.pair = None  # the torus' tracked multiplier at the last accepted point

    # ---- coordinates -------------------------------------------------------------------------
    def params(self, X, mu) -> tuple[float, float]:
        """(a, b) of the engine's (X, μ): μ is the free parameter, X[-1] the other."""
        q = float(X[-1])
        return (float(mu), q) if self.free == 0 else (q, float(mu))

    def engine_point(self, x, a, b) -> tuple[np.ndarray, float]:
        """The engine's (X, μ) of (x, a, b)."""
        p, q = (a, b) if self.free == 0 else (b, a)
        return np.append(np.asarray(x, float), q), float(p)

    # ---- the condition -----------------------------------------------------------------------
    def _matrix(self, jac):
        return np.asarray(jac, float) - CRITICAL_MULTIPLIER[self.kind] * np.eye(self.n)

    def set_borders(self, x, a, b) -> None:
        """Borders from the singular vectors of A at (x, a, b): the bordered matrix is then as
        far from singular as it can be near there. For a torus, the multiplier to track: the
        upper member of the complex pair nearest the unit circle at the start, then the one
        nearest the last point's."""
        _, jac = self.evaluate(x, a, b, True)
        if self.kind == "torus":
            self.pair = complex(self.tracked_pair(jac)[0])
            return
        u, _, vt = np.linalg.svd(self._matrix(jac))
        self.borders = (u[:, -1].copy(), vt[-1].copy())

    def tracked_pair(self, jac):
        """(λ, r, l) of the torus' multiplier in ``jac`` = P_x: λ with Im λ > 0 (module
        text), r its right eigenvector, l its left one conjugated (lᴴ J = λ lᴴ, as a row)."""
        lam, vl, vr = scipy.linalg.eig(np.asarray(jac, float), left=True, right=True)
        upper = np.flatnonzero(lam.imag > PAIR_IMAG * np.maximum(np.abs(lam), 1e-300))
        if not upper.size:
            raise CurveError("no complex pair of multipliers here: a torus curve needs one "
                             "(the pair has met the real axis)")
        if self.pair is None:
            k = upper[np.argmin(np.abs(np.abs(lam[upper]) - 1.0))]
        else:
            k = upper[np.argmin(np.abs(lam[upper] - self.pair))]
        return lam[k], vr[:, k], vl[:, k].conj()

    def bordered(self, A):
        """(g, v, w) of the bordered systems (module text)."""
        if self.borders is None:
            raise CurveError("the bordered system has no borders: call set_borders first")
        bb, cc = self.borders
        n = self.n
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n], M[n, :n] = A, bb, cc
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        vg = np.linalg.solve(M, rhs)
        wh = np.linalg.solve(M.T, rhs)
        return float(vg[n]), vg[:n], wh[:n]

    def condition(self, x, a, b, jac):
        """(g, g_x, (g_a, g_b)) at (x, a, b), ``jac`` = P_x there."""
        ha, hb = self.steps
        if self.kind == "grazing":
            g, gx = self.grazing(x, a, b, True)
            ga = (self.grazing(x, a + ha, b, False)[0]
                  - self.grazing(x, a - ha, b, False)[0]) / (2 * ha)
            gb = (self.grazing(x, a, b + hb, False)[0]
                  - self.grazing(x, a, b - hb, False)[0]) / (2 * hb)
            return float(g), np.asarray(gx, float), (float(ga), float(gb))
        if self.kind == "torus":
            return self._torus_condition(x, a, b, jac)
        g, v, w = self.bordered(self._matrix(jac))
        # A_x v: the derivative of P_x along v (the Hessian is symmetric in its two x slots)
        tau = HESSIAN_STEP / max(float(np.max(np.abs(v) / self.scale)), 1e-300)
        up = self.evaluate(x + tau * v, a, b, True)[1]
        down = self.evaluate(x - tau * v, a, b, True)[1]
        gx = -w @ ((np.asarray(up, float) - np.asarray(down, float)) / (2 * tau))
        gp = []
        for da, db, h in ((ha, 0.0, ha), (0.0, hb, hb)):
            up = self.evaluate(x, a + da, b + db, True)[1]
            down = self.evaluate(x, a - da, b - db, True)[1]
            gp.append(float(-w @ ((np.asarray(up, float) - np.asarray(down, float)) @ v)
                            / (2 * h)))
        return g, gx, tuple(gp)

    def _directional_jacobian(self, x, a, b, v):
        """(P_x(x + τv) − P_x(x − τv)) / 2τ: the Jacobian's derivative along the real v."""
        tau = HESSIAN_STEP / max(float(np.max(np.abs(v) / self.scale)), 1e-300)
        up = self.evaluate(x + tau * v, a, b, True)[1]
        down = self.evaluate(x - tau * v, a, b, True)[1]
        return (np.asarray(up, float) - np.asarray(down, float)) / (2 * tau)

    def _torus_condition(self, x, a, b, jac):
        """(g, g_x, (g_a, g_b)) of g = |λ|² − 1 (module text)."""
        lam, r, l = self.tracked_pair(jac)
        norm = complex(l @ r)
        # D_r J = D_(Re r) J + i D_(Im r) J, J linear in its direction
        dj = self._directional_jacobian(x, a, b, r.real).astype(complex)
        if np.any(r.imag):
            dj = dj + 1j * self._directional_jacobian(x, a, b, r.imag)
        lam_x = (l @ dj) / norm
        gx = 2.0 * np.real(np.conj(lam) * lam_x)
        gp = []
        for da, db, h in ((self.steps[0], 0.0, self.steps[0]), (0.0, self.steps[1],
                                                                  self.steps[1])):
            up = np.asarray(self.evaluate(x, a + da, b + db, True)[1], float)
            down = np.asarray(self.evaluate(x, a - da, b - db, True)[1], float)
            lam_p = (l @ (((up - down) / (2 * h)) @ r)) / norm
            gp.append(float(2.0 * np.real(np.conj(lam) * lam_p)))
        return float(abs(lam) ** 2 - 1.0), gx, tuple(gp)

    # ---- the residual ------------------------------------------------------------------------
    def full(self, x, a, b):
        """(r, J) of [P − x; g] at (x, a, b): r (n + 1), J (n + 1) × (n + 2) in the columns
        (x, a, b)."""
        n, (ha, hb) = self.n, self.steps
        p, jac = self.evaluate(x, a, b, True)
        need = self.kind != "grazing"  # the condition's differences need these Jacobians too
        pa = (self.evaluate(x, a + ha, b, need)[0]
              - self.evaluate(x, a - ha, b, need)[0]) / (2 * ha)
        pb = (self.evaluate(x, a, b + hb, need)[0]
              - self.evaluate(x, a, b - hb, need)[0]) / (2 * hb)
        g, gx, (ga, gb) = self.condition(x, a, b, jac)
        r = np.append(np.asarray(p, float) - x, g)
        J = np.zeros((n + 1, n + 2))
        J[:n, :n] = np.asarray(jac, float) - np.eye(n)
        J[:n, n], J[:n, n + 1] = pa, pb
        J[n, :n], J[n, n], J[n, n + 1] = gx, ga, gb
        return r, J

    def residual(self, X, mu):
        """The engine's ``residual(X, mu) -> (r, J_X, J_mu)``."""
        X = np.asarray(X, float)
        a, b = self.params(X, mu)
        r, J = self.full(X[:-1], a, b)
        n = self.n
        p_col, q_col = n + self.free, n + 1 - self.free
        return r, np.hstack([J[:, :n], J[:, q_col:q_col + 1]]), J[:, p_col]


# ---------------------------------------------------------------------------------------------
# the curve


@dataclass
class Curve:
    """A bifurcation curve in the plane (a, b).

    type : "grazing", "fold", "period-doubling" or "torus"; names : the two parameters' names
    points : [(a, b), ...] along the curve, from one end to the other (the start inside)
    states : the fixed point x at each point (same order)
    start : (a, b) where it started (the one-parameter event); start_index : its index
    stops : one per direction from the start, ``{"direction": -1|+1, "stopped": str,
        "message": str, "points": int}``; "range" where the curve left the plane (its last
        point on the edge), else the engine's reason
    marks : [(name, value, (a, b)), ...]: the curve's points located where a parameter
        takes a requested value (``marks`` of :func:`continue_curve`), in the order found
        (a curve may pass a value more than once)
    branches : the two engine :class:`~.arclength.Branch` es (their points' ``x`` ends with
        the non-free parameter)
    """

    type: str
    names: tuple[str, str]
    points: list = field(default_factory=list)
    states: list = field(default_factory=list)
    start: tuple[float, float] = (math.nan, math.nan)
    start_index: int = 0
    stops: list = field(default_factory=list)
    marks: list = field(default_factory=list)
    branches: list = field(default_factory=list)
    period: int = 1

    def to_json(self) -> dict:
        """The contract's ``{"type", "points": [[x, y], ...]}`` with the start, the stops, the
        marks and ``period``, the orbit's k (a curve of period-k orbits: of P^k)."""
        return {"type": self.type, "period": self.period,
                "points": [[float(a), float(b)] for a, b in self.points],
                "start": [float(v) for v in self.start], "stops": self.stops,
                "marks": [{"name": k, "value": v, "point": [float(u) for u in p]}
                          for k, v, p in self.marks]}

    def at(self, name: str, value: float) -> list:
        """The located points (a, b) where ``name`` = ``value`` (a requested mark)."""
        return [p for k, v, p in self.marks if k == name and v == float(value)]


def _mark_name(name: str, value: float) -> str:
    return f"{name}={value!r}"


def continue_curve(system: DefiningSystem, x0, a0: float, b0: float, *,
                   names: tuple[str, str] = ("a", "b"), scale=None,
                   a_range=(-math.inf, math.inf), b_range=(-math.inf, math.inf),
                   ds: float = 0.02, ds_min: float = 1e-5, ds_max: float = 0.05,
                   max_steps: int = 40, tol: float = 1e-7, marks: Sequence = (),
                   accept: Callable | None = None, on_point=None,
                   directions=(-1, +1), predictor: str = "tangent",
                   turn_test: str = "tangent") -> Curve:
    """Continue the curve of ``system`` (its kind and map) through (x0, a0, b0) in both
    directions (``directions``) until it leaves ``a_range`` × ``b_range``.

    scale : typical magnitudes of (x, a, b) (n + 2 values): the arclength is measured in
        x / scale, so ``ds``, ``ds_min``, ``ds_max`` and ``tol`` are in those units (with the
        parameters scaled by the plane's spans, ds = 0.02 is a fiftieth of the plane)
    marks : (name, value) pairs, name one of ``names``: the curve's points there are located
        (:attr:`Curve.marks`)
    accept : ``accept(previous, new)`` on two engine points (:class:`~.arclength.Problem`)
    on_point : ``on_point(curve_type, a, b, x)`` for each accepted point; False stops
    predictor, turn_test : the engine's (:func:`~.arclength.continue_branch`): the coupled
        curves take "secant" and "chord" (:func:`coupled_curve`)
    The start needs no more than to lie near the curve: it is corrected at fixed free
    parameter. Raises :class:`CurveError` when the start is outside the rectangle or the
    defining system does not converge there.
    """
    n = system.n
    x0 = np.asarray(x0, float)
    scale = np.ones(n + 2) if scale is None else np.asarray(scale, float)
    ranges = (tuple(map(float, a_range)), tuple(map(float, b_range)))
    for (lo, hi), v, name in zip(ranges, (a0, b0), names):
        if not lo <= v <= hi:
            raise CurveError(f"the {system.kind} curve's start {name} = {v:g} lies outside "
                             f"[{lo:g}, {hi:g}]")
    if system.kind != "grazing":
        system.set_borders(x0, a0, b0)
    start_pair = system.pair  # a torus' multiplier at the start, tracked from there each way
    # the start's tangent in (x, a, b): which parameter the curve leaves along faster
    try:
        _, J = system.full(x0, a0, b0)
    except Exception as exc:
        raise CurveError(f"the {system.kind} curve's defining system cannot be evaluated at "
                         f"{names[0]} = {a0:g}, {names[1]} = {b0:g}: {exc}") from exc
    t = np.linalg.svd(J * scale)[2][-1] * scale
    t_ab = np.abs(t[n:] / scale[n:])
    system.free = int(np.argmax(t_ab))
    free, other = system.free, 1 - system.free
    X0, mu0 = system.engine_point(x0, a0, b0)
    eng_scale = np.concatenate([scale[:n], [scale[n + other], scale[n + free]]])
    t_eng = np.concatenate([t[:n], [t[n + other], t[n + free]]])
    lo_q, hi_q = ranges[other]

    def edge(X, mu):  # > 0 inside the other parameter's range
        q = float(X[-1])
        return min(q - lo_q, hi_q - q)

    events = [EventFunction("edge", edge, terminal=True)]
    for name, value in marks:
        if name not in names:
            raise ParameterError(f"mark {name}={value}: name one of {names}")
        on_free = names.index(name) == free

        def fn(X, mu, v=float(value), on_mu=on_free):
            return (mu if on_mu else float(X[-1])) - v

        events.append(EventFunction(_mark_name(name, float(value)), fn))
    problem = Problem(system.residual, None, events, accept)
    curve = Curve(system.kind, tuple(names))
    halves = []
    for direction in directions:
        if system.kind != "grazing":
            system.pair = start_pair
            system.set_borders(x0, a0, b0)

        def hook(pt):
            a, b = system.params(pt.x, pt.mu)
            if system.kind != "grazing":  # the borders follow the curve
                system.set_borders(pt.x[:-1], a, b)
            if on_point is not None:
                return on_point(system.kind, a, b, pt.x[:-1])
            return None

        try:
            br = continue_branch(problem, X0, mu0, direction, ds=ds, ds_min=ds_min,
                                 ds_max=ds_max, max_steps=max_steps, mu_range=ranges[free],
                                 tol=tol, on_point=hook, scale=eng_scale, tangent=t_eng,
                                 detect=(), locate_tol=tol, predictor=predictor,
                                 turn_test=turn_test)
        except CasvoiceError as exc:
            raise CurveError(f"the {system.kind} curve does not start at {names[0]} = "
                             f"{a0:g}, {names[1]} = {b0:g}: {exc}") from exc
        halves.append((direction, br))
    curve.start = (float(a0), float(b0))
    rows = []
    for direction, br in halves:
        pts = [(system.params(p.x, p.mu), p.x[:-1]) for p in br.points]
        stopped, message = br.stopped, br.message
        if stopped == "event" and br.events and br.events[-1].kind == "edge":
            q = float(br.points[-1].x[-1])
            stopped, message = "range", f"left the plane at {names[other]} = {q:.10g}"
        elif stopped == "range":
            message = f"left the plane at {names[free]} = {br.points[-1].mu:.10g}"
        curve.stops.append({"direction": direction, "stopped": stopped, "message": message,
                            "points": len(pts)})
        for e in br.events:
            if e.kind != "edge":
                name, _, value = e.kind.partition("=")
                curve.marks.append((name, float(value), system.params(e.point.x, e.point.mu)))
        rows.append(pts)
        curve.branches.append(br)
    back = rows[0][::-1] if len(rows) > 1 else []
    ahead = rows[-1][1:] if len(rows) > 1 else rows[0]  # the start once
    joined = back + ahead
    curve.points = [ab for ab, _ in joined]
    curve.states = [x for _, x in joined]
    curve.start_index = max(len(back) - 1, 0)
    return curve


# ---------------------------------------------------------------------------------------------
# the coupled model in a plane


class CoupledPlane:
    """The coupled model over two parameters: ``make(a, b) -> CoupledModel`` and the fixed
    section (``level``, ``rearm``, m; ``dt``, s) of the one-parameter branch the curves start
    from, so that its points' states are the curves' too. Sections and maps are cached (the
    corrector, its differences and the borders ask for the same ones)."""

    def __init__(self, make: Callable, level: float, rearm: float, dt: float = 2e-5,
                 returns: int = 1, switching: str = "ramp"):
        self.make, self.level, self.rearm, self.dt = make, float(level), float(rearm), float(dt)
        self.returns = int(returns)
        self._cache = SectionCache(make, level, rearm, dt, sections=12, maps=24,
                                   returns=self.returns, switching=switching)

    def section(self, a: float, b: float) -> CoupledSection:
        return self._cache.section((float(a), float(b)))

    def map(self, s, a: float, b: float, jacobian: bool = True):
        """The :class:`~.coupled_orbits.CoupledLevelMap` from s at (a, b) (cached)."""
        return self._cache.map(s, (float(a), float(b)), jacobian)

    def evaluate(self, s, a, b, jacobian=True):
        """(P, P_s) for :class:`DefiningSystem`."""
        m = self.map(s, a, b, jacobian)
        return m.s1, m.jac

    def grazing(self, s, a, b, gradient=True):
        """(min over the orbit of ΔW1 − ε (m), its gradient in s or None). The minimum is
        that of the cubic through the two samples that bracket dΔW1/dt = 0, with ΔW1 and its
        time derivative at both (:func:`_bracketing_cubic`); its gradient is that cubic's at
        the minimum's fixed instant, from the tangents at the two samples (the envelope
        theorem). Unlike a parabola through the three lowest samples, the cubic's minimum
        and its gradient stay continuous when the lowest sample moves to the next step, so
        that the curve's defining system has no kinks there.

        Of a period-k orbit (``returns`` > 1), the deepest of its k cycles' minima, with the
        gradient by the chain rule through the passes before it."""
        sec = self.section(a, b)
        s = np.asarray(s, float)
        if self.returns == 1:
            return _grazing(sec, s, sec.params.eps, gradient)
        m = self.map(s, a, b, gradient)
        i = int(np.argmin([p.min_dW1 for p in m.passes]))
        start = s if i == 0 else m.passes[i - 1].s1
        g, g_s = _grazing(sec, start, sec.params.eps, gradient)
        if gradient:
            for p in m.passes[:i][::-1]:  # ∂g/∂s = g_{s_i} J_{i-1} ... J_0
                g_s = g_s @ p.jac
        return g, g_s


def _bracketing_cubic(d, r, dt, k):
    """The minimum of ΔW1 near the lowest sample ``k`` of the samples ``d`` (m), with their
    time derivatives ``r`` (m/s) and the step ``dt`` (s): on the step [j, j + 1] where
    dΔW1/dt changes sign, the cubic Hermite interpolant c(τ) = h00 d_j + h10 dt r_j + h01
    d_j+1 + h11 dt r_j+1 has its minimum at τ* ∈ [0, 1]. Returns (j, (h00, h10, h01, h11)
    at τ*): the minimum is that combination. At a sample (r = 0 there) both steps' cubics
    give that sample's value and weight, so the minimum and its weights are continuous as
    the bracket moves on."""
    j = k if r[k] < 0 else k - 1
    if not 0 <= j < len(d) - 1:
        raise CasvoiceError("ΔW1's minimum lies at the pass' end: no grazing function")
    d0, d1, m0, m1 = d[j], d[j + 1], dt * r[j], dt * r[j + 1]
    # c'(τ) = A τ² + B τ + C; the minimum is its root in [0, 1] where c'' = 2Aτ + B > 0
    A, B, C = 6 * d0 + 3 * m0 - 6 * d1 + 3 * m1, -6 * d0 - 4 * m0 + 6 * d1 - 2 * m1, m0
    roots = [t.real for t in np.roots([A, B, C]) if abs(t.imag) < 1e-12] if abs(A) > 0 \
        else ([-C / B] if B != 0 else [])
    inside = [t for t in roots if -1e-12 <= t <= 1 + 1e-12 and 2 * A * t + B >= 0]
    if not inside:
        raise CasvoiceError("dΔW1/dt does not change sign on the step by the lowest sample: "
                            "no grazing function")
    t = min(max(inside[0], 0.0), 1.0)
    return j, (2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2)


def _grazing(sec, s, eps, gradient=True):
    """(min ΔW1 − ε, ∂/∂s or None) of one pass of ``sec`` from ``s`` (CoupledPlane.grazing)."""

    ZL = sec.ZL

    class Recording(StructuredTangent):
        def __init__(self, section, V0):
            super().__init__(section, V0)
            self.zs = []

        def push(self, z, step):
            super().push(z, step)
            self.zs.append(np.asarray(z, float).copy())

    class Samples:  # the states only: the steps are taken without their Jacobians
        def __init__(self):
            self.zs = []

        def push(self, z, step):
            self.zs.append(np.asarray(z, float).copy())

    class ValuesOnly:  # the stepper, asked for no Jacobians whatever run_pass asks for
        def __getattr__(self, name):
            return getattr(sec, name)

        def step(self, z, jacobian):
            return sec.step(z, False)

    if gradient:
        V0 = sec.carried_jacobian()
        rec = Recording(sec, V0)
        ps = run_pass(sec.section, sec, sec.carried(s), tangent=rec)
    else:
        rec = Samples()
        ps = run_pass(sec.section, ValuesOnly(), sec.carried(s), tangent=rec)
    zs = [*rec.zs, np.asarray(ps.z_last, float)]
    d = np.array([sec.dW1(z) for z in zs])
    r = np.array([z[ZL["dw21"]] - z[ZL["dw11"]] for z in zs])  # dΔW1/dt (m/s)
    k = int(np.argmin(d[1:-1])) + 1
    j, w = _bracketing_cubic(d, r, sec.dt, k)
    value = w[0] * d[j] + w[1] * sec.dt * r[j] + w[2] * d[j + 1] + w[3] * sec.dt * r[j + 1]
    if not gradient:
        return float(value - eps), None

    def grad(i):  # ∂ΔW1(z_i)/∂s and ∂(dΔW1/dt)(z_i)/∂s
        V = rec.matrix(i)
        return V[ZL["w21"]] - V[ZL["w11"]], V[ZL["dw21"]] - V[ZL["dw11"]]

    (gd0, gr0), (gd1, gr1) = grad(j), grad(j + 1)
    g = w[0] * gd0 + w[1] * sec.dt * gr0 + w[2] * gd1 + w[3] * sec.dt * gr1
    return float(value - eps), np.asarray(g, float).ravel()


def coupled_scale(s0, SL, t, ab_scale) -> np.ndarray:
    """The arclength's scales of (s, a, b) for a coupled curve: the state's as a one-parameter
    coupled branch has them (:func:`.coupled_branch._scale`), each block weighted down until
    it moves along the curve's first tangent ``t`` (n + 2, in the caller's units) at most
    :data:`~.coupled_branch.STATE_SHARE` as much as the two parameters together; the
    parameters by ``ab_scale`` (their spans in a map)."""
    n = s0.size
    ab_scale = np.asarray(ab_scale, float)
    motion = float(np.linalg.norm(t[n:] / ab_scale)) or 1.0
    sc = _scale(s0, SL, 1.0, t[:n] / motion)
    return np.concatenate([sc[:n], ab_scale])


def coupled_curve(kind: str, make: Callable, level: float, rearm: float, s0, a0: float,
                  b0: float, *, names=("a", "b"), a_range=(-math.inf, math.inf),
                  b_range=(-math.inf, math.inf), ab_scale=None, dt: float = 2e-5,
                  fd_step: float | None = None, marks=(), on_point=None, returns: int = 1,
                  switching: str = "ramp", **settings) -> Curve:
    """The ``kind`` curve of the coupled model ``make(a, b)`` through its orbit's point
    ``s0`` on the section (``level``, ``rearm``, m) at (a0, b0): e.g. a located event of a
    :func:`~.coupled_branch.continue_coupled_orbits` branch (its family's level and re-arm).

    ab_scale : the parameters' typical magnitudes (default |a0|, |b0|); fd_step : the
    relative step of ∂/∂a, ∂/∂b (default :data:`~.coupled_branch.FD_STEP`); the other
    ``settings`` go to :func:`continue_curve` (``ds``, ``ds_max``, ``max_steps``, ...). A point
    whose period jumps by more than :data:`~.coupled_branch.MAX_PERIOD_CHANGE` is rejected
    (the corrector found another orbit). ``returns`` = k: a curve of period-k orbits
    (``s0`` a fixed point of P^k on that section, e.g. of a
    :func:`~.coupled_branch.continue_coupled_orbits` branch with ``returns=k``);
    ``switching``: the maps' step with a switch (:data:`~.coupled_orbits.SWITCHINGS`)."""
    fd = FD_STEP if fd_step is None else float(fd_step)
    plane = CoupledPlane(make, level, rearm, dt, returns=returns, switching=switching)
    s0 = np.asarray(s0, float)
    steps = (fd * max(abs(a0), 1e-12), fd * max(abs(b0), 1e-12))
    ab_scale = (np.array([abs(a0) or 1.0, abs(b0) or 1.0]) if ab_scale is None
                else np.asarray(ab_scale, float))
    n = s0.size
    system = DefiningSystem(kind, plane.evaluate, n, steps, grazing=plane.grazing)
    # the first tangent, in unscaled variables, for the state's weights
    if kind != "grazing":
        system.set_borders(s0, a0, b0)
    _, J = system.full(s0, a0, b0)
    t = np.linalg.svd(J)[2][-1]
    SL = plane.section(a0, b0).SL
    scale = coupled_scale(s0, SL, t, ab_scale)
    system.scale = scale[:n]

    def accept(previous, new):
        pa, pb = system.params(previous.x, previous.mu)
        na, nb = system.params(new.x, new.mu)
        return _period_jump(plane.map(previous.x[:-1], pa, pb).period,
                            plane.map(new.x[:-1], na, nb).period, "period",
                            "another orbit, not the curve's")

    # the defining system's Jacobian, with its finite-difference columns, is ill-conditioned
    # (smallest singular value 4e-12 of its largest on set 2's grazing curve): its null
    # vector, the tangent, can come out tens of degrees off a step of 1e-5 away, while the
    # corrected points lie on the curve to 1e-11. So the predictor is the secant and the
    # branch-jumping guard the chord's angle to it (docs/maps.md).
    settings.setdefault("predictor", "secant")
    settings.setdefault("turn_test", "chord")
    # Newton on the coupled orbit stagnates near 4e-7 in the scaled variables at some points
    # (set 2's grazing curve at 1500 Pa did not start at 1e-7): 1e-6 of the map's spans
    # (the arclength's scales) is 2.7e-7 m of tube and 1.6e-3 Pa on set 2's whole plane,
    # far inside the 1e-4 the curves are checked to
    settings.setdefault("tol", 1e-6)
    curve = continue_curve(system, s0, a0, b0, names=names, scale=scale, a_range=a_range,
                           b_range=b_range, marks=marks, accept=accept, on_point=on_point,
                           **settings)
    curve.period = plane.returns
    return curve


def start_events(branch: Branch, types=CURVE_TYPES) -> list:
    """The events of a one-parameter branch that a curve of ``types`` starts from, in order."""
    return [e for e in branch.events if e.kind in types]
