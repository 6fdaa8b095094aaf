"""Pulse metrics of a simulated glottis (spec §7): F0, open quotient, mean flow, skew.

All metrics are taken over whole glottal periods, delimited by consecutive *opening*
instants (located mode switches closed → open) inside the analysis window.
"""

from __future__ import annotations

import inspect
import math
from array import array
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError
from ..glottis import STEP_OUTPUTS, narrow_opening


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


def positive_intervals(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per sample interval, the time during which y(t) > 0 (s), with linear interpolation at
    crossings."""
    t, y = np.asarray(t), np.asarray(y)
    y0, y1, dt = y[:-1], y[1:], np.diff(t)
    both = (y0 > 0) & (y1 > 0)
    cross = (y0 > 0) != (y1 > 0)
    frac = np.zeros_like(dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        f_cross = np.where(y0 > 0, y0 / (y0 - y1), y1 / (y1 - y0))
    frac[both] = 1.0
    frac[cross] = f_cross[cross]
    return frac * dt


def positive_time(t: np.ndarray, y: np.ndarray) -> float:
    """Time during which the sampled signal y(t) > 0, with linear interpolation at crossings (s)."""
    return float(np.sum(positive_intervals(t, y)))


def trapezoid_intervals(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per sample interval, the trapezoid rule's share of ∫ f dt (as ``np.trapezoid``)."""
    return np.diff(t) * (f[1:] + f[:-1]) / 2.0


#: What :func:`pulse_metrics` reads of a simulation.
_SIMULATION_FIELDS = ("t", "switch_times", "switch_to_open", "glottal_area", "flow", "dW1")


def pulse_metrics(sim, skip: float | None = None) -> PulseMetrics:
    """Metrics of ``sim`` (a :class:`casvoice.engines.Simulation`) after ``skip`` seconds.

    ``skip`` defaults to half the run, discarding the initial transient. Linear in the run
    length: the windows are index ranges of the (increasing) time grid found by bisection,
    and the per-period peaks one ``reduceat`` over them.
    """
    # looked up without evaluating: the area, flow and ΔW1 are computed properties
    missing = [n for n in _SIMULATION_FIELDS if inspect.getattr_static(sim, n, None) is None]
    if missing:
        raise ParameterError(
            "pulse_metrics takes a simulation (what casvoice.engines.simulate returns: t, "
            f"switch_times, switch_to_open, glottal_area, flow, dW1), got "
            f"{type(sim).__name__}"
            + ("" if len(missing) == len(_SIMULATION_FIELDS) else f" without {', '.join(missing)}")
        )
    if skip is not None and (
        isinstance(skip, bool)
        or not isinstance(skip, (int, float, np.integer, np.floating))
        or not math.isfinite(skip)
    ):
        raise ParameterError(
            f"skip = {skip!r} s must be a finite time from the run's start, or None (half the run)"
        )
    if getattr(sim, "every", 1) > 1:
        raise ParameterError(
            f"this run kept every {sim.every}th step only, and pulse metrics need every step: "
            "pass observe=PulseMetricsObserver(params, duration) to simulate and read its "
            "result(), or simulate with every=1"
        )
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
    lo = int(np.searchsorted(t, T0, side="left"))  # t[lo:hi] is T0 <= t <= T1
    hi = int(np.searchsorted(t, T1, side="right"))
    flow = sim.flow
    ts = t[lo:hi]
    open_q = positive_time(ts, sim.dW1[lo:hi]) / (T1 - T0)
    mean_flow = np.sum(trapezoid_intervals(ts, flow[lo:hi])) / (T1 - T0)
    skews, peaks = _opening_phases(t, flow, opens, closes)
    return _metrics(opens, open_q, mean_flow, peaks, skews, max_area)


def _metrics(opens, open_q, mean_flow, peaks, skews, max_area) -> PulseMetrics:
    nan = math.nan
    periods = np.diff(opens)
    return PulseMetrics(
        f0_hz=float(1.0 / np.mean(periods)),
        open_quotient=float(open_q),
        mean_flow_lps=float(mean_flow * 1e3),
        peak_flow_lps=float(np.mean(peaks) * 1e3) if len(peaks) else nan,
        pulse_skew=float(np.mean(skews)) if len(skews) else nan,
        max_area_mm2=max_area,
        periods=int(len(periods)),
        window_s=(float(opens[0]), float(opens[-1])),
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


class PulseMetricsObserver:
    """:func:`pulse_metrics` computed as the run goes, from every step: for decimated runs
    (``simulate(..., every=K, observe=observer)``), whose results no longer hold every step.

    Pass it as ``observe``; afterwards :meth:`result` gives the metrics that
    :func:`pulse_metrics` gives for the same run kept in full, with the same definitions
    (the same per-interval rules, :func:`positive_intervals` and :func:`trapezoid_intervals`)
    and up to rounding: the window's integrals are differences of running sums, the peaks
    the same first maxima. Memory (:meth:`memory_bytes`): ten numbers a glottal period and
    two a chunk, in flat arrays, and the steps near the window's start (whose exact place is
    known only at the end).

    params : the run's glottis parameters (g, A_o, h); duration : the run's duration (s);
    skip : as in :func:`pulse_metrics` (default half the run)
    """

    #: Numbers kept per opening: its time, the running sums at its window edges (left and
    #: right, two each) and its opening phase (start, closing, peak, peak time, samples).
    NUMBERS_PER_OPENING = 10
    #: Numbers kept per chunk: its first time and its largest area.
    NUMBERS_PER_CHUNK = 2
    #: The share of the run around the window's start whose samples (t, area) are kept.
    NEAR_START = 0.02

    def __init__(self, params, duration: float, skip: float | None = None):
        for name in ("g", "A_o", "h"):
            if not isinstance(getattr(params, name, None), (int, float, np.integer, np.floating)):
                raise ParameterError(
                    "PulseMetricsObserver takes the run's GlottisParameters (it reads g, A_o "
                    f"and h), got {type(params).__name__}"
                )
        if (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float, np.integer, np.floating))
            or not (math.isfinite(duration) and duration > 0)
        ):
            raise ParameterError(
                f"PulseMetricsObserver: duration = {duration!r} s must be "
                "the run's positive, finite duration"
            )
        if skip is not None and (
            isinstance(skip, bool)
            or not isinstance(skip, (int, float, np.integer, np.floating))
            or not 0 <= skip < duration
        ):
            raise ParameterError(
                f"PulseMetricsObserver: skip = {skip!r} s must lie in [0, "
                f"duration = {duration:g} s), or be None (half the run)"
            )
        self.rows = STEP_OUTPUTS
        self.g, self.A_o, self.h = params.g, params.A_o, params.h
        self.skip = skip
        self.duration = float(duration)
        self.t0 = None
        self.last = None  # (t, dW1, flow) of the last sample seen
        self.S = (0.0, 0.0)  # running ∫(ΔW1 > 0) dt and ∫ flow dt at the last sample
        # Per opening k (flat arrays, ten numbers an opening: a long decimated run keeps
        # them for every glottal period): its time, the running sums at its first t ≥ T (as
        # the start of a window) and at its last t ≤ T (as the end), NaN until seen.
        self.opens = array("d")
        self.left_p, self.left_q = array("d"), array("d")
        self.right_p, self.right_q = array("d"), array("d")
        self.pending: list[int] = []  # openings whose edges are not both seen yet
        self.phase = None  # [a, c, peak, t_peak, count] of the opening phase under way
        # the finished opening phases: start a, closing c, peak flow, its time, samples
        self.ph_a, self.ph_c, self.ph_peak = array("d"), array("d"), array("d")
        self.ph_t, self.ph_n = array("d"), array("d")
        self.chunk_t0, self.chunk_max = array("d"), array("d")  # every chunk's first t, max area
        self.near_start: list[tuple] = []  # (t, area) of the chunks around the window start

    def memory_bytes(self, steps: int, chunks: int, switches: int) -> float:
        """What observing a run of ``steps`` steps in ``chunks`` chunks with at most
        ``switches`` mode switches keeps (bytes): :attr:`NUMBERS_PER_OPENING` numbers an
        opening (half the switches), :attr:`NUMBERS_PER_CHUNK` a chunk (a quarter more for
        the arrays' growth), and the (t, area) samples of :attr:`NEAR_START` of the run and
        of the two chunks at its ends."""
        per_chunk = steps / max(chunks, 1)
        numbers = self.NUMBERS_PER_OPENING * (switches / 2 + 1) + self.NUMBERS_PER_CHUNK * chunks
        return 8.0 * (1.25 * numbers + 2 * (self.NEAR_START * steps + 2 * per_chunk))

    def _phase_done(self, ph) -> None:
        for arr, v in zip((self.ph_a, self.ph_c, self.ph_peak, self.ph_t, self.ph_n), ph):
            arr.append(v)

    def __call__(self, Yk) -> None:
        R = self.rows
        t = Yk[R["t"]]
        if not len(t):
            return
        d = narrow_opening(Yk[R["w11"]], Yk[R["w21"]], self.g)
        f = self.A_o * Yk[R["v_o"]]
        # Running sums at every sample of the chunk; te starts with the last sample before it.
        if self.last is None:
            self.t0 = float(t[0])
            te, de, fe, S0 = t, d, f, (0.0, 0.0)
        else:
            te, de, fe = (np.concatenate([[a], b]) for a, b in zip(self.last, (t, d, f)))
            S0 = self.S
        Sp = S0[0] + np.concatenate([[0.0], np.cumsum(positive_intervals(te, de))])
        Sq = S0[1] + np.concatenate([[0.0], np.cumsum(trapezoid_intervals(te, fe))])
        self.last = (float(t[-1]), float(d[-1]), float(f[-1]))
        self.S = (float(Sp[-1]), float(Sq[-1]))
        # the switches of this chunk, in time order
        sw = Yk[R["t_switch"]] >= 0
        touched = [self.phase] if self.phase is not None else []
        for T, to_open in zip(Yk[R["t_switch"], sw].tolist(), (Yk[R["mode"], sw] > 0.5).tolist()):
            if to_open:
                self.pending.append(len(self.opens))
                self.opens.append(T)
                for arr in (self.left_p, self.left_q, self.right_p, self.right_q):
                    arr.append(math.nan)
                if self.phase is not None and self.phase[1] is None:  # no closing: dropped
                    touched = [p for p in touched if p is not self.phase]
                self.phase = [T, None, -math.inf, math.nan, 0]
                touched.append(self.phase)
            elif self.phase is not None and self.phase[1] is None:
                self.phase[1] = T
        # the running sums where each pending opening's window edges fall: its first sample
        # with t ≥ T (as the start of a window) and its last with t ≤ T (as the end)
        for k in list(self.pending):
            T = self.opens[k]
            if math.isnan(self.left_p[k]):
                i = int(np.searchsorted(te, T, side="left"))
                if i < len(te):
                    self.left_p[k], self.left_q[k] = float(Sp[i]), float(Sq[i])
            if math.isnan(self.right_p[k]) and T <= te[-1]:
                i = int(np.searchsorted(te, T, side="right")) - 1
                self.right_p[k], self.right_q[k] = float(Sp[i]), float(Sq[i])
            if not (math.isnan(self.left_p[k]) or math.isnan(self.right_p[k])):
                self.pending.remove(k)
        # the opening phases: flow peak (first maximum) and sample count over a ≤ t ≤ c
        for ph in touched:
            a, c = ph[0], ph[1]
            i0 = int(np.searchsorted(t, a, side="left"))
            i1 = int(np.searchsorted(t, c, side="right")) if c is not None else len(t)
            if i1 > i0:
                j = i0 + int(np.argmax(f[i0:i1]))
                if f[j] > ph[2]:
                    ph[2], ph[3] = float(f[j]), float(t[j])
                ph[4] += i1 - i0
            if c is not None and t[-1] >= c:  # every sample up to the closing is in
                self._phase_done(ph)
                if ph is self.phase:
                    self.phase = None
        # the largest area: per chunk, and every sample near where the window may start
        area = self.h * np.maximum(d, 0.0)
        self.chunk_t0.append(float(t[0]))
        self.chunk_max.append(float(np.max(area)))
        centre = self.t0 + (0.5 * self.duration if self.skip is None else self.skip)
        margin = self.NEAR_START / 2 * self.duration
        if t[-1] >= centre - margin and t[0] <= centre + margin:
            self.near_start.append((t.copy(), area))

    def result(self) -> PulseMetrics:
        """The metrics of the run observed (call after it ends)."""
        nan = math.nan
        if self.last is None:
            raise ValueError("PulseMetricsObserver saw no step: pass it to simulate(observe=)")
        t_end = self.last[0]
        start = self.t0 + (0.5 * (t_end - self.t0) if self.skip is None else self.skip)
        chunk_t0, chunk_max = np.asarray(self.chunk_t0), np.asarray(self.chunk_max)
        cands = chunk_max[chunk_t0 >= start].tolist()
        for t, area in self.near_start:
            sel = area[t >= start]
            if len(sel):
                cands.append(float(np.max(sel)))
        max_area = max(cands) * 1e6 if cands and start <= t_end else nan
        all_opens = np.asarray(self.opens)
        ks = np.flatnonzero(all_opens >= start)
        opens = all_opens[ks]
        if len(opens) < 2:
            return PulseMetrics(nan, nan, nan, nan, nan, max_area, 0, (float(start), t_end))
        T0, T1 = opens[0], opens[-1]
        end = (self.S[0], self.S[1])

        def edge(p, q, k):  # NaN: the edge was not reached, so the run's end
            return end if math.isnan(p[k]) else (p[k], q[k])

        lo = edge(self.left_p, self.left_q, ks[0])
        hi = edge(self.right_p, self.right_q, ks[-1])
        open_q = (hi[0] - lo[0]) / (T1 - T0)
        mean_flow = (hi[1] - lo[1]) / (T1 - T0)
        a, c = np.asarray(self.ph_a), np.asarray(self.ph_c)
        done = (T0 <= a) & (a < T1) & (np.asarray(self.ph_n) >= 2)
        peaks = np.asarray(self.ph_peak)[done]
        skews = (np.asarray(self.ph_t)[done] - a[done]) / (c[done] - a[done])
        return _metrics(opens, open_q, mean_flow, peaks, skews, max_area)
