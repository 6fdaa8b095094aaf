"""Poincaré sections of the glottis' oscillation, the one pass that runs from a section back to
it, and the one Newton iteration that finds a periodic orbit on it.

Two sections (issue 9):

* :class:`OpeningSection`, the opening event: ΔW1 = ε crossed from closed to open. It exists
  only while the folds close;
* :class:`LevelSection`, a level of the opening: Σ_L = {ΔW1 = L, ΔW1 rising}, with L between
  the extremes of ΔW1 on the orbit, well above ε (so that a step never crosses Σ_L and the
  switching surface at once). It exists whether or not the glottis closes, and its map is
  continuous across a grazing. An optional re-arm threshold (m, at most L) makes a crossing
  count only after ΔW1 has fallen below it: the tract of the coupled model adds a ripple to
  ΔW1 that must not end a period.

:func:`run_pass` steps from a state on a section (t = 0, open mode) to the section's next
crossing, which is located inside its step by Illinois iterations on sub-steps
(:func:`casvoice.engines.accurate.switch_point`; the section's own guard for a level). What
it steps is a *stepper*: :class:`GlottisStepper` here, the coupled model's in
:mod:`.coupled_orbits`. With a tangent (:class:`DenseTangent` here) the pass carries the
derivatives of the state by AD through every step, the located switches included, so that
the Jacobian of the map carries the saltation of each switch: no saltation matrix is
assembled by hand.

:func:`find_orbit` is Newton's method on P(x) = x, for any of these maps; its multipliers
(the eigenvalues of ∂P/∂x, :func:`sorted_multipliers`) are the orbit's Floquet multipliers.
One is ≈ 0: the direction along the flow, which P maps back to the section.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import glottis as G
from ..engines import accurate
from ..engines.compile import compile_function
from ..engines.scheme import STEP_INPUTS, STEP_OUTPUTS
from ..errors import CasvoiceError, LevelLostError, ParameterError
from ..layout import Layout
from ..parameters import GlottisParameters
from ._sampling import Buffered, SampledMinimum

Z, Y = accurate.Z, STEP_OUTPUTS
NX = G.N_STATE
#: The columns of a pass's tangent: the start state x0 on the section, then the step input p.
TANGENT = Layout(("x0", NX), ("p", STEP_INPUTS.size))
#: The columns of the step input p (:data:`~casvoice.engines.scheme.STEP_INPUTS`) that hold
#: the glottis parameters (GlottisParameters.names() order); the last input is Δt.
PARAMETER_COLUMNS = STEP_INPUTS["params"]

_CACHE: dict = {}


# ---- the sections ------------------------------------------------------------------------
class OpeningSection:
    """The opening event: ΔW1 = ε crossed from closed to open."""

    kind = "opening"

    def check(self, params: GlottisParameters) -> None:
        """Nothing to check: the switching surface is a section for every parameter set."""

    def watch(self) -> _OpeningWatch:
        return _OpeningWatch()

    def lost(self, max_period: float) -> CasvoiceError:
        return CasvoiceError(f"no closing and reopening within {max_period:g} s: the glottis "
                             "does not oscillate from this state (it stays open or closed)")


class _OpeningWatch:
    """One pass's record of the opening section: whether the glottis has closed."""

    def __init__(self):
        self.closed_seen = False

    def crosses(self, d0: float, d1: float, switched: bool, open_after: bool) -> bool:
        return self.closed_seen and switched and open_after

    def passed(self, d1: float, switched: bool, open_after: bool) -> None:
        if switched and not open_after:
            self.closed_seen = True


@dataclass(frozen=True)
class LevelSection:
    """Σ_L = {ΔW1 = ``level``, rising} (m), re-armed by ΔW1 falling below ``rearm`` (m;
    default the level itself)."""

    level: float
    rearm: float | None = None
    kind = "level"

    def __post_init__(self):
        if not math.isfinite(self.level):
            raise ParameterError(f"section level L = {self.level!r} m must be finite")
        if self.rearm is not None and not self.rearm <= self.level:
            raise ParameterError(f"rearm = {self.rearm:g} m must not lie above the level "
                                 f"{self.level:g} m")

    @property
    def threshold(self) -> float:
        """The value of ΔW1 (m) below which a crossing is armed."""
        return self.level if self.rearm is None else self.rearm

    def check(self, params: GlottisParameters) -> None:
        if not self.level > params.eps:
            raise ParameterError(f"section level L = {self.level:g} m must lie above eps = "
                                 f"{params.eps:g} m (between the extremes of ΔW1 on the orbit)")

    def watch(self) -> _LevelWatch:
        return _LevelWatch(self)

    def lost(self, max_period: float) -> LevelLostError:
        return LevelLostError(f"ΔW1 did not fall below and rise through {self.level:g} m "
                              f"within {max_period:g} s: no oscillation around that level")


class _LevelWatch:
    """One pass's record of a level section: whether ΔW1 has fallen below the re-arm."""

    def __init__(self, section: LevelSection, armed: bool = False):
        self.level, self.threshold, self.below = section.level, section.threshold, armed

    def crosses(self, d0: float, d1: float, switched: bool, open_after: bool) -> bool:
        hit = self.below and d0 < self.level <= d1
        if hit and switched:
            raise CasvoiceError(f"the step that crosses ΔW1 = {self.level:g} m also switches "
                                "the mode: choose a level farther from eps")
        return hit

    def passed(self, d1: float, switched: bool, open_after: bool) -> None:
        self.below = self.below or d1 < self.threshold


def mid_level(dW1) -> float:
    """The mid-range of the openings ``dW1`` (m): a section level between their extremes."""
    d = np.asarray(dW1, float)
    return float(0.5 * (d.min() + d.max()))


def sorted_multipliers(monodromy) -> np.ndarray:
    """The eigenvalues of ``monodromy``, by descending modulus (the Floquet multipliers)."""
    mult = np.linalg.eigvals(monodromy)
    return mult[np.argsort(-np.abs(mult))]


# ---- one pass ----------------------------------------------------------------------------
@dataclass
class Step:
    """One step of a stepper: the carried state after it, whether it switched the mode (and
    when, s; −1 without a switch), and what its tangent needs (``jac``, the stepper's own)."""

    z: np.ndarray
    switched: bool
    t_switch: float = -1.0
    jac: object = None


@dataclass
class Pass:
    """One pass from a section to its next crossing.

    z_last : the carried state at the start of the crossing step; landing : the stepper's
    located crossing inside it (:meth:`GlottisStepper.land`); period : the time taken (s);
    min_dW1 : the smallest ΔW1 on the way, refined between samples (m); max_dW1 : the largest
    sampled; switches : the mode switches on the way; tangent : the tangent object, carried
    to the crossing step (None without)
    """

    z_last: np.ndarray
    landing: dict
    period: float
    min_dW1: float
    max_dW1: float
    switches: int
    tangent: object = None


def run_pass(section, stepper, z, *, tangent=None, max_period: float = 0.05,
             armed: bool = False) -> Pass:
    """Step from the carried state ``z`` to the next crossing of ``section`` and locate it.

    stepper : ``step(z, jacobian) -> Step``, ``dW1(z)`` (m), ``land(section, z)`` (the
        crossing inside the step from z), ``open_after(step)``, ``time(z)`` (s)
    tangent : ``push(z, step)`` after each step that is not the crossing one (None: values
        only, the steps are taken without their Jacobians)
    armed : the crossing counts at once (a level section's re-arm already passed)
    Raises the section's :meth:`lost` error (a :class:`~casvoice.errors.LevelLostError` on a
    level) when no crossing comes within ``max_period`` s.
    """
    watch = section.watch()
    if armed:
        watch.below = True
    lowest, highest, switches = SampledMinimum(), -math.inf, 0
    t0 = stepper.time(z)
    for _ in range(int(max_period / stepper.dt) + 1):
        step = stepper.step(z, tangent is not None)
        d0, d1 = stepper.dW1(z), stepper.dW1(step.z)
        lowest.add(d0)
        highest = max(highest, d0)
        open_after = stepper.open_after(step)
        if watch.crosses(d0, d1, step.switched, open_after):
            landing = stepper.land(section, z)
            return Pass(z, landing, float(stepper.time(z) - t0 + landing["tau"].item()),
                        lowest.value(min(d0, d1)), highest, switches, tangent)
        switches += int(step.switched)
        watch.passed(d1, step.switched, open_after)
        if tangent is not None:
            tangent.push(z, step)
        z = step.z
    raise section.lost(max_period)


# ---- the glottis alone -------------------------------------------------------------------
def _glottis_functions():
    """The accurate step's pieces with named outputs, built once: the plain step in each
    mode (compiled: the other 99 % of steps; the switch search is left out, ~15× cheaper),
    the step with its located switch (from either mode), and the two section crossings (the
    reopening from the closed mode; a level ``L`` of ΔW1 from the open mode), each with its
    Jacobians w.r.t. the carried state z and the whole step input p (parameters, Δt)."""
    if "glottis" in _CACHE:
        return _CACHE["glottis"]
    z = ca.SX.sym("z", Z.size)
    p = ca.SX.sym("p", STEP_INPUTS.size)
    P, dt = G.unpack(p[STEP_INPUTS["params"]]), p[STEP_INPUTS["dt"]]

    def with_jacobians(name, inputs, outputs: dict):
        names = list(outputs)
        exprs = list(outputs.values())
        for k in list(outputs):
            for wrt, w in (("z", z), ("p", p)):
                names.append(f"d{k}_d{wrt}")
                exprs.append(ca.densify(ca.jacobian(outputs[k], w)))
        ins = [z, p] + inputs
        return ca.Function(name, ins, exprs, ["z", "p"] + [str(i) for i in inputs], names,
                           {"cse": True})

    plain = {}
    for mode, name in ((G.OPEN, "open"), (G.CLOSED, "closed")):
        x_full, crossing = accurate.full_step(z, P, dt, mode=mode)
        zn = ca.vertcat(x_full, z[Z["t"]] + dt, mode)  # in the order of Z
        f = ca.Function(f"section_plain_step_{name}", [z, p],
                        [zn, crossing, ca.densify(ca.jacobian(zn, z)),
                         ca.densify(ca.jacobian(zn, p))],
                        ["z", "p"], ["z_next", "crossed", "dz_next_dz", "dz_next_dp"],
                        {"cse": True})
        plain[mode] = Buffered(compile_function(f)[0])
    x_full, crossing = accurate.full_step(z, P, dt)
    zn, y = accurate.finish_step(z, x_full, crossing, P, dt)
    switching = with_jacobians("section_switching_step", [],
                               {"z_next": zn, "t_switch": y[Y["t_switch"]]})
    x = z[Z["x"]]
    x_closed = accurate.imex_step(x, G.CLOSED, dt, 0.0, P)
    tau, x_sw = accurate.switch_point(x, x_closed, G.CLOSED, P, dt)
    reopening = with_jacobians("section_reopening", [], {"tau": tau, "x": x_sw})
    level = ca.SX.sym("L")
    x_open = accurate.imex_step(x, G.OPEN, dt, 0.0, P)
    tau, x_at = accurate.switch_point(
        x, x_open, G.OPEN, P, dt, guard=lambda X: G.openings(X, P)[0] - level)
    level_point = with_jacobians("section_level_point", [level], {"tau": tau, "x": x_at})
    _CACHE["glottis"] = (plain, Buffered(switching), Buffered(reopening),
                         Buffered(level_point))
    return _CACHE["glottis"]


class GlottisStepper:
    """The accurate scheme's fixed steps of the glottis alone (``params``, step ``dt`` s),
    for :func:`run_pass`. Every step is taken with its Jacobians (the plain steps compiled)."""

    def __init__(self, params: GlottisParameters, dt: float = 2e-5):
        self.params, self.dt = params, float(dt)
        self.p = STEP_INPUTS.pack(params=params.vector(), dt=dt)
        self.plain, self.switching, self.reopening, self.level_point = _glottis_functions()

    def time(self, z) -> float:
        return float(z[Z["t"]])

    def dW1(self, z) -> float:
        return float(G.narrow_opening(z[Z["w11"]], z[Z["w21"]], self.params.g))

    def open_after(self, step: Step) -> bool:
        return bool(step.z[Z["mode"]] > 0.5)

    def step(self, z, jacobian: bool = True) -> Step:
        out = self.plain[G.OPEN if z[Z["mode"]] > 0.5 else G.CLOSED].named(z, self.p)
        if not out["crossed"].item():  # the step as the plain (no switch) function took it
            return Step(out["z_next"].ravel(), False, -1.0, out)
        out = self.switching.named(z, self.p)
        return Step(out["z_next"].ravel(), True, float(out["t_switch"].item()), out)

    def land(self, section, z) -> dict:
        """The crossing of ``section`` inside the step from ``z``: ``tau`` (s from the step's
        start), ``x`` the state there, and their Jacobians w.r.t. z and p."""
        if section.kind == "opening":
            return self.reopening.named(z, self.p)
        return self.level_point.named(z, self.p, section.level)


class DenseTangent:
    """The tangent S = ∂z/∂(x0, p) of the carried state (11 × (9 + the step inputs)), stepped
    by the chain rule, S' = (∂f/∂z) S + [0 ∂f/∂p]; it records each switch's instant with its
    derivative (``events``: "close"/"open" → (t, ∂t/∂(x0, p)), the last of each kind) and,
    with ``samples``, v_o at every step end with its derivative."""

    def __init__(self, z0, samples: bool = False):
        self.S = np.zeros((Z.size, TANGENT.size))
        self.S[Z["x"], TANGENT["x0"]] = np.eye(NX)
        self.events: dict = {}
        self.samples = samples
        if samples:
            self.t, self.v, self.Dv = [0.0], [float(z0[Z["v_o"]])], [self.S[Z["v_o"]].copy()]

    def _total(self, jz, jp):
        D = np.asarray(jz) @ self.S
        D[:, TANGENT["p"]] += jp
        return D

    def push(self, z, step: Step) -> None:
        j = step.jac
        if step.switched:
            kind = "open" if step.z[Z["mode"]] > 0.5 else "close"
            self.events[kind] = (step.t_switch, self._total(j["dt_switch_dz"],
                                                            j["dt_switch_dp"])[0])
        self.S = self._total(j["dz_next_dz"], j["dz_next_dp"])
        if self.samples:
            self.t.append(float(step.z[Z["t"]]))
            self.v.append(float(step.z[Z["v_o"]]))
            self.Dv.append(self.S[Z["v_o"]].copy())

    def landing(self, landing: dict, z) -> tuple[np.ndarray, np.ndarray]:
        """(∂x1/∂(x0, p), ∂T/∂(x0, p)) of the located crossing, T = t_k + τ."""
        D_x = self._total(landing["dx_dz"], landing["dx_dp"])
        D_T = self._total(landing["dtau_dz"], landing["dtau_dp"])[0] + self.S[Z["t"]]
        return D_x, D_T


@dataclass
class SectionMap:
    """One application of a glottis section's map P from x0 (t = 0, open mode).

    x1 : the state at the next crossing (m, m/s; STATE_NAMES order); period : the time taken
    (s); jac_x = ∂x1/∂x0 (9 × 9); jac_p = ∂x1/∂p (9 × the step inputs: the parameters in
    GlottisParameters.names() order, then Δt); d_period : ∂T/∂(x0, p) (columns:
    :data:`TANGENT`); min_dW1 (refined),
    max_dW1 (sampled): the extremes of ΔW1 on the way (m); switches : the mode switches on
    the way; events : the switch instants inside the pass ("close", "open" → (t, ∂t/∂(x0,
    p))); samples : ``(t, v_o, ∂v_o/∂(x0, p))`` at the step ends and the crossing, when asked
    """

    x1: np.ndarray
    period: float
    jac_x: np.ndarray
    jac_p: np.ndarray
    d_period: np.ndarray
    min_dW1: float
    max_dW1: float
    switches: int
    events: dict = field(default_factory=dict)
    samples: tuple | None = None


def section_map(section, x0, params: GlottisParameters, dt: float = 2e-5,
                max_period: float = 0.05, samples: bool = False) -> SectionMap:
    """The map of ``section`` (:class:`OpeningSection` or :class:`LevelSection`) from ``x0``
    for the glottis alone (accurate scheme, step ``dt`` s), with its Jacobians by AD.

    Raises :class:`~casvoice.errors.ParameterError` for a level at or below ε, and the
    section's own error when it is not crossed again within ``max_period`` s
    (:class:`~casvoice.errors.LevelLostError` on a level: no oscillation around it)."""
    params = params.validated()
    section.check(params)
    stepper = GlottisStepper(params, dt)
    z = accurate.initial_z(np.asarray(x0, float), 0.0, G.OPEN)
    tangent = DenseTangent(z, samples)
    ps = run_pass(section, stepper, z, tangent=tangent, max_period=max_period)
    D_x, D_T = tangent.landing(ps.landing, ps.z_last)
    x1 = ps.landing["x"].ravel()
    sampled = None
    if samples:
        sampled = (np.array(tangent.t + [ps.period]), np.array(tangent.v + [x1[G.V_O]]),
                   np.array(tangent.Dv + [D_x[G.V_O]]))
    return SectionMap(x1, ps.period, D_x[:, TANGENT["x0"]], D_x[:, TANGENT["p"]], D_T,
                      ps.min_dW1, ps.max_dW1,
                      ps.switches, dict(tangent.events), sampled)


# ---- one Newton --------------------------------------------------------------------------
@dataclass
class OrbitFix:
    """Newton's result on P(x) = x: the point ``x``, the map there (``value``: what
    ``map_fn`` returned), ``residual`` |P(x) − x|/|x|, ``iterations``, and the Floquet
    ``multipliers`` (eigenvalues of ∂P/∂x at x, by descending modulus)."""

    x: np.ndarray
    value: object
    residual: float
    iterations: int
    multipliers: np.ndarray


def find_orbit(map_fn: Callable, guess, *, tol: float, max_iter: int,
               what: str = "the periodic orbit", strict: bool = True) -> OrbitFix:
    """Newton's method on P(x) = x from ``guess``.

    map_fn : x → (P(x), ∂P/∂x, value) (``value``: anything to keep, e.g. the whole map)
    tol : the relative residual |P(x) − x|/|x| to reach; max_iter : the most map evaluations
    strict : raise :class:`CasvoiceError` when ``tol`` is not reached in ``max_iter`` steps
        (False: return the last point, for a start that a corrector refines anyway)
    Raises on NaN (the state left the model's range) and on three rising residuals in a row
    (Newton diverges: no orbit near the guess).
    """
    x = np.asarray(guess, float).copy()
    history: list[float] = []
    for it in range(1, max_iter + 1):
        x1, M, value = map_fn(x)
        r = x1 - x
        res = float(np.linalg.norm(r) / np.linalg.norm(x))
        if not math.isfinite(res):
            raise CasvoiceError(f"{what}'s Newton iteration produced NaN: the parameters "
                                "drive the glottis out of the model's range")
        if res < tol:
            return OrbitFix(x, value, res, it, sorted_multipliers(M))
        history.append(res)
        if len(history) >= 3 and history[-1] > history[-2] > history[-3]:
            raise CasvoiceError(f"{what}'s Newton iteration diverges (residual {res:.2e} "
                                f"after {it} steps): no orbit near the guess")
        if it == max_iter and not strict:
            return OrbitFix(x, value, res, it, sorted_multipliers(M))
        x = x - np.linalg.solve(M - np.eye(len(x)), r)
    raise CasvoiceError(f"{what} did not converge in {max_iter} Newton steps (residual "
                        f"{res:.2e}): a multiplier near 1 (a bifurcation) or a poor guess")
