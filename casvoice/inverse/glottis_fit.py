"""Fitting the glottis to a recorded pulse: the periodic orbit's flow shape, F0 and OQ
against a :class:`~casvoice.analysis.pulse_target.PulseTarget` (issue 10 §3).

The model is the glottis alone with its lumped flow constants (the ``glottis`` presets, or
any :class:`~casvoice.parameters.GlottisParameters`), on the accurate scheme. Its periodic
orbit and the orbit's exact parameter sensitivities come from
:func:`casvoice.continuation.orbit_sensitivity.orbit_sensitivity` (AD through every step and
the located switches, the orbit's move by the implicit function theorem), on the level
section ΔW1 = L of :mod:`casvoice.continuation.level_section` (L the mid-range of ΔW1 at the
start, held): it exists whether or not the glottis closes, so the fit goes on through the
grazing where the closed phase vanishes, toward the open quotients near 1 that the detector
reads on some recordings.

Residual, each term in units of a stated tolerance (:class:`FitWeights`):

* shape: at each target phase ψ_j, the model's flow at t_j = ((ψ_j + s) mod 1) T, mapped by
  the affine a u + c that fits the target best (variable projection: a, c are solved in
  closed form at every evaluation and differentiated through), minus the target shape
  (0 … 1), over ``shape`` · √(points): the shape's rms misfit over ``shape``, so that the
  shape counts as one observation, as F0 and OQ do. The default 0.1 is the scale of what
  IAIF delivers on the model's own radiated pressure (feedforward/oe: the start's pulse
  misses IAIF's by rms 0.10 of the span, the best fit still by 0.06, for an undershoot at
  each closure and a sloping closed phase that no glottis makes; QCP with exact
  integration, the recording fit's default, 0.06 and 0.02–0.05), so a recovered shape is
  trusted no further than the inverse filter can deliver it; for a flow known exactly (a
  model's), 0.02 is fitting. (Counting each phase point as one would let an inverse
  filter's smooth, systematic distortions outweigh everything else: its misfit is
  correlated from point to point.) An uncalibrated recording has no
  scale or offset, hence a, c; s is the free alignment (a fraction of the period).
* F0: T/T_target − 1 over ``f0`` (0.002, relative).
* OQ: the model's q + δ − OQ_target over ``oq`` (0.01). q (:func:`pulse_oq`) is the
  detector's construction on the orbit's own samples, differentiated exactly; δ the
  difference between the detector's OQ (:mod:`casvoice.analysis.gci`, the definition the
  target's OQ has) on the orbit's flow sampled at the recording's rate and q (measured
  within 0.003 at 800–280 Pa, 0.018 at 250 Pa). δ is held during a solve and updated between
  solves until it settles (at most 3), so that the matched OQ is the detector's. (The
  model's own t_close/T would stop at 1 at the grazing, with no gradient beyond.)
* spectrum envelope (only with ``spectrum``, a tolerance in dB): the levels of harmonics
  2 … K re the first (:func:`harmonic_levels`, a DFT of the model's pulse on the target's
  phases, differentiated exactly) minus the target's (``harmonics_db``), over
  ``spectrum`` · √(K − 1): one observation, like the shape. K counts the harmonics up to
  ``spectrum_max_hz`` (1 kHz). The envelope carries what the shape hardly does: on the
  model's own pulse (all 29 harmonics) it brings the springs' scale back to 0.02 % and g and
  C_iner to 2 %, against 2 %, 11 % and 15 % from the shape. But inverse filtering tilts the
  envelope: on the model's own radiated pressure QCP's flow lies 2 dB below the true one at
  1.2 kHz and 7 dB at 2.4 kHz, and all 29 harmonics drive the fit to confident, wrong values
  (intervals excluding the truth). Up to 1 kHz the intervals hold the truth. Raise the
  limit only for a flow whose spectrum is trusted.
* mean flow (only with a calibration, ``mean_flow``): the orbit's mean flow over the given
  one, minus 1, over ``mean_flow`` (0.05, relative). Without it the flow's scale is free.
* prior: x_i/ln(``prior_factor``) for each free quantity, x_i = ln(value/start): a
  log-normal prior of a factor ``prior_factor`` (3) at one standard deviation around the
  start. Along a direction the data leave free the start's value holds, not a drift; where
  the data decide, this pull is small against the data terms.

IPOPT minimises the sum of squares with the Gauss–Newton Hessian
(:func:`~.least_squares.ipopt_least_squares`), over x = log-values (bounds of
:mod:`.fit_parameters`) and s. Its first iterate is the start, unless the start's F0 is off
the target's by more than 5 %: then the free stiffness is scaled by F0's ratio (squared for
k_scale) first, while the prior stays centred on the start.

Identifiability (:class:`Identifiability`): the singular values of the data rows'
Jacobian in x, with s profiled out, and their right singular vectors; the Laplace
approximation of the posterior, C = (J_dᵀJ_d + J_pᵀJ_p)⁻¹, with each data term's noise the
larger of its tolerance and its misfit at the optimum (a misfit larger than the tolerance
widens the intervals instead of being taken for information), and 95 % intervals
value · exp(±1.96 √C_ii). A quantity is ``determined`` when its posterior standard deviation
is below a third of the prior's; otherwise the prior (the start) sets it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import trapezoid

from ..analysis.pulse_target import PulseTarget
from ..continuation.orbit_sensitivity import OrbitSensitivity, orbit_sensitivity
from ..errors import CasvoiceError, ParameterError
from ..parameters import GlottisParameters
from . import fit_parameters as FP
from .least_squares import ipopt_least_squares

#: What a fit frees by default: F0 (the springs), the opening (the gap) and the skew (the
#: inertance); p_sub stays the preset's (an uncalibrated recording cannot set it).
DEFAULT_FREE = ("k_scale", "g", "C_iner")
#: Outer rounds of the detector-offset update, and when δ counts as settled.
DETECTOR_ROUNDS = 3
DETECTOR_TOL = 0.005


@dataclass(frozen=True)
class FitWeights:
    """Tolerances the residual terms are divided by (module text): shape (rms, a fraction of
    the pulse's span), f0 (relative), oq (absolute), mean_flow (relative); spectrum (dB, rms
    over the harmonics 2 … up to ``spectrum_max_hz``; ``None``: the spectrum envelope is not
    fitted); prior_factor: the free quantities' prior width, a factor at one standard
    deviation."""

    shape: float = 0.1
    f0: float = 0.002
    oq: float = 0.01
    mean_flow: float = 0.05
    prior_factor: float = 3.0
    spectrum: float | None = None
    spectrum_max_hz: float = 1000.0

    def __post_init__(self):
        for k in ("shape", "f0", "oq", "mean_flow"):
            if not getattr(self, k) > 0:
                raise ParameterError(f"the fit's {k} tolerance must be positive")
        if not self.spectrum_max_hz > 0:
            raise ParameterError(f"spectrum_max_hz must be positive, got "
                                 f"{self.spectrum_max_hz:g}")
        if self.spectrum is not None and not self.spectrum > 0:
            raise ParameterError(f"the spectrum tolerance must be positive (dB), got "
                                 f"{self.spectrum:g}")
        if not self.prior_factor > 1:
            raise ParameterError(f"prior_factor must exceed 1, got {self.prior_factor:g}")


def _antiderivative(orbit: OrbitSensitivity):
    """``(F, DF)``: ∫₀^{t_k} of the orbit's linearly interpolated flow at its samples, and
    its derivative w.r.t. the orbit's ``wrt`` (trapezoids)."""
    t, f, D = orbit.t, orbit.flow, orbit.d_flow
    h = np.diff(t)
    F = np.r_[0.0, np.cumsum(0.5 * h * (f[:-1] + f[1:]))]
    DF = np.vstack([np.zeros((1, D.shape[1])),
                    np.cumsum(0.5 * h[:, None] * (D[:-1] + D[1:]), axis=0)])
    return F, DF


def _cyclic_integral(orbit: OrbitSensitivity, F, DF, tq, frac):
    """``(G, dG, u)``: G(t) = ∫₀ᵗ of the orbit's flow, linearly interpolated between its
    steps and continued periodically (t any real), at ``tq`` = frac T ± const, from the
    :func:`_antiderivative` ``F, DF``; its total derivative w.r.t. the orbit's ``wrt`` (the
    instants move with T as frac T does); and the interpolated flow at ``tq``."""
    t, f, D, T = orbit.t, orbit.flow, orbit.d_flow, orbit.period
    h = np.diff(t)
    n = np.floor(tq / T)
    r = tq - n * T
    k = np.clip(np.searchsorted(t, r, side="right") - 1, 0, len(t) - 2)
    tau, hk = r - t[k], h[k]
    slope = (f[k + 1] - f[k]) / hk
    G = n * F[-1] + F[k] + f[k] * tau + 0.5 * slope * tau**2
    u = f[k] + slope * tau
    dG = (n[:, None] * DF[-1] + DF[k] + D[k] * tau[:, None]
          + 0.5 * ((D[k + 1] - D[k]) / hk[:, None]) * (tau**2)[:, None])
    # T moves the instant r = tq − n T by (frac − n) dT and the whole periods by F(T)'s
    # growth f(T) dT
    dG += ((n * f[-1] + u * (frac - n))[:, None]) * orbit.d_period[None, :]
    return G, dG, u


def model_pulse(orbit: OrbitSensitivity, phase, shift: float):
    """``(u, du_dp, du_ds)``: the orbit's flow (m³/s) at t_j = ((ψ_j + shift) mod 1) T, with
    its derivatives w.r.t. the orbit's ``wrt`` parameters (the sample instants move with T)
    and w.r.t. ``shift``.

    The flow there is the mean over one step Δt around t_j of the flow interpolated
    linearly between the steps: a quadratic spline, whose derivative in t_j is continuous.
    Reading the linear interpolant itself would put a kink at every step into the
    residual's dependence on the alignment, on which the solver's line search stalls near
    the optimum. On the reference orbit the mean departs from the interpolant by rms 5e-4
    of the pulse's span, 0.012 at most: at the closure, where the flow falls steeply within
    a step (there the interpolant itself is no closer to the flow)."""
    frac = np.mod(np.asarray(phase, float) + shift, 1.0)
    T, dt = orbit.period, orbit.dt
    tj = frac * T
    F, DF = _antiderivative(orbit)
    Gb, dGb, ub = _cyclic_integral(orbit, F, DF, tj + 0.5 * dt, frac)
    Ga, dGa, ua = _cyclic_integral(orbit, F, DF, tj - 0.5 * dt, frac)
    return (Gb - Ga) / dt, (dGb - dGa) / dt, (ub - ua) / dt * T


def affine_residual(u, y, Du):
    """``(e, De, a, c)``: e = a u + c − y for the least-squares a, c, and its derivative
    De for u's derivative Du (columns), the variable projection's exact one:
    De = a P⊥ Du − B (BᵀB)⁻¹ e₁ (eᵀ Du), B = [u, 1]."""
    B = np.column_stack([u, np.ones_like(u)])
    G = B.T @ B
    beta = np.linalg.solve(G, B.T @ y)
    e = B @ beta - y
    a = beta[0]
    BGi = B @ np.linalg.inv(G)
    PDu = Du - BGi @ (B.T @ Du)
    De = a * PDu - np.outer(BGi[:, 0], e @ Du)
    return e, De, float(a), float(beta[1])


def pulse_oq(orbit: OrbitSensitivity) -> tuple[float, np.ndarray]:
    """``(oq, d_oq)``: the detector's open quotient (:mod:`casvoice.analysis.gci`) read off
    the orbit's own samples, with its exact derivative w.r.t. the orbit's ``wrt``.

    The same construction as the detector's, on one period taken as cyclic: the GCI at the
    most negative difference quotient of the flow (the parabola through it and its
    neighbours), the GOI extrapolated from the last upward crossings of 10 % and 30 % of the
    AC amplitude above the minimum before the peak (linear interpolation between samples),
    OQ = (GCI − GOI)/T. It is piecewise smooth in the flow samples, and defined whether or
    not the glottis closes — where the model's t_close/T stops at 1 while the detector's OQ
    goes on. What it leaves out (the recording's sampling rate, the running-median
    baseline) is the small offset δ of the fit (module text)."""
    t, u, D = orbit.t[:-1], orbit.flow[:-1], orbit.d_flow[:-1]  # the last sample is the first
    T, dT = orbit.period, orbit.d_period
    n = len(u)
    h = np.diff(np.r_[t, T])
    dh = np.zeros((n, len(dT)))
    dh[-1] = dT  # only the last interval, to the section's crossing, moves with T
    nxt = np.r_[np.arange(1, n), 0]
    du = u[nxt] - u
    dD = D[nxt] - D
    # the GCI: the steepest fall, refined by the parabola through three difference quotients
    q = du / h
    dq = dD / h[:, None] - (du / h**2)[:, None] * dh
    c = int(np.argmin(q))
    a, b, e = q[c - 1], q[c], q[(c + 1) % n]
    den = a - 2 * b + e
    t_gci = t[c] + 0.5 * h[c]
    d_gci = 0.5 * dh[c]
    if den > 0 and 0 < c < n - 2:  # uniform spacing around it (not next to the last step)
        off = 0.5 * (a - e) / den
        d_off = (0.5 * (dq[c - 1] - dq[c + 1]) * den
                 - 0.5 * (a - e) * (dq[c - 1] - 2 * dq[c] + dq[c + 1])) / den**2
        if abs(off) > 0.5:  # clipped as the detector clips it: continuous, flat beyond
            off, d_off = math.copysign(0.5, off), 0.0 * d_off
        t_gci, d_gci = t_gci + off * h[c], d_gci + d_off * h[c]
    # the GOI from the rising edge before the peak, searched backwards, cyclically
    pk, lo = int(np.argmax(u)), int(np.argmin(u))
    f_ac, d_ac = u[pk] - u[lo], D[pk] - D[lo]
    times = []
    for lev in (0.1, 0.3):
        L, dL = u[lo] + lev * f_ac, D[lo] + lev * d_ac
        for j in range(1, n):
            k = (pk - j) % n
            if u[k] < L <= u[nxt[k]]:
                break
        else:
            raise CasvoiceError("the orbit's flow has no rising edge: no open quotient")
        w = (L - u[k]) / du[k]
        dw = ((dL - D[k]) * du[k] - (L - u[k]) * dD[k]) / du[k] ** 2
        tk, dtk = t[k] + w * h[k], w * dh[k] + h[k] * dw
        if k > pk:  # found before the section: one period earlier
            tk, dtk = tk - T, dtk - dT
        times.append((tk, dtk))
    s1, s2 = math.sqrt(0.1), math.sqrt(0.3)
    t_goi = (times[0][0] * s2 - times[1][0] * s1) / (s2 - s1)
    d_goi = (times[0][1] * s2 - times[1][1] * s1) / (s2 - s1)
    span, d_span = t_gci - t_goi, d_gci - d_goi
    while span <= 0:  # the closure that ends this open phase
        span, d_span = span + T, d_span + dT
    while span > T:
        span, d_span = span - T, d_span - dT
    return span / T, d_span / T - span * dT / T**2


def harmonic_levels(u, Du, count: int):
    """``(L, dL)``: the levels 20 log10(A_k/A_1) (dB) of harmonics k = 1 … ``count`` of one
    period sampled uniformly in ``u`` (a DFT, as :mod:`casvoice.analysis.pulse_target`
    builds the target's), and their derivatives for u's derivative ``Du`` (columns):
    d ln A_k = Re(c̄_k dc_k)/|c_k|²."""
    m = len(u)
    E = np.exp(-2j * np.pi * np.outer(np.arange(1, count + 1), np.arange(m)) / m)
    c, dc = E @ u, E @ Du
    dln = (np.conj(c)[:, None] * dc).real / (np.abs(c) ** 2)[:, None]
    k = 20 / math.log(10)
    return k * np.log(np.abs(c) / np.abs(c[0])), k * (dln - dln[0])


def detector_oq(orbit: OrbitSensitivity, fs: float, periods: int = 12) -> float | None:
    """The detector's OQ (:func:`casvoice.analysis.gci.glottal_instants`) on the orbit's flow
    repeated ``periods`` times and sampled at ``fs`` Hz: the definition a recording's OQ has."""
    from ..analysis.gci import glottal_instants
    from ..analysis.voice_quality import cycle_parameters

    T = orbit.period
    tt = np.arange(int(periods * T * fs)) / fs
    flow = np.interp(np.mod(tt, T), orbit.t, orbit.flow)
    g = glottal_instants(flow, fs, f0=1.0 / T)
    oq = cycle_parameters(g)["OQ"]
    oq = oq[np.isfinite(oq)]
    return float(np.median(oq)) if len(oq) else None


@dataclass
class Identifiability:
    """What the data determine (module text).

    singular_values : of the data Jacobian in the log-values (shift profiled out), descending,
        relative to the largest; directions : their right singular vectors, by name (rows in
        the same order); std_log : posterior standard deviation of ln(value);
        prior_std_log : the prior's; interval : {name: [lo, hi]} 95 % (SI units);
        determined : {name: bool}; noise_scale : {term: the factor its tolerance was
        widened by, ≥ 1} (module text)
    """

    singular_values: list
    directions: list
    std_log: dict
    prior_std_log: float
    interval: dict
    determined: dict
    noise_scale: dict

    def to_dict(self) -> dict:
        return {
            "singular_values": self.singular_values,
            "directions": self.directions,
            "std_log": self.std_log,
            "prior_std_log": self.prior_std_log,
            "interval_95": self.interval,
            "determined": self.determined,
            "noise_scale": self.noise_scale,
        }


@dataclass
class GlottisFit:
    """Result of :func:`fit_glottis`.

    parameters : {field: value} of the GlottisParameters fields the fit changed (SI), for
        ``casvoice simulate --set``; params : the fitted GlottisParameters
    free : {name: value} of the free quantities (SI); start : the same at the start;
    bounds : {name: [lo, hi]}
    target : the PulseTarget; phase, model_shape : the fitted model's pulse on the target's
        phases, affinely mapped (a u + c); start_shape : the start's
    shape_rms : rms of model_shape − target.shape; shape_rms_start
    f0_hz, oq, oq_event : the fitted orbit's F0, detector OQ and the model's own open
        quotient (the share of the period with ΔW1 > ε; 1 if the glottis does not close)
    spectrum : {"target_db", "model_db", "start_db" (harmonics 2 … K re the first, dB),
        "rms_db", "rms_db_start" (over all of them), "fitted" (the term was in the
        objective), "fitted_max_hz" (its highest harmonic's limit)}, or None when the
        target has no envelope
    identifiability : :class:`Identifiability`; success, iterations, evaluations, seconds
    weights : the :class:`FitWeights`; notes : what the fit assumed or decided
    """

    parameters: dict
    params: GlottisParameters
    free: dict
    start: dict
    bounds: dict
    target: PulseTarget
    phase: np.ndarray
    model_shape: np.ndarray
    start_shape: np.ndarray
    shape_rms: float
    shape_rms_start: float
    f0_hz: float
    oq: float | None
    oq_event: float
    identifiability: Identifiability
    success: bool
    iterations: int
    evaluations: int
    seconds: float
    weights: FitWeights
    orbit: OrbitSensitivity = field(repr=False)
    notes: list = field(default_factory=list)
    spectrum: dict | None = None


def _levels(orb, target, s):
    """The orbit's harmonic levels 2 … K (dB re the first) on ``target``'s phases."""
    u, _, _ = model_pulse(orb, target.phase, s)
    L, _ = harmonic_levels(u, np.zeros((len(u), 0)), len(target.harmonics_db))
    return L[1:]


class _Problem:
    """The residual r(x, s) and its Jacobian (module text), with the orbit warm-started."""

    def __init__(self, base, free, target, weights, dt, fs, x_guess, level, mean_flow=None):
        self.base, self.free, self.target, self.w = base, free, target, weights
        self.mean_flow = mean_flow
        self.dt, self.fs = dt, fs
        self.start = FP.start_values(base, free)
        self.guess = np.asarray(x_guess, float)
        self.level = level
        self.delta = 0.0
        self.last: OrbitSensitivity | None = None
        self.orbits: dict = {}  # z.tobytes() → orbit, of the recent evaluations
        self.n = len(free)
        self.n_spec = 0
        if weights.spectrum is not None:
            if target.harmonics_db is None or len(target.harmonics_db) < 2:
                raise ParameterError("the target has no spectrum envelope (harmonics_db) to "
                                     "fit; build it with pulse_target")
            k_max = int(min(len(target.harmonics_db), weights.spectrum_max_hz // target.f0_hz))
            if k_max < 2:
                raise ParameterError(f"no harmonic above the first lies below spectrum_max_hz "
                                     f"= {weights.spectrum_max_hz:g} Hz at F0 = "
                                     f"{target.f0_hz:.1f} Hz")
            self.n_spec = k_max - 1
        self.m_data = (len(target.phase) + self.n_spec + 1 + (target.oq is not None)
                       + (mean_flow is not None))

    def values(self, x) -> dict:
        return {f: self.start[f] * math.exp(x[i]) for i, f in enumerate(self.free)}

    def orbit(self, x):
        """``(orbit, Jf)``: the orbit at log-values x and ∂fields/∂x (fields × n)."""
        vals = self.values(x)
        params, D = FP.apply(self.base, vals)
        fields = tuple(sorted(D))
        Jf = np.array([[D[fl].get(f, 0.0) * vals[f] for f in self.free] for fl in fields])
        # From the last orbit; a failure (no orbit there, or too far) is a NaN residual, on
        # which IPOPT shortens its step: cheaper than settling each trial by simulation.
        orb = orbit_sensitivity(params, self.guess, fields, self.dt, max_iter=8,
                                level=self.level)
        self.guess = orb.x0
        return orb, Jf

    def __call__(self, z):
        x, s = z[: self.n], z[self.n]
        try:
            orb, Jf = self.orbit(x)
            oq = pulse_oq(orb) if self.target.oq is not None else None
        except CasvoiceError:
            m = self.m_data + self.n
            return np.full(m, np.nan), np.zeros((m, self.n + 1))
        self.last = orb
        self.orbits[np.asarray(z, float).tobytes()] = orb
        if len(self.orbits) > 16:
            self.orbits.pop(next(iter(self.orbits)))
        tg, w = self.target, self.w
        u, du_dp, du_ds = model_pulse(orb, tg.phase, s)
        Du = np.column_stack([du_dp @ Jf, du_ds])
        e, De, _, _ = affine_residual(u, tg.shape, Du)
        sc = w.shape * math.sqrt(len(e))
        rows, jac = [e / sc], [De / sc]
        if self.n_spec:
            L, dL = harmonic_levels(u, Du, self.n_spec + 1)
            sc = w.spectrum * math.sqrt(self.n_spec)
            rows.append((L[1:] - tg.harmonics_db[1 : self.n_spec + 1]) / sc)
            jac.append(dL[1:] / sc)
        T0 = 1.0 / tg.f0_hz
        dT = np.r_[orb.d_period @ Jf, 0.0]
        rows.append([(orb.period / T0 - 1) / w.f0])
        jac.append(dT[None, :] / (T0 * w.f0))
        if tg.oq is not None:
            q, dq = oq
            rows.append([(q + self.delta - tg.oq) / w.oq])
            jac.append(np.r_[dq @ Jf, 0.0][None, :] / w.oq)
        if self.mean_flow is not None:
            # mean = ∫flow/T; the last interval's end moves with T but the flow is zero there
            mean = trapezoid(orb.flow, orb.t) / orb.period
            dm = np.r_[trapezoid(orb.d_flow, orb.t, axis=0) @ Jf, 0.0] / orb.period
            dm -= mean * dT / orb.period
            rows.append([(mean / self.mean_flow - 1) / w.mean_flow])
            jac.append(dm[None, :] / (self.mean_flow * w.mean_flow))
        sp = math.log(w.prior_factor)
        rows.append(x / sp)
        jac.append(np.column_stack([np.eye(self.n) / sp, np.zeros(self.n)]))
        return np.concatenate(rows), np.vstack(jac)


def best_alignment(orb, target) -> float:
    """The alignment s (fraction of T) of the best affine fit on a grid of 200 shifts."""
    best, s_best = np.inf, 0.0
    for s in np.arange(200) / 200:
        u, _, _ = model_pulse(orb, target.phase, s)
        e, _, a, _ = affine_residual(u, target.shape, np.zeros((len(u), 0)))
        if a > 0 and (q := float(e @ e)) < best:
            best, s_best = q, s
    return s_best


def _identifiability(problem: _Problem, r, J, z) -> Identifiability:
    n, md = problem.n, problem.m_data
    Jd, rd = J[:md], r[:md]
    Jx, Js = Jd[:, :n], Jd[:, n:]
    Jx_p = Jx - Js @ np.linalg.lstsq(Js, Jx, rcond=None)[0]  # the shift profiled out
    _, sv, Vt = np.linalg.svd(Jx_p, full_matrices=False)
    rel = (sv / sv[0]).tolist() if sv[0] > 0 else sv.tolist()
    # each data term's noise: the larger of its tolerance and its misfit (module text)
    # the shape and the spectrum are blocks, one observation each; then the scalar terms
    blocks = [("shape", len(problem.target.phase))]
    blocks += [("spectrum", problem.n_spec)] if problem.n_spec else []
    noise, parts, i = {}, [], 0
    for name, size in blocks:
        chi = float(np.sqrt(rd[i : i + size] @ rd[i : i + size]))
        noise[name] = max(chi, 1.0)
        parts.append(np.full(size, noise[name]))
        i += size
    scale = np.r_[np.concatenate(parts), np.maximum(np.abs(rd[i:]), 1.0)]
    terms = ["f0"] + (["oq"] if problem.target.oq is not None else [])
    terms += ["mean_flow"] if problem.mean_flow is not None else []
    noise.update({k: float(scale[i + j]) for j, k in enumerate(terms)})
    Jd = Jd / scale[:, None]
    Jp = J[md:]
    C = np.linalg.pinv(Jd.T @ Jd + Jp.T @ Jp)
    std = np.sqrt(np.maximum(np.diag(C)[:n], 0.0))
    prior = math.log(problem.w.prior_factor)
    vals = problem.values(z[:n])
    return Identifiability(
        singular_values=rel,
        directions=[{f: float(v[i]) for i, f in enumerate(problem.free)} for v in Vt],
        std_log={f: float(std[i]) for i, f in enumerate(problem.free)},
        prior_std_log=prior,
        interval={f: [vals[f] * math.exp(-1.96 * std[i]), vals[f] * math.exp(1.96 * std[i])]
                  for i, f in enumerate(problem.free)},
        determined={f: bool(std[i] < prior / 3) for i, f in enumerate(problem.free)},
        noise_scale=noise,
    )


def _f0_matched_start(pb: _Problem, free, orb0, lo, hi):
    """``(x0, moved)``: the solver's first iterate. Where the start's F0 is off the
    target's by more than 5 %, the free stiffness is scaled by F0's ratio squared (k_scale)
    or the eigenfrequencies by the ratio (f1, f2) — F0 ∝ √k to first order — within the
    bounds, and the orbit is settled anew there (a guess far from it would not converge).
    From the preset itself Gauss–Newton spent its iterations in backtracking on the F0
    term (measured: a female voice at 226 Hz from the 118 Hz preset, 40 iterations unsettled)."""
    from ..continuation.level_section import start_on_level

    x0 = np.zeros(len(free))
    ratio = pb.target.f0_hz / orb0.f0_hz
    if abs(math.log(ratio)) < math.log(1.05):
        return x0, False
    for name, power in (("k_scale", 2.0), ("f1", 1.0), ("f2", 1.0)):
        if name in free:
            i = free.index(name)
            x0[i] = float(np.clip(power * math.log(ratio), lo[i], hi[i]))
    if not x0.any():
        return x0, False
    params, _ = FP.apply(pb.base, pb.values(x0))
    try:
        pb.guess, pb.level = start_on_level(params, pb.dt)
    except CasvoiceError:  # no oscillation there: keep the start as it is
        return np.zeros(len(free)), False
    return x0, True


def fit_glottis(target: PulseTarget, params: GlottisParameters | None = None,
                free=DEFAULT_FREE, *, weights: FitWeights | None = None, dt: float = 2e-5,
                fs: float = 10000.0, x_guess=None, level: float | None = None,
                mean_flow: float | None = None,
                max_seconds: float = 100.0, print_level: int = 0,
                on_evaluation=None) -> GlottisFit:
    """Fit the ``free`` quantities (:data:`~.fit_parameters.FREE`) of the glottis ``params``
    (default: the reference set) so that its periodic orbit matches ``target``'s pulse
    shape, F0 and OQ (module text).

    fs : the rate (Hz) the target's OQ was measured at; the detector runs on the model's
        flow at the same rate. x_guess, level : a state on the level section ΔW1 = level
        (m) to start the orbit from, and that level (default both: settle by simulation,
        :func:`casvoice.continuation.level_section.start_on_level`); ``level=None`` with a
        guess means the opening section instead. mean_flow : a calibration (m³/s), fitted as a
        term of its own; free p_sub for it to have an effect. max_seconds : the solver's
        budget over all rounds (the fit then reports its last iterate, not a success).
        on_evaluation : called with (orbit evaluations so far in this round, ½‖r‖²) after
        each, for progress.
        Raises :class:`ParameterError` for unknown free names or a start outside the bounds,
        :class:`CasvoiceError` when the start does not oscillate.
    """
    from ..continuation.level_section import start_on_level

    t_start = time.perf_counter()
    base = (params or GlottisParameters()).validated()
    free = FP.check_free(free)
    weights = weights or FitWeights()
    if x_guess is None:
        x_guess, level = start_on_level(base, dt)
    if mean_flow is not None and not mean_flow > 0:
        raise ParameterError(f"the mean flow must be positive, got {mean_flow:g} m^3/s")
    pb = _Problem(base, free, target, weights, dt, fs, x_guess, level, mean_flow)
    lo, hi = FP.log_bounds(free, pb.start)
    notes = []
    A = lbg = ubg = None
    if "f1" in free:  # ln f2 − ln f1 ≥ ln(ratio bound), in x: x_f2 − x_f1 ≥ …
        i1, i2 = free.index("f1"), free.index("f2")
        A = np.zeros((1, len(free) + 1))
        A[0, i1], A[0, i2] = -1.0, 1.0
        lbg = [math.log(FP.ratio_bound(base) * pb.start["f1"] / pb.start["f2"])]
        ubg = [np.inf]
    x0 = np.zeros(len(free))
    orb0, _ = pb.orbit(x0)
    s_start = best_alignment(orb0, target)
    start_shape = mapped_pulse(orb0, target, s_start)
    have_spectrum = target.harmonics_db is not None and len(target.harmonics_db) > 1
    start_db = _levels(orb0, target, s_start) if have_spectrum else None
    x0, moved = _f0_matched_start(pb, free, orb0, lo, hi)
    if moved:
        notes.append(f"the solver starts from the stiffness scaled to the target's F0 "
                     f"({orb0.f0_hz:.1f} → {target.f0_hz:.1f} Hz); the prior stays at the "
                     "start's values")
        orb0, _ = pb.orbit(x0)
    s0 = best_alignment(orb0, target)
    z = np.r_[x0, s0]
    if target.oq is None:
        notes.append("the target has no OQ (no opening detected): OQ is not fitted")
    iters = evals = 0
    success = True
    for rnd in range(DETECTOR_ROUNDS):
        orb = pb.last or orb0
        d = detector_oq(orb, fs)
        delta = (d - pulse_oq(orb)[0]) if d is not None else 0.0
        if rnd > 0 and abs(delta - pb.delta) < DETECTOR_TOL:
            break
        pb.delta = delta
        left = max_seconds - (time.perf_counter() - t_start)
        if rnd > 0 and (left < 5 or not success):
            break
        res = ipopt_least_squares(pb, z, lo + [s0 - 0.5], hi + [s0 + 0.5], A=A, lbg=lbg,
                                  ubg=ubg, max_seconds=left, print_level=print_level,
                                  on_evaluation=on_evaluation)
        z, iters, evals = res.x, iters + res.iterations, evals + res.evaluations
        success = res.success
        pb.last = pb.orbits.get(z.tobytes(), pb.last)  # the solution's orbit
        pb.guess = pb.last.x0
    r, J = pb(z)
    if not np.all(np.isfinite(r)):
        raise CasvoiceError("the fit ended where the model has no periodic orbit through its "
                            "section; try other free quantities or another start")
    orb = pb.last
    vals = pb.values(z[: len(free)])
    fitted, _ = FP.apply(base, vals)
    changed = {k: float(v) for k, v in zip(GlottisParameters.names(), fitted.vector())
               if v != getattr(base, k)}
    model_shape = mapped_pulse(orb, target, z[-1])
    spectrum = None
    if have_spectrum:
        tdb, mdb = target.harmonics_db[1:], _levels(orb, target, z[-1])
        spectrum = {"target_db": tdb.tolist(), "model_db": mdb.tolist(),
                    "start_db": start_db.tolist(),
                    "rms_db": float(np.sqrt(np.mean((mdb - tdb) ** 2))),
                    "rms_db_start": float(np.sqrt(np.mean((start_db - tdb) ** 2))),
                    "fitted": weights.spectrum is not None,
                    "fitted_max_hz": (weights.spectrum_max_hz if weights.spectrum is not None
                                      else None)}
    if "p_sub" not in free and mean_flow is None:
        notes.append(f"p_sub stays at the start's {base.p_sub:g} Pa, and the flow's scale is "
                     "not fitted: an uncalibrated recording fixes the pulse's shape and "
                     "timing only")
    return GlottisFit(
        parameters=changed, params=fitted, free=vals, start=dict(pb.start),
        bounds=FP.describe_bounds(free), target=target, phase=target.phase,
        model_shape=model_shape, start_shape=start_shape,
        shape_rms=float(np.sqrt(np.mean((model_shape - target.shape) ** 2))),
        shape_rms_start=float(np.sqrt(np.mean((start_shape - target.shape) ** 2))),
        f0_hz=orb.f0_hz, oq=detector_oq(orb, fs), oq_event=orb.open_quotient,
        identifiability=_identifiability(pb, r, J, z), success=success, iterations=iters,
        evaluations=evals, seconds=time.perf_counter() - t_start, weights=weights, orbit=orb,
        notes=notes, spectrum=spectrum,
    )


def mapped_pulse(orb, target, s):
    """The orbit's pulse on ``target``'s phases at alignment ``s``, under the affine map
    that fits the target best."""
    u, _, _ = model_pulse(orb, target.phase, s)
    e, _, _, _ = affine_residual(u, target.shape, np.zeros((len(u), 0)))
    return e + target.shape
