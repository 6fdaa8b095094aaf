"""Voicing, F0 and frame-wise IAIF of recorded speech (issue 10 §2).

Voicing and F0: :mod:`casvoice.analysis.voicing` (YIN), re-exported here.

Frame-wise IAIF (:func:`speech_iaif`): the same algorithm as
:func:`casvoice.analysis.iaif.iaif` (high-pass once over the whole signal, then
per frame), the formants and bandwidths the medians over the voiced frames; the flow of the
whole signal is the signal inverse filtered by each frame's tract polynomial over that
frame's hop (a time-varying FIR), then integrated once (lip radiation cancelled).

Tract estimate (``method``): ``"iaif"`` — each voiced frame's IAIF tract; ``"qcp"`` —
quasi-closed-phase analysis (:mod:`casvoice.analysis.qcp`, Airaksinen et al. 2014): the
closures of the IAIF flow (:func:`casvoice.analysis.gci.glottal_instants`, after the polarity
check) weight each frame's fit toward its closed phases. On the model's own radiated
pressure (16 kHz, exact integration) the detector's OQ of the recovered flow is 0.697 with
QCP and 0.741 with IAIF, against 0.692 on the flow that made it (``tests/test_qcp.py``).

Integration (``lip``): 0.99 by default, the leaky integrator of IAIF; ``lip=1`` integrates
exactly and removes the drift at zero phase (:func:`casvoice.analysis.iaif.integrate`),
which keeps a flat closed phase flat.

Polarity: a glottal flow derivative has its sharpest peak negative (the closure, −Ee of the
LF model). When most voiced frames of the recovered derivative have a larger positive than
negative peak, the recording is taken as inverted: the signal is flipped and a note says so.
The derivative is that of the flow under a running median of 1 ms (a quarter period at most;
:func:`casvoice.analysis.gci.running_median`): an inverse filter's undershoot right after
each closure falls and recovers within a fraction of a millisecond, and its recovery, a
sharp positive step, outvoted the closure in 60–64 % of the frames of the model's own radiated
pressure at 10 kHz (all of them vote right under the median, ``tests/test_qcp.py``).

Band (``band_hz``): a recording resampled above its own rate holds nothing above half that
rate, and the all-pole fit places its spare poles in the empty band anyway (a 2 kHz file at
10 kHz gave "formants" at 2258 Hz): resonances at or above ``band_hz`` are not formants,
are dropped frame by frame, and a note says what was dropped.

Not a voice (:func:`harmonic_contrast_db`, :data:`TONE_CONTRAST_DB`): YIN calls any periodic
frame voiced, a pure tone included, and the all-pole fit of a sinusoid returns two poles on
the unit circle around it (a 200 Hz tone: "F1 187, F2 216 Hz" at 2.5 Hz bandwidths). A
voice's source is a train of pulses whose every closure excites all harmonics at once: in
the radiated pressure the second-strongest harmonic lies within about 10 dB of the strongest
(medians over the voiced frames: −1 to −7.5 dB on the ARCTIC excerpts, the two EGG
recordings' microphones and the synthetic vowels of the tests; −10 dB on the EGG channels
themselves). A pure tone has one harmonic and the rest at the noise floor (−70 dB for a
16-bit tone, −48 dB for an 8-bit one, −27 dB with white noise only 10 dB below it). A
recording whose median contrast is below −20 dB is refused as not voice-like.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from ..errors import DataFileError, ParameterError
from .gci import BASELINE_MEDIAN_S, glottal_instants, running_median
from .iaif import iaif, integrate, lpc_formants
from .qcp import qcp_tract
from .voicing import Voicing, frame_starts, voicing

__all__ = ["METHODS", "SpeechIAIF", "Voicing", "harmonic_contrast_db", "speech_iaif", "voicing"]

#: Tract estimates of :func:`speech_iaif`.
METHODS = ("iaif", "qcp")
#: Median harmonic contrast (dB) below which a periodic recording is a tone, not a voice.
TONE_CONTRAST_DB = -20.0
#: Highest harmonic the contrast uses (Hz): a voice's harmonics are strong below it.
CONTRAST_MAX_HZ = 4000.0
#: Voiced frames the contrast is measured on, at most (evenly spread; its cost is per frame).
CONTRAST_FRAMES = 100


@dataclass
class SpeechIAIF:
    """Frame-wise IAIF of a recording.

    voicing: the :class:`Voicing`; f0_hz: median F0 over voiced frames; formants_hz,
    bandwidths_hz: medians over the voiced frames (a formant is reported when at least half
    of them have it); frame_formants_hz: per voiced frame, its first four (NaN-padded);
    signal: the analysed signal (flipped if the polarity was); flow, flow_derivative: the
    recovered glottal flow and its one-step differences, on the signal's samples; fs: Hz;
    vocal_tract: per frame the tract polynomial (``None`` for unvoiced frames); flipped: the
    polarity was inverted; notes: what was decided; method: the tract estimate.
    """

    voicing: Voicing
    f0_hz: float
    formants_hz: np.ndarray
    bandwidths_hz: np.ndarray
    frame_formants_hz: np.ndarray
    signal: np.ndarray
    flow: np.ndarray
    flow_derivative: np.ndarray
    fs: float
    vocal_tract: list
    flipped: bool
    notes: list[str] = field(default_factory=list)
    method: str = "iaif"

    @property
    def voiced_frames(self) -> int:
        return int(self.voicing.voiced.sum())


def harmonic_contrast_db(x, fs: float, vc: Voicing, band_hz: float = np.inf) -> np.ndarray:
    """Per frame of ``vc``: the level of the second-strongest harmonic of the frame's F0
    re the strongest (dB, ≤ 0; module text), NaN where unvoiced, where fewer than two
    harmonics lie below min(:data:`CONTRAST_MAX_HZ`, 0.9 ``band_hz``, 0.45 ``fs``), and on
    the voiced frames beyond :data:`CONTRAST_FRAMES` evenly spread ones.

    The harmonics' amplitudes are a least-squares fit of a constant and cos/sin pairs at
    k·F0 (k = 1 … K, F0 from YIN) to the frame: exact for any periodic frame, and white
    noise adds to them only its projection on those 2K functions, a share 2K/N of its
    energy over a frame of N samples."""
    x = np.asarray(x, dtype=float)
    frame = int(round(vc.frame_s * fs))
    hop = int(round(vc.hop_s * fs))
    starts = frame_starts(len(x), frame, hop)
    out = np.full(len(starts), np.nan)
    voiced = np.flatnonzero(vc.voiced)
    if len(voiced) > CONTRAST_FRAMES:
        voiced = voiced[np.linspace(0, len(voiced) - 1, CONTRAST_FRAMES).round().astype(int)]
    top = min(CONTRAST_MAX_HZ, 0.9 * band_hz, 0.45 * fs)
    t = np.arange(frame) / fs
    for i in voiced:
        f0 = vc.f0_hz[i]
        k = np.arange(1, int(top // f0) + 1)
        if len(k) < 2:
            continue
        ph = 2 * np.pi * f0 * np.outer(t, k)
        basis = np.column_stack([np.ones(frame), np.cos(ph), np.sin(ph)])
        c, *_ = np.linalg.lstsq(basis, x[starts[i] : starts[i] + frame], rcond=None)
        energy = np.sort(c[1 : 1 + len(k)] ** 2 + c[1 + len(k) :] ** 2)
        if energy[-1] > 0:
            out[i] = 10 * np.log10(max(energy[-2] / energy[-1], 1e-30))
    return out


def _framewise(x, fs, vc: Voicing, vt_order, glottis_order, lip):
    frame = int(round(vc.frame_s * fs))
    hop = int(round(vc.hop_s * fs))
    starts = frame_starts(len(x), frame, hop)
    tracts: list = [None] * len(starts)
    for i in np.flatnonzero(vc.voiced):
        s = starts[i]
        # only the tract is kept: its passes integrate leakily (lip ≤ 0.99) in any case
        tracts[i] = iaif(
            x[s : s + frame],
            fs,
            vt_order,
            glottis_order,
            None if lip is None else min(lip, 0.99),
            highpass_hz=0.0,
        )
    return starts, frame, hop, tracts


def _qcp_tracts(x, fs, vc: Voicing, starts, frame, flow, order):
    """Each voiced frame's QCP tract, weighted by the closures of ``flow``."""
    gci = glottal_instants(flow, fs, vc).all_gci_s * fs
    polys: list = [None] * len(starts)
    for i in np.flatnonzero(vc.voiced):
        s = starts[i]
        period = fs / vc.f0_hz[i]
        g = gci[(gci >= s - period) & (gci < s + frame)] - s
        polys[i] = qcp_tract(x[s : s + frame], fs, g, period, order)
    return polys


def _inverse_filter(x, starts, frame, hop, polys, lip, fs, highpass_hz):
    """The flow of the whole of ``x``: each sample filtered by the tract of the frame whose
    hop (centred in it) contains it, nearest voiced frame elsewhere, then integrated."""
    voiced = [i for i, a in enumerate(polys) if a is not None]
    centres = starts + frame // 2
    dg = np.zeros_like(x)
    bounds = np.concatenate([[0], (centres[1:] + centres[:-1]) // 2, [len(x)]])
    vc = np.array(voiced)
    for i in range(len(starts)):
        j = i if polys[i] is not None else int(vc[np.argmin(np.abs(vc - i))])
        a = polys[j]
        lo, hi = int(bounds[i]), int(bounds[i + 1])
        pre = max(lo - (len(a) - 1), 0)
        dg[lo:hi] = signal.lfilter(a, [1.0], x[pre:hi])[lo - pre :]
    return integrate(dg, lip, fs, highpass_hz or 40.0)


def speech_iaif(
    x,
    fs: float,
    vt_order: int | None = None,
    glottis_order: int | None = None,
    lip: float | None = 0.99,
    highpass_hz: float = 40.0,
    check_polarity: bool = True,
    method: str = "iaif",
    band_hz: float | None = None,
    **voicing_options,
) -> SpeechIAIF:
    """Voicing, F0 and frame-wise IAIF of the pressure ``x`` recorded at ``fs`` Hz.

    vt_order, glottis_order, lip, highpass_hz: as in :func:`casvoice.analysis.iaif.iaif`
    (lip 0.99: a microphone records the radiated pressure; 1: exact integration);
    check_polarity: flip an inverted recording (see the module text); method: the tract
    estimate, ``"iaif"`` or ``"qcp"`` (module text); band_hz: the highest frequency the
    recording holds (Hz; default fs/2; :attr:`casvoice.analysis.audio.Audio.band_hz`):
    no formant at or above it is reported (module text); voicing_options: passed to
    :func:`voicing`. Raises :class:`DataFileError` when no frame is voiced, or when the
    periodic frames hold a single harmonic (a tone, not a voice: module text).
    """
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    x = np.asarray(x, dtype=float)
    if highpass_hz:
        x = signal.sosfiltfilt(signal.butter(4, highpass_hz, "high", fs=fs, output="sos"), x)
    vc = voicing(x, fs, **voicing_options)
    if not vc.voiced.any():
        raise DataFileError(
            f"no voiced frames: none of the {len(vc.t_s)} frames is periodic in "
            f"{voicing_options.get('fmin', 60.0):g}–{voicing_options.get('fmax', 500.0):g} Hz"
        )
    band = fs / 2 if band_hz is None or not band_hz < fs / 2 else float(band_hz)
    contrast = harmonic_contrast_db(x, fs, vc, band)
    if np.isfinite(contrast).any() and np.nanmedian(contrast) < TONE_CONTRAST_DB:
        raise DataFileError(
            f"not voice-like: its {int(vc.voiced.sum())} periodic frames (F0 "
            f"{vc.f0_median_hz:.1f} Hz) hold a single harmonic — the second-strongest lies "
            f"{-np.nanmedian(contrast):.0f} dB below the strongest (median; a voice's lie "
            f"within about 10 dB, and more than {-TONE_CONTRAST_DB:.0f} dB is refused): a pure tone "
            "has no formants to find"
        )
    notes: list[str] = []
    starts, frame, hop, res = _framewise(x, fs, vc, vt_order, glottis_order, lip)
    polys = [r.vocal_tract if r is not None else None for r in res]
    dg = _inverse_filter(x, starts, frame, hop, polys, lip, fs, highpass_hz)
    flipped = False
    if check_polarity:
        # the vote reads the flow under a running median (module text)
        fm = running_median(dg, fs, min(BASELINE_MEDIAN_S, 0.25 / vc.f0_median_hz))
        votes = []
        for i in np.flatnonzero(vc.voiced):
            seg = np.diff(fm[starts[i] : starts[i] + frame])
            votes.append(-seg.min() >= seg.max())
        if np.mean(votes) < 0.5:
            flipped = True
            x, dg = -x, -dg
            notes.append(
                f"polarity inverted (the flow derivative's positive peaks were the larger in "
                f"{100 * (1 - np.mean(votes)):.0f} % of the voiced frames): the signal was flipped"
            )

    if method == "qcp":
        order = vt_order or 2 * round(fs / 2000) + 4
        polys = _qcp_tracts(x, fs, vc, starts, frame, dg, order)
        dg = _inverse_filter(x, starts, frame, hop, polys, lip, fs, highpass_hz)

    # per-frame formants from the tract polynomials (sign-independent), below the band
    rows = []
    bws = []
    dropped = []
    for i in np.flatnonzero(vc.voiced):
        f, b = lpc_formants(polys[i], fs)
        keep = f < band
        dropped.extend(f[~keep])
        f, b = f[keep], b[keep]
        rows.append(np.pad(f[:4], (0, 4 - len(f[:4])), constant_values=np.nan))
        bws.append(np.pad(b[:4], (0, 4 - len(b[:4])), constant_values=np.nan))
    if dropped:
        notes.append(
            f"the recording holds nothing above {band:g} Hz (half its own rate): "
            f"{len(dropped)} resonances of the all-pole fit above it (median "
            f"{np.median(dropped):.0f} Hz, {np.min(dropped):.0f}–{np.max(dropped):.0f} Hz) "
            "are not formants and were dropped"
        )
    if method == "qcp":
        notes.append(
            "tract by quasi-closed-phase analysis (QCP), weighted by the closures of the IAIF flow"
        )
    F, B = np.array(rows), np.array(bws)
    have = np.mean(np.isfinite(F), axis=0) >= 0.5
    formants = np.array([np.nanmedian(F[:, k]) for k in range(4) if have[k]])
    bandwidths = np.array([np.nanmedian(B[:, k]) for k in range(4) if have[k]])
    return SpeechIAIF(
        voicing=vc,
        f0_hz=vc.f0_median_hz,
        formants_hz=formants,
        bandwidths_hz=bandwidths,
        frame_formants_hz=F,
        signal=x,
        flow=dg,
        flow_derivative=np.diff(dg, prepend=dg[0]),
        fs=fs,
        vocal_tract=polys,
        flipped=flipped,
        notes=notes,
        method=method,
    )
