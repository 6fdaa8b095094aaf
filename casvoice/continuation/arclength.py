"""Pseudo-arclength continuation of fixed points of maps (and of any square system F(x, μ) = 0)
in one parameter, with detection of folds, period doublings and torus bifurcations.

The engine is problem-agnostic: it takes callables, never a casvoice model. The intended use
is periodic orbits of a hybrid (impacting) system through their Poincaré map P, with
F(x, μ) = P(x, μ) − x, but anything that supplies a residual and its Jacobians will do.

Method
------
A branch is a curve y(s) = (x(s), μ(s)) in R^(n+1) on which F(y) = 0, parametrised by its
arclength s. Its unit tangent t is the null vector of the n × (n+1) Jacobian [F_x  F_μ],
oriented to continue the previous tangent. From an accepted point y_k with tangent t_k the
predictor is y_pred = y_k + Δs·d (d = t_k, or the secant through the last two points), and
Newton's method corrects it on Keller's augmented system

    F(y) = 0,    d·(y − y_k) − Δs = 0,

whose Jacobian [[F_x, F_μ], [dᵀ]] stays nonsingular at a fold, where F_x is singular and μ
turns back. The branch is therefore followed *through* folds, which natural-parameter
continuation (fixing μ and solving for x) cannot do.

Step control: a step whose corrector converges fast grows Δs (up to ``ds_max``); a step whose
corrector fails (no convergence, a raising or non-finite residual, a singular augmented
Jacobian, a tangent that turns by more than ``max_turn``) is retried with Δs halved, and the
continuation stops with ``stopped == "ds_min"`` once Δs would fall below ``ds_min``. Every
accepted point is handed to ``on_point`` as soon as it is found, so a caller can write it out:
a continuation that stops, fails or is interrupted (KeyboardInterrupt) keeps what it found.

Test functions
--------------
Each point carries scalar test functions that change sign at a bifurcation. Between two
consecutive points with a sign change the zero is located by Illinois (safeguarded regula
falsi) iterations on the arclength σ between them; every iterate is a point corrected onto
the branch on the plane d·(y − y_k) = σ, so the located point lies on the branch.

* fold: the μ-component of the tangent, t_μ. It changes sign where μ turns back (and not at
  a branch point, where det F_x also changes sign but μ does not turn).
* period doubling: (−1)^(number of real multipliers < −1) · min|λ + 1|. The sign is that of
  Π(λ + 1) = det(P_x + I) for a map, the magnitude keeps it continuous: it vanishes exactly
  where a real multiplier crosses −1.
* torus (Neimark–Sacker): sign of Π_(i<j)(λ_i λ_j − 1), the determinant of the bialternate
  product P_x ⊙ P_x − I, times min_(i<j)|λ_i λ_j − 1|. It vanishes where a complex pair
  crosses the unit circle (λ λ̄ = 1) and at a "neutral saddle" (two real multipliers with
  product 1); the latter is no bifurcation and is discarded after locating.
* user events: any scalar function g(x, μ) supplied by the caller (for example a grazing
  function min(ΔW1 − ε) along the orbit); an event may be terminal.

The multiplier tests assume map (Floquet) multipliers, which are critical on the unit circle.
One bifurcation of each kind is located per step: keep Δs small enough that multipliers
do not cross twice within one step.

Units
-----
The arclength is measured in the scaled variables y / ``scale`` (one typical magnitude per
component of (x, μ); default 1). With components of very different magnitudes (metres and
pascals, say) pass ``scale``: ``ds``, ``ds_min``, ``ds_max``, ``tol`` and the location
tolerance are then in those scaled units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import CasvoiceError

__all__ = [
    "BIFURCATIONS",
    "Branch",
    "ContinuationError",
    "Event",
    "EventFunction",
    "Point",
    "Problem",
    "Restart",
    "continue_branch",
    "iterate_map",
    "map_problem",
    "switch_period_doubling",
]

#: the bifurcation kinds detected from the tangent and the multipliers
BIFURCATIONS = ("fold", "period-doubling", "torus")

# A multiplier counts as real when |Im λ| is below this (relative to max(1, |λ|)). numpy's
# eigvals of a real matrix returns exact conjugate pairs and exactly zero imaginary parts for
# real eigenvalues; the tolerance is for eigenvalues from other sources (Arnoldi, say).
_REAL_TOL = 1e-9
#: A corrector whose steps stop shrinking below this many times ``tol`` has converged as far
#: as the residual's rounding allows (a step that grows above it is divergence).
ROUNDING_FLOOR = 10.0


class ContinuationError(CasvoiceError):
    """A continuation cannot start or switch branches (the start does not converge, the event
    is not a period doubling, ...), or, kept in :attr:`Branch.error`, why a branch stopped.

    ``cause``: the exception a hook of the problem raised behind the last failure (e.g. a
    :class:`~casvoice.errors.LevelLostError` from the map), or None."""

    def __init__(self, message: str, cause: BaseException | None = None):
        super().__init__(message)
        self.cause = cause


@dataclass(frozen=True)
class EventFunction:
    """A user test function along the branch.

    name : the event's kind in :attr:`Event.kind` and its key in :attr:`Point.tests`
    fn : ``fn(x, mu) -> float``; an event is located where it changes sign
    terminal : stop the continuation at the first located event
    """

    name: str
    fn: Callable[[np.ndarray, float], float]
    terminal: bool = False


@dataclass(frozen=True)
class Problem:
    """A square system F(x, μ) = 0 to continue.

    residual : ``residual(x, mu) -> (r, J_x, J_mu)`` with r = F(x, μ) (n,), J_x = ∂F/∂x
        (n × n) and J_mu = ∂F/∂μ (n,). It may raise or return non-finite values where F is
        undefined (an orbit that ceased to exist): that is a failed step, not an error.
    multipliers : optional ``multipliers(x, mu, J_x) -> eigenvalues`` (any order), the
        multipliers of the point; for a fixed point of a map, r = P − x, they are
        eig(J_x + I). Without it only folds and user events are detected and
        :attr:`Point.stable` is None.
    events : user :class:`EventFunction`s
    accept : optional ``accept(previous, new) -> str | None`` on two consecutive
        :class:`Point`s: a message rejects the new one (the step is retried shorter, as when
        the tangent turns too far), e.g. a periodic orbit whose period jumped, which is a
        corrector that converged onto another branch
    """

    residual: Callable[[np.ndarray, float], tuple]
    multipliers: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None
    events: Sequence[EventFunction] = ()
    accept: Callable | None = None


@dataclass
class Point:
    """A point of a branch.

    x, mu : the solution and the parameter
    tangent : (dx/ds, dμ/ds), the unit tangent of the scaled branch in the caller's units
    multipliers : eigenvalues by descending modulus (None without a multipliers hook)
    stable : all multipliers inside the unit circle (None without a multipliers hook)
    s : arclength from the start (scaled units, the sum of the accepted steps)
    tests : values of the user event functions here, by name
    label : None for a regular point, else the kind of the event located here
    iterations : Newton iterations of its corrector; residual : |F(x, μ)|_∞ there
    ds_next : the arclength step the continuation takes next from this point, on the points
        it steps from (the start and each step's end point); None on a located event point
        between two of them
    steps : the regular steps taken up to this point (0 at the start)
    scale : the arclength's scales of (x, μ) on this branch (``continue_branch``'s ``scale``)
    converged : on a located event point, whether its location met the tolerance
        (:attr:`Event.converged`); None elsewhere
    orbit : the periodic orbit found here, where the engine keeps one (an object with
        ``period`` in s and ``multipliers``, e.g. :class:`~.orbits.PeriodicOrbit`), else None
    origin : the branch's first point (x, μ), which a restart carries on so that a closed
        branch is still found to close (None: unknown)
    """

    x: np.ndarray
    mu: float
    tangent: np.ndarray
    multipliers: np.ndarray | None
    stable: bool | None
    s: float
    tests: dict = field(default_factory=dict)
    label: str | None = None
    iterations: int = 0
    residual: float = 0.0
    ds_next: float | None = None
    steps: int = 0
    scale: np.ndarray | None = None
    converged: bool | None = None
    orbit: object | None = None
    origin: np.ndarray | None = None

    @property
    def restart(self) -> Restart | None:
        """Where a continuation interrupted after this point goes on (None on an event
        point located inside a step: the continuation does not step from those)."""
        if self.ds_next is None:
            return None
        return Restart(np.asarray(self.x, float), float(self.mu),
                       np.asarray(self.tangent, float), self.ds_next, self.s, self.steps,
                       None if self.scale is None else np.asarray(self.scale, float),
                       None if self.origin is None else np.asarray(self.origin, float))


@dataclass(frozen=True)
class Restart:
    """A point a continuation steps from, with all it needs to go on from there as if it
    had never stopped (:attr:`Point.restart`; store it to resume a killed continuation).

    x, mu : the point (already on the branch: it is not corrected again); tangent : its unit
        tangent (dx/ds, dμ/ds) in the caller's units, which orients the next one; ds : the
        next step (scaled units); s : its arclength; steps : the regular steps taken so far;
        scale : the branch's scales of (x, μ) (None: all 1)
    """

    x: np.ndarray
    mu: float
    tangent: np.ndarray
    ds: float
    s: float = 0.0
    steps: int = 0
    scale: np.ndarray | None = None
    origin: np.ndarray | None = None

    def to_json(self) -> dict:
        """The restart as JSON values (floats written exactly: ``json`` uses ``repr``); the
        origin only where known (a record written before it existed reads the same)."""
        d = {"x": [float(v) for v in self.x], "mu": float(self.mu),
             "tangent": [float(v) for v in self.tangent], "ds": float(self.ds),
             "s": float(self.s), "steps": int(self.steps),
             "scale": None if self.scale is None else [float(v) for v in self.scale]}
        if self.origin is not None:
            d["origin"] = [float(v) for v in self.origin]
        return d

    @classmethod
    def from_json(cls, d: dict) -> Restart:
        """The inverse of :meth:`to_json`."""
        try:
            return cls(np.asarray(d["x"], float), float(d["mu"]),
                       np.asarray(d["tangent"], float), float(d["ds"]), float(d["s"]),
                       int(d["steps"]),
                       None if d.get("scale") is None else np.asarray(d["scale"], float),
                       None if d.get("origin") is None else np.asarray(d["origin"], float))
        except (KeyError, TypeError, ValueError) as exc:
            raise ContinuationError(f"not a continuation restart record ({exc})") from None


@dataclass
class Event:
    """A located bifurcation or user event.

    kind : "fold", "period-doubling", "torus" or a user event's name
    mu : the parameter value where it was located
    point : the located point on the branch (also in :attr:`Branch.points`, labelled)
    test : the test function's value at the point (≈ 0)
    bracket : the parameter values of the two regular points between which it lies
    converged : the location met its tolerance (False: the best point found)
    """

    kind: str
    mu: float
    point: Point
    test: float
    bracket: tuple[float, float]
    converged: bool = True


@dataclass
class Branch:
    """The result of :func:`continue_branch`.

    points : the accepted points in arclength order, located event points included
    events : the located events in order
    stopped : why it ended: "range" (μ reached an end of ``mu_range``, the last point is on
        it), "max_steps", "ds_min" (the corrector failed at every step size down to
        ``ds_min``; ``message`` names the last failure), "event" (a terminal user event),
        "callback" (``on_point`` returned False), "interrupted" (KeyboardInterrupt),
        "loop" (the branch came back to its first point: it is closed, and complete),
        "error" (a hook raised; the exception is in ``error``) or, set by the callers that
        follow orbits (:mod:`.level_section`, :mod:`.coupled_branch`), "hopf" (the
        oscillation's amplitude went to zero: the orbit collapses onto the steady state,
        the branch's physical end; see :mod:`.ends`)
    message : a human-readable account of the stop
    error : the exception behind a "ds_min" or "error" stop, else None (raise it to fail)
    parameter : the continued parameter's name, where the caller gives it
    end_mu : the parameter value of a physical end: the Hopf point's estimate of a "hopf"
        stop, the first point's of a "loop"; else None

    The one branch type of the package: the natural-parameter continuation of
    :func:`~.orbits.continue_orbit` returns it too (its points carry their orbits).
    """

    points: list[Point] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    stopped: str = ""
    message: str = ""
    error: BaseException | None = None
    parameter: str | None = None
    end_mu: float | None = None

    def __len__(self) -> int:
        return len(self.points)

    @property
    def mu(self) -> np.ndarray:
        return np.array([p.mu for p in self.points])

    @property
    def x(self) -> np.ndarray:
        """The solutions, one row per point."""
        return np.array([p.x for p in self.points])

    @property
    def stable(self) -> np.ndarray:
        return np.array([p.stable for p in self.points])

    @property
    def orbits(self) -> list:
        """The points' periodic orbits (:attr:`Point.orbit`), where the engine kept them."""
        return [p.orbit for p in self.points]

    @property
    def f0_hz(self) -> np.ndarray:
        """1/period of each point's orbit (Hz); needs :attr:`Point.orbit`."""
        return np.array([1.0 / p.orbit.period for p in self.points])

    @property
    def max_multiplier(self) -> np.ndarray:
        """|λ_1| along the branch: the orbit loses stability where it reaches 1."""
        return np.array([abs(p.multipliers[0]) for p in self.points])

    def events_of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]


# ---------------------------------------------------------------------------------------------
# maps


def map_problem(map_fn: Callable, events: Sequence[EventFunction] = (),
                accept: Callable | None = None) -> Problem:
    """The fixed-point problem F(x, μ) = P(x, μ) − x of a map, with its multipliers
    eig(∂P/∂x).

    map_fn : ``map_fn(x, mu) -> (P, P_x, P_mu)``: the image (n,), ∂P/∂x (n × n), ∂P/∂μ (n,)
    events : user :class:`EventFunction`s; accept : see :class:`Problem`
    """

    def residual(x, mu):
        p, px, pmu = map_fn(x, mu)
        px = np.asarray(px, float)
        return np.asarray(p, float) - x, px - np.eye(px.shape[0]), pmu

    def multipliers(x, mu, jx):
        return np.linalg.eigvals(jx + np.eye(jx.shape[0]))

    return Problem(residual, multipliers, tuple(events), accept)


def iterate_map(map_fn: Callable, k: int = 2) -> Callable:
    """The k-th iterate P^k of a map with its Jacobians by the chain rule:
    ∂(P∘Q)/∂x = P_x(Q) Q_x, ∂(P∘Q)/∂μ = P_x(Q) Q_μ + P_μ(Q).

    map_fn : ``map_fn(x, mu) -> (P, P_x, P_mu)``; returns a callable of the same signature.
    """
    if k < 1:
        raise ContinuationError(f"iterate_map needs k >= 1, got {k}")

    def iterated(x, mu):
        y, jx, jmu = map_fn(x, mu)
        y, jx, jmu = np.asarray(y, float), np.asarray(jx, float), np.asarray(jmu, float)
        for _ in range(k - 1):
            y, ax, amu = map_fn(y, mu)
            ax = np.asarray(ax, float)
            jx, jmu = ax @ jx, ax @ jmu + np.asarray(amu, float)
            y = np.asarray(y, float)
        return y, jx, jmu

    return iterated


# ---------------------------------------------------------------------------------------------
# test functions of the multipliers


def _is_real(lam: np.ndarray) -> np.ndarray:
    return np.abs(lam.imag) <= _REAL_TOL * np.maximum(1.0, np.abs(lam))


def _psi_pd(lam: np.ndarray) -> float:
    """Signed distance of the multipliers from −1: the sign of Π(λ + 1), the magnitude
    min|λ + 1|; continuous, and zero exactly where a multiplier is −1."""
    if lam.size == 0:
        return 1.0
    negative = int(np.count_nonzero(_is_real(lam) & (lam.real < -1.0)))
    return math.copysign(float(np.min(np.abs(lam + 1.0))), (-1.0) ** negative)


def _pair_products(lam: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(lam.size, k=1)
    return lam[i] * lam[j], i, j


def _psi_ns(lam: np.ndarray) -> float:
    """Signed distance from a Neimark–Sacker point: the sign of Π_(i<j)(λ_i λ_j − 1) (only the
    real factors count: the others come in conjugate pairs), the magnitude
    min_(i<j)|λ_i λ_j − 1|."""
    if lam.size < 2:
        return 1.0
    real = _is_real(lam)
    # conjugate pairs inside the unit circle: factor |λ|² − 1 < 0 (count each pair once)
    n_neg = int(np.count_nonzero(~real & (lam.imag > 0) & (np.abs(lam) < 1.0)))
    r = lam[real].real
    if r.size >= 2:
        prod, _, _ = _pair_products(r)
        n_neg += int(np.count_nonzero(prod < 1.0))
    prod, _, _ = _pair_products(lam)
    return math.copysign(float(np.min(np.abs(prod - 1.0))), (-1.0) ** n_neg)


def _is_torus(lam: np.ndarray) -> bool:
    """At a zero of the torus test: is the critical pair a complex conjugate pair (rather than
    two real multipliers with product 1, a neutral saddle)?"""
    prod, i, j = _pair_products(lam)
    k = int(np.argmin(np.abs(prod - 1.0)))
    li, lj = lam[i[k]], lam[j[k]]
    return bool(not _is_real(np.array([li]))[0] and abs(li - np.conj(lj)) <= 1e-6 * abs(li))


# ---------------------------------------------------------------------------------------------
# the engine


def _closes(origin, a, b) -> bool:
    """Whether the step from state ``a`` to ``b`` passes through the branch's first point
    ``origin`` (scaled): it lies within a tenth of the step's length of the chord, between
    its ends, and the branch has gone at least twice that far. A smooth branch passing its start again does so within
    κh²/8 of the chord (κ its curvature, h the step): the tenth of h holds it for κh < 0.8."""
    if origin is None:
        return False
    ab = b.z - a.z
    h = float(np.linalg.norm(ab))
    if h == 0 or b.point.s < 2 * h:
        return False
    lam = float((origin - a.z) @ ab) / h**2
    if not 0.0 <= lam <= 1.0:
        return False
    return bool(np.linalg.norm(a.z + lam * ab - origin) < 0.1 * h)


class _StepFailure(Exception):
    """The corrector failed at this step size: retry with a smaller one."""


@dataclass
class _State:
    """A point with what the engine needs of it: scaled y, scaled unit tangent, test values."""

    z: np.ndarray
    t: np.ndarray
    point: Point
    tests: dict  # kind -> signed test value (bifurcations and user events)


class _Engine:
    def __init__(self, problem, n, scale, tol, max_newton, max_turn, detect, locate_tol):
        self.problem, self.n, self.scale = problem, n, scale
        self.origin = None  # the branch's first point, scaled (see _closes)
        self.tol, self.max_newton, self.locate_tol = tol, max_newton, locate_tol
        self.cos_turn = math.cos(max_turn)
        self.detect = tuple(k for k in BIFURCATIONS if k in detect)
        unknown = set(detect) - set(BIFURCATIONS)
        if unknown:
            raise ContinuationError(
                f"unknown bifurcation kinds {sorted(unknown)}; choose from {BIFURCATIONS}"
            )
        if problem.multipliers is None:  # only the tangent tells without multipliers
            self.detect = tuple(k for k in self.detect if k == "fold")
        self.user = {e.name: e for e in problem.events}
        clash = set(self.user) & {*BIFURCATIONS, "range"}
        if clash or len(self.user) != len(problem.events):
            raise ContinuationError(
                f"event names must be unique and none of {BIFURCATIONS} "
                f"or 'range'; got {[e.name for e in problem.events]}"
            )

    # scaled y = (x, μ) / scale <-> (x, μ)
    def split(self, z):
        y = z * self.scale
        return y[: self.n].copy(), float(y[self.n])

    def evaluate(self, z):
        """(r, J_x, J_mu) at scaled z; a raising or non-finite residual is a step failure."""
        x, mu = self.split(z)
        try:
            r, jx, jmu = self.problem.residual(x, mu)
        except Exception as exc:  # the map may be undefined here: a failed step, not a crash
            raise _StepFailure(
                f"the residual raised {type(exc).__name__}: {exc} (at mu = {mu:.10g})"
            ) from exc
        n = self.n
        r = np.asarray(r, float).reshape(n)
        jx = np.asarray(jx, float).reshape(n, n)
        jmu = np.asarray(jmu, float).reshape(n)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jx)) and np.all(np.isfinite(jmu))):
            raise _StepFailure(f"the residual or its Jacobian is not finite at mu = {mu:.10g}")
        return r, jx, jmu

    def jac_z(self, jx, jmu):
        """[F_x F_μ] in the scaled variables (n × (n+1))."""
        return np.hstack([jx * self.scale[: self.n], (jmu * self.scale[self.n])[:, None]])

    def correct(self, z_pred, z_base, normal, sigma):
        """Newton on F(z) = 0, normal·(z − z_base) = σ from z_pred. Returns
        (z, r, J_x, J_mu, iterations); raises _StepFailure."""
        z, last, it = z_pred.astype(float).copy(), math.inf, 0
        while True:
            r, jx, jmu = self.evaluate(z)
            if it > 0 and last <= self.tol * (1.0 + np.max(np.abs(z))):
                return z, r, jx, jmu, it
            if it == self.max_newton:
                _, mu = self.split(z)
                raise _StepFailure(
                    f"Newton did not converge in {self.max_newton} iterations "
                    f"near mu = {mu:.10g} (last step {last:.3g})"
                )
            a = np.vstack([self.jac_z(jx, jmu), normal])
            rhs = np.append(r, normal @ (z - z_base) - sigma)
            try:
                dz = np.linalg.solve(a, rhs)
            except np.linalg.LinAlgError:
                dz = np.full_like(z, np.nan)
            if not np.all(np.isfinite(dz)):
                raise _StepFailure("the augmented Jacobian is singular")
            step = float(np.max(np.abs(dz)))
            # Newton from a good predictor contracts; growth means the step was too long. The
            # second step may still exceed the first (which only corrects the predictor, in
            # the max-norm of the scaled variables): growth counts from the third on.
            if it > 1 and step > last and step > self.tol:
                if last <= ROUNDING_FLOOR * self.tol * (1.0 + np.max(np.abs(z))):
                    # stagnating, not diverging: the steps are at the residual's rounding
                    # floor (an orbit near a Hopf point, whose map's Jacobian grows as its
                    # amplitude shrinks): z is as converged as the map allows
                    return z, r, jx, jmu, it
                raise _StepFailure(f"Newton diverges (step {last:.3g} -> {step:.3g})")
            z, last, it = z - dz, step, it + 1

    def tangent(self, jz, t_ref):
        """The unit null vector of jz, oriented along t_ref (the bordered solve
        [jz; t_refᵀ] t = e_(n+1) gives t·t_ref > 0; SVD when that system is singular)."""
        a = np.vstack([jz, t_ref])
        rhs = np.zeros(self.n + 1)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(a, rhs)
            if np.all(np.isfinite(t)) and np.linalg.norm(t) > 0:
                return t / np.linalg.norm(t)
        except np.linalg.LinAlgError:
            pass
        t = np.linalg.svd(jz)[2][-1]
        return -t if t @ t_ref < 0 else t

    def on_mu(self, st, mu: float, base):
        """``st`` moved onto μ = ``mu`` exactly (Newton with the plane μ = mu in place of the
        arclength's): a located end lies on its bound to the corrector's tolerance, not to
        the location's (a resumed branch recognises its end by it). ``st`` itself where that
        corrector fails (it was on the plane normal to the step, within the location's
        tolerance of mu)."""
        e = np.zeros(self.n + 1)
        e[-1] = 1.0
        try:
            z, r, jx, jmu, it = self.correct(st.z, np.zeros(self.n + 1), e, mu / self.scale[-1])
        except _StepFailure:
            return st
        return self.state(z, r, jx, jmu, base.t, st.point.s, it, label=st.point.label)

    def state(self, z, r, jx, jmu, t_ref, s, iterations, label=None):
        """Build the point at a corrected z (tangent oriented along t_ref) with its tests."""
        x, mu = self.split(z)
        t = self.tangent(self.jac_z(jx, jmu), t_ref)
        lam = stable = None
        if self.problem.multipliers is not None:
            lam = np.asarray(self.problem.multipliers(x, mu, jx), complex).ravel()
            lam = lam[np.argsort(-np.abs(lam), kind="stable")]
            stable = bool(lam.size == 0 or np.max(np.abs(lam)) < 1.0)
        user = {name: float(e.fn(x, mu)) for name, e in self.user.items()}
        point = Point(
            scale=self.scale,
            x=x,
            mu=mu,
            tangent=t * self.scale,
            multipliers=lam,
            stable=stable,
            s=s,
            tests=user,
            label=label,
            iterations=iterations,
            residual=float(np.max(np.abs(r))) if r.size else 0.0,
            origin=None if self.origin is None else self.origin * self.scale,
        )
        tests = dict(user)
        if "fold" in self.detect:
            tests["fold"] = float(t[self.n])
        if "period-doubling" in self.detect:
            tests["period-doubling"] = _psi_pd(lam)
        if "torus" in self.detect:
            tests["torus"] = _psi_ns(lam)
        return _State(z, t, point, tests)

    def locate(self, kind, a, b, normal, ds, g_fn):
        """The zero of g_fn(state) between a (σ = 0) and b (σ = ds) on the planes
        normal·(z − z_a) = σ, by Illinois iterations. Returns (state, σ, converged)."""
        s0, g0, z0 = 0.0, g_fn(a), a.z
        s1, g1, z1 = ds, g_fn(b), b.z
        xtol = self.locate_tol * (1.0 + np.max(np.abs(a.z)))
        best, best_s, best_g = (b, ds, abs(g1)) if abs(g1) < abs(g0) else (a, 0.0, abs(g0))
        side, s_prev, failures, s_fail = 0, math.nan, 0, math.nan
        for _ in range(100):
            mid = 0.5 * (s0 + s1)
            s = s1 - g1 * (s1 - s0) / (g1 - g0) if g1 != g0 else mid
            lo, hi = min(s0, s1), max(s0, s1)
            if not (lo < s < hi):
                s = mid
            if failures:  # the corrector failed at s_fail: retry closer to the nearer end
                s = 0.5 * (s_fail + (s0 if abs(s_fail - s0) < abs(s_fail - s1) else s1))
            w = (s - s0) / (s1 - s0)  # predictor: interpolate between the bracket ends
            try:
                z, r, jx, jmu, it = self.correct((1 - w) * z0 + w * z1, a.z, normal, s)
            except _StepFailure:
                failures, s_fail = failures + 1, s
                if failures > 3:
                    return best, best_s, False
                continue
            failures = 0
            st = self.state(z, r, jx, jmu, a.t, a.point.s + s, it, label=kind)
            g = g_fn(st)
            if not math.isfinite(g):
                return best, best_s, False
            if abs(g) <= best_g:
                best, best_s, best_g = st, s, abs(g)
            if g == 0.0 or abs(s - s_prev) < xtol:
                return st, s, True
            s_prev = s
            if np.signbit(g) == np.signbit(g1):
                s1, g1, z1 = s, g, z
                if side == 1:  # the same end moved twice: halve the other's weight
                    g0 *= 0.5
                side = 1
            else:
                s0, g0, z0 = s, g, z
                if side == -1:
                    g1 *= 0.5
                side = -1
            if abs(s1 - s0) < xtol:
                return best, best_s, True
        return best, best_s, False


def _changes(ga, gb) -> bool:
    return math.isfinite(ga) and math.isfinite(gb) and bool(np.signbit(ga) != np.signbit(gb))


def continue_branch(
    problem: Problem | Callable,
    x0,
    mu0: float,
    direction: int = +1,
    ds: float = 1e-2,
    ds_min: float = 1e-8,
    ds_max: float = 1e-1,
    max_steps: int = 1000,
    mu_range: tuple[float, float] = (-math.inf, math.inf),
    tol: float = 1e-10,
    on_point: Callable[[Point], bool | None] | None = None,
    *,
    scale=None,
    tangent=None,
    predictor: str = "tangent",
    detect: Collection[str] = BIFURCATIONS,
    max_newton: int = 10,
    max_turn: float = math.pi / 6,
    turn_test: str = "tangent",
    grow: float = 1.5,
    fast_newton: int = 3,
    locate_tol: float = 1e-10,
    restart: Restart | None = None,
) -> Branch:
    """Follow the branch of F(x, μ) = 0 through (x0, mu0) by pseudo-arclength continuation.

    problem : a :class:`Problem`, or just its residual ``residual(x, mu) -> (r, J_x, J_mu)``
    x0, mu0 : a start near the branch; x0 is first corrected at μ = mu0 by Newton
    direction : +1 or −1: start towards increasing or decreasing μ (along ``tangent`` if given)
    ds, ds_min, ds_max : first, smallest and largest arclength step (scaled units)
    max_steps : the most regular steps to take
    mu_range : (lo, hi); the continuation stops on the first end it reaches, with a point on it
    tol : Newton stops when its step is below tol·(1 + |y|_∞) (scaled units)
    on_point : called with every accepted point (event points included) as soon as it is
        found; returning False stops the continuation ("callback")
    scale : typical magnitudes of (x_1, …, x_n, μ) (n + 1 values, or one); default 1
    tangent : a direction (dx, dμ) to start along instead of increasing μ, e.g. an
        eigenvector at a branch point
    predictor : "tangent" (Euler along the tangent) or "secant" (through the last two points)
    detect : the bifurcation kinds to detect and locate (subset of :data:`BIFURCATIONS`)
    max_newton : Newton iterations per corrector; max_turn : largest angle (rad) between
        consecutive tangents before a step is rejected (guards against branch jumping)
    turn_test : what ``max_turn`` bounds: "tangent", the angle between consecutive tangents
        (null vectors of the Jacobian), or "chord", the angle between the step's predictor
        direction and the chord to the corrected point. The chord is as exact as the
        corrector; use it (with the secant predictor) where the Jacobian's null vector is
        ill-conditioned, e.g. a defining system with finite-difference columns whose
        smallest singular value is 4e-12 of its largest: there the tangent of a point a
        step of 1e-5 away can come out tens of degrees off while the points themselves lie
        on the curve to 1e-11
    grow, fast_newton : Δs is multiplied by ``grow`` after a corrector that took at most
        ``fast_newton`` iterations
    locate_tol : events are located to an arclength interval below
        locate_tol·(1 + |y|_∞) (scaled units)
    restart : go on from a point of an earlier continuation of the same problem with the
        same settings (:attr:`Point.restart`) instead of starting at (x0, mu0): the branch
        then continues exactly as the unbroken one would have (its first step, step size,
        arclength and step count are the stored ones; the point itself is not emitted
        again, so ``branch.points`` holds only the new points); ``max_steps`` still counts
        from the original start; ``scale`` defaults to the restart's. Exact with the
        tangent predictor; with the secant one the first step after a restart is a tangent
        step (the point before it is not kept)

    Raises :class:`ContinuationError` when the start does not converge; every later failure
    ends the branch with ``stopped`` saying why and the points found kept.
    """
    if not isinstance(problem, Problem):
        problem = Problem(problem)
    if predictor not in ("tangent", "secant"):
        raise ContinuationError(f"predictor must be 'tangent' or 'secant', got {predictor!r}")
    if turn_test not in ("tangent", "chord"):
        raise ContinuationError(f"turn_test must be 'tangent' or 'chord', got {turn_test!r}")
    if direction not in (1, -1):
        raise ContinuationError(f"direction must be +1 or -1, got {direction!r}")
    if not 0 < ds_min <= ds <= ds_max:
        raise ContinuationError(f"need 0 < ds_min <= ds <= ds_max, got {ds_min}, {ds}, {ds_max}")
    lo, hi = (float(v) for v in mu_range)
    if restart is not None:  # x0 and mu0 are the restart's
        x0, mu0 = restart.x, restart.mu
        scale = restart.scale if scale is None else scale
    if not lo <= mu0 <= hi:
        raise ContinuationError(f"mu0 = {mu0} lies outside mu_range = ({lo}, {hi})")
    x0 = np.atleast_1d(np.asarray(x0, float))
    n = x0.size
    scale = np.broadcast_to(np.asarray(1.0 if scale is None else scale, float), (n + 1,)).copy()
    if not np.all(scale > 0):
        raise ContinuationError("scale must be positive")
    eng = _Engine(problem, n, scale, tol, max_newton, max_turn, detect, locate_tol)

    # the start: Newton at fixed μ (normal e_μ), then the tangent along the requested direction
    z_start = np.append(x0, mu0) / scale
    e_mu = np.zeros(n + 1)
    e_mu[n] = 1.0
    if tangent is None:
        hint = direction * e_mu
    else:
        hint = direction * np.asarray(tangent, float).reshape(n + 1) / scale
        hint /= np.linalg.norm(hint)
    steps = 0
    if restart is None:
        try:
            z, r, jx, jmu, it = eng.correct(z_start, z_start, e_mu, 0.0)
        except _StepFailure as exc:
            raise ContinuationError(
                f"the start does not converge at mu0 = {mu0:g}: {exc}"
            ) from exc
        jz = eng.jac_z(jx, jmu)
        t0 = np.linalg.svd(jz)[2][-1]  # the null vector, whatever the start (a fold included)
        t0 = -t0 if t0 @ hint < 0 else t0
        eng.origin = z.copy()
        cur = eng.state(z, r, jx, jmu, t0, 0.0, it)
    else:
        # the stored point is on the branch: evaluate it (no Newton step, which would move it
        # by up to tol) and orient its tangent by the stored one, as the unbroken run did
        if restart.x.size != n:
            raise ContinuationError(f"the restart point has {restart.x.size} unknowns, "
                                    f"the problem {n}")
        if not (ds_min <= restart.ds <= ds_max and restart.steps >= 0):
            raise ContinuationError(
                f"the restart's step {restart.ds:g} lies outside [ds_min, ds_max] = "
                f"[{ds_min:g}, {ds_max:g}]: not a point of a continuation with these settings"
            )
        z = np.append(np.asarray(restart.x, float), float(restart.mu)) / scale
        try:
            r, jx, jmu = eng.evaluate(z)
        except _StepFailure as exc:
            raise ContinuationError(f"the restart point cannot be evaluated: {exc}") from exc
        t_ref = np.asarray(restart.tangent, float).reshape(n + 1) / scale
        if restart.origin is not None:
            eng.origin = np.asarray(restart.origin, float).reshape(n + 1) / scale
        cur = eng.state(z, r, jx, jmu, t_ref / np.linalg.norm(t_ref), float(restart.s), 0)
        ds, steps = float(restart.ds), int(restart.steps)

    branch = Branch()
    prev = None

    def emit(state) -> bool:
        branch.points.append(state.point)
        return on_point is None or on_point(state.point) is not False

    def finish(stopped, message, error=None):
        branch.stopped, branch.message, branch.error = stopped, message, error
        return branch

    try:
        cur.point.ds_next, cur.point.steps = ds, steps
        if restart is None and not emit(cur):
            return finish("callback", "on_point returned False at the start")
        while steps < max_steps:
            if predictor == "secant" and prev is not None:
                d = cur.z - prev.z
                d /= np.linalg.norm(d)
            else:
                d = cur.t
            try:
                z, r, jx, jmu, it = eng.correct(cur.z + ds * d, cur.z, d, ds)
                nxt = eng.state(z, r, jx, jmu, cur.t, cur.point.s + ds, it)
                if turn_test == "chord":
                    chord = nxt.z - cur.z
                    turn = float(chord @ d) / max(float(np.linalg.norm(chord)), 1e-300)
                    what = "the step's chord left its predictor"
                else:
                    turn = float(nxt.t @ cur.t)
                    what = "the tangent turned"
                if turn < eng.cos_turn:
                    raise _StepFailure(
                        f"{what} by {math.degrees(math.acos(max(min(turn, 1), -1))):.1f}"
                        f"° (> max_turn) at mu = {nxt.point.mu:.10g}"
                    )
                why = None if problem.accept is None else problem.accept(cur.point, nxt.point)
                if why:
                    raise _StepFailure(f"rejected at mu = {nxt.point.mu:.10g}: {why}")
            except _StepFailure as exc:
                ds *= 0.5
                if ds < ds_min:
                    return finish(
                        "ds_min",
                        f"step size below ds_min = {ds_min:g} after "
                        f"{steps} steps; last failure: {exc}",
                        ContinuationError(str(exc), cause=exc.__cause__),
                    )
                continue
            steps += 1
            step_ds = ds
            if it <= fast_newton:
                ds = min(ds * grow, ds_max)

            # the range end: cut the step there (the end point lies on the boundary)
            end = None
            mu_b = nxt.point.mu
            if mu_b > hi or mu_b < lo:
                bound = hi if mu_b > hi else lo

                def g_range(st, bound=bound):
                    return st.point.mu - bound

                nxt, step_ds, _ = eng.locate("range", cur, nxt, d, step_ds, g_range)
                nxt = eng.on_mu(nxt, bound, cur)
                nxt.point.label = None
                end = "range"

            # events between cur and nxt, located and emitted in arclength order
            found = []
            for kind, gb in nxt.tests.items():
                if _changes(cur.tests[kind], gb):
                    st, sig, ok = eng.locate(
                        kind, cur, nxt, d, step_ds, lambda s, k=kind: s.tests[k]
                    )
                    if kind == "torus" and not _is_torus(st.point.multipliers):
                        continue  # a neutral saddle: no bifurcation
                    found.append((sig, kind, st, ok))
            found.sort(key=lambda f: f[0])
            stop_event = None
            for sig, kind, st, ok in found:
                at_end = sig >= step_ds - eng.locate_tol * (1.0 + np.max(np.abs(cur.z)))
                if at_end:  # the zero is the step's end point itself
                    st = nxt
                emitted = at_end or st is cur  # (cur: a location that found nothing better)
                st.point.label, st.point.converged = kind, bool(ok)
                if st is not cur:
                    st.point.steps = steps  # inside the step that ends at nxt
                branch.events.append(
                    Event(
                        kind,
                        st.point.mu,
                        st.point,
                        st.tests.get(kind, 0.0),
                        (cur.point.mu, nxt.point.mu),
                        ok,
                    )
                )
                if not emitted and not emit(st):
                    return finish("callback", f"on_point returned False at the {kind} point")
                user = eng.user.get(kind)
                if user is not None and user.terminal:
                    stop_event = (st, kind)
                    break
            nxt.point.ds_next, nxt.point.steps = ds, steps  # where a restart goes on
            if stop_event is not None:
                st, kind = stop_event
                if st is nxt and not emit(nxt):
                    return finish("callback", "on_point returned False")
                return finish("event", f"terminal event {kind!r} at mu = {st.point.mu:.10g}")
            if not emit(nxt):
                return finish("callback", f"on_point returned False at mu = {nxt.point.mu:.10g}")
            prev, cur = cur, nxt
            if end == "range":
                return finish("range", f"mu reached {cur.point.mu:.10g}, an end of mu_range")
            if _closes(eng.origin, prev, cur):
                branch.end_mu = float(eng.origin[-1] * scale[-1])
                return finish("loop", f"the branch came back to its first point (mu = "
                                      f"{eng.origin[-1] * scale[-1]:.10g}) after arclength "
                                      f"{cur.point.s:.6g}: it is closed")
        return finish("max_steps", f"max_steps = {max_steps} steps taken")
    except KeyboardInterrupt as exc:
        return finish("interrupted", f"interrupted after {len(branch.points)} points", exc)
    except Exception as exc:  # a hook (multipliers, event, on_point) raised: keep the points
        return finish("error", f"{type(exc).__name__}: {exc}", exc)


def switch_period_doubling(
    map_fn: Callable,
    event: Event,
    amplitude: float = 1e-3,
    *,
    doubled: Callable | None = None,
    events: Sequence[EventFunction] = (),
    side: int = +1,
    scale=None,
    tol: float = 1e-10,
    max_newton: int = 10,
    accept: Callable | None = None,
    pd_tol: float = 1e-5,
    restart: Restart | None = None,
    **continue_kwargs,
) -> Branch:
    """Start and continue the branch of the doubled orbit (fixed points of P∘P) at a located
    period doubling of the map P.

    At the period doubling x* of P the map P² has a pitchfork: the doubled branch leaves x*
    along the eigenvector v of ∂P/∂x for −1, at constant μ to first order. Its first point is
    corrected from x* + amplitude·v by Newton on P²(x) − x = 0 with μ free and the component
    along v fixed, (v, 0)·(y − y*) = amplitude; the branch is then continued away from x* by
    :func:`continue_branch`. Either side gives the same 2-cycle (its two points swap).

    map_fn : the map ``map_fn(x, mu) -> (P, P_x, P_mu)`` (not the residual)
    event : a "period-doubling" :class:`Event` of the fixed-point branch of ``map_fn``
    amplitude : the first point's distance from x* along v (scaled units, v of unit length)
    doubled : P∘P with the same signature, if the caller composes it better (a Poincaré map
        whose second period reuses the first's setup); default :func:`iterate_map` (map_fn, 2)
    events : user :class:`EventFunction`s on the doubled branch
    side : +1 or −1, the sign of the eigenvector to start along
    accept : see :class:`Problem` (on the doubled branch's points)
    pd_tol : how close to −1 the event's nearest multiplier must be
    restart : go on along the doubled branch from a point of an earlier run
        (:attr:`Point.restart`; the switch is not made again), as :func:`continue_branch`
    scale, tol, max_newton, continue_kwargs : as for :func:`continue_branch`
    """
    if event.kind != "period-doubling":
        raise ContinuationError(
            f"switch_period_doubling needs a period-doubling event, got {event.kind!r}"
        )
    problem = map_problem(doubled or iterate_map(map_fn, 2), events, accept)
    if restart is not None:
        return continue_branch(problem, restart.x, restart.mu, scale=scale, tol=tol,
                               max_newton=max_newton, restart=restart, **continue_kwargs)
    x_star = np.atleast_1d(np.asarray(event.point.x, float))
    mu_star, n = float(event.point.mu), x_star.size
    scale = np.broadcast_to(np.asarray(1.0 if scale is None else scale, float), (n + 1,)).copy()
    _, px, _ = map_fn(x_star, mu_star)
    lam, vecs = np.linalg.eig(np.asarray(px, float).reshape(n, n))
    k = int(np.argmin(np.abs(lam + 1.0)))
    if abs(lam[k] + 1.0) > pd_tol:
        raise ContinuationError(
            f"no multiplier -1 at mu = {mu_star:.10g}: the nearest is "
            f"{lam[k]:.6g}; locate the period doubling more tightly"
        )
    v = np.real(vecs[:, k]) / scale[:n]  # in scaled units
    v *= side / np.linalg.norm(v)
    normal = np.append(v, 0.0)
    eng = _Engine(problem, n, scale, tol, max_newton, math.pi, (), 1e-10)
    z_star = np.append(x_star, mu_star) / scale
    try:
        z, *_ = eng.correct(z_star + amplitude * normal, z_star, normal, amplitude)
    except _StepFailure as exc:
        raise ContinuationError(
            f"no doubled orbit found at amplitude {amplitude:g} from the "
            f"period doubling at mu = {mu_star:.10g}: {exc}"
        ) from exc
    x1, mu1 = eng.split(z)
    return continue_branch(
        problem,
        x1,
        mu1,
        +1,
        scale=scale,
        tol=tol,
        max_newton=max_newton,
        tangent=normal * scale,
        **continue_kwargs,
    )
