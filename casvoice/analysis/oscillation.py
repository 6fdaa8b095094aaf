"""F0 and the oscillation regime of a simulated glottis from ΔW1 itself (issue 9 §2).

:func:`casvoice.analysis.metrics.pulse_metrics` delimits periods by the *opening* events
(mode switches closed → open). With a narrow vocal tract the folds can oscillate without
the glottis ever closing (ΔW1 stays above ε), so there are no openings, F0 is NaN and a
sweep loses the point. :func:`analyse_oscillation` takes the periods from the signal ΔW1
instead, valid whether or not the glottis closes, and says which regime the oscillation is
in: periodic (with or without closure), period-k, quasi-periodic, irregular or steady.

Method (all over the analysis window t ≥ start, start half the run by default as in
``pulse_metrics``):

* Cycles are delimited by the upward crossings of the window mean of ΔW1, the crossing
  times linearly interpolated between samples. The vocal tract adds ripple (its formants)
  to ΔW1, which would cross the mean several times per cycle; a Schmitt trigger rejects it:
  a crossing counts only when ΔW1 goes from below mean − h to above mean + h, with
  h = :data:`HYSTERESIS` × the half range of ΔW1, and the crossing taken is the last one of
  the mean in that rise. Hysteresis rather than a low-pass filter: a filter would delay and
  deform the signal and make the crossing times depend on its cut-off, while hysteresis
  only decides which crossings count and leaves their times those of ΔW1 itself. In a
  periodic orbit every cycle has the same crossing, so the periods are exact, and when the
  glottis closes every cycle they agree with the periods between openings.
* Every Schmitt cycle is a cycle: it is one return of ΔW1 upwards through its mean, the
  Poincaré section a continuation of the orbit uses, so a period-2 orbit (a large and a
  small cycle in turn) reads period-2 at its cycle rate whatever the two cycles' shapes,
  and F0 does not halve where the family's second cycle weakens. Where the glottis closes
  in only some of the cycles, ``closes`` is False and the opening rate (one opening per
  repeat, :func:`~casvoice.analysis.metrics.pulse_metrics`) is a different convention: the
  thesis code's.
* Only where the cycles do not repeat does the autocorrelation of ΔW1 speak: it confirms
  the crossing period if it has a maximum of at least :data:`ACF_CONFIRM` within
  ±:data:`ACF_TOLERANCE` of the mean crossing period; otherwise (ripple beyond the
  hysteresis) F0 is 1/T_a, T_a the lag of its first maximum within 0.9 of the highest (if
  that is ≥ :data:`ACF_CONFIRM`; parabolically refined); no such maximum (noise): F0 is
  NaN.
* In a period-k orbit F0 is the frequency of the *basic cycle* (one crossing per cycle;
  what ``pulse_metrics`` counts where every cycle closes), taken over a whole number of repeats
  so that the short and long cycles balance; the whole pattern repeats at F0/k.

The regimes (:data:`REGIMES`), tested in this order:

* ``steady``: half range of ΔW1 below :data:`MIN_AMPLITUDE` or fewer than 3 crossings;
* ``periodic`` / ``periodic-no-closure``: the periods are constant to :data:`REPEAT_RTOL`
  (or to :data:`GRID_FRACTION` of the run's step, the jitter of its fixed grid)
  (and the per-cycle maximum and minimum of ΔW1 to :data:`EXTREMA_RTOL` of the range, or
  :data:`EXTREMA_GRID_FRACTION` of Δt/T), with / without
  ΔW1 ≤ ε in every cycle; k = 1;
* ``period-k``: the same holds, cycle by cycle, for the subsequence of every k-th cycle,
  for some k = 2 … :data:`MAX_K` (the smallest is reported) but not for k = 1;
* ``quasi-periodic``: a line spectrum of ΔW1 (Hann window) with a strong peak that is not
  at a rational multiple p/q (q ≤ :data:`MAX_Q`) of F0: two incommensurate frequencies;
* ``irregular``: anything else (chaos, noise, a transient still drifting).

Linear in the run length (vectorised NumPy: one pass for the crossings, ``reduceat`` for
the per-cycle extrema), apart from the FFTs of the autocorrelation and (only when the
cycles do not repeat) the spectrum, n log n.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: The regimes :func:`analyse_oscillation` reports.
REGIMES = (
    "periodic",
    "periodic-no-closure",
    "period-k",
    "quasi-periodic",
    "irregular",
    "steady",
)

#: Half width of the Schmitt trigger around the window mean, as a fraction of the half
#: range (max − min)/2 of ΔW1: ripple smaller than this cannot make a spurious cycle.
HYSTERESIS = 0.25
#: Below this half range (m) ΔW1 counts as constant (no oscillation).
MIN_AMPLITUDE = 1e-9
#: Periods are "the same" (periodic, period-k) to this, relative to their mean, or to
#: GRID_FRACTION of the time step, whichever is larger (see below).
REPEAT_RTOL = 1e-4
#: The engines' fixed grid jitters the period of a periodic orbit by a fraction of a step:
#: measured on set 2 of the straight tube (0.20 m, accurate scheme, feedback), the periods
#: spread by 4.4e-4 of their mean peak to peak (1.0 µs, 0.05 Δt) at Δt = 2e-5 s, unchanged
#: from 0.3 to 1.2 s (so not a transient), and by 9.0e-5 at Δt = 5e-6 s: numerical, not
#: physical. So do the per-cycle extrema: at 0.24 m, by 1.2e-3 of the range at 2e-5 s and
#: 2.8e-4 at 5e-6 s. A period repeats to GRID_FRACTION of a step, and the extrema to that
#: share of the range, when these exceed REPEAT_RTOL and EXTREMA_RTOL.
GRID_FRACTION = 0.25
#: The extrema's share: measured on set 2 at 1889 Pa, 0.27 m (deep contact, min ΔW1 =
#: −0.38 mm, λ = −80 1/s, so a stable orbit), 0.6 s past its transient, the per-cycle
#: maximum spreads by 2.0e-3 of the range and the minimum by 1.6e-3 with Δt/T = 6.4e-3 (0.31
#: and 0.25 of it), and the signal read irregular or period-4 … 8 at a quarter; half a
#: step's share keeps a margin of 1.6.
EXTREMA_GRID_FRACTION = 0.5
#: Per-cycle extrema of ΔW1 are "the same" to this, relative to its peak-to-peak range.
#: Looser than REPEAT_RTOL because measured: over the last 30 cycles of the periodic
#: "feedback" preset (thesis scheme, 0.5 s) the extrema spread by 1.0e-4 of the range
#: (numerical jitter), the periods by only 3.7e-5 of their mean.
EXTREMA_RTOL = 1e-3
#: Longest repeat looked for (period-k, k = 2 … MAX_K).
MAX_K = 8
#: Largest denominator q of a rational multiple p/q of F0 (quasi-periodicity test).
MAX_Q = 8
#: The autocorrelation must reach this (of its value at lag 0) to confirm a period ...
ACF_CONFIRM = 0.5
#: ... within this relative distance of the mean crossing period.
ACF_TOLERANCE = 0.15
#: A spectral peak is "strong" above this fraction of the highest peak (amplitude).
STRONG_PEAK = 0.1
#: The spectrum is a line spectrum (needed for quasi-periodic) when the main lobes of its
#: LINE_PEAKS highest peaks hold at least LINE_POWER of the power.
LINE_PEAKS, LINE_POWER = 32, 0.9


@dataclass(frozen=True)
class Oscillation:
    """F0 and regime of the oscillation of ΔW1 in the analysis window (issue 9 §2).

    f0_hz: fundamental frequency, 1/(mean period of the basic cycle) (Hz); NaN if steady or
        not confirmed by the autocorrelation (see the module docstring)
        (in period-k, the basic cycle: one crossing; the whole pattern repeats at F0/k)
    regime: one of :data:`REGIMES` (module docstring)
    k: cycles after which the pattern repeats: 1 periodic, 2 … 8 period-k, 0 otherwise
    closes: ΔW1 ≤ ε (params.eps, the flow cut-off) in every whole cycle of the window;
        False when there are no cycles (steady)
    min_dW1: smallest ΔW1 in the window (m)
    amplitude_m: half range (max − min)/2 of ΔW1 in the window (m)
    periods: the cycle lengths between successive upward crossings (s)
    spread: relative spread of the periods, std/mean (1; NaN with fewer than two)
    window_s: (start, end) of the analysed span (s)
    """

    f0_hz: float
    regime: str
    k: int
    closes: bool
    min_dW1: float
    amplitude_m: float
    periods: tuple
    spread: float
    window_s: tuple

    @property
    def no_oscillation(self) -> bool:
        """ΔW1 is (nearly) constant in the window: regime "steady"."""
        return self.regime == "steady"

    def to_dict(self) -> dict:
        """All fields as JSON values (lists for the tuples, None for NaN)."""
        d = asdict(self)
        d["periods"] = [float(p) for p in self.periods]
        d["window_s"] = [float(v) for v in self.window_s]
        d["no_oscillation"] = self.no_oscillation
        # JSON has no NaN: report missing values as None.
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def analyse_oscillation(sim, skip: float | None = None) -> Oscillation:
    """F0 and regime of ``sim`` (a :class:`casvoice.engines.Simulation`, or anything with
    ``t`` (s), ``dW1`` (m) and ``params.eps`` (m)) after ``skip`` seconds (default half the
    run, as :func:`~casvoice.analysis.metrics.pulse_metrics`). See the module docstring for
    the method. A decimated run (``simulate(every=K)``) is analysed on the samples it kept:
    the crossing times then carry the interpolation error of that coarser grid."""
    t = np.asarray(sim.t, dtype=float)
    start = t[0] + (0.5 * (t[-1] - t[0]) if skip is None else skip)
    i0 = int(np.searchsorted(t, start, side="left"))  # t[i0:] is t >= start
    t, y = t[i0:], np.asarray(sim.dW1, dtype=float)[i0:]
    window = (float(start), float(t[-1]) if len(t) else float(start))
    nan = math.nan
    if len(t) < 3:
        return Oscillation(nan, "steady", 0, False, nan, nan, (), nan, window)
    eps = float(sim.params.eps)
    lo, hi = float(np.min(y)), float(np.max(y))
    amp = 0.5 * (hi - lo)
    steady = Oscillation(nan, "steady", 0, False, lo, amp, (), nan, window)
    if not amp >= MIN_AMPLITUDE:  # also NaN
        return steady
    yc = y - np.mean(y)
    k_up, times = _crossings(t, yc, HYSTERESIS * amp)
    if len(times) < 3:
        return steady
    # the run's step (s): the grid's jitter sets how well a period can repeat
    step = float(getattr(sim, "dt", 0.0) or 0.0) * int(getattr(sim, "every", 1) or 1)
    cyc = _cycles(y, k_up, times, eps, amp, step)
    k = cyc["k"]
    if k:
        # The Schmitt cycles repeat (k ≤ MAX_K): each is one return of ΔW1 through its
        # mean, the Poincaré section's, so F0 is their rate and k their repeat, whatever
        # the cycles' shapes. (Until 2026-12-25 an autocorrelation below ACF_CONFIRM at one
        # cycle made every other crossing "ripple": set 1's feed-forward period-2 orbit read
        # periodic at half its cycle rate at 0.65–0.69 m and period-2 at 0.62–0.64 m.)
        f0 = 1.0 / cyc["T"]
        if k > 1:
            regime = "period-k"
        else:
            regime = "periodic" if cyc["closes"] else "periodic-no-closure"
    else:
        # Not repeating. The autocorrelation and the spectrum need a uniform grid (the
        # thesis scheme shortens the steps at the mode switches): linear interpolation onto
        # the mean step. The autocorrelation confirms the crossing rate, or gives its own
        # period where ripple beyond the hysteresis adds crossings; none: noise, F0 NaN.
        n = len(t)
        dt = (t[-1] - t[0]) / (n - 1)
        yu = np.interp(t[0] + dt * np.arange(n), t, yc)
        lag = _acf_period(_autocorrelation(yu), cyc["T"] / dt)
        if lag is None:
            f0 = 1.0 / cyc["T"]
        else:
            f0 = math.nan if math.isnan(lag) else 1.0 / (lag * dt)
        regime = "quasi-periodic" if _quasi_periodic(yu, dt, f0) else "irregular"
    periods = cyc["periods"]
    return Oscillation(
        f0_hz=float(f0),
        regime=regime,
        k=int(k),
        closes=cyc["closes"],
        min_dW1=lo,
        amplitude_m=amp,
        periods=tuple(float(p) for p in periods),
        spread=float(np.std(periods) / np.mean(periods)),
        window_s=window,
    )


def _cycles(y, k_up, times, eps, amp, step: float = 0.0) -> dict:
    """The cycles between successive crossings: ``periods`` (s), ``closes`` (every cycle
    reaches ε), the repeat ``k`` (:func:`_repeat`) and the mean basic period ``T`` (s), over
    a whole number of repeats in a period-k orbit (so that short and long cycles balance)."""
    periods = np.diff(times)
    # a cycle's samples: after its opening crossing, up to and including the next one
    starts = k_up + 1
    cmax = _segment_extremum(y, starts, np.maximum)
    cmin = _segment_extremum(y, starts, np.minimum)
    T = float(np.mean(periods))
    grid = step / T
    k = _repeat(periods, cmax, cmin, 2.0 * amp, max(REPEAT_RTOL, GRID_FRACTION * grid),
                max(EXTREMA_RTOL, EXTREMA_GRID_FRACTION * grid))
    m = (len(periods) // k) * k if k else len(periods)
    return {
        "periods": periods,
        "closes": bool(np.all(cmin <= eps)),
        "k": k,
        "T": float((times[m] - times[0]) / m),
    }


def _crossings(t, y, h):
    """Upward crossings of 0 by ``y`` that rise from below −h to above h (Schmitt trigger).

    Returns the sample indices k (y[k] ≤ 0 < y[k + 1]) and the interpolated times (s).
    """
    state = np.where(y > h, 1, np.where(y < -h, -1, 0))
    nz = np.flatnonzero(state)
    s = state[nz]
    # first sample above +h after a sample below −h: a rise through the band
    rise = nz[1:][(s[1:] == 1) & (s[:-1] == -1)]
    up = np.flatnonzero((y[:-1] <= 0) & (y[1:] > 0))
    # the last crossing of 0 before the rise ends (there is one: y goes from < −h to > h)
    k = up[np.searchsorted(up, rise, side="left") - 1]
    y0, y1 = y[k], y[k + 1]
    return k, t[k] + (t[k + 1] - t[k]) * (-y0 / (y1 - y0))


def _segment_extremum(y, starts, ufunc):
    """The extremum (``np.maximum`` or ``np.minimum``) of y over each [starts[i],
    starts[i + 1]), refined by the parabola through the extreme sample and its neighbours
    (so that it does not jitter with the sampling phase)."""
    n = np.diff(starts)
    ext = ufunc.reduceat(y[: starts[-1]], starts[:-1])  # the last segment ends at starts[-1]
    # first index of the extremum in each segment
    idx = np.arange(starts[0], starts[-1])
    hit = y[idx] == np.repeat(ext, n)
    first = np.minimum.reduceat(np.where(hit, idx, len(y)), starts[:-1] - starts[0])
    j = np.clip(first, 1, len(y) - 2)
    a, b, c = y[j - 1], y[j], y[j + 1]
    curv = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = b - (c - a) ** 2 / (8.0 * curv)
    # only a true interior extremum is refined (curvature of the right sign)
    ok = (first == j) & ((curv < 0) if ufunc is np.maximum else (curv > 0))
    return np.where(ok, vertex, ext)


def _repeat(periods, cmax, cmin, p2p, rtol: float = REPEAT_RTOL,
            etol: float = EXTREMA_RTOL) -> int:
    """The smallest k ≤ MAX_K such that, in every residue class of the cycles modulo k, the
    periods are constant to ``rtol`` of their mean and the per-cycle extrema to ``etol``
    of the peak-to-peak range, seen over at least two repeats; 0 if none."""
    T = np.mean(periods)
    for k in range(1, MAX_K + 1):
        if len(periods) < 2 * k:
            break
        if all(
            np.ptp(periods[r::k]) <= rtol * T
            and np.ptp(cmax[r::k]) <= etol * p2p
            and np.ptp(cmin[r::k]) <= etol * p2p
            for r in range(k)
        ):
            return k
    return 0


def _autocorrelation(y):
    """Normalised autocorrelation of y (mean removed) at lags 0 … n − 1 (samples), each lag
    averaged over its own overlap (unbiased), so periodic peaks do not shrink with the lag."""
    n = len(y)
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, size)
    r = np.fft.irfft(f * np.conj(f), size)[:n]
    r = r / (n - np.arange(n))
    return r / r[0]


def _acf_period(acf, lag):
    """None if the autocorrelation has a maximum ≥ ACF_CONFIRM within ACF_TOLERANCE of the
    crossing period ``lag`` (samples); else the lag (samples, parabolically refined) of its
    first maximum within 0.9 of the highest, if that is ≥ ACF_CONFIRM; else NaN."""
    # interior local maxima, up to half the window (longer lags average too few samples)
    r = acf[: len(acf) // 2]
    peaks = np.flatnonzero((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])) + 1
    # only after the first fall below ACF_CONFIRM: a wiggle of the central peak (a few
    # samples from lag 0) is no period (it gave 88 kHz for a slow, ragged oscillation)
    below = np.flatnonzero(r < ACF_CONFIRM)
    peaks = peaks[peaks > (below[0] if len(below) else len(r))]
    peaks = peaks[r[peaks] >= ACF_CONFIRM]
    if len(peaks) == 0:
        return math.nan
    if np.any(np.abs(peaks - lag) <= ACF_TOLERANCE * lag):
        return None
    # the first nearly-highest peak: the period, not a ripple (lower) or a multiple of it
    j = peaks[r[peaks] >= 0.9 * r[peaks].max()][0]
    a, b, c = r[j - 1], r[j], r[j + 1]
    curv = a - 2.0 * b + c
    return j + (0.5 * (a - c) / curv if curv < 0 else 0.0)


def _spectral_peaks(y, dt):
    """Frequencies (Hz, parabolically refined on the log amplitude) and amplitudes of the
    local maxima of the Hann-windowed spectrum of y, 8× zero-padded; and the bin width of
    the unpadded spectrum (Hz)."""
    n = len(y)
    size = 1 << (8 * n - 1).bit_length()
    a = np.abs(np.fft.rfft(y * np.hanning(n), size))
    j = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
    la, lb, lc = (np.log(np.maximum(a[i], 1e-300)) for i in (j - 1, j, j + 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(la - 2 * lb + lc < 0, 0.5 * (la - lc) / (la - 2 * lb + lc), 0.0)
    df = 1.0 / (size * dt)
    return (j + shift) * df, a[j], a, 1.0 / (n * dt), df


def _quasi_periodic(y, dt, f0) -> bool:
    """A line spectrum with a strong peak not at a rational multiple p/q (q ≤ MAX_Q) of F0.

    F0 is taken as the spectral peak nearest ``f0`` (or the highest peak if f0 is NaN), so
    that both frequencies of the ratio carry the same (small) peak-location error. A ratio
    counts as rational within half a bin of the unpadded spectrum (1/window length).
    """
    freqs, amps, spec, bin_hz, df = _spectral_peaks(y, dt)
    if len(freqs) < 2:
        return False
    # line spectrum: the main lobes (±2 bins for Hann) of the highest peaks hold the power
    top = np.argsort(amps)[::-1][:LINE_PEAKS]
    lobe = int(round(2 * bin_hz / df))
    centres = np.round(freqs[top] / df).astype(int)
    edges = np.clip(np.stack([centres - lobe, centres + lobe + 1]), 0, len(spec))
    marks = np.zeros(len(spec) + 1, dtype=int)
    np.add.at(marks, edges[0], 1)
    np.add.at(marks, edges[1], -1)
    in_lobe = np.cumsum(marks)[:-1] > 0
    power = spec**2
    if power[in_lobe].sum() < LINE_POWER * power.sum():
        return False
    strong = amps >= STRONG_PEAK * amps.max()
    fs, ref = freqs[strong], None
    if math.isfinite(f0):
        ref = freqs[strong][np.argmin(np.abs(fs - f0))]
    else:
        ref = freqs[np.argmax(amps)]
    others = fs[np.abs(fs - ref) > 2 * bin_hz]
    q = np.arange(1, MAX_Q + 1)
    # distance (Hz) of each peak to the nearest p/q · ref: for each q, |f − round(f q/ref) ref/q|
    dist = np.abs(others[:, None] - np.round(others[:, None] * q / ref) * ref / q)
    return bool(np.any(dist.min(axis=1) > 0.5 * bin_hz))
