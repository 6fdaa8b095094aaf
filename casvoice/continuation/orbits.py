"""Periodic orbits of the glottis alone and their Floquet multipliers (saltation included).

Poincaré section: the opening event, ΔW1 = ε crossed from closed to open. The Poincaré map
P takes a state there, at t = 0 in the open mode, through the accurate scheme's fixed steps
to the next opening, and returns the state at that instant. Every switch on the way, the
closing and the final opening, is located inside its step by Illinois iterations on
sub-steps (:func:`casvoice.engines.accurate.switch_point`). The switch time is therefore a
smooth function of the step's start, and the Jacobian of P by AD, the product of the step
Jacobians, carries the saltation of each switch. No saltation matrix is assembled by hand.

A fixed point x* = P(x*) is a periodic orbit; the eigenvalues of ∂P/∂x there are its Floquet
multipliers. One is ≈ 0: the direction along the flow, which P maps back to x*. The orbit is
stable when all the others lie inside the unit circle.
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

Z, Y = accurate.Z, STEP_OUTPUTS

_CACHE: dict = {}


def _functions():
    """``(step_jac, cross)``: the accurate step with its Jacobian w.r.t. the carried state,
    and the opening point of a step from the closed mode (τ, x_sw, ∂x_sw/∂z); built once."""
    if "f" not in _CACHE:
        step = step_function(accurate.ACCURATE)
        z = ca.SX.sym("z", Z.size)
        p = ca.SX.sym("p", STEP_INPUTS.size)
        P, dt = G.unpack(p[STEP_INPUTS["params"]]), p[STEP_INPUTS["dt"]]
        x = z[Z["x"]]
        # the step that opens the glottis: from the closed mode
        x_full = accurate.imex_step(x, G.CLOSED, dt, 0.0, P)
        tau, x_sw = accurate.switch_point(x, x_full, G.CLOSED, P, dt)
        cross = ca.Function("opening_point", [z, p], [tau, x_sw, ca.jacobian(x_sw, z)])
        z_next, y = step(z, p)
        # one evaluation gives the step and its Jacobian
        step_jac = ca.Function("step_jac", [z, p], [z_next, y, ca.jacobian(z_next, z)],
                               {"cse": True})
        _CACHE["f"] = (step_jac, cross)
    return _CACHE["f"]


def poincare_map(x0, params: GlottisParameters, dt: float = 2e-5, max_period: float = 0.05):
    """``(x1, T, M)``: the state at the next opening from ``x0`` (at an opening, t = 0, open
    mode), the time taken (s) and the Jacobian ∂x1/∂x0 (9 × 9), by AD through every step.
    Raises :class:`CasvoiceError` when no closing and reopening follow within ``max_period``
    seconds (F0 below 20 Hz by default)."""
    step_jac, cross = _functions()
    max_steps = int(max_period / dt) + 1
    p = STEP_INPUTS.pack(params=params.validated().vector(), dt=dt)
    # On the section ΔW1 = ε exactly: the mode is open by definition (the map starts there).
    z = accurate.initial_z(np.asarray(x0, float), 0.0, G.OPEN)
    J = np.eye(Z.size)
    closed_seen = False
    for _ in range(max_steps):
        z_next, y, Jk = step_jac(z, p)
        z_next, y = np.array(z_next).ravel(), np.array(y).ravel()
        switched, open_after = y[Y["t_switch"]] >= 0, z_next[Z["mode"]] > 0.5
        if closed_seen and switched and open_after:  # this step opens the glottis
            tau, x_sw, dx = cross(z, p)  # dx = ∂x_sw/∂z (9 × 11)
            M = (np.array(dx) @ J)[:, Z["x"]]
            return np.array(x_sw).ravel(), float(z[Z["t"]] + float(tau)), M
        if switched and not open_after:
            closed_seen = True
        J = np.array(Jk) @ J
        z = z_next
    raise CasvoiceError(f"no closing and reopening within {max_period:g} s: the glottis does "
                        "not oscillate from this state (it stays open or closed)")


class OrbitMeasures:
    """F0 and stability of an orbit with ``period`` (s) and ``multipliers`` (by modulus,
    descending): shared by the orbits of every section."""

    @property
    def f0_hz(self) -> float:
        """1/period (Hz)."""
        return 1.0 / self.period

    @property
    def stable(self) -> bool:
        """All Floquet multipliers inside the unit circle."""
        return bool(np.abs(self.multipliers[0]) < 1)


@dataclass
class PeriodicOrbit(OrbitMeasures):
    """A periodic orbit through the opening section.

    x0 : the state at the opening (m, m/s; STATE_NAMES order); period : T (s)
    multipliers : Floquet multipliers (eigenvalues of the monodromy matrix), by modulus,
        descending; monodromy : ∂P/∂x at x0 (9 × 9)
    residual : |P(x0) − x0| relative to |x0|; iterations : Newton steps taken
    """

    x0: np.ndarray
    period: float
    multipliers: np.ndarray
    monodromy: np.ndarray
    residual: float
    iterations: int
    params: GlottisParameters
    dt: float



def periodic_orbit(params: GlottisParameters | None = None, x_guess=None, dt: float = 2e-5,
                   tol: float = 1e-12, max_iter: int = 20, settle: float = 0.3) -> PeriodicOrbit:
    """Newton's method on P(x) = x (accurate scheme, step ``dt``).

    x_guess : a state at an opening; default: the opening state after ``settle`` seconds of
        simulation from the spec §8 initial state (the attracting orbit)
    """
    from ..engines.run import simulate_glottis

    params = (params or GlottisParameters()).validated()
    if x_guess is None:
        sim = simulate_glottis(params, duration=settle, scheme="accurate", dt=dt,
                               progress=False)
        opens = sim.switch_times[sim.switch_to_open]
        if len(opens) < 2:
            raise CasvoiceError(f"the glottis does not oscillate within {settle} s; no "
                                "periodic orbit to start from (pass x_guess)")
        x_guess, _, _ = poincare_map(_state_at(sim, opens[-2]), params, dt)
    x = np.asarray(x_guess, float)
    if x.shape != (G.N_STATE,):
        raise ParameterError(f"x_guess must have {G.N_STATE} entries, got {x.shape}")
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        x1, T, M = poincare_map(x, params, dt)
        r = x1 - x
        res = float(np.linalg.norm(r) / np.linalg.norm(x))
        if res < tol:
            break
        x = x - np.linalg.solve(M - np.eye(G.N_STATE), r)
    else:
        raise CasvoiceError(f"Newton did not converge in {max_iter} steps (residual {res:.2e}); "
                            "a multiplier near 1 (a bifurcation) or a poor guess")
    mult = np.linalg.eigvals(M)
    mult = mult[np.argsort(-np.abs(mult))]
    return PeriodicOrbit(x, T, mult, M, res, iterations, params, dt)


def _state_at(sim, t):
    """The simulated state at time ``t`` by linear interpolation between steps, with the
    flow from rest (at an opening)."""
    x = np.array([np.interp(t, sim.t, sim.x[:, i]) for i in range(G.N_STATE)])
    x[G.V_O] = 0.0
    return x


@dataclass
class Branch:
    """Orbits followed in one parameter: ``values`` where an orbit was found, in order,
    ``orbits`` the matching :class:`PeriodicOrbit`s, and ``stopped`` why the continuation
    ended early (None if it reached the last value)."""

    parameter: str
    values: list
    orbits: list
    stopped: str | None = None

    @property
    def f0_hz(self) -> np.ndarray:
        return np.array([o.f0_hz for o in self.orbits])

    @property
    def max_multiplier(self) -> np.ndarray:
        """|λ_1| along the branch: the orbit loses stability where it reaches 1."""
        return np.array([abs(o.multipliers[0]) for o in self.orbits])


def continue_orbit(parameter: str, values, params: GlottisParameters | None = None,
                   dt: float = 2e-5, tol: float = 1e-12) -> Branch:
    """Follow the periodic orbit through ``values`` of one parameter (natural-parameter
    continuation with a secant predictor: each orbit starts Newton from the extrapolation of
    the previous two).

    Stops, keeping what it found, where Newton fails or the orbit disappears: typically
    where the oscillation no longer closes the glottis, a grazing of the switching surface
    at which the Poincaré section of the opening ceases to exist, or where a multiplier
    reaches 1. The reference glottis grazes between p_sub = 300 and 280 Pa: below, the folds
    oscillate without closing (the smallest ΔW1 is 28 µm > ε at 280 Pa).
    """
    params = (params or GlottisParameters()).validated()
    if parameter not in GlottisParameters.names():
        raise ParameterError(f"unknown parameter {parameter!r}; choose one of "
                             f"{GlottisParameters.names()}")
    values = [float(v) for v in values]
    if len(values) < 1:
        raise ParameterError("values must hold at least one parameter value")
    branch = Branch(parameter, [], [])
    for v in values:
        p = params.with_(**{parameter: v})
        try:
            p.validated()
            if len(branch.orbits) >= 2:  # secant predictor in (value, x0)
                (v0, o0), (v1, o1) = zip(branch.values[-2:], branch.orbits[-2:])
                guess = o1.x0 + (o1.x0 - o0.x0) * (v - v1) / (v1 - v0)
            elif branch.orbits:
                guess = branch.orbits[-1].x0
            else:
                guess = None
            orb = periodic_orbit(p, guess, dt=dt, tol=tol)
        except CasvoiceError as exc:
            branch.stopped = f"at {parameter} = {v:g}: {exc}"
            break
        branch.values.append(v)
        branch.orbits.append(orb)
    return branch
