"""Parameter sensitivities of the glottis' periodic orbit: the flow over one period, the
period and the closing instant, with their exact derivatives with respect to every
parameter, the orbit's own move included.

The orbit is the fixed point x* = P(x*, θ) of the opening-section map of
:mod:`.orbits`, or (``level=L``) of the level section ΔW1 = L of :mod:`.level_section`,
which exists whether or not the glottis closes, so that a fit can follow the orbit through
a grazing (accurate scheme, fixed steps, every switch located inside its step). One pass
over the period carries the tangent S_k = ∂z_k/∂(x0, θ) of the carried state by AD, step by
step: S_{k+1} = (∂f/∂z) S_k + [0 ∂f/∂θ]. The closing switch lies inside its step, so its
saltation is in the step's Jacobian; the reopening is the section itself, located by
:func:`casvoice.engines.accurate.switch_point` (on the level section both switches, when
there are any, lie inside their steps, and the section is the level's crossing, located
the same way with the level as the guard). The pass gives the monodromy M = ∂P/∂x0 and
∂P/∂θ, and the implicit function theorem the orbit's sensitivity

    dx*/dθ = (I − M)⁻¹ ∂P/∂θ,

invertible since the section is transverse: M's multiplier along the flow is ≈ 0, not 1.
Any quantity q(x0, θ) read off the pass then has dq/dθ = ∂q/∂x0 dx*/dθ + ∂q/∂θ.

These are the orbit sensitivities the fits share (:mod:`casvoice.inverse.glottis_fit`);
``tests/test_orbit_sensitivity.py`` checks them against central finite differences of
independently recomputed orbits.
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
from .level_section import level_map
from .orbits import poincare_map

Z, Y = accurate.Z, STEP_OUTPUTS
NX = G.N_STATE
#: Parameter vector entries (GlottisParameters.names() order) inside the step input p.
_PARAMS = STEP_INPUTS["params"]
_A_O = GlottisParameters.names().index("A_o")

_CACHE: dict = {}


def _functions(columns: tuple[int, ...]):
    """``(step, cross, level)``: the accurate step with its Jacobians w.r.t. the carried
    state and the parameters ``columns`` (indices into the parameter vector), the reopening
    point and the crossing of a level of ΔW1 (its third input) with the same; built once per
    set of columns (SX, not compiled). Only the columns a fit frees are differentiated: a
    step's cost grows with their number."""
    if columns not in _CACHE:
        step = step_function(accurate.ACCURATE)
        z = ca.SX.sym("z", Z.size)
        p = ca.SX.sym("p", STEP_INPUTS.size)
        th = p[_PARAMS]
        wrt = ca.vertcat(*[th[i] for i in columns]) if columns else ca.SX(0, 1)
        P, dt = G.unpack(th), p[STEP_INPUTS["dt"]]
        z_next, y = step(z, p)
        out = ca.vertcat(z_next, y)
        f_step = ca.Function("step_sens", [z, p],
                             [z_next, y, ca.jacobian(out, z), ca.jacobian(out, wrt)],
                             {"cse": True})
        x = z[Z["x"]]
        x_full = accurate.imex_step(x, G.CLOSED, dt, 0.0, P)
        tau, x_sw = accurate.switch_point(x, x_full, G.CLOSED, P, dt)
        out = ca.vertcat(tau, x_sw)
        f_cross = ca.Function("reopening_sens", [z, p],
                              [out, ca.jacobian(out, z), ca.jacobian(out, wrt)], {"cse": True})
        level = ca.SX.sym("L")
        x_open = accurate.imex_step(x, G.OPEN, dt, 0.0, P)
        tau, x_at = accurate.switch_point(
            x, x_open, G.OPEN, P, dt, guard=lambda X: G.openings(X, P)[0] - level)
        out = ca.vertcat(tau, x_at)
        f_level = ca.Function("level_sens", [z, p, level],
                              [out, ca.jacobian(out, z), ca.jacobian(out, wrt)], {"cse": True})
        _CACHE[columns] = (f_step, f_cross, f_level)
    return _CACHE[columns]


@dataclass
class _Pass:
    """One pass of the map from x0: values and partial derivatives w.r.t. (x0, θ)."""

    x1: np.ndarray  # state at the section's next crossing
    D_x1: np.ndarray  # ∂x1/∂(x0, θ)   (9 × (9 + n))
    t: np.ndarray  # sample times: step ends from 0, then the crossing T (s)
    v: np.ndarray  # v_o at those times (m/s)
    D_v: np.ndarray  # ∂v/∂(x0, θ)
    period: float
    D_period: np.ndarray
    t_close: float | None  # None: the glottis does not close (level section only)
    D_close: np.ndarray | None
    t_open: float | None = None  # the reopening inside the pass (level section)
    D_open: np.ndarray | None = None


def _one_pass(x0, theta, columns, dt, max_period, level=None) -> _Pass:
    if level is not None:
        return _level_pass(x0, theta, columns, dt, level, max_period)
    f_step, f_cross, _ = _functions(columns)
    n = len(columns)
    p = STEP_INPUTS.pack(params=theta, dt=dt)
    z = accurate.initial_z(np.asarray(x0, float), 0.0, G.OPEN)
    S = np.zeros((Z.size, NX + n))
    S[Z["x"], :NX] = np.eye(NX)
    iy = Z.size + np.arange(Y.size)  # rows of y in the stacked Jacobians
    ts, vs, Dv = [0.0], [z[G.V_O]], [S[G.V_O].copy()]
    closed_seen = False
    t_close = D_close = None
    for _ in range(int(max_period / dt) + 1):
        z_next, y, jz, jp = (np.array(a) for a in f_step(z, p))
        z_next, y = z_next.ravel(), y.ravel()
        switched, open_after = y[Y["t_switch"]] >= 0, z_next[Z["mode"]] > 0.5
        if closed_seen and switched and open_after:  # this step reopens: the section
            out, dz, dth = (np.array(a) for a in f_cross(z, p))
            D = dz @ S
            D[:, NX:] += dth
            T = float(z[Z["t"]] + out[0, 0])
            D_T = D[0]  # T = t_k + τ, and t_k = k Δt depends on nothing
            x1 = out[1:, 0]
            ts.append(T)
            vs.append(x1[G.V_O])
            Dv.append(D[1 + G.V_O])
            return _Pass(x1, D[1:], np.array(ts), np.array(vs), np.array(Dv), T, D_T,
                         t_close, D_close)
        J_y = jz[iy] @ S
        J_y[:, NX:] += jp[iy]
        S_next = jz[: Z.size] @ S
        S_next[:, NX:] += jp[: Z.size]
        if switched and not open_after:
            closed_seen = True
            t_close, D_close = float(y[Y["t_switch"]]), J_y[Y["t_switch"]]
        z, S = z_next, S_next
        ts.append(float(z[Z["t"]]))
        vs.append(z[G.V_O])
        Dv.append(S[G.V_O].copy())
    raise CasvoiceError(f"no closing and reopening within {max_period:g} s: the glottis does "
                        "not oscillate from this state (it stays open or closed)")


def _level_pass(x0, theta, columns, dt, level, max_period) -> _Pass:
    """The pass on the level section ΔW1 = ``level`` (rising; x0 on it, open): to the
    level's next upward crossing, with the closing and reopening inside their steps."""
    f_step, _, f_level = _functions(columns)
    n = len(columns)
    p = STEP_INPUTS.pack(params=theta, dt=dt)
    g = theta[GlottisParameters.names().index("g")]
    z = accurate.initial_z(np.asarray(x0, float), 0.0, G.OPEN)
    S = np.zeros((Z.size, NX + n))
    S[Z["x"], :NX] = np.eye(NX)
    iy = Z.size + np.arange(Y.size)
    ts, vs, Dv = [0.0], [z[G.V_O]], [S[G.V_O].copy()]
    below = False
    events: dict = {}
    for _ in range(int(max_period / dt) + 1):
        z_next, y, jz, jp = (np.array(a) for a in f_step(z, p))
        z_next, y = z_next.ravel(), y.ravel()
        d0 = G.narrow_opening(z[Z["w11"]], z[Z["w21"]], g)
        d1 = G.narrow_opening(z_next[Z["w11"]], z_next[Z["w21"]], g)
        switched = y[Y["t_switch"]] >= 0
        if below and d0 < level <= d1:  # this step crosses the section
            if switched:
                raise CasvoiceError(f"the step that crosses ΔW1 = {level:g} m also switches "
                                    "the mode: choose a level farther from eps")
            out, dz, dth = (np.array(a) for a in f_level(z, p, level))
            D = dz @ S
            D[:, NX:] += dth
            T = float(z[Z["t"]] + out[0, 0])
            x1 = out[1:, 0]
            ts.append(T)
            vs.append(x1[G.V_O])
            Dv.append(D[1 + G.V_O])
            return _Pass(x1, D[1:], np.array(ts), np.array(vs), np.array(Dv), T, D[0],
                         *events.get("close", (None, None)), *events.get("open", (None, None)))
        if switched:
            J_y = jz[iy] @ S
            J_y[:, NX:] += jp[iy]
            kind = "open" if z_next[Z["mode"]] > 0.5 else "close"
            events[kind] = (float(y[Y["t_switch"]]), J_y[Y["t_switch"]])
        below = below or d1 < level
        S_next = jz[: Z.size] @ S
        S_next[:, NX:] += jp[: Z.size]
        z, S = z_next, S_next
        ts.append(float(z[Z["t"]]))
        vs.append(z[G.V_O])
        Dv.append(S[G.V_O].copy())
    raise CasvoiceError(f"ΔW1 did not fall below and rise through {level:g} m within "
                        f"{max_period:g} s: no oscillation around that level")


@dataclass
class OrbitSensitivity:
    """A periodic orbit through its section with its parameter sensitivities.

    params : the parameters; dt : the step (s); x0 : the state on the section (9)
    level : None for the opening section, else L (m) of the level section ΔW1 = L
    t : sample times from the section (s): the step ends, then its next crossing at ``period``
    flow : the glottal flow A_o v_o there (m³/s)
    period : T (s); t_close : the closing instant from the section (s; None if the glottis
        does not close); t_open : the reopening inside the pass (level section; None
        otherwise)
    monodromy : ∂P/∂x at x0 (9 × 9); residual : |P(x0) − x0|/|x0|
    wrt : the parameter names the derivatives are taken by
    d_flow, d_period, d_close, d_open : total derivatives w.r.t. ``wrt`` (SI units of each;
        None where the instant is): the orbit moves with the parameters, the sample times
        stay (t_k = k Δt from the section)
    """

    params: GlottisParameters
    dt: float
    x0: np.ndarray
    t: np.ndarray
    flow: np.ndarray
    period: float
    t_close: float
    monodromy: np.ndarray
    residual: float
    iterations: int
    wrt: tuple
    d_flow: np.ndarray
    d_period: np.ndarray
    d_close: np.ndarray | None
    level: float | None = None
    t_open: float | None = None
    d_open: np.ndarray | None = None

    @property
    def f0_hz(self) -> float:
        return 1.0 / self.period

    @property
    def closes(self) -> bool:
        return self.t_close is not None

    @property
    def open_quotient(self) -> float:
        """The share of the period with ΔW1 > ε (the model's own definition): t_close/T on
        the opening section, 1 − (t_open − t_close)/T on a level section, 1 without
        closure."""
        if self.t_close is None:
            return 1.0
        if self.level is None:
            return self.t_close / self.period
        return 1.0 - ((self.t_open - self.t_close) % self.period) / self.period


def orbit_sensitivity(params: GlottisParameters, x_guess, wrt: tuple[str, ...],
                      dt: float = 2e-5, tol: float = 1e-10, max_iter: int = 20,
                      max_period: float = 0.05, level: float | None = None
                      ) -> OrbitSensitivity:
    """The periodic orbit of ``params`` by Newton on P(x) = x from ``x_guess`` (a state on
    the section, e.g. a :class:`~.orbits.PeriodicOrbit`'s ``x0`` or a previous result's), and
    its sensitivities w.r.t. the parameters named in ``wrt`` (see the module text).

    level : None for the opening section; L (m, above ε) for the level section ΔW1 = L
        (:func:`.level_section.state_on_level` gives a guess on it), through grazings.
    Newton takes the value-and-Jacobian map of :func:`.orbits.poincare_map` (or
    :func:`.level_section.level_map`); one more pass at the converged point carries the
    parameter tangent. Raises :class:`CasvoiceError` when Newton fails (a multiplier near 1,
    no oscillation from the guess) or the state turns NaN.
    """
    params = params.validated()
    names = GlottisParameters.names()
    bad = [w for w in wrt if w not in names]
    if bad:
        raise ParameterError(f"unknown parameter(s) {bad}; known: {', '.join(names)}")
    columns = tuple(names.index(w) for w in wrt)
    theta = params.vector()
    x = np.asarray(x_guess, float)
    if x.shape != (NX,):
        raise ParameterError(f"x_guess must have {NX} entries, got {x.shape}")
    history = []
    for it in range(1, max_iter + 1):
        if level is None:
            x1, _, M = poincare_map(x, params, dt, max_period)
        else:
            m = level_map(x, params, level, dt, max_period)
            x1, M = m.x1, m.jac_x
        r = x1 - x
        res = float(np.linalg.norm(r) / np.linalg.norm(x))
        if not np.isfinite(res):
            raise CasvoiceError("the orbit's Newton iteration produced NaN: the parameters "
                                "drive the glottis out of the model's range")
        if res < tol:
            break
        history.append(res)
        if len(history) >= 3 and history[-1] > history[-2] > history[-3]:
            raise CasvoiceError(f"the periodic orbit's Newton iteration diverges (residual "
                                f"{res:.2e} after {it} steps): no orbit near the guess")
        x = x - np.linalg.solve(M - np.eye(NX), r)
    else:
        raise CasvoiceError(f"the periodic orbit did not converge in {max_iter} Newton steps "
                            f"(residual {res:.2e}): a multiplier near 1 or a poor guess")
    ps = _one_pass(x, theta, columns, dt, max_period, level)
    M = ps.D_x1[:, :NX]
    # dx*/dθ = (I − M)⁻¹ ∂P/∂θ; then dq/dθ = ∂q/∂x0 dx*/dθ + ∂q/∂θ
    dx = np.linalg.solve(np.eye(NX) - M, ps.D_x1[:, NX:])

    def total(D):
        return None if D is None else D[..., :NX] @ dx + D[..., NX:]

    A_o = theta[_A_O]
    d_flow = A_o * total(ps.D_v)
    if _A_O in columns:
        d_flow[:, columns.index(_A_O)] += ps.v
    return OrbitSensitivity(
        params=params, dt=dt, x0=x, t=ps.t, flow=A_o * ps.v, period=ps.period,
        t_close=ps.t_close, monodromy=M, residual=res, iterations=it, wrt=tuple(wrt),
        d_flow=d_flow, d_period=total(ps.D_period), d_close=total(ps.D_close), level=level,
        t_open=ps.t_open, d_open=total(ps.D_open),
    )
