"""Glottal closure and opening instants (GCI, GOI) of a glottal flow (issue 10 §2).

The same detector serves a flow recovered from a recording (:func:`casvoice.analysis.speech.
speech_iaif`) and a model's flow (:func:`glottal_instants` with ``f0=None``), so that a
quotient measured on either means the same thing.

GCI (after SEDREAMS, Drugman & Dutoit 2009, Interspeech, 1779–1782; Drugman et al. 2012,
IEEE TASLP 20, 994): per voiced run, the *mean-based signal* of the flow derivative — its
moving average under a Blackman window of 1.75 T0, T0 the run's median period — oscillates
once per period, its minimum near the closure; each interval between two consecutive maxima
of it holds one GCI, the most negative sample of the flow derivative d there (SEDREAMS takes
the peak of the LP residual; on the recovered source the derivative itself is the excitation).
The instant and the peak −d_peak are refined by a parabola through the three samples around
it. The derivative is the one-step difference (U[n+1] − U[n]) fs, placed at n + ½.

Pulses: pulse k spans [b_k, b_{k+1}], b_k the minimum between GCI k−1 and GCI k (in the
closed phase) of the flow under a 1 ms running median; its baseline is the line through
that median flow at b_k and b_{k+1} (the recovered flow drifts). The median drops an
inverse filter's undershoot just after each closure (narrower than 1 ms; IAIF leaves one on
the model's own radiated pressure), which would otherwise be taken for the closed phase and
put the GOI right after the GCI; on a flat or monotone closed phase it changes nothing. The
pulse's AC amplitude f_ac is the largest flow above that baseline, its peak instant the
maximum (parabola-refined), its period T = (GCI_{k+1} − GCI_{k−1})/2. A pulse is
kept when both neighbouring GCIs exist in the same run and the two periods differ by less
than a factor 1.5 (no missed or extra closure).

GOI: where the flow leaves its baseline. Near the opening an LF or Fant flow grows like
(t − t_o)², so √(U − baseline) is nearly linear in t: through the last upward crossings of
10 % and 30 % of f_ac before the peak, t_o = (t₁√0.3 − t₂√0.1)/(√0.3 − √0.1) (a level
crossing of the AC flow, as the quasi-open quotient's 50 % level, Dromey et al. 1992, J.
Voice 6, 44, extrapolated to zero), and never before b_k (a pulse rising straight from
its minimum, with no closed phase, would otherwise give OQ > 1). On LF pulses with tp/T in
0.3–0.5 and te/T in 0.45–0.7 it lands within 1.2 % of T of the LF opening t = 0, so that the open quotient
(GCI − GOI)/T estimates the LF's OQ = te/T0 (Fant 1995, STL-QPSR 36(2–3), 119). It is *not*
the model's ``open_quotient`` of :mod:`casvoice.analysis.metrics` (glottal area > 0), which
also counts the return phase after te.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal

from ..errors import ParameterError
from .voicing import Voicing, voicing

#: Levels (fractions of f_ac) of the rising-edge crossings the GOI is extrapolated from.
GOI_LEVELS = (0.1, 0.3)
#: Width (s) of the running median the closed-phase baseline is read from.
BASELINE_MEDIAN_S = 1e-3


@dataclass
class GlottalInstants:
    """Per pulse (arrays of equal length, times in s from the first sample):

    gci_s, goi_s: closure and opening instants; peak_s: the flow's peak; period_s: T;
    f_ac: AC flow amplitude (flow units); d_peak: −(the derivative at the GCI) (flow units
    per s, > 0); qoq_time_s: the time the flow is above 50 % of f_ac; fs: Hz;
    all_gci_s: every GCI found (also at the runs' ends, where no whole pulse is).
    """

    gci_s: np.ndarray
    goi_s: np.ndarray
    peak_s: np.ndarray
    period_s: np.ndarray
    f_ac: np.ndarray
    d_peak: np.ndarray
    qoq_time_s: np.ndarray
    all_gci_s: np.ndarray
    fs: float

    def __len__(self) -> int:
        return len(self.gci_s)


def _parabola(y, k):
    """Vertex offsets (|δ| ≤ ½) and values of the parabolas through y[k−1], y[k], y[k+1]."""
    a, b, c = y[k - 1], y[k], y[k + 1]
    den = a - 2 * b + c
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(den != 0, 0.5 * (a - c) / den, 0.0)
    d = np.clip(d, -0.5, 0.5)
    return d, b - 0.25 * (a - c) * d


def _segment_argext(y, lo, hi, maximum=False):
    """Index of the extreme of y in each [lo_j, hi_j) (non-empty, disjoint, increasing)."""
    z = -y if maximum else y
    lens = hi - lo
    seg = np.repeat(np.arange(len(lo)), lens)
    first = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(int)
    idx = np.arange(lens.sum()) - np.repeat(first - lo, lens)
    order = np.lexsort((idx, z[idx], seg))  # per segment, the smallest value, first index
    return idx[order[first]]


def running_median(flow, fs, width_s: float = BASELINE_MEDIAN_S):
    """The flow under a running median of ``width_s`` (an odd number of samples, at least
    3); a median keeps monotone stretches and steps where they are."""
    n = max(int(round(width_s * fs)) // 2 * 2 + 1, 3)
    return ndimage.median_filter(flow, size=n, mode="nearest")


def _runs(voiced):
    """(first, last) frame indices of the runs of True in ``voiced``."""
    v = np.concatenate([[False], np.asarray(voiced, bool), [False]])
    dv = np.diff(v.astype(int))
    return np.flatnonzero(dv == 1), np.flatnonzero(dv == -1) - 1


def _gci_in_run(d, fs, t0, min_t0):
    """GCI sample indices (of the derivative d) and refined positions in one run."""
    L = max(int(round(1.75 * t0 * fs)) | 1, 3)
    w = np.blackman(L)
    m = signal.oaconvolve(d, w / w.sum(), mode="same")
    peaks, _ = signal.find_peaks(m, distance=max(int(0.5 * min_t0 * fs), 1))
    if len(peaks) < 2:
        return np.array([], dtype=int)
    k = _segment_argext(d, peaks[:-1], peaks[1:])
    return k[(k > 0) & (k < len(d) - 1)]


def glottal_instants(flow, fs: float, f0=None) -> GlottalInstants:
    """GCIs, GOIs and the per-pulse quantities of the glottal ``flow`` sampled at ``fs`` Hz
    (see the module text).

    f0 : the periods' guide — a :class:`casvoice.analysis.voicing.Voicing` of the signal
        (its voiced runs are analysed, each with its median F0), a number (Hz; the whole
        signal is one run), or ``None``: YIN (:func:`~casvoice.analysis.voicing.voicing`) on
        the flow itself, for a model's flow.
    """
    flow = np.asarray(flow, dtype=float)
    if len(flow) < 8:
        raise ParameterError(f"a flow of {len(flow)} samples has no glottal cycle")
    if f0 is None:
        f0 = voicing(flow, fs)
    if isinstance(f0, Voicing):
        first, last = _runs(f0.voiced)
        frame = int(round(f0.frame_s * fs))
        starts = np.round(f0.t_s * fs).astype(int) - frame // 2
        spans = [
            (max(starts[a], 0), min(starts[b] + frame, len(flow)), f0.f0_hz[a : b + 1])
            for a, b in zip(first, last)
        ]
    else:
        f = float(f0)
        if not 0 < f < fs / 2:
            raise ParameterError(f"F0 must lie in (0, fs/2), got {f:g} Hz")
        spans = [(0, len(flow), np.array([f]))]
    d = np.diff(flow) * fs  # at n + ½
    gci_idx, run_id = [], []
    for r, (lo, hi, f0s) in enumerate(spans):
        t0 = 1.0 / float(np.median(f0s))
        if hi - lo - 1 < 3 * t0 * fs:
            continue
        k = _gci_in_run(d[lo : hi - 1], fs, t0, 1.0 / float(np.max(f0s))) + lo
        gci_idx.append(k)
        run_id.append(np.full(len(k), r))
    k = np.concatenate(gci_idx) if gci_idx else np.array([], dtype=int)
    run = np.concatenate(run_id) if run_id else np.array([], dtype=int)
    if len(k):
        # voiced runs a frame or two apart overlap by most of a frame, and a closure there
        # is found by both: keep each once, in order (the pulses need increasing closures)
        order = np.argsort(k, kind="stable")
        k, run = k[order], run[order]
        f_top = max(float(np.max(f0s)) for _, _, f0s in spans)
        keep = np.concatenate([[True], np.diff(k) >= 0.25 * fs / f_top])
        k, run = k[keep], run[keep]
    delta, dmin = _parabola(d, k) if len(k) else (np.array([]), np.array([]))
    gci = (k + 0.5 + delta) / fs
    return _pulses(flow, fs, k, gci, -dmin, run)


def _pulses(flow, fs, k, gci, d_peak, run) -> GlottalInstants:
    empty = np.array([])
    if len(k) < 3:
        return GlottalInstants(*([empty] * 7), gci, fs)
    # pulse j has closure k[j], j = 1 … len − 2; its neighbours in the same run
    j = np.arange(1, len(k) - 1)
    p0, p1 = k[j] - k[j - 1], k[j + 1] - k[j]
    ok = (
        (run[j - 1] == run[j])
        & (run[j + 1] == run[j])
        & (np.maximum(p0, p1) < 1.5 * np.minimum(p0, p1))
    )
    # closed-phase minima between consecutive closures (indices into flow; d[k] is k→k+1),
    # of the flow under a running median (module text): an inverse filter's undershoot at
    # the closure is narrower than the window and drops out
    fm = running_median(flow, fs)
    b = _segment_argext(fm, k[:-1] + 1, k[1:] + 1)
    j = j[ok]
    if len(j) == 0:
        return GlottalInstants(*([empty] * 7), gci, fs)
    lo, hi = b[j - 1], b[j]  # pulse j spans flow[lo … hi]
    period = (gci[j + 1] - gci[j - 1]) / 2
    n = hi - lo + 1
    seg = np.repeat(np.arange(len(j)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    idx = np.arange(n.sum()) - np.repeat(first, n) + np.repeat(lo, n)
    u0, u1 = fm[lo], fm[hi]
    frac = (idx - np.repeat(lo, n)) / np.repeat(hi - lo, n)
    y = flow[idx] - (np.repeat(u0, n) + frac * np.repeat(u1 - u0, n))  # above the baseline
    pk_local = _segment_argext(y, first, first + n, maximum=True)
    f_ac = y[pk_local]
    pk_local = np.clip(pk_local, first + 1, first + n - 2)
    dp, vp = _parabola(y, pk_local)
    f_ac = np.maximum(f_ac, vp)
    pk_idx = idx[pk_local]
    with np.errstate(invalid="ignore", divide="ignore"):
        yn = y / np.repeat(np.where(f_ac > 0, f_ac, np.nan), n)  # 0: the baseline, 1: the peak
    # the QOQ time: above 50 % of f_ac, with linear interpolation at the crossings
    a, c = yn[:-1] - 0.5, yn[1:] - 0.5
    same = seg[:-1] == seg[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        part = np.where((a > 0) & (c > 0), 1.0, np.where(a > 0, a / (a - c), c / (c - a)))
    part = np.where(((a > 0) | (c > 0)) & same, part, 0.0)
    qoq_time = np.bincount(seg[:-1], weights=part, minlength=len(j)) / fs
    # GOI: the last upward crossings of the two levels before the peak
    rising = same & (idx[:-1] < np.repeat(pk_idx, n)[:-1])
    times = []
    for level in GOI_LEVELS:
        up = rising & (yn[:-1] < level) & (yn[1:] >= level)
        pos = np.flatnonzero(up)
        last = np.full(len(j), -1)
        np.maximum.at(last, seg[pos], pos)
        okc = last >= 0
        lc = np.maximum(last, 0)
        t_cross = idx[lc] + (level - yn[lc]) / (yn[lc + 1] - yn[lc])
        times.append(np.where(okc, t_cross / fs, np.nan))
    s1, s2 = np.sqrt(GOI_LEVELS)
    goi = (times[0] * s2 - times[1] * s1) / (s2 - s1)
    # the extrapolation cannot reach before the closed phase's minimum (a pulse with no
    # closed phase, rising from its minimum, would otherwise give OQ > 1)
    goi = np.maximum(goi, lo / fs)
    keep = np.isfinite(goi) & (f_ac > 0)  # a pulse without a rising edge is left out
    return GlottalInstants(
        gci_s=gci[j][keep],
        goi_s=goi[keep],
        peak_s=((pk_idx + dp) / fs)[keep],
        period_s=period[keep],
        f_ac=f_ac[keep],
        d_peak=d_peak[j][keep],
        qoq_time_s=qoq_time[keep],
        all_gci_s=gci,
        fs=fs,
    )
