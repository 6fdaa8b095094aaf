"""Optimal pulse fitting (spec §7, thesis Fig. 5.1): the flow constants that make (2.12),
driven by a prescribed opening, produce a target glottal pulse.

The opening is ΔW1(t) = A sin(ωt) on [0, T], ω = π/T; the flow runs while ΔW1 > ε, from
rest. (2.12) is integrated by BDF2 (one implicit Euler start), L-stable for the stiff loss
C_g/ΔW1³ near the ends; the implicit equation of each step is a quadratic in v_o with a
closed-form root, so the whole pulse is one explicit CasADi expression of the parameters.
The fit minimises the squared error to the target over the chosen parameters (log-scaled;
C_VT ≥ 0 linear) with IPOPT.

Only two terms of (2.12) shape the pulse once the mouth term and C_VT are negligible:
p_sub/C_iner and C_g/C_iner. Fitting C_iner, C_g and p_sub together is then not unique: any
common scaling of the three leaves the pulse (almost) unchanged. :class:`PulseFit` shows it:
the singular values of the residual's Jacobian (w.r.t. the log-parameters) and the direction
of the smallest one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import glottis as G
from ..errors import ParameterError
from ..parameters import GlottisParameters

FITTABLE = ("C_iner", "C_g", "C_VT", "p_sub")
# C_g = 12 μ A_o L2/h (2.10) is derived: it is fitted through the loss length L2 (A_o also
# sets the mouth term and U = A_o v_o, so it stays fixed).
_STORED_AS = {"C_g": "L2"}


def _flow_terms(P, dW1):
    """(a, b, c) of (2.12) written as v̇ = a − b v − c v²: the model's own source and loss."""
    a = G.flow_source(0.0, P)
    c = a - G.flow_source(1.0, P)
    b = G.flow_loss_rate(dW1, P)
    return a, b, c


def _implicit(rhs, k, b, c):
    """Root v ≥ 0 of k c v² + (1 + k b) v = rhs (a step of the implicit scheme, step factor
    k): 2 rhs / (B + sqrt(B² + 4 k c rhs)), free of cancellation, valid for c = 0."""
    B = 1 + k * b
    return 2 * rhs / (B + ca.sqrt(B * B + 4 * k * c * ca.fmax(rhs, 0)))


def _opening(P, amplitude: float, duration: float, n: int):
    """Sample times (s) and openings ΔW1 = A sin(πt/T) (m) over the span where ΔW1 > ε."""
    try:
        eps = float(ca.evalf(P.eps)) if isinstance(P.eps, (ca.SX, ca.MX)) else float(P.eps)
    except RuntimeError:
        raise ParameterError("ε must be a number here, not a fitted parameter") from None
    if not amplitude > eps:
        raise ParameterError(f"amplitude = {amplitude:g} m must exceed ε = {eps:g} m, or the "
                             "glottis never opens")
    if not duration > 0 or n < 2:
        raise ParameterError(f"need duration > 0 and n >= 2, got {duration:g} s, n = {n}")
    w = math.pi / duration
    t0 = math.asin(eps / amplitude) / w
    t = np.linspace(t0, duration - t0, n + 1)
    return t, amplitude * np.sin(w * t)


def sine_driven_pulse(P, amplitude: float, duration: float, n: int = 2000, symbols=None):
    """``(t, F)``: sample times (s) and ``F(θ)``, the glottal flow A_o v_o (m³/s) there, of
    (2.12) driven by ΔW1 = ``amplitude`` sin(πt/``duration``), flowing from rest while ΔW1 > ε.

    ``P`` (:func:`casvoice.glottis.unpack`) may hold SX expressions of ``symbols`` (the SX
    vector θ that ``F`` then takes; none: ``F`` takes an empty vector). The flow is one BDF2
    step iterated by ``mapaccum``: quick to build and to differentiate.
    """
    t, dW1 = _opening(P, amplitude, duration, n)
    h = t[1] - t[0]
    th = ca.SX.sym("theta", 0) if symbols is None else symbols
    d = ca.SX.sym("dW1")
    vv = ca.SX.sym("v", 2)  # (v_{k−1}, v_{k−2})
    a, b, c = _flow_terms(P, d)
    # BDF2: v + (2h/3)(b v + c v²) = (4 v_{k−1} − v_{k−2})/3 + (2h/3) a
    v_new = _implicit((4 * vv[0] - vv[1]) / 3 + 2 * h / 3 * a, 2 * h / 3, b, c)
    bdf2 = ca.Function("bdf2", [vv, d, th], [ca.vertcat(v_new, vv[0])])
    # implicit Euler start: v1 + h(b v1 + c v1²) = h a
    euler = ca.Function("euler", [d, th], [_implicit(h * a, h, b, c)])
    A_o = ca.Function("A_o", [th], [P.A_o])
    thm = ca.MX.sym("theta", th.shape[0])
    v1 = euler(dW1[1], thm)
    V = bdf2.mapaccum("bdf2_acc", n - 1)(ca.vertcat(v1, 0), ca.DM(dW1[2:]).T,
                                          ca.repmat(thm, 1, n - 1))
    flow = A_o(thm) * ca.vertcat(0, v1, V[0, :].T)
    return t, ca.Function("sine_driven_pulse", [thm], [flow])


def pulse_flow(params: GlottisParameters, amplitude: float, duration: float, n: int = 2000):
    """(t, flow) of :func:`sine_driven_pulse` for fixed parameters, as NumPy arrays."""
    t, F = sine_driven_pulse(G.unpack(params.validated().vector()), amplitude, duration, n)
    return t, np.array(F(ca.DM.zeros(0, 1))).ravel()


@dataclass
class PulseFit:
    """Result of :func:`fit_pulse`.

    parameters : fitted values (SI units) by name; start : the starting values
    rms_rel : rms misfit relative to the target's peak; rms_rel_start : the same at start
    t, flow, target, flow_start : samples (s, m³/s)
    singular_values : of ∂(residual)/∂(log parameter) at the optimum, descending, relative
        to the largest; null_direction : the right singular vector of the smallest, by name
    success : IPOPT's verdict; iterations
    """

    parameters: dict
    start: dict
    rms_rel: float
    rms_rel_start: float
    t: np.ndarray
    flow: np.ndarray
    target: np.ndarray
    flow_start: np.ndarray
    singular_values: np.ndarray
    null_direction: dict
    success: bool
    iterations: int
    free: tuple = field(default_factory=tuple)

    @property
    def unique(self) -> bool:
        """False when one direction of the parameters changes the pulse by less than 1e-4 of
        the best-determined one: the optimum is (practically) a curve, not a point."""
        return bool(self.singular_values[-1] > 1e-4)


def fit_pulse(target, amplitude: float, duration: float, *,
              free: tuple[str, ...] = ("C_iner", "C_g", "C_VT"),
              params: GlottisParameters | None = None, n: int = 2000,
              c_vt_scale: float = 1.0, regularization: float = 1e-8,
              print_level: int = 0) -> PulseFit:
    """Fit the ``free`` flow constants so that the sine-driven pulse matches ``target``.

    target : the target flow (m³/s) as a callable of time on [0, ``duration``] (e.g. an
        :class:`~casvoice.analysis.pulses.LFPulse`'s ``flow``), or an array at the
        :func:`sine_driven_pulse` sample times
    amplitude : peak opening A (m); duration : open time T (s)
    free : any of ``C_iner``, ``C_g``, ``C_VT``, ``p_sub``; the rest stay at ``params``
    c_vt_scale : scale of C_VT (kg/(m² s)), which may be 0 and is fitted linearly, ≥ 0
    regularization : weight of Σ (log θ/θ_base)² added to the objective. Where the optimum
        is a curve (see the module docstring), this picks its point nearest ``params`` instead
        of letting the solver drift along it; small enough not to move a unique optimum.
    """
    base = (params or GlottisParameters()).validated()
    free = tuple(free)
    bad = [f for f in free if f not in FITTABLE]
    if bad or not free or len(set(free)) != len(free):
        raise ParameterError(f"free must be distinct names from {FITTABLE}, got {free}")
    names = GlottisParameters.names()
    theta = ca.SX.sym("theta", len(free))
    vec = ca.SX(ca.DM(base.vector()))
    base_P = G.unpack(base.vector())
    ref = {f: float(getattr(base_P, f)) for f in free}
    for i, f in enumerate(free):
        k = names.index(_STORED_AS.get(f, f))
        if f == "C_VT":
            vec[k] = c_vt_scale * theta[i]
        else:
            vec[k] = float(base.vector()[k]) * ca.exp(theta[i])
    P = G.unpack(vec)
    t, F = sine_driven_pulse(P, amplitude, duration, n, symbols=theta)
    theta_mx = ca.MX.sym("theta", len(free))
    flow = F(theta_mx)
    tgt = np.asarray(target(t) if callable(target) else target, dtype=float).ravel()
    if tgt.shape != (len(t),):
        raise ParameterError(f"target has {tgt.size} samples, the pulse {len(t)}")
    peak = float(np.max(np.abs(tgt)))
    if not peak > 0:
        raise ParameterError("the target pulse is zero")
    resid = (flow - tgt) / (peak * math.sqrt(len(t)))
    f_flow = ca.Function("pulse", [theta_mx], [flow])
    f_jac = ca.Function("pulse_jac", [theta_mx], [ca.jacobian(resid, theta_mx)])
    x0 = [ref["C_VT"] / c_vt_scale if f == "C_VT" else 0.0 for f in free]
    lbx = [0.0 if f == "C_VT" else -20.0 for f in free]
    ubx = [1e6 if f == "C_VT" else 20.0 for f in free]
    logs = ca.vertcat(*[theta_mx[i] for i, f in enumerate(free) if f != "C_VT"])
    objective = ca.sumsqr(resid) + regularization * ca.sumsqr(logs)
    solver = ca.nlpsol("pulse_fit", "ipopt", {"x": theta_mx, "f": objective},
                       {"ipopt.print_level": print_level, "print_time": False,
                        "ipopt.sb": "yes", "ipopt.tol": 1e-12, "ipopt.max_iter": 500})
    sol = solver(x0=x0, lbx=lbx, ubx=ubx)
    stats = solver.stats()
    x = np.array(sol["x"]).ravel()

    def values(xv):
        # IPOPT may sit a hair outside the bound C_VT ≥ 0
        return {f: (max(c_vt_scale * xv[i], 0.0) if f == "C_VT" else ref[f] * math.exp(xv[i]))
                for i, f in enumerate(free)}

    J = np.array(f_jac(x))  # w.r.t. the log-parameters (C_VT: per c_vt_scale)
    s = np.linalg.svd(J, compute_uv=True)
    sv = s[1] / s[1][0] if s[1][0] > 0 else s[1]
    null = {f: float(s[2][-1][i]) for i, f in enumerate(free)}
    flow_fit = np.array(f_flow(x)).ravel()
    flow0 = np.array(f_flow(x0)).ravel()
    return PulseFit(
        parameters=values(x), start=values(np.array(x0)),
        rms_rel=float(np.sqrt(np.mean((flow_fit - tgt) ** 2)) / peak),
        rms_rel_start=float(np.sqrt(np.mean((flow0 - tgt) ** 2)) / peak),
        t=t, flow=flow_fit, target=tgt, flow_start=flow0, singular_values=sv,
        null_direction=null, success=bool(stats["success"]), iterations=int(stats["iter_count"]),
        free=free,
    )


def reference_lf_target(tp: float = 0.7, te: float = 0.9, ta: float = 0.02):
    """The thesis-style fitting problem on the reference glottis: ``(target, A, T, lf)``.

    A (m) and T (s) are the largest opening and the open time of a 0.5 s reference-glottis
    run; ``lf`` is the LF pulse with tp, te, ta given as fractions of T and tc = T; ``target``
    is its flow scaled to the run's peak flow (m³/s), a callable of time.
    """
    from ..analysis.metrics import pulse_metrics
    from ..analysis.pulses import LFPulse
    from ..engines import simulate

    ref = simulate("glottis", duration=0.5)
    m = pulse_metrics(ref)
    A, T = m.max_area_mm2 * 1e-6 / ref.params.h, m.open_quotient / m.f0_hz
    lf = LFPulse(tp * T, te * T, ta * T, T)
    scale = m.peak_flow_lps * 1e-3 / np.max(lf.flow(np.linspace(0, T, 2001)))
    return (lambda t: scale * lf.flow(t)), A, T, lf
