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

    ``skip`` defaults to half the run, discarding the initial transient.
    """
    t = sim.t
    start = t[0] + (0.5 * (t[-1] - t[0]) if skip is None else skip)
    opens = sim.switch_times[sim.switch_to_open & (sim.switch_times >= start)]
    closes = sim.switch_times[~sim.switch_to_open & (sim.switch_times >= start)]
    win = t >= start
    max_area = float(np.max(sim.glottal_area[win]) * 1e6) if win.any() else math.nan
    nan = math.nan
    if len(opens) < 2:
        return PulseMetrics(nan, nan, nan, nan, nan, max_area, 0, (float(start), float(t[-1])))
    T0, T1 = opens[0], opens[-1]
    periods = np.diff(opens)
    sel = (t >= T0) & (t <= T1)
    ts, dW1, flow = t[sel], sim.dW1[sel], sim.flow[sel]
    open_q = positive_time(ts, dW1) / (T1 - T0)
    mean_flow = np.trapezoid(flow, ts) / (T1 - T0)
    skews, peaks = [], []
    for a, b in zip(opens[:-1], opens[1:]):
        c = closes[(closes > a) & (closes < b)]
        if len(c) == 0:
            continue
        seg = (t >= a) & (t <= c[0])
        if seg.sum() < 2:
            continue
        k = int(np.argmax(sim.flow[seg]))
        tmax = t[seg][k]
        skews.append((tmax - a) / (c[0] - a))
        peaks.append(sim.flow[seg][k])
    return PulseMetrics(
        f0_hz=float(1.0 / np.mean(periods)),
        open_quotient=float(open_q),
        mean_flow_lps=float(mean_flow * 1e3),
        peak_flow_lps=float(np.mean(peaks) * 1e3) if peaks else nan,
        pulse_skew=float(np.mean(skews)) if skews else nan,
        max_area_mm2=max_area,
        periods=int(len(periods)),
        window_s=(float(T0), float(T1)),
    )
