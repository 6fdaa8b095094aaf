"""The electroglottograph (EGG) as an independent truth for the acoustic glottal instants.

An EGG measures vocal-fold contact (here "positive = contact": higher is more contact). Its
derivative dEGG has a sharp positive peak at each glottal closure (GCI) and a weaker,
broader negative peak at each opening (GOI).

Steps of :func:`egg_analysis` (after the DECOM method of Henrich, d'Alessandro, Doval &
Castellengo 2004, JASA 115(3), 1321–1332):

* Drift: a zero-phase high-pass (2nd-order Butterworth, forward and backward) at
  :data:`HIGHPASS_HZ` (20 Hz, at most fmin/3) removes the slow component of larynx
  movement, which is often larger than the vocal folds' own signal.
* Noise: a Gaussian smoothing of σ = :data:`CLOSURE_SMOOTH_S` (0.08 ms; −3 dB at 1.7 kHz).
  An EGG holds little above 1–2 kHz, but its electronics add broadband noise (the raw dEGG
  of Praat's ``aaaa02.wav`` is noise from peak to peak). A Gaussian is zero-phase, so a
  symmetric peak stays where it is, and has no negative lobes, so a closure peak leaves no
  dip beside it (with a 4th-order Butterworth low-pass of 1.5–3 kHz instead, 17–18 % of
  ``aaaa02``'s openings were found in its ringing beside the next closure, OQ < 0.3; 1.4 %
  with this Gaussian).
* dEGG: the central difference (x[n+1] − x[n−1]) fs/2, at sample n (no half-sample shift).
* Polarity: the closure peaks are sharper and larger than the opening ones, so the dEGG
  of a positive-contact EGG is skewed to the positive side (skewness +2.9 and +3.9 on the
  two EGG recordings). With ``polarity="auto"`` a dEGG of negative skewness is taken as an
  inverted recording ("contact = down", as many devices record): it is flipped and a note
  says so.
* Closures: the local maxima of dEGG above both :data:`PEAK_THRESHOLD` (0.3) of the local
  peak level (the largest dEGG within ±1/fmin) and :data:`NOISE_SIGMAS` (4) robust
  standard deviations of the dEGG (1.4826 × its median absolute deviation; most of a
  cycle's dEGG is near zero, so this is about the noise: the peaks of smoothed white noise
  exceed it less than once a second, too rarely to make cycles in silence; the weakest
  closures of ``aaaa02`` lie just above it, and 5 would lose 3 of its 792 cycles), and
  standing out of the dips beside them by half that height; refined by a parabola through
  three samples. An EGG whose derivative is nearly sinusoidal (breathy or falsetto
  phonation with no clear closure) has no such peaks: the dEGG method cannot analyse it
  (Henrich et al. 2004; Herbst 2004, KTH) and it is refused.
* Double closure peaks (two peaks of the same sign within one closure, as a closure
  travelling along the folds makes): peaks closer than max(:data:`DOUBLE_PEAK_S`,
  :data:`DOUBLE_PEAK_FRACTION` × the median period) = max(0.5 ms, 10 % of T), and never
  more than half the shortest period, are one event, at the *main* (larger) peak. DECOM
  takes the main peak or, for imprecise peaks, the first or the mean of the two; the main
  one is taken here because it is the fastest increase of contact, the instant at which the
  flow is cut off most abruptly, which is what an acoustic GCI (the negative peak of the
  flow derivative) marks; the first or the mean would follow the smaller, partial contact.
  A note counts them. Closures closer than 1/fmax keep the larger one.
* Cycles: cycle k runs from GCI k to GCI k+1 (period T_k ≤ 1/fmin); it is kept when it has
  a neighbour cycle and its period is within a factor :data:`PERIOD_RATIO` (1.5) of each
  neighbour's (a missed or an extra closure changes a period by a factor of about 2).
* Opening: the main negative peak of the dEGG between GCI k and GCI k+1 (5 % of T_k away
  from both), parabola-refined, on the EGG smoothed by σ = :data:`OPENING_SMOOTH_S`
  (0.15 ms, −3 dB at 0.9 kHz) instead: the folds part more slowly than they close, so an
  opening peak is broad (≥ 0.5 ms) and stays in place, while the noise and the narrow
  wiggles that otherwise decide which sample of a broad opening is the lowest average out.
  On ``aaaa02``, whose contact falls slowly through most of the cycle, the interquartile
  range of OQ narrows from 0.59–0.65 (with the closures' smoothing) to 0.61–0.65, and the
  openings found right before the next closure (OQ < 0.3) fall from 1.4 % to 0.3 % of the
  cycles. A cycle whose lowest dEGG lies at the edge of that span (the contact falls until
  the next closure: no opening peak) has no GOI (NaN), and a note counts it.
* Open quotient (DECOM): OQ_k = (GCI_{k+1} − GOI_k)/T_k.
* Contact quotient by a criterion level (Rothenberg & Mahshie 1988, J. Speech Hear. Res.
  31, 421; Orlikoff 1991, J. Speech Hear. Res. 34, 1066): per cycle, the level is at the
  criterion's fraction of the cycle's peak-to-peak amplitude above its minimum (of the
  smoothed EGG from GCI k to GCI k+1), and CQ_k is the share of that span the EGG spends
  above it (linear interpolation at the crossings; both ends lie on rising edges, above the
  level, so the cut through the next cycle's rise adds what it removes from this one's).
  Criteria (:data:`CRITERIA`): ``"25%"``, ``"35%"`` and Howard's ``"3:7"`` (Howard 1995,
  J. Voice 9, 163: the level divides the amplitude 3:7, 30 % above the minimum; Howard's
  hybrid takes the contacting instant at the dEGG peak instead, which this criterion-level
  version does not), ``"N%"``, or a fraction in (0, 1). CQ ≈ 1 − OQ only roughly: the
  level crossings lie within the edges, the dEGG peaks at their steepest points.

Not an EGG (:func:`looks_like_egg`, and the :class:`~casvoice.errors.DataFileError` of
:func:`egg_analysis`), checked in this order:

* flat: at most 3 distinct sample values (a disconnected channel: ±1 code around a level);
* clipped: more than :data:`~casvoice.analysis.audio.CLIP_LIMIT` (10 %, the limit of
  :mod:`casvoice.analysis.audio`) of the samples at full scale — the extreme codes (±1) of
  an integer array, |x| ≥ 0.999 of a float array in [−1, 1], or within 0.1 % of the peak of
  one beyond it;
* fewer than 3 whole cycles, when the closure peaks found are regular (at least half of
  the intervals between them form kept cycles) or too few to tell (at most 3 closures);
* else, with fewer than 3 cycles: speech (or an EGG without clear closures) when YIN
  (:func:`~casvoice.analysis.voicing.voicing`) finds the channel periodic, aperiodic when
  it does not (white noise, no voicing);
* speech rather than EGG: an EGG is a smooth waveform with one maximum per cycle, the
  contact, while a microphone's signal rings at its formants, several times per cycle.
  Measured: the number of maxima of the smoothed signal per cycle (GCI k to GCI k+1) that
  stand out of their surroundings by :data:`MAXIMA_PROMINENCE` (10 %) of the cycle's
  peak-to-peak amplitude, mean over the cycles: 1.00–1.10 on the EGG channels of Praat's
  ``aaaa02.wav`` and ``s_egg_test.wav`` (a noise wiggle or a knee now and then), 2.1–5.2 on
  their microphone channels and on the two CMU ARCTIC excerpts of ``tests/data``; above
  :data:`SPEECH_MAXIMA` (1.5) the channel is refused as speech. Two other measures do not
  separate them: the share of spectral energy above 1.5 kHz (0.05–0.06 on ``aaaa02``'s EGG,
  its broadband noise; 0.04–0.08 on its microphone, an /a/ holding most of its energy below
  1.5 kHz) and the share of each cycle's dEGG energy at its closure (0.8 on the real EGGs,
  0.35–0.56 on the microphones, but 0.58 on an EGG with a double closure). A voice of a
  high F0 and a low first formant (a sung /u/ near 300 Hz) rings less than once per cycle
  and would pass: give the EGG channel.

Delay (:func:`egg_delay`) and comparison (:func:`compare_with_egg`): the sound reaches a
microphone later than the contact changes (≈ 0.5 ms through the tract, then ≈ 0.6–0.9 ms
through 20–30 cm of air), so acoustic instants are compared with the EGG's after removing
their median delay.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, signal

from ..errors import DataFileError, ParameterError
from .audio import CLIP_LIMIT
from .gci import _parabola
from .metrics import positive_intervals
from .voicing import voicing

__all__ = [
    "CRITERIA",
    "EggAnalysis",
    "compare_with_egg",
    "contact_criterion",
    "egg_analysis",
    "egg_delay",
    "looks_like_egg",
]

#: Named contact-quotient criteria: the level's fraction of the cycle's peak-to-peak
#: amplitude above its minimum.
CRITERIA = {"25%": 0.25, "35%": 0.35, "3:7": 0.3}
#: Corner of the zero-phase high-pass that removes the drift (Hz; at most fmin/3).
HIGHPASS_HZ = 20.0
#: σ of the Gaussian smoothing of the EGG for the closures and the contact quotient (s).
CLOSURE_SMOOTH_S = 0.08e-3
#: σ of the Gaussian smoothing of the EGG for the openings (s).
OPENING_SMOOTH_S = 0.15e-3
#: A closure peak exceeds this fraction of the local peak level of the dEGG ...
PEAK_THRESHOLD = 0.3
#: ... and this many robust standard deviations of the dEGG.
NOISE_SIGMAS = 4.0
#: Two peaks closer than the larger of these (s; fraction of the period) are one event.
DOUBLE_PEAK_S = 0.5e-3
DOUBLE_PEAK_FRACTION = 0.1
#: Largest ratio between the periods of a kept cycle and of its neighbours.
PERIOD_RATIO = 1.5
#: Mean number of maxima per cycle above which a channel is speech, not an EGG ...
SPEECH_MAXIMA = 1.5
#: ... counting the maxima that stand out by this fraction of the cycle's peak-to-peak.
MAXIMA_PROMINENCE = 0.1
#: Fewest whole cycles analysed.
MIN_CYCLES = 3


@dataclass
class EggAnalysis:
    """Per whole cycle k (arrays of equal length; times in s from the first sample):

    gci_s: its closure (GCI k); goi_s: its opening (NaN where it has no opening peak);
    period_s: GCI k+1 − GCI k; oq: (GCI k+1 − GOI k)/T_k; cq: the contact quotient at the
    criterion level. criterion: its name (``"35%"``, ``"3:7"``, …); level: its fraction of
    the peak-to-peak amplitude; polarity: +1 (as recorded) or −1 (flipped); flipped: whether
    ``polarity="auto"`` flipped it; all_gci_s: every closure found (s; also those of cycles
    left out), for :func:`egg_delay`; fs: Hz; notes: what was found and done.
    """

    gci_s: np.ndarray
    goi_s: np.ndarray
    period_s: np.ndarray
    oq: np.ndarray
    cq: np.ndarray
    criterion: str
    level: float
    polarity: int
    flipped: bool
    all_gci_s: np.ndarray
    fs: float
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.gci_s)

    @property
    def f0_hz(self) -> float:
        """F0 (Hz): 1 / the median period."""
        return float(1.0 / np.median(self.period_s))

    def summary(self) -> dict:
        """For JSON: ``{"gci_s", "goi_s", "oq": {"median", "q1", "q3", "per_cycle"}, "cq":
        {"criterion", "median", "q1", "q3"}, "polarity": "positive" | "inverted", "f0_hz",
        "cycles"}`` (s, quotients 0 … 1, Hz; None where a value is missing)."""
        return {
            "gci_s": _floats(self.gci_s),
            "goi_s": _floats(self.goi_s),
            "oq": {**_quartiles(self.oq), "per_cycle": _floats(self.oq)},
            "cq": {"criterion": self.criterion, **_quartiles(self.cq)},
            "polarity": "positive" if self.polarity > 0 else "inverted",
            "f0_hz": self.f0_hz,
            "cycles": len(self),
        }


def _floats(v) -> list:
    """A list of floats for JSON (None for NaN)."""
    return [float(x) if np.isfinite(x) else None for x in np.asarray(v, dtype=float)]


def _quartiles(v) -> dict:
    """``{"median", "q1", "q3"}`` of the finite values of v (None if there are none)."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3)}


def contact_criterion(criterion) -> tuple[str, float]:
    """(name, level) of a contact-quotient criterion given by name (:data:`CRITERIA`, or
    ``"N%"``) or as a fraction in (0, 1); :class:`ParameterError` otherwise."""
    if isinstance(criterion, str):
        key = criterion.strip().replace(" ", "")
        if key in CRITERIA:
            return key, CRITERIA[key]
        if key.endswith("%"):
            try:
                level = float(key[:-1]) / 100.0
            except ValueError:
                level = float("nan")
            if 0 < level < 1:
                return f"{100 * level:g}%", level
        raise ParameterError(
            f"unknown contact-quotient criterion {criterion!r}: give one of "
            f"{', '.join(CRITERIA)}, a percentage such as '50%', or a fraction in (0, 1)"
        )
    if isinstance(criterion, bool) or not isinstance(criterion, (int, float, np.number)):
        raise ParameterError(f"the criterion must be a name or a fraction, got {criterion!r}")
    level = float(criterion)
    if not 0 < level < 1:
        raise ParameterError(
            f"the contact-quotient level {level:g} (a fraction of the cycle's peak-to-peak "
            "amplitude above its minimum) must lie in (0, 1), e.g. 0.35"
        )
    return f"{100 * level:g}%", level


def _check_options(fs, fmin, fmax, polarity) -> None:
    for name, v in (("fs", fs), ("fmin", fmin), ("fmax", fmax)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float, np.number))
            or not (np.isfinite(v) and v > 0)
        ):
            raise ParameterError(f"{name} = {v!r} Hz must be a positive finite number")
    if not fmin < fmax:
        raise ParameterError(f"fmin = {fmin:g} Hz must lie below fmax = {fmax:g} Hz")
    if fmax > fs / 8:
        raise ParameterError(
            f"fmax = {fmax:g} Hz is too high for fs = {fs:g} Hz: a cycle needs at least 8 "
            f"samples (fmax ≤ fs/8 = {fs / 8:g} Hz); give a lower fmax or a higher rate"
        )
    if isinstance(polarity, bool) or polarity not in ("auto", 1, -1):
        raise ParameterError(f"polarity must be 'auto', +1 or -1, got {polarity!r}")


def _full_scale_share(x: np.ndarray) -> float:
    """Share of the samples at full scale (module text)."""
    if x.dtype.kind in "iu":
        info = np.iinfo(x.dtype)
        return float(np.mean((x <= info.min + 1) | (x >= info.max - 1)))
    a = np.abs(x)
    return float(np.mean(a >= 0.999 * max(float(np.max(a)), 1.0)))


def _screen(x: np.ndarray) -> None:
    """A flat, clipped or non-finite channel: :class:`DataFileError`."""
    if x.ndim != 1:
        raise ParameterError(f"the EGG must be one channel (a 1-D array), got shape {x.shape}")
    if x.dtype.kind not in "iuf":
        raise DataFileError(f"the EGG channel holds {x.dtype} values, not samples")
    if x.dtype.kind == "f" and not np.all(np.isfinite(x)):
        raise DataFileError("the EGG channel holds NaN or infinite samples")
    distinct = len(np.unique(x))
    if distinct <= 3:
        raise DataFileError(
            f"the EGG channel is flat, no signal: {distinct} distinct sample value"
            f"{'s' if distinct > 1 else ''} (at least 4 needed); check the electrodes and "
            "the channel number"
        )
    share = _full_scale_share(x)
    if share > CLIP_LIMIT:
        raise DataFileError(
            f"the EGG channel is clipped: {100 * share:.1f} % of its samples are at full "
            f"scale (more than {100 * CLIP_LIMIT:.0f} % is refused); record it with a lower "
            "gain"
        )


def _smoothed(y: np.ndarray, fs: float, sigma_s: float) -> np.ndarray:
    """y under a Gaussian of σ = ``sigma_s`` (s)."""
    return ndimage.gaussian_filter1d(y, sigma_s * fs, mode="nearest")


def _closures(d: np.ndarray, fs: float, fmin: float, fmax: float) -> tuple[np.ndarray, int]:
    """(closure peak sample indices, number of double peaks merged) (module text)."""
    sigma = 1.4826 * float(np.median(np.abs(d - np.median(d))))
    local = ndimage.maximum_filter1d(np.maximum(d, 0.0), size=2 * int(fs / fmin) + 1)
    height = np.maximum(
        np.maximum(PEAK_THRESHOLD * local, NOISE_SIGMAS * sigma), np.finfo(float).tiny
    )
    # a ripple on the flank of a peak is no second peak: it must stand out of its dip
    p, _ = signal.find_peaks(d, height=height, prominence=0.5 * height)
    if len(p) < 2:
        return p, 0
    gaps = np.diff(p) / fs
    regular = (gaps >= 1.0 / fmax) & (gaps <= 1.0 / fmin)
    t_med = float(np.median(gaps[regular])) if regular.any() else 1.0 / fmax
    window = min(max(DOUBLE_PEAK_S, DOUBLE_PEAK_FRACTION * t_med), 0.5 / fmax)
    # chains of peaks closer than the window are one event, at the largest of them
    group = np.concatenate([[0], np.cumsum(gaps >= window)])
    order = np.lexsort((-d[p], group))
    main = p[order[np.searchsorted(group[order], np.arange(group[-1] + 1))]]
    doubles = int(np.sum(np.bincount(group) > 1))
    # closures closer than the shortest period keep the larger one: find_peaks's distance
    # rule, on a signal that is zero but at the closures (all of them > 0)
    z = np.zeros(len(d))
    z[main] = d[main]
    kept, _ = signal.find_peaks(z, distance=max(int(fs / fmax), 1))
    return kept, doubles


def _kept_cycles(k: np.ndarray, fs: float, fmin: float) -> tuple[np.ndarray, int]:
    """(indices j of the kept cycles, closure k[j] to k[j+1]; number of intervals between
    closures up to 1/fmin long) (module text)."""
    if len(k) < 2:
        return np.array([], dtype=int), 0
    T = np.diff(k) / fs
    inside = T <= 1.0 / fmin
    ok = np.ones(len(T), bool)
    has_neighbour = np.zeros(len(T), bool)
    for nb_T, nb_in in (
        (np.r_[np.inf, T[:-1]], np.r_[False, inside[:-1]]),  # the previous cycle
        (np.r_[T[1:], np.inf], np.r_[inside[1:], False]),  # the next one
    ):
        ok &= ~nb_in | (np.maximum(T, nb_T) <= PERIOD_RATIO * np.minimum(T, nb_T))
        has_neighbour |= nb_in
    return np.flatnonzero(inside & ok & has_neighbour), int(inside.sum())


def _contact_maxima(e: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    """Mean number per cycle (samples start to end) of the maxima of e standing out by
    :data:`MAXIMA_PROMINENCE` of the cycle's peak-to-peak amplitude (module text)."""
    counts = []
    for a, b in zip(start, end):
        seg = e[a : b + 1]
        peaks, _ = signal.find_peaks(seg, prominence=MAXIMA_PROMINENCE * float(np.ptp(seg)))
        counts.append(len(peaks))
    return float(np.mean(counts))


def _openings(d: np.ndarray, start: np.ndarray, end: np.ndarray, fs: float) -> np.ndarray:
    """GOI (s, NaN without an opening peak) of each cycle from sample start to end: the
    lowest d more than 5 % of the cycle away from both ends, parabola-refined."""
    guard = np.maximum(np.round(0.05 * (end - start)).astype(int), 1)
    lo, hi = start + guard, end - guard
    idx = np.array([a + int(np.argmin(d[a : b + 1])) for a, b in zip(lo, hi)], dtype=int)
    delta, _ = _parabola(d, idx)
    inner = (idx > lo) & (idx < hi)
    return np.where(inner, (idx + delta) / fs, np.nan)


def _contact_quotients(e: np.ndarray, gci_s, period_s, fs: float, level: float) -> np.ndarray:
    """CQ of each cycle at the criterion ``level`` (module text)."""
    cq = np.full(len(gci_s), np.nan)
    for i, (g, T) in enumerate(zip(gci_s, period_s)):
        a, b = int(round(g * fs)), int(round((g + T) * fs))
        if a < 0 or b >= len(e) or b - a < 2:
            continue
        seg = e[a : b + 1]
        lo, hi = float(seg.min()), float(seg.max())
        if hi > lo:
            t = np.arange(len(seg)) / fs
            above = positive_intervals(t, seg - (lo + level * (hi - lo)))
            cq[i] = float(np.sum(above)) / t[-1]
    return cq


def _few_cycles(e, k, cycles, intervals, fs, fmin, fmax) -> str:
    """Why fewer than :data:`MIN_CYCLES` cycles were found (module text)."""
    n = len(e)
    # regular closures, or too few intervals to tell (a cycle needs a neighbour to be kept)
    if intervals and (len(cycles) >= 0.5 * intervals or intervals <= 2):
        return (
            f"fewer than {MIN_CYCLES} whole cycles in the EGG channel: {len(k)} closures in "
            f"{n / fs * 1e3:.0f} ms, {len(cycles)} cycles kept; give a longer voiced span"
        )
    try:
        vc = voicing(e, fs, fmin, fmax, frame_s=max(0.04, 2.0 / fmin))  # ≥ 2 periods
        periodic = int(vc.voiced.sum())
    except DataFileError:  # shorter than one voicing frame
        periodic = 0
    if periodic:
        return (
            f"the channel looks like speech, not an EGG: it is periodic ({periodic} voiced "
            f"frames, F0 {vc.f0_median_hz:.0f} Hz), but its derivative has no sharp closure "
            "peak per cycle standing out (as speech, or an EGG of phonation without a clear "
            "closure, e.g. breathy or falsetto, which the dEGG method cannot analyse); "
            "check the channel number"
        )
    return (
        f"the EGG channel is aperiodic: no regular closure peaks ({len(k)} peak"
        f"{'' if len(k) == 1 else 's'} of its derivative above {NOISE_SIGMAS:g} robust "
        f"standard deviations, {len(cycles)} regular cycles of {1e3 / fmax:.3g}–"
        f"{1e3 / fmin:.3g} ms); it holds no voicing, or is not an EGG"
    )


def _analyse(x, fs, fmin, fmax, criterion, polarity) -> tuple[EggAnalysis | None, str]:
    """(the analysis, "") or (None, why the channel is not an EGG)."""
    name, level = contact_criterion(criterion)
    _check_options(fs, fmin, fmax, polarity)
    x = np.asarray(x)
    _screen(x)
    fs, fmin, fmax = float(fs), float(fmin), float(fmax)
    if len(x) < MIN_CYCLES * fs / fmax:
        return None, (
            f"fewer than {MIN_CYCLES} whole cycles in the EGG channel: {len(x) / fs * 1e3:.1f} "
            f"ms hold fewer than {MIN_CYCLES} periods even at fmax = {fmax:g} Hz"
        )
    y = x.astype(np.float64)
    y = y - np.mean(y)
    hp = signal.butter(2, min(HIGHPASS_HZ, fmin / 3.0), "high", fs=fs, output="sos")
    y = signal.sosfiltfilt(hp, y)
    e = _smoothed(y, fs, CLOSURE_SMOOTH_S)
    d = np.gradient(e) * fs
    c = d - d.mean()
    var = float(np.mean(c * c))
    skew = float(np.mean(c**3)) / var**1.5 if var > 0 else 0.0
    notes: list[str] = []
    flipped = False
    if polarity == "auto":
        sign = -1 if skew < 0 else 1
        flipped = sign < 0
        if flipped:
            notes.append(
                f"the EGG is inverted (contact = down): its derivative's negative peaks "
                f"dominate (skewness {skew:.2f}); it was flipped"
            )
    else:
        sign = int(polarity)
        if sign * skew < 0:
            notes.append(
                f"polarity {sign:+d} as asked, although the derivative's opening peaks then "
                f"dominate (skewness {sign * skew:.2f}): the closures found may be openings"
            )
    if abs(skew) < 0.5:
        notes.append(
            f"the polarity is uncertain: the EGG's derivative is nearly symmetric (skewness "
            f"{skew:.2f})"
        )
    e, d = sign * e, sign * d
    k, doubles = _closures(d, fs, fmin, fmax)
    j, intervals = _kept_cycles(k, fs, fmin)
    if len(j) < MIN_CYCLES:
        return None, _few_cycles(e, k, j, intervals, fs, fmin, fmax)
    delta, _ = _parabola(d, np.clip(k, 1, len(d) - 2))
    all_gci = (k + delta) / fs
    gci, period = all_gci[j], all_gci[j + 1] - all_gci[j]
    maxima = _contact_maxima(e, k[j], k[j + 1])
    if maxima > SPEECH_MAXIMA:
        return None, (
            f"the channel looks like speech, not an EGG: its waveform has {maxima:.1f} "
            f"maxima per cycle (an EGG has one, the contact; at most {SPEECH_MAXIMA:g} "
            "accepted): it rings at formants; check the channel number"
        )
    d_open = sign * np.gradient(_smoothed(y, fs, OPENING_SMOOTH_S)) * fs
    goi = _openings(d_open, k[j], k[j + 1], fs)
    oq = (all_gci[j + 1] - goi) / period
    cq = _contact_quotients(e, gci, period, fs, level)
    if doubles:
        notes.append(
            f"{doubles} double closure peak{'s' if doubles > 1 else ''} (two peaks within "
            f"max({DOUBLE_PEAK_S * 1e3:g} ms, {100 * DOUBLE_PEAK_FRACTION:g} % of the period)) "
            "counted once, at the larger peak"
        )
    missing = int(np.sum(~np.isfinite(goi)))
    if missing:
        notes.append(
            f"{missing} of {len(j)} cycles have no opening peak (the contact falls until the "
            "next closure): no GOI or OQ for them"
        )
    if len(j) < 0.5 * intervals:
        notes.append(
            f"only {len(j)} of the {intervals} intervals between closures form regular "
            "cycles; the others were left out"
        )
    return EggAnalysis(gci, goi, period, oq, cq, name, level, sign, flipped, all_gci, fs, notes), ""


def egg_analysis(
    egg,
    fs: float,
    *,
    fmin: float = 60.0,
    fmax: float = 500.0,
    criterion="35%",
    polarity="auto",
) -> EggAnalysis:
    """Closures, openings, open and contact quotients of the EGG channel ``egg`` sampled at
    ``fs`` Hz (module text); times in s from its first sample.

    egg : one channel, of any scale (integer codes or floats)
    fmin, fmax : the range of F0 (Hz); intervals between closures outside 1/fmax … 1/fmin
        are no cycles
    criterion : the contact-quotient level: ``"25%"``, ``"35%"``, ``"3:7"``, ``"N%"`` or a
        fraction in (0, 1) of the cycle's peak-to-peak amplitude above its minimum
    polarity : ``"auto"`` (an inverted EGG is flipped, with a note), +1 (as recorded,
        positive = contact) or −1 (contact = down: flipped)

    Raises :class:`ParameterError` for bad options and :class:`DataFileError` for a channel
    that is flat, clipped, aperiodic, shorter than 3 whole cycles or looks like speech.
    """
    result, reason = _analyse(egg, fs, fmin, fmax, criterion, polarity)
    if result is None:
        raise DataFileError(reason)
    return result


def looks_like_egg(x, fs: float, *, fmin: float = 60.0, fmax: float = 500.0) -> tuple[bool, str]:
    """``(True, what was found)`` when the channel ``x`` sampled at ``fs`` Hz passes every
    check of :func:`egg_analysis` (module text), else ``(False, the reason it would give)``.
    Bad options raise :class:`ParameterError`."""
    try:
        result, reason = _analyse(x, fs, fmin, fmax, "35%", "auto")
    except DataFileError as exc:
        return False, str(exc)
    if result is None:
        return False, reason
    how = "inverted (contact = down)" if result.flipped else "positive = contact"
    return True, (
        f"an EGG: {len(result)} regular cycles at {result.f0_hz:.1f} Hz, one sharp closure "
        f"peak each, {how}"
    )


def _nearest(sorted_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index into the sorted, non-empty ``sorted_t`` of the element nearest to each of t."""
    i = np.clip(np.searchsorted(sorted_t, t), 1, max(len(sorted_t) - 1, 1))
    i = np.minimum(i, len(sorted_t) - 1)
    left = np.maximum(i - 1, 0)
    return np.where(np.abs(t - sorted_t[left]) <= np.abs(sorted_t[i] - t), left, i)


def egg_delay(egg_gci_s, acoustic_gci_s, max_delay_s: float = 0.003) -> float:
    """Delay (s) of the acoustic GCIs after the EGG's closures, acoustic minus EGG: positive
    when the sound arrives later (its travel from the glottis to the microphone).

    Each EGG closure is paired with its nearest acoustic GCI; pairs further apart than
    ``max_delay_s`` (s) are dropped (a closure missed or added on either side), and the
    delay is the median of the rest, then the median of the pairs within a quarter of
    ``max_delay_s`` of that (the pairs of a missed GCI with the next cycle's fall away).
    Raises :class:`ParameterError` when no pair is left."""
    if (
        isinstance(max_delay_s, bool)
        or not isinstance(max_delay_s, (int, float, np.number))
        or not 0 < max_delay_s < np.inf
    ):
        raise ParameterError(f"max_delay_s = {max_delay_s!r} s must be a positive number")
    eg = np.asarray(egg_gci_s, dtype=float)
    ac = np.sort(np.asarray(acoustic_gci_s, dtype=float))
    eg, ac = eg[np.isfinite(eg)], ac[np.isfinite(ac)]
    if not len(eg) or not len(ac):
        raise ParameterError("the delay needs closures of both the EGG and the sound")
    diff = ac[_nearest(ac, eg)] - eg
    diff = diff[np.abs(diff) <= max_delay_s]
    if not len(diff):
        raise ParameterError(
            f"no acoustic GCI lies within ±{max_delay_s * 1e3:g} ms of an EGG closure: are "
            "the channels simultaneous? otherwise widen max_delay_s"
        )
    first = float(np.median(diff))
    near = diff[np.abs(diff - first) <= 0.25 * max_delay_s]
    return float(np.median(near))


def compare_with_egg(
    egg: EggAnalysis, gci_s, goi_s=None, oq=None, *, delay_s=None, max_delay_s: float = 0.003
) -> dict:
    """Acoustic glottal instants against the EGG's, the EGG as truth, after removing the
    delay; both in s from the first sample of the same span.

    gci_s, goi_s, oq : per acoustic pulse (equal lengths, as the
        :class:`~casvoice.analysis.gci.GlottalInstants` of a recovered flow and its OQ): its
        closure (s), the opening before it (s) and its open quotient; goi_s and oq may be
        None
    delay_s : the acoustic delay (s); default :func:`egg_delay` of ``egg.all_gci_s`` and
        ``gci_s`` within ``max_delay_s``

    A pulse matches EGG cycle k when its closure, less the delay, lies within a quarter of
    T_k of GCI k+1, the closure that ends the open phase both describe. Returns ``{"delay_s",
    "gci_error_ms", "goi_error_ms", "oq_error", "matched_cycles", "egg_cycles",
    "matched_share"}``: each error acoustic minus EGG over the matched cycles, as
    ``{"median", "q1", "q3", "median_abs"}`` (ms for the instants, absolute for OQ; None
    without values); matched_share the share of the EGG's cycles matched (0 … 1).
    """
    gci_s = np.asarray(gci_s, dtype=float)
    n = len(gci_s)
    for what, v in (("goi_s", goi_s), ("oq", oq)):
        if v is not None and len(v) != n:
            raise ParameterError(f"{what} has {len(v)} values and gci_s {n}: one per pulse")
    if delay_s is None:
        delay = egg_delay(egg.all_gci_s, gci_s, max_delay_s)
    else:
        delay = float(delay_s)
    ac = gci_s - delay
    end = egg.gci_s + egg.period_s  # GCI k+1
    if n and len(egg):
        order = np.argsort(ac)
        pulse = order[_nearest(ac[order], end)]
        matched = np.abs(ac[pulse] - end) <= 0.25 * egg.period_s
    else:
        pulse, matched = np.zeros(len(egg), int), np.zeros(len(egg), bool)
    k, pulse = np.flatnonzero(matched), pulse[matched]
    goi_err = oq_err = np.array([])
    if goi_s is not None:
        goi_err = (np.asarray(goi_s, dtype=float)[pulse] - delay - egg.goi_s[k]) * 1e3
    if oq is not None:
        oq_err = np.asarray(oq, dtype=float)[pulse] - egg.oq[k]
    return {
        "delay_s": delay,
        "gci_error_ms": _errors((ac[pulse] - end[k]) * 1e3),
        "goi_error_ms": _errors(goi_err),
        "oq_error": _errors(oq_err),
        "matched_cycles": int(len(k)),
        "egg_cycles": len(egg),
        "matched_share": float(len(k) / len(egg)) if len(egg) else 0.0,
    }


def _errors(v) -> dict:
    """``{"median", "q1", "q3", "median_abs"}`` of the finite values of v."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    out = _quartiles(v)
    out["median_abs"] = float(np.median(np.abs(v))) if len(v) else None
    return out
