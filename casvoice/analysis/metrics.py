"""Pulse metrics of a simulated glottis (spec §7): F0, open quotient, mean flow, skew.

All metrics are taken over whole glottal periods, delimited by consecutive *opening*
instants (located mode switches closed → open) inside the analysis window.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PulseMetrics:
    """Summary of the self-oscillation (NaN where fewer than two openings were found).

    f0_hz: fundamental frequency 1/mean period (Hz)
    open_quotient: time with glottal area > 0 (ΔW1 > 0) per period (1)
    mean_flow_lps: mean glottal volume flow A_o v_o over whole periods (L/s)
    peak_flow_lps: mean over periods of the peak flow (L/s)
    pulse_skew: mean (T_max − T1)/(T2 − T1), opening T1, flow peak T_max, closing T2 (1)
    max_area_mm2: largest glottal area h ΔW1 in the window (mm²)
    periods: number of whole periods analysed
    window_s: (start, end) of the analysed span (s)
    """

    f0_hz: float
    open_quotient: float
    mean_flow_lps: float
    peak_flow_lps: float
    pulse_skew: float
    max_area_mm2: float
    periods: int
    window_s: tuple

    def to_dict(self) -> dict:
        d = asdict(self)
        d["window_s"] = list(self.window_s)
        # JSON has no NaN: report missing values as None.
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def positive_time(t: np.ndarray, y: np.ndarray) -> float:
    """Time during which the sampled signal y(t) > 0, with linear interpolation at crossings (s)."""
    t, y = np.asarray(t), np.asarray(y)
    y0, y1, dt = y[:-1], y[1:], np.diff(t)
    both = (y0 > 0) & (y1 > 0)
    cross = (y0 > 0) != (y1 > 0)
    frac = np.zeros_like(dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        f_cross = np.where(y0 > 0, y0 / (y0 - y1), y1 / (y1 - y0))
    frac[both] = 1.0
    frac[cross] = f_cross[cross]
    return float(np.sum(frac * dt))


def pulse_metrics(sim, skip: float | None = None) -> PulseMetrics:
    """Metrics of ``sim`` (a :class:`casvoice.engines.Simulation`) after ``skip`` seconds.

    ``skip`` defaults to half the run, discarding the initial transient. Linear in the run
    length: the windows are index ranges of the (increasing) time grid found by bisection,
    and the per-period peaks one ``reduceat`` over them.
    """
    t = sim.t
    start = t[0] + (0.5 * (t[-1] - t[0]) if skip is None else skip)
    late = sim.switch_times >= start
    opens = sim.switch_times[sim.switch_to_open & late]
    closes = sim.switch_times[~sim.switch_to_open & late]
    i_win = int(np.searchsorted(t, start, side="left"))  # t[i_win:] is t >= start
    max_area = float(np.max(sim.glottal_area[i_win:]) * 1e6) if i_win < len(t) else math.nan
    nan = math.nan
    if len(opens) < 2:
        return PulseMetrics(nan, nan, nan, nan, nan, max_area, 0, (float(start), float(t[-1])))
    T0, T1 = opens[0], opens[-1]
    periods = np.diff(opens)
    lo = int(np.searchsorted(t, T0, side="left"))  # t[lo:hi] is T0 <= t <= T1
    hi = int(np.searchsorted(t, T1, side="right"))
    flow = sim.flow
    ts = t[lo:hi]
    open_q = positive_time(ts, sim.dW1[lo:hi]) / (T1 - T0)
    mean_flow = np.trapezoid(flow[lo:hi], ts) / (T1 - T0)
    skews, peaks = _opening_phases(t, flow, opens, closes)
    return PulseMetrics(
        f0_hz=float(1.0 / np.mean(periods)),
        open_quotient=float(open_q),
        mean_flow_lps=float(mean_flow * 1e3),
        peak_flow_lps=float(np.mean(peaks) * 1e3) if len(peaks) else nan,
        pulse_skew=float(np.mean(skews)) if len(skews) else nan,
        max_area_mm2=max_area,
        periods=int(len(periods)),
        window_s=(float(T0), float(T1)),
    )


def _opening_phases(t, flow, opens, closes):
    """Per period [a, b) of consecutive openings with a closing c in (a, b) (the first), the
    flow peak over t in [a, c] and its skew (t_max − a)/(c − a), the first maximum taken;
    periods whose opening phase holds fewer than two samples are left out."""
    a, b = opens[:-1], opens[1:]
    j = np.searchsorted(closes, a, side="right")  # first closing after each opening
    has = j < len(closes)
    c = np.where(has, closes[np.minimum(j, len(closes) - 1)] if len(closes) else 0.0, np.inf)
    keep = has & (c < b)
    a, c = a[keep], c[keep]
    s = np.searchsorted(t, a, side="left")  # samples t[s:e] are a <= t <= c
    e = np.searchsorted(t, c, side="right")
    keep = e - s >= 2
    a, c, s, e = a[keep], c[keep], s[keep], e[keep]
    if len(s) == 0:
        return np.empty(0), np.empty(0)
    # [s_k, e_k) are ordered and disjoint (c_k < a_{k+1}); reduce over s_0, e_0, s_1, e_1, ...
    # and keep the even entries. An end index may be len(flow): pad one sample.
    padded = np.append(flow, flow[-1])
    bounds = np.column_stack([s, e]).ravel()
    peak = np.maximum.reduceat(padded, bounds)[::2]
    # first index of the maximum in each range (NaN: the first NaN, as np.argmax)
    n = e - s
    idx = np.repeat(s - np.cumsum(n) + n, n) + np.arange(n.sum())
    seg_peak = np.repeat(peak, n)
    hit = (flow[idx] == seg_peak) | (np.isnan(seg_peak) & np.isnan(flow[idx]))
    first = np.minimum.reduceat(np.where(hit, idx, len(flow)), np.cumsum(n) - n)
    skews = (t[first] - a) / (c - a)
    return skews, flow[first]
