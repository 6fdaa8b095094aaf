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

import warnings
from dataclasses import dataclass

import numpy as np

from .. import glottis as G
from ..errors import ParameterError
from ..parameters import GlottisParameters
from .sections import (
    PARAMETER_COLUMNS,
    TANGENT,
    LevelSection,
    OpeningSection,
    find_orbit,
    section_map,
)

NX = G.N_STATE
_A_O = GlottisParameters.names().index("A_o")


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
    def event_open_quotient(self) -> float:
        """The share of the period in the open mode, between the switching events ΔW1 = ε
        (the model's own switching; not :attr:`~casvoice.analysis.metrics.PulseMetrics.open_quotient`,
        which counts ΔW1 > 0, what an EGG sees): t_close/T on the opening section,
        1 − (t_open − t_close)/T on a level section, 1 without closure."""
        if self.t_close is None:
            return 1.0
        if self.level is None:
            return self.t_close / self.period
        return 1.0 - ((self.t_open - self.t_close) % self.period) / self.period

    @property
    def open_quotient(self) -> float:
        """Deprecated name of :attr:`event_open_quotient`."""
        warnings.warn("OrbitSensitivity.open_quotient is deprecated: use event_open_quotient "
                      "(ΔW1 > ε; PulseMetrics.open_quotient counts ΔW1 > 0)",
                      DeprecationWarning, stacklevel=2)
        return self.event_open_quotient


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
    section = OpeningSection() if level is None else LevelSection(float(level))

    def map_fn(x):
        m = section_map(section, x, params, dt, max_period)
        return m.x1, m.jac_x, None

    fix = find_orbit(map_fn, x, tol=tol, max_iter=max_iter)
    x, res, it = fix.x, fix.residual, fix.iterations
    # one more pass at the converged point carries the parameter tangent and the samples
    m = section_map(section, x, params, dt, max_period, samples=True)
    t, v, D_v = m.samples
    wrt_p = [PARAMETER_COLUMNS.start + c for c in columns]  # the freed columns of p
    x0_cols, p_cols = TANGENT["x0"], np.arange(TANGENT.size)[TANGENT["p"]][wrt_p]
    M = m.jac_x
    # dx*/dθ = (I − M)⁻¹ ∂P/∂θ; then dq/dθ = ∂q/∂x0 dx*/dθ + ∂q/∂θ
    dx = np.linalg.solve(np.eye(NX) - M, m.jac_p[:, wrt_p])

    def total(D):
        """The total derivative w.r.t. θ_wrt of a partial one over the tangent's columns."""
        return None if D is None else D[..., x0_cols] @ dx + D[..., p_cols]

    t_close, D_close = m.events.get("close", (None, None))
    t_open, D_open = m.events.get("open", (None, None))
    A_o = theta[_A_O]
    d_flow = A_o * total(D_v)
    if _A_O in columns:
        d_flow[:, columns.index(_A_O)] += v
    return OrbitSensitivity(
        params=params, dt=dt, x0=x, t=t, flow=A_o * v, period=m.period,
        t_close=t_close, monodromy=M, residual=res, iterations=it, wrt=tuple(wrt),
        d_flow=d_flow, d_period=total(m.d_period), d_close=total(D_close), level=level,
        t_open=t_open, d_open=total(D_open),
    )
