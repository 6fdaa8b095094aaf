"""Glottal pulse models (spec §7): the Fant (1979) three-parameter pulse and the
Liljencrants–Fant (LF, 1985) flow-derivative model.

Times in s, flows in m³/s (or any unit: the models are linear in the amplitude).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError


@dataclass(frozen=True)
class FantPulse:
    """U = ½U0 (1 − cos ω(t − T1)) on (T1, T_max); U0 (K cos ω(t − T_max) − K + 1) on
    [T_max, T2); 0 elsewhere, with ω = π/(T_max − T1), K = 1/(1 − cos ω(T2 − T_max)).

    T1, T_max, T2: opening, peak and closing instants (s); U0: peak flow.
    """

    T1: float
    T_max: float
    T2: float
    U0: float

    def __post_init__(self):
        if not (self.T1 < self.T_max < self.T2):
            raise ParameterError(f"Fant pulse needs T1 < T_max < T2, got {self.T1:g}, "
                                 f"{self.T_max:g}, {self.T2:g} s")
        if self.omega * (self.T2 - self.T_max) > math.pi:
            raise ParameterError(
                f"Fant pulse: the closing phase T2 − T_max = {self.T2 - self.T_max:g} s is "
                f"longer than the opening phase T_max − T1 = {self.T_max - self.T1:g} s; "
                "the falling branch would not be monotone (the model needs skew ≥ 0.5)")

    @property
    def omega(self) -> float:
        return math.pi / (self.T_max - self.T1)

    @property
    def K(self) -> float:
        return 1.0 / (1.0 - math.cos(self.omega * (self.T2 - self.T_max)))

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        w, K = self.omega, self.K
        rise = 0.5 * self.U0 * (1 - np.cos(w * (t - self.T1)))
        fall = self.U0 * (K * np.cos(w * (t - self.T_max)) - K + 1)
        return np.where((t > self.T1) & (t < self.T_max), rise,
                        np.where((t >= self.T_max) & (t < self.T2), fall, 0.0))


def fant_fit(sim, period: int = -1, skip: float | None = None) -> tuple[FantPulse, dict]:
    """The Fant pulse of one simulated glottal pulse, by its opening and closing instants,
    its peak time and its peak flow (spec §7; thesis Fig. 2.7).

    ``period`` indexes the whole pulses (opening → closing) after ``skip`` seconds (default
    half the run). Returns the pulse and ``{"t", "flow", "model", "rms_rel"}``: the simulated
    samples of that pulse, the model at them and the rms error relative to the peak.
    """
    t = sim.t
    start = t[0] + (0.5 * (t[-1] - t[0]) if skip is None else skip)
    sw, to_open = sim.switch_times, sim.switch_to_open
    opens = sw[to_open & (sw >= start)]
    pulses = []
    for a in opens:
        c = sw[~to_open & (sw > a)]
        if len(c):
            pulses.append((a, c[0]))
    if not pulses:
        raise ParameterError("no whole glottal pulse (opening and closing) after "
                             f"t = {start:g} s; run longer or lower skip")
    try:
        T1, T2 = pulses[period]
    except IndexError:
        raise ParameterError(f"period {period} out of range: {len(pulses)} pulses") from None
    sel = (t >= T1) & (t <= T2)
    ts, flow = t[sel], sim.flow[sel]
    k = int(np.argmax(flow))
    pulse = FantPulse(float(T1), float(ts[k]), float(T2), float(flow[k]))
    model = pulse(ts)
    rms = float(np.sqrt(np.mean((model - flow) ** 2)) / flow[k])
    return pulse, {"t": ts, "flow": flow, "model": model, "rms_rel": rms}


@dataclass(frozen=True)
class LFPulse:
    """The LF flow derivative over one period T0 = tc (s), per spec §7:

    E(t) = E0 e^{αt} sin(ω_g t) on [0, te]; −(Ee/(ε ta)) (e^{−ε(t−te)} − e^{−ε(tc−te)}) on
    (te, tc]; ω_g = π/tp. ε solves ε ta = 1 − e^{−ε(tc−te)}; α makes the net flow over the
    cycle zero; E0 makes E continuous at te (E(te) = −Ee).

    tp: peak-flow instant, te: instant of the main excitation (the negative peak −Ee),
    ta: return-phase time constant, tc: end of the cycle (s); Ee: excitation strength
    (flow units per s).
    """

    tp: float
    te: float
    ta: float
    tc: float
    Ee: float = 1.0

    def __post_init__(self):
        if not (0 < self.tp < self.te < self.tc):
            raise ParameterError(f"LF pulse needs 0 < tp < te < tc, got tp = {self.tp:g}, "
                                 f"te = {self.te:g}, tc = {self.tc:g} s")
        if not (0 < self.ta < self.tc - self.te):
            raise ParameterError(f"LF pulse needs 0 < ta < tc − te = {self.tc - self.te:g} s, "
                                 f"got ta = {self.ta:g} s")
        if not self.te < 2 * self.tp:
            raise ParameterError(f"LF pulse needs tp < te < 2 tp (the derivative must turn "
                                 f"negative before te), got tp = {self.tp:g}, te = {self.te:g} s")
        eps = _solve_epsilon(self.ta, self.tc - self.te)
        object.__setattr__(self, "epsilon", eps)
        alpha = _solve_alpha(self.tp, self.te, self.ta, self.tc, eps)
        object.__setattr__(self, "alpha", alpha)
        wg = math.pi / self.tp
        object.__setattr__(self, "E0", -self.Ee / (math.exp(alpha * self.te) * math.sin(wg * self.te)))

    @property
    def omega_g(self) -> float:
        return math.pi / self.tp

    def derivative(self, t) -> np.ndarray:
        """E(t), the flow derivative, for t in [0, tc] (periodic beyond)."""
        t = np.mod(np.asarray(t, dtype=float), self.tc)
        open_ = self.E0 * np.exp(self.alpha * t) * np.sin(self.omega_g * t)
        ret = -(self.Ee / (self.epsilon * self.ta)) * (
            np.exp(-self.epsilon * (t - self.te)) - np.exp(-self.epsilon * (self.tc - self.te)))
        return np.where(t <= self.te, open_, ret)

    def flow(self, t) -> np.ndarray:
        """U(t) = ∫_0^t E, in closed form (zero at 0 and, by construction, at tc)."""
        t = np.mod(np.asarray(t, dtype=float), self.tc)
        a, w, eps = self.alpha, self.omega_g, self.epsilon

        def open_int(x):
            return self.E0 * (np.exp(a * x) * (a * np.sin(w * x) - w * np.cos(w * x)) + w) / (a * a + w * w)

        ue = open_int(self.te)
        x = t - self.te
        ret = ue - (self.Ee / (eps * self.ta)) * (
            (1 - np.exp(-eps * x)) / eps - x * np.exp(-eps * (self.tc - self.te)))
        return np.where(t <= self.te, open_int(t), ret)


def _solve_epsilon(ta: float, t3: float) -> float:
    """The positive root of ε ta = 1 − e^{−ε t3} (exists for ta < t3)."""

    def g(e):
        return e * ta - 1 + math.exp(-e * t3)

    lo, hi = 1e-9 / ta, 2.0 / ta  # g(lo) < 0 < g(hi) = 1 + e^{−2 t3/ta}; the root is ≤ 1/ta
    return brentq(g, lo, hi, xtol=1e-14 / ta, rtol=1e-15, maxiter=200)


def _net_flow(alpha, tp, te, ta, tc, eps):
    """∫_0^tc E dt with Ee = 1 (closed form), a function of α; written with E0 e^{α te} =
    −1/sin(ω_g te) so that no exponential of α te appears in a denominator."""
    w = math.pi / tp
    s, c = math.sin(w * te), math.cos(w * te)
    open_ = -((alpha * s - w * c) + w * math.exp(-alpha * te)) / (s * (alpha**2 + w**2))
    t3 = tc - te
    ret = -(1.0 / (eps * ta)) * ((1 - math.exp(-eps * t3)) / eps - t3 * math.exp(-eps * t3))
    return open_ + ret


def _solve_alpha(tp, te, ta, tc, eps) -> float:
    """α such that the net flow over the cycle is zero, bracketed on a grid of α te in
    [−40, 40]."""
    grid = np.linspace(-40.0, 40.0, 161) / te
    vals = [_net_flow(a, tp, te, ta, tc, eps) for a in grid]
    for a0, a1, v0, v1 in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if v0 * v1 <= 0:
            return brentq(_net_flow, a0, a1, args=(tp, te, ta, tc, eps), xtol=1e-13 / te,
                          rtol=1e-14, maxiter=200)
    raise ParameterError(f"LF pulse (tp = {tp:g}, te = {te:g}, ta = {ta:g}, tc = {tc:g} s) has "
                         "no α with zero net flow; use tp < te < tc with a shorter ta")
